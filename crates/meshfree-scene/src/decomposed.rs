//! Scenes decomposed over MPI (feature `mpi`): what `mpirun -np N meshfree run scene.toml` and
//! `mpirun -np N meshfree resume DIR` run.
//!
//! Every rank reads the scene, generates the whole particle set and builds the whole solver,
//! then keeps its slab ([`meshfree_mpi::DistributedSph`], [`meshfree_mpi::DistributedMps`]).
//! The run loop is the one-process loop ([`crate::run`]) with these differences:
//!
//! - **Decisions**: whatever rests on the wall clock or a signal (how many steps a call takes,
//!   a checkpoint's age, a stop request) is rank 0's, broadcast; a write that fails on one rank
//!   fails the run on every rank at the same point ([`SceneError::RankFailed`] elsewhere).
//! - **Probes** are read where their particles are: each rank computes its part of every
//!   scene probe over its own particles (sums, a farthest or a nearest particle) and the parts
//!   are combined (`probes::across`), so a probe whose support straddles a cut reads every
//!   particle it reads in one process. A set with SPH's force probe or a user's probe is read
//!   on rank 0 from every rank's own particles of the kinds it reads (the fluid; MPS's walls;
//!   every particle for SPH's forces), gathered at each sample. Either way the sums run in
//!   another order than in one process, so values may differ from one process's by rounding.
//! - **Outputs**: rank 0 writes `probes.csv`, `summary.json` and the plots; each snapshot is one
//!   VTU piece a rank (`snapshot_NNNNN_R.vtu`, its own particles) joined by
//!   `snapshot_NNNNN.pvtu`, listed in `snapshots.pvd` (ParaView opens it as one dataset).
//! - **Checkpoints**: each rank's part (`checkpoint.rankR-of-N.G.state`, two alternating sets
//!   G) and rank 0's `checkpoint.state` with the run's state, the rank count and each part's
//!   hash; `resume` on the same rank count continues from the last complete one (another count
//!   is refused by name).
//! - **One rank** is the one-process run (same bytes): nothing is decomposed.
//!
//! SPH runs with the scene's walls (DBC or mDBC: mDBC's fluid ghosts reach past its ghost
//! nodes). Refused by name: the GPU backend.

use crate::engine::{solver_error, Engine};
use crate::error::SceneError;
use crate::generate::SceneParticles;
use crate::probes::{GatheredWalls, KindsRead, ProbeSet};
use crate::report::RunSummary;
use crate::run::{
    agreed, claim_output, drive, open_checkpoint, read_checkpoint_part, Drive, Ranks,
};
use crate::spec::{Method, Scene};
use crate::{ComputeBackend, RunOptions};
use meshfree_core::{
    BoundaryModel, Checkpoint, KernelFunction, NeighbourSearch, ParticleSet, ProbeContext, Reorder,
    Solver, SolverError, StateError, StateRecord, StepReport, Vector,
};
use meshfree_kernels::WendlandC2;
use meshfree_mpi::{DecompositionSettings, DistributedMps, DistributedSph, MpiError};
use meshfree_neighbours::CellList;
use meshfree_sph::SphWall;
use mpi::datatype::PartitionMut;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use std::path::Path;

/// The MPI job this process was started in by a launcher (`mpirun -np N`, more than one
/// rank), joined, for a program that runs scenes decomposed when launched so and alone
/// otherwise (the `meshfree` command, the examples):
///
/// ```no_run
/// use meshfree_scene::{decomposed::LaunchedJob, run, RunOptions, Scene};
///
/// let scene = Scene::from_file("scenes/kleefsman.toml").unwrap();
/// let job = LaunchedJob::join().unwrap();
/// let summary = match &job {
///     Some(job) => job.run(&scene, &RunOptions::default()),
///     None => run(&scene, &RunOptions::default()),
/// };
/// if job.as_ref().is_none_or(|j| j.is_root()) {
///     println!("{summary:?}");
/// }
/// ```
pub struct LaunchedJob {
    // Declared first, dropped first: the communicator before MPI is finalised.
    world: SimpleCommunicator,
    _universe: mpi::environment::Universe,
}

