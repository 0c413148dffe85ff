//! The run loop: step the engine, sample probes, snapshots and checkpoints at their
//! intervals, report progress, keep `summary.json` current, and write the plots at the end.
//!
//! What survives what: probe rows are flushed every 100 rows and at every checkpoint, stop
//! and end; `summary.json` and `checkpoint.state` are replaced atomically (a temporary file and
//! a rename), `summary.json` every [`RunOptions::summary_interval_s`] of wall time, so a killed
//! run leaves the last one whole. A run asked to stop ([`RunOptions::stop`], which the command
//! line sets on SIGINT and SIGTERM) finishes its step, writes a checkpoint when the scene keeps
//! them, flushes everything and writes the summary with `"status": "interrupted"`. An output
//! folder is locked (`DIR/.lock`, holding the process id) while a run writes it.

use crate::engine::{ComputeBackend, Engine};
use crate::error::SceneError;
use crate::estimate::ResourceEstimate;
use crate::generate::GeneratedWater;
use crate::generate::SceneParticles;
use crate::lock::OutputLock;
use crate::output::{write_atomic, Fnv64, ProbeCsv, Snapshots};
use crate::plot::read_csv_columns;
use crate::probes::ProbeSet;
use crate::report::{comparison_plots, progress_bar, write_summary, RunSummary};
use crate::run_state::{RunState, Schedule, MIN_CHECKPOINT_WALL_S};
use crate::spec::Scene;
use meshfree_core::{ProbeContext, StateRecord};
use meshfree_run::ProbeRows;
use std::path::Path;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// The file a run's checkpoints go to, in its output folder.
pub const CHECKPOINT_FILE: &str = "checkpoint.state";

/// The backend a checkpoint of a user's solver ([`Engine::from_solver`]) records.
const CUSTOM_BACKEND: &str = "custom";

/// How a run reports itself and when it stops early.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Show a progress bar (simulated time, Δt, ETA, particles) on standard error; it stays
    /// hidden anyway when standard error is not a terminal.
    pub progress: bool,
    /// Where the solver runs (`cpu` by default; `gpu` for SPH with the `gpu` feature).
    pub backend: ComputeBackend,
    /// Set to `true` (e.g. by a signal handler) to stop the run after its current step; the
    /// run then ends with [`SceneError::Interrupted`] and everything written.
    pub stop: Option<Arc<AtomicBool>>,
    /// Wall seconds between rewrites of `summary.json` during the run (default 10).
    pub summary_interval_s: f64,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            progress: true,
            backend: ComputeBackend::Cpu,
            stop: None,
            summary_interval_s: 10.0,
        }
    }
}

/// Runs `scene` to its `t_end`, writing into [`Scene::output_dir`]: `probes.csv` (if the scene
/// has probes), VTU snapshots and `snapshots.pvd` (if it asks for them), `checkpoint.state`
/// (if it has a `checkpoint_interval`), `summary.json`, and a PNG per `[[output.compare]]`
/// entry. Returns the summary; PNGs that could not be written are listed in its
/// `write_errors`. A solver failure, a failed probe or snapshot write, or a stop request ends
/// the run with the summary written and an error ([`SceneError::Run`],
/// [`SceneError::Interrupted`]); errors before the run starts ([`SceneError::Field`],
/// [`SceneError::Resources`], [`SceneError::Locked`]…) write nothing.
pub fn run(scene: &Scene, options: &RunOptions) -> Result<RunSummary, SceneError> {
    refuse_if_launched()?;
    scene.validate()?;
    execute(scene, options, None)
}

/// Runs `scene` as this process was started: decomposed over the ranks of the MPI job a
/// launcher started it in (`mpirun -np N`, a build with the `mpi` feature:
/// [`crate::decomposed::LaunchedJob`]), or alone ([`run`]). Returns the run's outcome and
/// whether this process reports it (rank 0, or the only process). It joins and leaves MPI
/// itself, which a process can do once: call it once.
pub fn run_as_launched(
    scene: &Scene,
    options: &RunOptions,
) -> (Result<RunSummary, SceneError>, bool) {
    #[cfg(feature = "mpi")]
    match crate::decomposed::LaunchedJob::join() {
        Ok(Some(job)) => return (job.run(scene, options), job.is_root()),
        Ok(None) => {}
        Err(e) => return (Err(e), true),
    }
    (run(scene, options), true)
}

/// The size of the MPI job this process was started in, and the variable that says it
/// (OpenMPI's, MPICH's and Slurm's launchers set one), if more than one rank.
pub fn launched_ranks() -> Option<(usize, &'static str)> {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"]
        .into_iter()
        .find_map(|name| {
            let size: usize = std::env::var(name).ok()?.trim().parse().ok()?;
            (size > 1).then_some((size, name))
        })
}

/// A one-process run started as one of several MPI ranks would run the whole scene on every
/// rank into the same folder: refused by name.
fn refuse_if_launched() -> Result<(), SceneError> {
    match launched_ranks() {
        Some((size, variable)) => Err(SceneError::Backend(format!(
            "this process is one of {size} MPI ranks ({variable} = {size}), and a one-process \
             run would run the whole scene on every rank into the same folder: decompose it \
             with `meshfree_scene::run_decomposed` (feature `mpi`; `meshfree run` does under \
             mpirun), or run it without mpirun"
        ))),
        None => Ok(()),
    }
}