impl LaunchedJob {
    /// Joins the job (`Threading::Serialized`) if a launcher started this process as one of
    /// several ranks ([`crate::launched_ranks`]); `None` otherwise.
    pub fn join() -> Result<Option<Self>, SceneError> {
        if crate::launched_ranks().is_none() {
            return Ok(None);
        }
        let (universe, level) = mpi::initialize_with_threading(mpi::Threading::Serialized)
            .ok_or_else(|| SceneError::Backend("MPI could not be initialised".into()))?;
        if level < mpi::Threading::Serialized {
            return Err(SceneError::Backend(format!(
                "this MPI gives thread level {level:?}; a decomposed run needs Serialized"
            )));
        }
        Ok(Some(Self {
            world: universe.world(),
            _universe: universe,
        }))
    }

    /// Whether this is rank 0 (which prints and writes the run's files).
    pub fn is_root(&self) -> bool {
        self.world.rank() == 0
    }

    /// [`run_decomposed`] on the job's ranks.
    pub fn run(&self, scene: &Scene, options: &RunOptions) -> Result<RunSummary, SceneError> {
        run_decomposed(scene, options, self.world.duplicate())
    }

    /// [`resume_decomposed`] on the job's ranks.
    pub fn resume(
        &self,
        dir: &Path,
        t_end: Option<f64>,
        options: &RunOptions,
    ) -> Result<RunSummary, SceneError> {
        resume_decomposed(dir, t_end, options, self.world.duplicate())
    }
}

/// Runs `scene` decomposed over the ranks of `world` (every rank calls it with the same
/// scene): the outputs of [`crate::run`], written as the module documentation says. MPI must
/// be initialised with `Threading::Serialized` or above. With one rank this is [`crate::run`].
pub fn run_decomposed(
    scene: &Scene,
    options: &RunOptions,
    world: SimpleCommunicator,
) -> Result<RunSummary, SceneError> {
    scene.validate()?;
    if world.size() == 1 {
        return crate::run(scene, options);
    }
    let ranks = MpiRanks::new(&world);
    match scene.dimensions {
        2 => start::<2>(scene, options, world, &ranks, None),
        _ => start::<3>(scene, options, world, &ranks, None),
    }
}

/// Goes on with the decomposed run whose output folder is `dir` (every rank reads it: one
/// machine, or a shared file system), from its last complete checkpoint, on as many ranks as
/// wrote it, to `t_end` (the scene's, or a later one). With one rank this is
/// [`crate::resume`].
pub fn resume_decomposed(
    dir: &Path,
    t_end: Option<f64>,
    options: &RunOptions,
    world: SimpleCommunicator,
) -> Result<RunSummary, SceneError> {
    if world.size() == 1 {
        return crate::resume(dir, t_end, options);
    }
    let ranks = MpiRanks::new(&world);
    let opened = open_checkpoint(dir, t_end).and_then(|(scene, record)| {
        let part = read_checkpoint_part(dir, &record, ranks.rank, ranks.size)?;
        Ok((scene, record, part))
    });
    let (scene, record, part) = agreed(&ranks, opened)?;
    match scene.dimensions {
        2 => start::<2>(&scene, options, world, &ranks, Some((record, part))),
        _ => start::<3>(&scene, options, world, &ranks, Some((record, part))),
    }
}

/// The run's record (`checkpoint.state`) and this rank's part, when resuming.
type Resumed = Option<(StateRecord, StateRecord)>;

fn start<const D: usize>(
    scene: &Scene,
    options: &RunOptions,
    world: SimpleCommunicator,
    ranks: &MpiRanks,
    resumed: Resumed,
) -> Result<RunSummary, SceneError> {
    // What may fail on one rank only (a file) is agreed before the first collective of the
    // solver's construction.
    let prepared = prepare::<D>(scene, options);
    let (generated, probes) = agreed(ranks, prepared)?;
    // Rank 0 makes and locks the folder before any rank writes into it.
    let claimed = if ranks.rank == 0 {
        claim_output(scene).map(|(estimate, lock)| (estimate, Some(lock)))
    } else {
        scene.check_resources().map(|estimate| (estimate, None))
    };
    let (estimate, lock) = agreed(ranks, claimed)?;
    let (record, part) = resumed.unzip();
    // Collective: the ranks check that they were given the same particles and cut them.
    let reading = ProbeReading {
        reads: probes.reads(),
        across: probes.reads_across(),
    };
    let engine = build_engine(scene, &generated, reading, world, part.as_ref())?;
    let restored = record.is_some();
    drive(
        scene,
        options,
        Drive {
            engine,
            generated,
            probes,
            resume_from: record,
            estimate,
            lock,
            ranks: Some(ranks),
            restored,
        },
    )
}