/// Goes on with the run whose output folder is `dir`, from its last checkpoint
/// (`DIR/checkpoint.state`), on the backend that wrote it (`options.backend` is not used), to
/// `t_end` (the scene's, or a later one): the outputs are
/// appended to, cut back to what they held at the checkpoint, so they end as an uninterrupted
/// run's would.
pub fn resume(
    dir: &Path,
    t_end: Option<f64>,
    options: &RunOptions,
) -> Result<RunSummary, SceneError> {
    refuse_if_launched()?;
    let (scene, record) = open_checkpoint(dir, t_end)?;
    if let Ok(ranks) = record.u64("run.ranks") {
        return Err(SceneError::Checkpoint {
            path: dir.join(CHECKPOINT_FILE).display().to_string(),
            problem: format!(
                "written by a run decomposed over {ranks} MPI ranks: resume it with \
                 `mpirun -np {ranks} meshfree resume {}`",
                dir.display()
            ),
        });
    }
    let mut options = options.clone();
    // Checkpoints written before the backend was recorded are all of the CPU backend.
    options.backend = match record.text("run.backend") {
        Err(meshfree_core::StateError::Missing { .. }) => ComputeBackend::Cpu,
        Ok(CUSTOM_BACKEND) => {
            return Err(SceneError::field(
                "run.backend",
                "the checkpoint is of a user's solver (`Engine::from_solver`), which `resume` \
                 cannot rebuild: build it again and call `Engine::restore_state`",
            ))
        }
        backend => backend?.parse()?,
    };
    execute(&scene, &options, Some(record))
}

/// The scene and the record of the checkpoint in `dir`, checked (its checksum, its identity
/// against the folder's run), with the folder as its output and `t_end` if given (not before
/// the checkpoint's time).
pub(crate) fn open_checkpoint(
    dir: &Path,
    t_end: Option<f64>,
) -> Result<(Scene, StateRecord), SceneError> {
    let path = dir.join(CHECKPOINT_FILE);
    let bytes = std::fs::read(&path).map_err(|e| SceneError::io(&path, e))?;
    let refused = |problem: String| SceneError::Checkpoint {
        path: path.display().to_string(),
        problem,
    };
    let record = StateRecord::from_bytes(unseal(&bytes).map_err(refused)?)?;
    let mut scene = Scene::from_toml(record.text("run.scene")?).map_err(|e| {
        refused(format!(
            "its scene does not read ({e}): the checkpoint is damaged or not meshfree's"
        ))
    })?;
    check_identity(&record, &scene, dir).map_err(refused)?;
    scene.output.dir = Some(dir.display().to_string());
    if let Some(t) = t_end {
        scene.t_end = t;
    }
    scene.validate()?;
    let saved = record.f64("time")?;
    if scene.t_end < saved {
        return Err(SceneError::field(
            "t_end",
            format!(
                "{} s is before the checkpoint's time, {saved} s: a resumed run can only go on",
                scene.t_end
            ),
        ));
    }
    Ok((scene, record))
}

fn execute(
    scene: &Scene,
    options: &RunOptions,
    resume_from: Option<StateRecord>,
) -> Result<RunSummary, SceneError> {
    match scene.dimensions {
        2 => execute_in::<2>(scene, options, resume_from),
        _ => execute_in::<3>(scene, options, resume_from),
    }
}

fn execute_in<const D: usize>(
    scene: &Scene,
    options: &RunOptions,
    resume_from: Option<StateRecord>,
) -> Result<RunSummary, SceneError> {
    // Built before the folder is made: a refused backend or a bad probe writes nothing.
    let (engine, generated) = Engine::<D>::build_in(scene, options.backend)?;
    let probes = ProbeSet::new(scene, &generated)?;
    let (estimate, lock) = claim_output(scene)?;
    drive(
        scene,
        options,
        Drive {
            engine,
            generated,
            probes,
            resume_from,
            estimate,
            lock: Some(lock),
            ranks: None,
            restored: false,
        },
    )
}

/// Runs `scene` with a solver built outside the scene layer (a user's, or a built-in one
/// wrapped; see [`Engine::from_solver`]), its probes (the scene's from [`ProbeSet::new`], with
/// any a user [`push`](ProbeSet::push)ed) and the particles it started from
/// ([`Scene::initial_particles`]): the same outputs, summary and stop handling as [`run`].
/// `options.backend` is not used. `D` is the scene's dimensions.
pub fn run_engine<const D: usize>(
    scene: &Scene,
    engine: Engine<D>,
    generated: SceneParticles<D>,
    probes: ProbeSet<D>,
    options: &RunOptions,
) -> Result<RunSummary, SceneError> {
    refuse_if_launched()?;
    scene.validate()?;
    scene.check_dimensions::<D>()?;
    let mut engine = engine;
    check_solver_matches(scene, &mut engine, &generated)?;
    let (estimate, lock) = claim_output(scene)?;
    drive(
        scene,
        options,
        Drive {
            engine,
            generated,
            probes,
            resume_from: None,
            estimate,
            lock: Some(lock),
            ranks: None,
            restored: false,
        },
    )
}

/// Refuses a solver that was not built from `generated` (the scene's particles): another dp,
/// another scene or a set it changed gives another particle count, fluid count or mass. A run
/// of such a solver would score and report the wrong case under this scene's name.
fn check_solver_matches<const D: usize>(
    scene: &Scene,
    engine: &mut Engine<D>,
    generated: &SceneParticles<D>,
) -> Result<(), SceneError> {
    let ctx = engine
        .solver()
        .probe_context()
        .map_err(SceneError::Solver)?;
    let fluid_mass = |p: &meshfree_core::ParticleSet<f64, D>| -> (usize, f64) {
        let fluid = (0..p.len()).filter(|&i| p.kinds()[i].is_fluid());
        (fluid.clone().count(), fluid.map(|i| p.masses()[i]).sum())
    };
    let (solver_n, (solver_fluid, solver_mass)) = (ctx.particles.len(), fluid_mass(ctx.particles));
    let scene_n = generated.particles.len();
    let (scene_fluid, scene_mass) = fluid_mass(&generated.particles);
    let mismatch = |what: &str, solver: String, expected: String| {
        Err(SceneError::field(
            "solver",
            format!(
                "the solver's {what} is {solver}, but the scene (dp {} m) generates {expected}: \
                 build the solver from this scene's `initial_particles` (same dp and geometry)",
                scene.dp
            ),
        ))
    };
    if solver_n != scene_n {
        return mismatch("particle count", solver_n.to_string(), scene_n.to_string());
    }
    if solver_fluid != scene_fluid {
        return mismatch(
            "fluid particle count",
            solver_fluid.to_string(),
            scene_fluid.to_string(),
        );
    }
    // Sums of the same masses in another order agree to rounding, and a solver that holds
    // them in f32 (the GPU's) to f32's (each mass within 6e-8 of itself); another spacing
    // changes each mass by its cube, far more.
    if (solver_mass - scene_mass).abs() > 1e-6 * scene_mass {
        return mismatch(
            "fluid mass",
            format!("{solver_mass} kg"),
            format!("{scene_mass} kg"),
        );
    }
    if let Some(kernel) = ctx.kernel() {
        generated.check_kernel_support(meshfree_core::SphKernel::support_radius(&kernel))?;
    }
    Ok(())
}

/// Before anything is built: the resources checked, the output folder made and locked.
pub(crate) fn claim_output(scene: &Scene) -> Result<(ResourceEstimate, OutputLock), SceneError> {
    let estimate = scene.check_resources()?;
    let dir = scene.output_dir();
    std::fs::create_dir_all(&dir).map_err(|e| SceneError::io(&dir, e))?;
    Ok((estimate, OutputLock::acquire(&dir)?))
}

/// What a run starts with.
pub(crate) struct Drive<'r, const D: usize> {
    pub(crate) engine: Engine<D>,
    pub(crate) generated: SceneParticles<D>,
    pub(crate) probes: ProbeSet<D>,
    pub(crate) resume_from: Option<StateRecord>,
    pub(crate) estimate: ResourceEstimate,
    /// Rank 0's lock of the output folder (`None` on the other ranks of a decomposed run).
    pub(crate) lock: Option<OutputLock>,
    /// The other ranks of a run decomposed over MPI; `None` for one process.
    pub(crate) ranks: Option<&'r dyn Ranks>,
    /// The solver was built from `resume_from` already (a decomposed run's ranks resume from
    /// their own parts).
    pub(crate) restored: bool,
}

/// The processes of a run decomposed over MPI, as the run loop sees them
/// (`crate::decomposed`). Every rank runs the same loop and must make the same collective
/// calls in the same order, so whatever rests on the wall clock, a signal or a file write is
/// rank 0's decision or agreed: the length of a chunk of steps, a checkpoint's age, a stop
/// request, a failed write.
pub(crate) trait Ranks {
    /// This process's rank.
    fn rank(&self) -> usize;
    /// How many ranks run.
    fn size(&self) -> usize;
    /// Rank 0's `value`, on every rank.
    fn root_value(&self, value: f64) -> f64;
    /// The lowest rank's failure and its message, on every rank, if any rank has one.
    fn first_failure(&self, mine: Option<String>) -> Option<(usize, String)>;
    /// Every rank's `mine`, in rank order, on every rank.
    fn all_values(&self, mine: u64) -> Vec<u64>;
    /// Every rank's `mine` (of any length), in rank order, on every rank.
    #[cfg(feature = "mpi")]
    fn all_gather(&self, mine: &[f64]) -> Vec<Vec<f64>>;

    /// Rank 0's `flag`, on every rank.
    fn root_flag(&self, flag: bool) -> bool {
        self.root_value(if flag { 1.0 } else { 0.0 }) != 0.0
    }
}

/// The probes' row at the engine's state, on rank 0 (only its rows are written): read there
/// from the context of every rank's particles, or, where a decomposed run's probes read across
/// the ranks, by every rank from its own particles together.
fn sample_row<const D: usize>(
    probes: &mut ProbeSet<D>,
    ctx: &ProbeContext<'_, f64, D>,
    ranks: Option<&dyn Ranks>,
    root: bool,
    out: &mut [f64],
) {
    #[cfg(feature = "mpi")]
    if let Some(ranks) = ranks.filter(|_| probes.reads_across()) {
        probes.sample_across(ctx, ranks.rank(), &|mine| ranks.all_gather(mine), out);
        return;
    }
    #[cfg(not(feature = "mpi"))]
    let _ = ranks;
    if root {
        probes.sample(ctx, out);
    }
}

/// Rank 0's decision for every rank (one process decides alone).
fn decided(ranks: Option<&dyn Ranks>, flag: bool) -> bool {
    ranks.map_or(flag, |r| r.root_flag(flag))
}

/// `mine` if no rank failed; otherwise this rank's own error, or the lowest failing rank's
/// ([`SceneError::RankFailed`]). Collective.
pub(crate) fn agreed<X>(ranks: &dyn Ranks, mine: Result<X, SceneError>) -> Result<X, SceneError> {
    let failed = ranks.first_failure(mine.as_ref().err().map(ToString::to_string));
    match (mine, failed) {
        (Err(e), _) => Err(e),
        (Ok(_), Some((rank, message))) => Err(SceneError::RankFailed { rank, message }),
        (Ok(x), None) => Ok(x),
    }
}

/// After a stretch in which a rank may have failed on its own (a write): [`agreed`] on the
/// run's failure.
fn agree_failure(ranks: Option<&dyn Ranks>, failure: &mut Option<SceneError>) {
    if let Some(ranks) = ranks {
        *failure = agreed(ranks, failure.take().map_or(Ok(()), Err)).err();
    }
}

/// Wall seconds an [`Engine::advance_past`] call aims at, so that a stop request, a summary or
/// the progress bar waits no longer than about this (or one step).
const CHUNK_WALL_S: f64 = 0.2;