/// The scene's particles and probes, after the checks of what a decomposed run refuses.
fn prepare<const D: usize>(
    scene: &Scene,
    options: &RunOptions,
) -> Result<(SceneParticles<D>, ProbeSet<D>), SceneError> {
    if options.backend == ComputeBackend::Gpu {
        return Err(SceneError::Backend(
            "a run over MPI ranks runs on the CPU (GPU ranks are not built): run it with \
             `--backend cpu`, or on one process"
                .into(),
        ));
    }
    let generated = scene.initial_particles_in::<D>()?;
    let probes = ProbeSet::new(scene, &generated)?;
    Ok((generated, probes))
}

/// How a run's probes read the ranks' particles.
#[derive(Clone, Copy, Debug)]
struct ProbeReading {
    /// The particles the probes read.
    reads: KindsRead,
    /// Whether every rank reads its own ([`ProbeSet::reads_across`]); otherwise rank 0
    /// gathers those the probes read from every rank.
    across: bool,
}

fn build_engine<const D: usize>(
    scene: &Scene,
    generated: &SceneParticles<D>,
    reading: ProbeReading,
    world: SimpleCommunicator,
    part: Option<&StateRecord>,
) -> Result<Engine<D>, SceneError> {
    let fluid = generated
        .particles
        .count_of(meshfree_core::ParticleKind::Fluid);
    let size = world.size();
    match scene.method {
        Method::Sph => {
            let solver = scene.sph_solver(generated)?;
            let params = solver.parameters().clone();
            let kernel = *solver.kernel();
            let parameters = format!(
                "{params:?}, boundary: {}",
                BoundaryModel::<f64, D>::name(solver.boundary())
            );
            let settings = DecompositionSettings::default();
            let inner = match part {
                None => DistributedSph::new(world, solver, settings),
                Some(part) => DistributedSph::resume(world, solver, settings, part),
            }
            .map_err(scene_error)?;
            let search = ProbeSearch::new(
                params.domain_min,
                params.domain_max,
                kernel.support_radius() + params.neighbour_skin,
                // The solids first for the force probe, which is gathered.
                !reading.across,
            )?;
            let rank = RankSolver {
                inner,
                counted_at_start: fluid,
                escaped: 0,
                search,
                reading,
                kernel: Some(kernel),
                name: format!("SPH (CPU, {size} MPI ranks)"),
            };
            Ok(rank.into_engine(false, size, parameters))
        }
        Method::Mps => {
            let solver = scene.mps_solver(generated)?;
            let params = solver.parameters().clone();
            let parameters = format!("{params:?}");
            let settings = DecompositionSettings::mps();
            let inner = match part {
                None => DistributedMps::new(world, solver, settings),
                Some(part) => DistributedMps::resume(world, solver, settings, part),
            }
            .map_err(scene_error)?;
            let search = ProbeSearch::new(
                params.domain_min,
                params.domain_max,
                params.effective_radius(),
                false,
            )?;
            let rank = RankSolver {
                inner,
                counted_at_start: generated.particles.len(),
                escaped: 0,
                search,
                reading,
                kernel: None,
                name: format!("MPS (CPU, {size} MPI ranks)"),
            };
            Ok(rank.into_engine(true, size, parameters))
        }
    }
}

/// A decomposition failure as the scene layer names it: the solvers' own errors as they are,
/// the rest as a solver error.
fn scene_error(e: MpiError) -> SceneError {
    solver_error(solver_failure(e))
}

fn solver_failure(e: MpiError) -> SolverError {
    match e {
        MpiError::Sph(e) => SolverError::new(e),
        MpiError::Mps(e) => SolverError::new(e),
        other => SolverError::new(other),
    }
}

/// The run loop's view of the ranks, on a communicator of its own (a duplicate of the
/// world's, so its collectives never meet the solver's).
struct MpiRanks {
    comm: SimpleCommunicator,
    rank: usize,
    size: usize,
}

impl MpiRanks {
    fn new(world: &SimpleCommunicator) -> Self {
        Self {
            comm: world.duplicate(),
            rank: world.rank() as usize,
            size: world.size() as usize,
        }
    }
}

impl Ranks for MpiRanks {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.size
    }

    fn root_value(&self, value: f64) -> f64 {
        let mut value = value;
        self.comm.process_at_rank(0).broadcast_into(&mut value);
        value
    }

    fn first_failure(&self, mine: Option<String>) -> Option<(usize, String)> {
        let failed = i32::from(mine.is_some());
        let mut all = vec![0i32; self.size];
        self.comm.all_gather_into(&failed, &mut all[..]);
        let first = all.iter().position(|&f| f != 0)?;
        let root = self.comm.process_at_rank(first as i32);
        let mut bytes = mine
            .filter(|_| first == self.rank)
            .unwrap_or_default()
            .into_bytes();
        let mut len = bytes.len() as u64;
        root.broadcast_into(&mut len);
        bytes.resize(len as usize, 0);
        root.broadcast_into(&mut bytes[..]);
        Some((first, String::from_utf8_lossy(&bytes).into_owned()))
    }

    fn all_values(&self, mine: u64) -> Vec<u64> {
        let mut all = vec![0u64; self.size];
        self.comm.all_gather_into(&mine, &mut all[..]);
        all
    }

    fn all_gather(&self, mine: &[f64]) -> Vec<Vec<f64>> {
        let counts: Vec<i32> = self
            .all_values(mine.len() as u64)
            .into_iter()
            .map(|n| n as i32)
            .collect();
        let displacements: Vec<i32> = counts
            .iter()
            .scan(0, |at, &n| {
                let start = *at;
                *at += n;
                Some(start)
            })
            .collect();
        let total = counts.iter().sum::<i32>() as usize;
        let mut all = vec![0.0; total];
        let mut partition = PartitionMut::new(&mut all[..], &counts[..], &displacements[..]);
        self.comm.all_gather_varcount_into(mine, &mut partition);
        counts
            .iter()
            .zip(&displacements)
            .map(|(&n, &at)| all[at as usize..(at + n) as usize].to_vec())
            .collect()
    }
}

/// What the scene layer needs of a decomposed solver beyond its step.
trait Decomposed<const D: usize>: Send {
    fn step(&mut self) -> Result<StepReport<f64>, MpiError>;
    fn time(&self) -> f64;
    fn steps(&self) -> u64;
    fn gather_kinds(
        &self,
        root: usize,
        keep: &dyn Fn(meshfree_core::ParticleKind) -> bool,
    ) -> Option<ParticleSet<f64, D>>;
    fn owned_particles(&self) -> ParticleSet<f64, D>;
    fn owned_total(&self) -> usize;
    fn save_state(&mut self, record: &mut StateRecord) -> Result<(), StateError>;
    fn warnings(&self) -> &[String];
    /// What the SPH force probe reads of the solids, gathered from their owners on `root`
    /// (`meshfree_mpi::DistributedSph::gather_solid_walls`); MPS has none (nothing sent).
    #[allow(clippy::type_complexity)]
    fn gather_solid_walls(
        &self,
        root: usize,
    ) -> Option<(Vec<u32>, Vec<bool>, Vec<Vector<f64, D>>)> {
        let _ = root;
        None
    }
}

/// [`Decomposed`] for a driver of `meshfree_mpi`, whose methods of the same names it forwards to.
macro_rules! decomposed {
    ($driver:ty $(, { $($extra:item)* })?) => {
        impl<const D: usize> Decomposed<D> for $driver {
            fn step(&mut self) -> Result<StepReport<f64>, MpiError> {
                <$driver>::step(self)
            }
            fn time(&self) -> f64 {
                <$driver>::time(self)
            }
            fn steps(&self) -> u64 {
                meshfree_core::Solver::steps(self.solver())
            }
            fn gather_kinds(
                &self,
                root: usize,
                keep: &dyn Fn(meshfree_core::ParticleKind) -> bool,
            ) -> Option<ParticleSet<f64, D>> {
                <$driver>::gather_kinds(self, root, keep)
            }
            fn owned_particles(&self) -> ParticleSet<f64, D> {
                <$driver>::owned_particles(self)
            }
            fn owned_total(&self) -> usize {
                <$driver>::owned_total(self)
            }
            fn save_state(&mut self, record: &mut StateRecord) -> Result<(), StateError> {
                <$driver>::save_state(self, record)
            }
            fn warnings(&self) -> &[String] {
                meshfree_core::Solver::warnings(self.solver())
            }
            $($($extra)*)?
        }
    };
}