/// A run between its stages: what [`drive`] starts with, the run's own state and what its
/// summary reports.
struct Loop<'a, 'r, const D: usize> {
    scene: &'a Scene,
    options: &'a RunOptions,
    engine: Engine<D>,
    probes: ProbeSet<D>,
    state: RunState,
    /// The other ranks of a decomposed run.
    ranks: Option<&'r dyn Ranks>,
    /// Rank 0 writes the probe rows, the summary, the plots and the run's part of each
    /// checkpoint; every rank writes its piece of each snapshot and its part of each checkpoint.
    root: bool,
    dir: PathBuf,
    /// Whether the run samples probes: on rank 0 whether it has its file, elsewhere whether
    /// rank 0 has one (a file that could not be made has failed the run before the loop).
    sampling: bool,
    /// Series kept in memory for the probes a plot compares: the probe indices and their rows.
    compared: Vec<usize>,
    kept: Vec<Vec<(f64, f64)>>,
    /// The first failure of the run (a solver error, a write of rows or snapshots); agreed
    /// over the ranks before every collective decision.
    failure: Option<SceneError>,
    started: Instant,
    last_summary: Instant,
    last_progress: u64,
    bar: Option<indicatif::ProgressBar>,
    /// Simulated seconds an advance aims at: one step at first.
    chunk: f64,
    /// What the summary reports of the start.
    total: usize,
    fluid: usize,
    estimate: ResourceEstimate,
    scene_warnings: Vec<String>,
    generated_water: Vec<GeneratedWater>,
    _lock: Option<OutputLock>,
}

/// The run loop, in its stages: [`Loop::start`] (outputs opened or taken back from a
/// checkpoint), then per pass [`Loop::outputs`] (probe rows and snapshots due now),
/// [`Loop::checkpoint`] (a checkpoint due now, or the stop's), the end or the stop, and
/// [`Loop::advance`] (the solver to the next time anything is read); [`Loop::finish`] writes
/// the plots and the summary and says how the run ended.
pub(crate) fn drive<const D: usize>(
    scene: &Scene,
    options: &RunOptions,
    start: Drive<'_, D>,
) -> Result<RunSummary, SceneError> {
    let mut run = Loop::start(scene, options, start)?;
    let mut interrupted = false;
    while run.failure.is_none() {
        // Decided before the outputs, on the state they read.
        let (checkpoint_due, stepped) = run.checkpoint_due();
        run.outputs();
        agree_failure(run.ranks, &mut run.failure);
        if run.failure.is_some() {
            break;
        }
        let finished = run.engine.time() >= scene.t_end;
        let stop_asked = decided(
            run.ranks,
            options
                .stop
                .as_ref()
                .is_some_and(|s| s.load(Ordering::Relaxed)),
        );
        let stop_checkpoint =
            stop_asked && !finished && run.state.checkpoint_times.is_some() && stepped;
        if checkpoint_due || stop_checkpoint {
            run.checkpoint();
        }
        if finished {
            break;
        }
        if stop_asked {
            interrupted = true;
            break;
        }
        run.running_summary();
        run.advance();
    }
    run.finish(interrupted)
}

impl<'a, 'r, const D: usize> Loop<'a, 'r, D> {
    /// Opens the outputs of a fresh run (a stale checkpoint removed, the probe file created),
    /// or takes back the state of a resumed one (the solver, the schedules, the probe file cut
    /// back to the checkpoint's rows and the series a plot compares).
    fn start(
        scene: &'a Scene,
        options: &'a RunOptions,
        start: Drive<'r, D>,
    ) -> Result<Self, SceneError> {
        let Drive {
            mut engine,
            generated,
            probes,
            resume_from,
            estimate,
            lock,
            ranks,
            restored,
        } = start;
        let root = ranks.is_none_or(|r| r.rank() == 0);
        let dir = scene.output_dir();
        engine.set_end_time(scene.t_end);
        let total = generated.particles.len();
        let generated_water = generated.water.clone();
        let mut scene_warnings = scene.warnings();
        scene_warnings.extend(generated.warnings());
        for w in scene_warnings.iter().filter(|_| root) {
            eprintln!("warning: {w}");
        }
        let fluid = generated
            .particles
            .count_of(meshfree_core::ParticleKind::Fluid);
        // The solver holds its own copy; the generation's was only needed to set up the probes.
        drop(generated);

        let csv_path = dir.join("probes.csv");
        let mut failure: Option<SceneError> = None;
        let mut state = RunState {
            csv: None,
            rows: ProbeRows::new(scene.output.probe_interval, probes.columns().len()),
            last_checkpoint_at: None,
            recent_dt: 0.0,
            snapshots: scene
                .output
                .snapshot_interval
                .map(|every| (Snapshots::new(&dir), Schedule::new(every))),
            checkpoint_times: scene.output.checkpoint_interval.map(Schedule::new),
            checkpoint_generation: 0,
            particle_steps: 0.0,
            wall_before: 0.0,
            resumed_from: Vec::new(),
            last_checkpoint: None,
            write_errors: Vec::new(),
            files: Vec::new(),
        };
        match &resume_from {
            None => {
                // A checkpoint left by an earlier run in this folder does not belong to this one.
                let stale = dir.join(CHECKPOINT_FILE);
                if root && stale.exists() {
                    std::fs::remove_file(&stale).map_err(|e| SceneError::io(&stale, e))?;
                }
                if root {
                    remove_checkpoint_parts(&dir)?;
                }
                if root && !probes.columns().is_empty() {
                    // A file that cannot be created is a failed run with a summary, as a row
                    // that cannot be written is.
                    match ProbeCsv::create(&csv_path, probes.columns()) {
                        Ok(csv) => state.csv = Some(csv),
                        Err(e) => {
                            state.write_errors.push(e.to_string());
                            failure = Some(e.into());
                        }
                    }
                }
                // A fresh run: the first checkpoint comes one interval in, not at t = 0.
                if let Some(c) = state.checkpoint_times.as_mut() {
                    c.next = 1;
                }
            }
            Some(record) => {
                if !restored {
                    engine.restore_state(record)?;
                }
                let columns = if root { probes.columns() } else { &[] };
                state.restore_from(record, &dir, columns, engine.time())?;
            }
        }
        if state.csv.is_some() {
            state.files.push("probes.csv".to_string());
        }
        // Series kept in memory only for the probes a plot compares; a resumed run reads back
        // what the earlier part wrote.
        let compared: Vec<usize> = scene
            .output
            .compare
            .iter()
            .map(|c| {
                scene
                    .probes
                    .iter()
                    .position(|p| p.name() == c.probe)
                    .expect("validated")
            })
            .collect();
        let mut kept: Vec<Vec<(f64, f64)>> = vec![Vec::new(); compared.len()];
        if root && resume_from.is_some() {
            for (series, &p) in kept.iter_mut().zip(&compared) {
                *series = read_csv_columns(&csv_path, "time_s", &probes.columns()[p])?;
            }
        }
        let sampling = state.csv.is_some() || (!root && !probes.columns().is_empty());
        agree_failure(ranks, &mut failure);
        Ok(Self {
            scene,
            options,
            engine,
            probes,
            state,
            ranks,
            root,
            dir,
            sampling,
            compared,
            kept,
            failure,
            started: Instant::now(),
            last_summary: Instant::now(),
            last_progress: 0,
            bar: progress_bar(scene, options.progress).filter(|_| root),
            chunk: 1e-12,
            total,
            fluid,
            estimate,
            scene_warnings,
            generated_water,
            _lock: lock,
        })
    }

    /// Whether a scheduled checkpoint is due now: at most one a step, and at most one every
    /// [`MIN_CHECKPOINT_WALL_S`] of wall time (rank 0's clock). Also whether the solver has
    /// stepped since the last checkpoint.
    fn checkpoint_due(&self) -> (bool, bool) {
        let t = self.engine.time();
        let (stepped, aged) = self
            .state
            .last_checkpoint_at
            .map_or((true, true), |(step, at)| {
                (
                    step < self.engine.steps(),
                    at.elapsed().as_secs_f64() >= MIN_CHECKPOINT_WALL_S,
                )
            });
        let due = self.state.checkpoint_times.is_some_and(|s| s.due(t))
            && stepped
            && decided(self.ranks, aged);
        (due, stepped)
    }

    /// Stage 1: the probe rows and the snapshot due at the current time. A write that fails
    /// on one rank ends this stage there (the ranks agree after it).
    fn outputs(&mut self) {
        let t = self.engine.time();
        let sample_due = self.sampling && self.state.rows.due(t);
        let snapshot_due = self.state.snapshots.as_ref().is_some_and(|(_, s)| s.due(t));
        if !(sample_due || snapshot_due) {
            return;
        }
        let Self {
            engine,
            probes,
            state,
            kept,
            compared,
            ..
        } = self;
        // Collective in a decomposed run: rank 0's context holds every rank's particles.
        let ctx = match engine.probe_context() {
            Ok(ctx) => ctx,
            Err(e) => {
                self.failure = Some(e);
                return;
            }
        };
        if sample_due {
            sample_row(probes, &ctx, self.ranks, self.root, state.rows.values_mut());
            // A row at every sample time reached: the values there, interpolated linearly
            // between the last state sampled before it and this one; not past the end (an
            // MPS run's last step ends up to a step past it).
            let csv = &mut state.csv;
            let written = state
                .rows
                .write_due(t, self.scene.t_end, |ts, row| match csv {
                    Some(csv) => {
                        for (series, &p) in kept.iter_mut().zip(compared.iter()) {
                            series.push((ts, row[p]));
                        }
                        csv.row(ts, row)
                    }
                    None => Ok(()),
                });
            if let Err(e) = written {
                state.write_errors.push(e.to_string());
                self.failure = Some(e.into());
                return;
            }
        }
        if let Some((series, times)) = state.snapshots.as_mut().filter(|_| snapshot_due) {
            let written = match self.ranks {
                None => series.write(t, ctx.particles).map_err(SceneError::from),
                Some(r) => {
                    let _ = ctx;
                    write_snapshot_piece(engine, series, r, t)
                }
            };
            if let Err(e) = written {
                state.write_errors.push(e.to_string());
                self.failure = Some(e);
                return;
            }
            times.passed(t);
        }
    }

    /// Stage 2: a checkpoint (the scheduled one, or the stop's). A missed checkpoint costs a
    /// restart point, not the run.
    fn checkpoint(&mut self) {
        let t = self.engine.time();
        if let Some(c) = self.state.checkpoint_times.as_mut() {
            c.passed(t);
        }
        let written = match self.ranks {
            None => write_checkpoint(
                self.scene,
                &self.dir,
                &mut self.engine,
                &mut self.state,
                self.started,
            ),
            Some(r) => write_checkpoint_parts(
                self.scene,
                &self.dir,
                &mut self.engine,
                &mut self.state,
                self.started,
                r,
            ),
        };
        if let Err(e) = written {
            self.state.write_errors.push(e.to_string());
        }
        self.state.last_checkpoint_at = Some((self.engine.steps(), Instant::now()));
    }

    /// `summary.json` rewritten while the run goes on, every `summary_interval_s` (rank 0).
    fn running_summary(&mut self) {
        if self.root && self.last_summary.elapsed().as_secs_f64() >= self.options.summary_interval_s
        {
            self.last_summary = Instant::now();
            let summary = self.summary("running".into());
            if let Err(e) = write_summary(&self.dir, &summary) {
                self.state.write_errors.push(e.to_string());
            }
        }
    }