decomposed!(DistributedSph<f64, D, WendlandC2<f64, D>, SphWall<f64, D>>, {
    fn gather_solid_walls(
        &self,
        root: usize,
    ) -> Option<(Vec<u32>, Vec<bool>, Vec<Vector<f64, D>>)> {
        DistributedSph::gather_solid_walls(self, root)
    }
});
decomposed!(DistributedMps<D>);

/// Rank 0's search over the particles gathered for the probes: one cell list of the solver's
/// interaction radius, or (SPH, whose force probe reads solids first) one over the solids and
/// one over the fluid, the solids first.
struct ProbeSearch<const D: usize> {
    solids: CellList<f64, D>,
    fluid: CellList<f64, D>,
    split: bool,
    gathered: ParticleSet<f64, D>,
    time: f64,
    /// Which gathered solids may pull and their walls' normals, in the gathered order (SPH
    /// with mDBC or the Riemann term at walls; empty otherwise), for the force probe.
    walls: GatheredWalls<D>,
}

impl<const D: usize> ProbeSearch<D> {
    fn new(
        min: Vector<f64, D>,
        max: Vector<f64, D>,
        radius: f64,
        split: bool,
    ) -> Result<Self, SceneError> {
        let cell_list = || {
            CellList::with_subdivision(min, max, radius, 2)
                .map_err(|e| SceneError::Solver(SolverError::new(e)))
        };
        Ok(Self {
            solids: cell_list()?,
            fluid: cell_list()?,
            split,
            gathered: ParticleSet::new(),
            time: 0.0,
            walls: GatheredWalls::default(),
        })
    }

    /// Takes the gathered particles (sorted by id) and sorts them as the searches do.
    fn set(&mut self, time: f64, all: ParticleSet<f64, D>) -> Result<(), SolverError> {
        self.time = time;
        if !self.split {
            self.gathered = all;
            let order = self
                .solids
                .update(self.gathered.positions())
                .map_err(SolverError::new)?;
            self.gathered.reorder(order);
            return Ok(());
        }
        let mut solids = ParticleSet::with_capacity(all.len());
        let mut fluid = ParticleSet::with_capacity(all.len());
        for i in 0..all.len() {
            let target = if all.kinds()[i].is_fluid() {
                &mut fluid
            } else {
                &mut solids
            };
            target.push_state(all.state(i));
        }
        let order = self
            .solids
            .update(solids.positions())
            .map_err(SolverError::new)?;
        solids.reorder(order);
        let order = self
            .fluid
            .update(fluid.positions())
            .map_err(SolverError::new)?;
        fluid.reorder(order);
        for i in 0..fluid.len() {
            solids.push_state(fluid.state(i));
        }
        self.gathered = solids;
        Ok(())
    }

    fn context<'a>(
        &'a self,
        kernel: Option<&'a dyn KernelFunction<f64, D>>,
    ) -> ProbeContext<'a, f64, D> {
        let p = &self.gathered;
        let ctx = if self.split {
            let solid = p.kinds().partition_point(|k| !k.is_fluid());
            ProbeContext::with_blocks(
                self.time,
                p,
                (&self.solids, 0..solid),
                (&self.fluid, solid..p.len()),
            )
        } else {
            ProbeContext::new(self.time, p, &self.solids)
        };
        let ctx = match kernel {
            Some(k) => ctx.with_kernel(k),
            None => ctx,
        };
        if self.walls.tension.is_empty() && self.walls.normals.is_empty() {
            ctx
        } else {
            ctx.with_solver(&self.walls)
        }
    }

    /// The walls of the gathered solids in their order, from the owners' (`ids` sorted, with
    /// `tension` and `normals` alongside, each empty or as long).
    fn match_walls(&mut self, ids: &[u32], tension: &[bool], normals: &[Vector<f64, D>]) {
        self.walls.tension.clear();
        self.walls.normals.clear();
        let p = &self.gathered;
        let solids = p.kinds().partition_point(|k| !k.is_fluid());
        for &id in &p.ids()[..solids] {
            let k = ids.binary_search(&id).ok();
            if !tension.is_empty() {
                self.walls.tension.push(k.is_none_or(|k| tension[k]));
            }
            if !normals.is_empty() {
                self.walls
                    .normals
                    .push(k.map_or(Vector::zeros(), |k| normals[k]));
            }
        }
    }
}