    /// Stage 3: the solver to the next time anything is read (a probe row, a snapshot, a
    /// checkpoint or the end), and no further than about [`CHUNK_WALL_S`] of wall time at
    /// the last call's pace. Within about a step of the next row's time the state of every
    /// step is sampled (the last one before the row's time is its interpolation's lower end)
    /// and the solver goes one step at a time.
    fn advance(&mut self) {
        let t = self.engine.time();
        let n = self.total - self.engine.escaped();
        let mut target = self.scene.t_end.min(t + self.chunk);
        let mut near_sample = false;
        if self.sampling {
            // About a step and a half before the next sample time (the time itself before
            // the first step).
            let approach = self.state.rows.next_time() - 1.5 * self.state.recent_dt;
            near_sample = t >= approach;
            target = target.min(approach);
        }
        for s in [
            self.state.snapshots.as_ref().map(|(_, s)| *s),
            self.state.checkpoint_times,
        ]
        .into_iter()
        .flatten()
        {
            // A time already passed (a checkpoint held back by its rule) does not hold the
            // solver where it is.
            if s.time() > t {
                target = target.min(s.time());
            }
        }
        if near_sample {
            if self.state.rows.needs(t) {
                match self.engine.probe_context() {
                    Ok(ctx) => {
                        let (probes, ranks, root) = (&mut self.probes, self.ranks, self.root);
                        self.state
                            .rows
                            .remember(t, |before| sample_row(probes, &ctx, ranks, root, before));
                    }
                    Err(e) => {
                        self.failure = Some(e);
                        return;
                    }
                }
            }
            match self.engine.step() {
                Ok(report) => {
                    self.state.particle_steps += n as f64;
                    self.state.recent_dt = report.dt;
                }
                Err(e) => {
                    self.failure = Some(e);
                    return;
                }
            }
        } else {
            let call = Instant::now();
            // On the CPU the loop steps one at a time until the target or CHUNK_WALL_S of wall
            // time, so the stop flag is read at least that often even when the time step
            // collapses (gravity of 1e30 gave steps of 1e-17 s against a first chunk of 1e-12
            // s: SIGINT went unanswered for minutes). The GPU records its batch in one call,
            // once the first step has measured the time step.
            let batched =
                self.engine.backend() == Some(ComputeBackend::Gpu) && self.state.recent_dt > 0.0;
            let advanced = if batched {
                self.engine.advance_past(target)
            } else {
                step_towards(
                    &mut self.engine,
                    target,
                    call,
                    &mut self.state.recent_dt,
                    self.ranks,
                )
            };
            match advanced {
                Ok(steps) => {
                    self.state.particle_steps += (n as u64 * steps) as f64;
                    let (advanced, wall) = (self.engine.time() - t, call.elapsed().as_secs_f64());
                    if steps > 0 && advanced > 0.0 {
                        if batched {
                            self.state.recent_dt = advanced / steps as f64;
                        }
                        // Grow at most tenfold a call, so a slow stretch is met within one call.
                        self.chunk = (CHUNK_WALL_S * advanced / wall.max(1e-9))
                            .min(10.0 * self.chunk.max(advanced));
                    }
                    if let Some(r) = self.ranks {
                        self.chunk = r.root_value(self.chunk);
                    }
                }
                Err(e) => {
                    self.failure = Some(e);
                    return;
                }
            }
        }
        // Every 20 steps (a GPU batch may take many at once).
        if self.engine.steps() >= self.last_progress + 20 {
            self.last_progress = self.engine.steps();
            if let Some(bar) = &self.bar {
                bar.set_position((self.engine.time() * 1000.0) as u64);
                bar.set_message(format!(
                    "dt {:.2e} s, {} particles",
                    self.state.recent_dt,
                    self.total - self.engine.escaped()
                ));
            }
        }
    }

    /// The summary of the run as it stands, with `status`.
    fn summary(&self, status: String) -> RunSummary {
        let (engine, state, scene) = (&self.engine, &self.state, self.scene);
        let wall = state.wall_before + self.started.elapsed().as_secs_f64();
        let (steps, time) = (engine.steps(), engine.time());
        RunSummary {
            status,
            scene: scene.name.clone(),
            method: scene.method.name().into(),
            dp: scene.dp,
            particles: self.total,
            fluid_particles: self.fluid,
            solid_particles: self.total - self.fluid,
            escaped: engine.escaped(),
            steps,
            simulated_time_s: time,
            mean_dt_s: if steps > 0 { time / steps as f64 } else { 0.0 },
            wall_time_s: wall,
            particle_steps_per_s: state.particle_steps / wall.max(1e-9),
            wall_s_per_simulated_s: if time > 0.0 { wall / time } else { f64::NAN },
            threads: rayon::current_num_threads(),
            ranks: self.ranks.map_or(1, |r| r.size()),
            backend: engine.backend_description().to_string(),
            estimate: self.estimate.clone(),
            resumed_from_s: state.resumed_from.clone(),
            last_checkpoint_s: state.last_checkpoint,
            scene_warnings: self.scene_warnings.clone(),
            generated_water: self.generated_water.clone(),
            warnings: engine.warnings().to_vec(),
            write_errors: state.write_errors.clone(),
            parameters: engine.parameters_description().to_string(),
            scene_definition: scene.clone(),
            files: state.files.clone(),
        }
    }

    /// The end: the probe rows flushed, the plots (a completed run), the summary, and how the
    /// run ended.
    fn finish(mut self, interrupted: bool) -> Result<RunSummary, SceneError> {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
        if let Some(csv) = self.state.csv.as_mut() {
            if let Err(e) = csv.flush() {
                self.state.write_errors.push(e.to_string());
                self.failure.get_or_insert(e.into());
            }
        }
        // Rank 0's failed flush fails the run on every rank.
        agree_failure(self.ranks, &mut self.failure);
        if self.state.snapshots.is_some() {
            self.state.files.push("snapshots.pvd".to_string());
        }
        // Only a checkpoint that is there: an interval past t_end writes none.
        if self.state.checkpoint_times.is_some() && self.state.last_checkpoint.is_some() {
            self.state.files.push(CHECKPOINT_FILE.to_string());
        }
        let time = self.engine.time();
        if self.root && self.failure.is_none() && !interrupted {
            let (files, errors) =
                comparison_plots(self.scene, &self.dir, &self.kept, &self.compared, time);
            self.state.files.extend(files);
            self.state.write_errors.extend(errors);
        }
        self.state.files.push("summary.json".into());
        let status = match (&self.failure, interrupted) {
            (Some(e), _) => format!("failed: {e}"),
            (None, true) => "interrupted".into(),
            (None, false) => "completed".into(),
        };
        let summary = self.summary(status);
        let written = if self.root {
            write_summary(&self.dir, &summary)
        } else {
            Ok(())
        };
        let dir_name = self.dir.display().to_string();
        match (self.failure, interrupted) {
            (Some(e), _) => Err(SceneError::Run {
                error: Box::new(e),
                dir: dir_name,
            }),
            (None, true) => Err(SceneError::Interrupted {
                time,
                steps: self.engine.steps(),
                dir: dir_name,
                resumable: summary.last_checkpoint_s.is_some(),
            }),
            (None, false) => written.map(|()| summary),
        }
    }
}

/// Steps until the time reaches `target` (at least one step) or [`CHUNK_WALL_S`] of wall time
/// has passed since `call`; keeps the last step's length in `recent_dt`; returns the steps.
fn step_towards<const D: usize>(
    engine: &mut Engine<D>,
    target: f64,
    call: Instant,
    recent_dt: &mut f64,
    ranks: Option<&dyn Ranks>,
) -> Result<u64, SceneError> {
    let mut steps = 0;
    loop {
        *recent_dt = engine.step()?.dt;
        steps += 1;
        let at_target = engine.time() >= target;
        // Rank 0's clock decides for every rank (the target is the same everywhere).
        if at_target || decided(ranks, call.elapsed().as_secs_f64() >= CHUNK_WALL_S) {
            return Ok(steps);
        }
    }
}

/// Saves the solver and the run's own state (schedules, output lengths, counters, the scene).
fn write_checkpoint<const D: usize>(
    scene: &Scene,
    dir: &Path,
    engine: &mut Engine<D>,
    state: &mut RunState,
    started: Instant,
) -> Result<(), SceneError> {
    let mut record = StateRecord::new();
    engine.save_state(&mut record)?;
    let backend = engine
        .backend()
        .map_or(CUSTOM_BACKEND, ComputeBackend::name);
    write_run_record(scene, dir, state, started, record, backend)?;
    state.last_checkpoint = Some(engine.time());
    Ok(())
}

/// Completes a checkpoint's `record` with the run's own part (the scene, the backend, the
/// schedules and counters, the identity) and writes it, sealed, to `DIR/checkpoint.state`.
fn write_run_record(
    scene: &Scene,
    dir: &Path,
    state: &mut RunState,
    started: Instant,
    mut record: StateRecord,
    backend: &str,
) -> Result<(), SceneError> {
    record.put_text("run.scene", scene.to_toml()?);
    record.put_text("run.backend", backend);
    state.save_into(
        &mut record,
        state.wall_before + started.elapsed().as_secs_f64(),
    )?;
    record.put_text("run.identity", identity(scene, &record)?);
    Ok(write_atomic(
        &dir.join(CHECKPOINT_FILE),
        &seal(record.to_bytes()),
    )?)
}

/// The file of rank `rank`'s part of a checkpoint of a run over `ranks` ranks, in the set
/// `generation` (0 or 1).
pub(crate) fn checkpoint_part_file(rank: usize, ranks: usize, generation: u64) -> String {
    format!("checkpoint.rank{rank}-of-{ranks}.{generation}.state")
}

/// Removes the checkpoint parts an earlier decomposed run left in `dir`.
fn remove_checkpoint_parts(dir: &Path) -> Result<(), SceneError> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with("checkpoint.rank") && name.ends_with(".state") {
            let path = entry.path();
            std::fs::remove_file(&path).map_err(|e| SceneError::io(&path, e))?;
        }
    }
    Ok(())
}

/// A decomposed run's checkpoint. Each rank writes its part (its solver's state, sealed) to
/// [`checkpoint_part_file`] of the current set; once every rank has, rank 0 writes
/// `checkpoint.state` with the run's own state, the rank count, the set and every part's
/// hash. The parts alternate between two sets, so the checkpoint that `checkpoint.state`
/// names stays whole while the next one is written (a rank killed in between leaves the last
/// complete one). A part that cannot be written skips the checkpoint on every rank.
fn write_checkpoint_parts<const D: usize>(
    scene: &Scene,
    dir: &Path,
    engine: &mut Engine<D>,
    state: &mut RunState,
    started: Instant,
    ranks: &dyn Ranks,
) -> Result<(), SceneError> {
    let (rank, size) = (ranks.rank(), ranks.size());
    let generation = state.checkpoint_generation;
    let mut part = StateRecord::new();
    let written = engine.save_state(&mut part).and_then(|()| {
        let bytes = seal(part.to_bytes());
        let path = dir.join(checkpoint_part_file(rank, size, generation));
        write_atomic(&path, &bytes)
            .map(|()| Fnv64::of(&bytes))
            .map_err(SceneError::from)
    });
    let hash = agreed(ranks, written)?;
    let hashes = ranks.all_values(hash);
    state.checkpoint_generation = 1 - generation;
    if rank == 0 {
        let mut record = StateRecord::new();
        record.put_f64("time", engine.time());
        record.put_u64("steps", engine.steps());
        record.put_u64("run.ranks", size as u64);
        record.put_u64("run.parts_generation", generation);
        let lines: Vec<String> = hashes.iter().map(|h| format!("{h:016x}")).collect();
        record.put_lines("run.part_hashes", &lines);
        write_run_record(
            scene,
            dir,
            state,
            started,
            record,
            ComputeBackend::Cpu.name(),
        )?;
    }
    state.last_checkpoint = Some(engine.time());
    Ok(())
}