/// One rank of a decomposed scene run, as the run loop drives it ([`Solver`]): its step, the
/// count of particles removed over all ranks, rank 0's probe context over every rank's
/// particles, the rank's own particles as its state, its part of a checkpoint.
struct RankSolver<S, const D: usize> {
    inner: S,
    /// Particles that can leave the domain at the start (SPH: fluid; MPS: all).
    counted_at_start: usize,
    escaped: usize,
    search: ProbeSearch<D>,
    /// The particles the probes read (only those are gathered or searched), and where.
    reading: ProbeReading,
    kernel: Option<WendlandC2<f64, D>>,
    name: String,
}

impl<S: Decomposed<D>, const D: usize> RankSolver<S, D> {
    fn count_escaped(&self) -> usize {
        self.counted_at_start
            .saturating_sub(self.inner.owned_total())
    }
}

impl<S: Decomposed<D> + 'static, const D: usize> RankSolver<S, D> {
    /// The engine the run loop drives, with the particles removed so far (a resumed run's)
    /// counted over the ranks. Collective.
    fn into_engine(mut self, whole_steps_only: bool, size: i32, parameters: String) -> Engine<D> {
        self.escaped = self.count_escaped();
        Engine::from_parts(
            meshfree_core::boxed(self),
            whole_steps_only,
            format!("cpu, {size} MPI ranks"),
            parameters,
        )
    }
}

impl<S: Decomposed<D>, const D: usize> Solver<f64, D> for RankSolver<S, D> {
    type Error = SolverError;

    fn name(&self) -> &str {
        &self.name
    }

    fn time(&self) -> f64 {
        self.inner.time()
    }

    fn steps(&self) -> u64 {
        self.inner.steps()
    }

    /// The step on every rank, then the particles removed, counted over all ranks.
    fn step(&mut self) -> Result<StepReport<f64>, SolverError> {
        let report = self.inner.step().map_err(solver_failure)?;
        self.escaped = self.count_escaped();
        Ok(report)
    }

    /// This rank's own particles.
    fn read_state(&mut self, out: &mut ParticleSet<f64, D>) -> Result<(), SolverError> {
        *out = self.inner.owned_particles();
        Ok(())
    }

    /// Where the probes read across the ranks, this rank's own particles of the kinds they
    /// read, searched (nothing travels). Otherwise collective: on rank 0 every rank's own
    /// particles, gathered and searched; an empty context on the others (only rank 0 samples).
    fn probe_context(&mut self) -> Result<ProbeContext<'_, f64, D>, SolverError> {
        let time = self.inner.time();
        let reads = self.reading.reads;
        let kernel = self
            .kernel
            .as_ref()
            .map(|k| k as &dyn KernelFunction<f64, D>);
        if self.reading.across {
            let all = self.inner.owned_particles();
            let mut own = ParticleSet::with_capacity(all.len());
            for i in (0..all.len()).filter(|&i| reads.includes(all.kinds()[i])) {
                own.push_state(all.state(i));
            }
            self.search.set(time, own)?;
            return Ok(self.search.context(kernel));
        }
        let walls = if self.search.split {
            self.inner.gather_solid_walls(0)
        } else {
            None
        };
        match self.inner.gather_kinds(0, &|kind| reads.includes(kind)) {
            Some(all) => {
                self.search.set(time, all)?;
                if let Some((ids, tension, normals)) = walls {
                    self.search.match_walls(&ids, &tension, &normals);
                }
            }
            None => {
                self.search.time = time;
                self.search.gathered = ParticleSet::new();
            }
        }
        Ok(self.search.context(kernel))
    }

    fn escaped(&self) -> usize {
        self.escaped
    }

    fn warnings(&self) -> &[String] {
        self.inner.warnings()
    }

    fn checkpoint(&mut self) -> Option<&mut dyn Checkpoint> {
        Some(self)
    }
}

impl<S: Decomposed<D>, const D: usize> Checkpoint for RankSolver<S, D> {
    /// This rank's part.
    fn save_state(&mut self, record: &mut StateRecord) -> Result<(), StateError> {
        self.inner.save_state(record)
    }

    /// A rank resumes from its part when it is built ([`resume_decomposed`]); its state is not
    /// replaced afterwards.
    fn restore_state(&mut self, _: &StateRecord) -> Result<(), StateError> {
        Err(StateError::Unavailable {
            reason: "a rank of a decomposed run resumes when it is built (resume_decomposed)"
                .into(),
        })
    }
}

impl<S, const D: usize> std::fmt::Debug for RankSolver<S, D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name)
    }
}