#[cfg_attr(not(feature = "mpi"), allow(dead_code))]
/// This rank's part of a checkpoint that `record` (the run's `checkpoint.state`, read on every
/// rank) names: the part's record, after its hash was checked against the one recorded.
pub(crate) fn read_checkpoint_part(
    dir: &Path,
    record: &StateRecord,
    rank: usize,
    size: usize,
) -> Result<StateRecord, SceneError> {
    let checkpoint = dir.join(CHECKPOINT_FILE).display().to_string();
    let refused = |problem: String| SceneError::Checkpoint {
        path: checkpoint.clone(),
        problem,
    };
    let ranks = match record.u64("run.ranks") {
        Ok(n) => n as usize,
        Err(meshfree_core::StateError::Missing { .. }) => {
            return Err(refused(format!(
                "written by one process, not by a run over MPI ranks: resume it without mpirun \
                 (`meshfree resume {}`)",
                dir.display()
            )))
        }
        Err(e) => return Err(e.into()),
    };
    if ranks != size {
        return Err(refused(format!(
            "written by {ranks} MPI ranks, {size} are running: resume it with `mpirun -np \
             {ranks} meshfree resume {}` (repartitioning a checkpoint is not built)",
            dir.display()
        )));
    }
    let generation = record.u64("run.parts_generation")?;
    let hashes = record.lines("run.part_hashes")?;
    let path = dir.join(checkpoint_part_file(rank, size, generation));
    let bytes = std::fs::read(&path).map_err(|e| SceneError::io(&path, e))?;
    let actual = format!("{:016x}", Fnv64::of(&bytes));
    if hashes.get(rank) != Some(&actual) {
        return Err(SceneError::Checkpoint {
            path: path.display().to_string(),
            problem: format!(
                "its hash ({actual}) is not the one {CHECKPOINT_FILE} recorded for rank {rank} \
                 ({}): a part of another checkpoint, or damaged; refused",
                hashes.get(rank).map_or("none", String::as_str)
            ),
        });
    }
    let part = unseal(&bytes).map_err(|problem| SceneError::Checkpoint {
        path: path.display().to_string(),
        problem,
    })?;
    Ok(StateRecord::from_bytes(part)?)
}

/// This rank's piece of a decomposed run's snapshot (its own particles) and, on rank 0, the
/// `.pvtu` file that joins the pieces and the series with it.
fn write_snapshot_piece<const D: usize>(
    engine: &mut Engine<D>,
    series: &mut Snapshots,
    ranks: &dyn Ranks,
    time: f64,
) -> Result<(), SceneError> {
    let mut own = meshfree_core::ParticleSet::new();
    engine.read_state(&mut own)?;
    series.write_piece(ranks.rank(), &own)?;
    if ranks.rank() == 0 {
        Ok(series.write_parallel(time, ranks.size())?)
    } else {
        series.passed_parallel(time);
        Ok(())
    }
}

/// The last bytes of a checkpoint: this marker and the [`Fnv64`] hash of everything before it.
const SEAL: &[u8; 8] = b"MFSUM64\n";

/// A checkpoint's bytes with their checksum appended.
fn seal(mut bytes: Vec<u8>) -> Vec<u8> {
    let sum = Fnv64::of(&bytes);
    bytes.extend_from_slice(SEAL);
    bytes.extend_from_slice(&sum.to_le_bytes());
    bytes
}

/// The record of a sealed checkpoint, or what is wrong with it: any changed byte (the record
/// or the checksum) makes the sums differ.
fn unseal(bytes: &[u8]) -> Result<&[u8], String> {
    let n = bytes.len();
    if n < 16 || &bytes[n - 16..n - 8] != SEAL {
        return Err(format!(
            "no checksum at its end ({n} bytes): damaged, cut short, or written by a meshfree \
             older than checksummed checkpoints (2026-12-22): refused"
        ));
    }
    let (record, tail) = bytes.split_at(n - 16);
    let stored = u64::from_le_bytes(tail[8..].try_into().expect("eight bytes"));
    let actual = Fnv64::of(record);
    if stored != actual {
        return Err(format!(
            "its checksum differs ({actual:016x} computed, {stored:016x} stored): the file is \
             damaged; refused (resume from an earlier copy, or run again)"
        ));
    }
    Ok(record)
}

/// What a checkpoint says of the run it belongs to, as `key = value` lines: the scene's
/// name, method, dp, dimensions, backend and the hash of its text.
fn identity(scene: &Scene, record: &StateRecord) -> Result<String, SceneError> {
    Ok(format!(
        "name = {}\nmethod = {}\ndp = {:?}\ndimensions = {}\nbackend = {}\nscene_hash = {:016x}",
        scene.name,
        scene.method.name(),
        scene.dp,
        scene.dimensions,
        record.text("run.backend")?,
        Fnv64::of(scene.to_toml()?.as_bytes())
    ))
}

/// Refuses a checkpoint that is not of the run whose outputs are in `dir`: its identity
/// against its own scene (a checkpoint edited into another scene), and against the run that
/// `dir/summary.json` describes (another run's checkpoint copied into the folder). A folder
/// without a summary (a run killed before its first) is checked by its probe file's hash when
/// the rows are restored ([`ProbeCsv::resume`]).
fn check_identity(record: &StateRecord, scene: &Scene, dir: &Path) -> Result<(), String> {
    let saved = record
        .text("run.identity")
        .map_err(|e| format!("no identity ({e}): refused"))?;
    let own = identity(scene, record).map_err(|e| e.to_string())?;
    if saved != own {
        return Err(format!(
            "its identity ({}) is not its own scene's ({}): the file was changed",
            saved.replace('\n', ", "),
            own.replace('\n', ", ")
        ));
    }
    let Ok(text) = std::fs::read_to_string(dir.join("summary.json")) else {
        return Ok(());
    };
    let Ok(summary) = serde_json::from_str::<serde_json::Value>(&text) else {
        return Ok(());
    };
    let field = |k: &str| summary.get(k).cloned().unwrap_or(serde_json::Value::Null);
    let mut differs = Vec::new();
    if field("scene").as_str() != Some(scene.name.as_str()) {
        differs.push(format!("scene {} against {:?}", field("scene"), scene.name));
    }
    if field("method").as_str() != Some(scene.method.name()) {
        differs.push(format!(
            "method {} against {:?}",
            field("method"),
            scene.method.name()
        ));
    }
    if field("dp").as_f64() != Some(scene.dp) {
        differs.push(format!("dp {} against {}", field("dp"), scene.dp));
    }
    let backend = record.text("run.backend").unwrap_or("?");
    if field("backend")
        .as_str()
        .is_some_and(|b| !b.starts_with(backend))
    {
        differs.push(format!("backend {} against {backend:?}", field("backend")));
    }
    if differs.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "it is not the run of this folder (summary.json: {}): another run's checkpoint; \
             refused",
            differs.join(", ")
        ))
    }
}
