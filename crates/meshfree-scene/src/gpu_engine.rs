//! The SPH method on the GPU backend, as a scene runs it: the solver on the device and, for
//! probes and snapshots, an f64 copy of its state downloaded when they are due.

use crate::error::SceneError;
use crate::generate::SceneParticles;
use crate::spec::Scene;
use meshfree_boundary::SphWall;
use meshfree_core::motion::LinearMotion;
use meshfree_core::state::{Checkpoint, StateError, StateRecord};
use meshfree_core::{
    NeighbourSearch, ParticleSet, Permutation, ProbeContext, Reorder, Solver, StepReport, Vector,
};
use meshfree_gpu::{GpuError, GpuSphSolver};
use meshfree_neighbours::CellList;
use meshfree_sph::SphParameters;

/// The GPU solver with the f64 view the probes read: a [`Solver`] in f64 that wraps the f32
/// one, as a user's solver can wrap a built-in one. Built for a scene
/// ([`GpuEngine::for_scene`]) or from particles and parameters ([`GpuEngine::new`]), it is
/// driven by the scene's run loop through [`Engine::from_gpu`](crate::Engine::from_gpu) and
/// [`run_engine`](crate::run_engine). (The light loop of `meshfree-run` drives the f32
/// [`GpuSphSolver`] itself, without this view.)
pub struct GpuEngine {
    pub(crate) solver: GpuSphSolver,
    /// The CPU solver's parameters (the GPU runs their f32 copy).
    pub(crate) params: SphParameters<f64, 3>,
    /// The last downloaded state: solids first, then the fluid in the order of `fluid_search`.
    pub(crate) state: ParticleSet<f64, 3>,
    pub(crate) solid_count: usize,
    /// Whether each solid of `state` may pull the fluid (empty: every solid may).
    pub(crate) solid_tension: Vec<bool>,
    /// The wall's normal at each solid of `state`, under the Riemann dissipation at walls
    /// (empty otherwise), and the same by particle id.
    wall_normals: Vec<Vector<f64, 3>>,
    normals_by_id: Vec<Vector<f64, 3>>,
    pub(crate) fluid_search: CellList<f64, 3>,
    solid_search: CellList<f64, 3>,
    download: ParticleSet<f32, 3>,
    synced_steps: Option<u64>,
}

pub(crate) fn gpu_error(e: GpuError) -> SceneError {
    match e {
        GpuError::Sph(e) => SceneError::Sph(e),
        e => SceneError::Backend(e.to_string()),
    }
}

impl GpuEngine {
    /// The scene's SPH on the GPU: its particles, parameters, motions and boundary model
    /// (refusing the mDBC settings the GPU does not run). `generated` is
    /// [`Scene::initial_particles`]' output.
    pub fn for_scene(scene: &Scene, generated: &SceneParticles) -> Result<Self, SceneError> {
        if scene.sph.mdbc_every_stage == Some(false) {
            return Err(SceneError::Backend(
                "the GPU backend's mDBC corrects before every interaction \
                 (`mdbc_every_stage = true`): run once-per-step mDBC with `--backend cpu`"
                    .into(),
            ));
        }
        if scene.sph.slip.as_deref().is_some_and(|s| s != "wall") {
            return Err(SceneError::Backend(
                "the GPU backend's mDBC gives boundaries the wall's velocity only \
                 (`sph.slip = \"wall\"`): run other slip conditions with `--backend cpu`"
                    .into(),
            ));
        }
        let mut engine = Self::new(&generated.particles, scene.sph_parameters())?;
        for (s, solid) in scene.solids.iter().enumerate() {
            if let Some(m) = &solid.motion {
                let motion = LinearMotion::new(
                    Vector::from(m.velocity.map(|c| c as f32)),
                    m.start as f32,
                    m.stop.map_or(f32::MAX, |t| t as f32),
                );
                engine.set_motion(&generated.solid_ids(s), motion)?;
            }
        }
        if let SphWall::Modified(mdbc) = scene.sph_wall(&generated.particles) {
            let offsets: Vec<Option<Vector<f32, 3>>> = mdbc
                .ghost_offsets_by_id()
                .iter()
                .map(|o| o.map(|v| v.map(|c| c as f32)))
                .collect();
            engine
                .solver
                .use_mdbc(&offsets, mdbc.tension())
                .map_err(gpu_error)?;
            if scene.sph.riemann_walls == Some(true) {
                engine.normals_by_id = mdbc
                    .ghost_offsets_by_id()
                    .iter()
                    .map(|o| o.map_or(Vector::zeros(), |v| v.normalize()))
                    .collect();
                engine.synced_steps = None;
                engine.sync()?;
            }
        }
        Ok(engine)
    }

    /// SPH with DBC on the first GPU adapter, from f64 `particles` and `params` (run in f32 on
    /// the device; probes and snapshots read an f64 copy downloaded when they are due).
    pub fn new(
        particles: &ParticleSet<f64, 3>,
        params: SphParameters<f64, 3>,
    ) -> Result<Self, SceneError> {
        let single = particles.convert::<f32>();
        let solver = GpuSphSolver::new(single, params.convert::<f32>()).map_err(gpu_error)?;
        let search = || {
            CellList::new(
                params.domain_min,
                params.domain_max,
                2.0 * params.smoothing_length(),
            )
            .map_err(|e| SceneError::Backend(e.to_string()))
        };
        let (fluid_search, solid_search) = (search()?, search()?);
        let mut engine = Self {
            solver,
            params,
            state: ParticleSet::new(),
            solid_count: 0,
            solid_tension: Vec::new(),
            wall_normals: Vec::new(),
            normals_by_id: Vec::new(),
            fluid_search,
            solid_search,
            download: ParticleSet::new(),
            synced_steps: None,
        };
        engine.sync()?;
        Ok(engine)
    }

    /// Makes the solid particles `ids` follow `motion` (before the first step).
    pub(crate) fn set_motion(
        &mut self,
        ids: &[u32],
        motion: meshfree_core::motion::LinearMotion<f32, 3>,
    ) -> Result<(), SceneError> {
        self.solver.set_motion(ids, motion).map_err(gpu_error)?;
        self.synced_steps = None;
        self.sync()
    }

    /// Downloads the state (once per step count) and sorts it for the probes.
    pub(crate) fn sync(&mut self) -> Result<(), SceneError> {
        if self.synced_steps == Some(self.solver.steps()) {
            return Ok(());
        }
        self.solver
            .read_state(&mut self.download)
            .map_err(gpu_error)?;
        let d = &self.download;
        let mut state = d.convert::<f64>();
        for (p, &rho) in state.pressures_mut().iter_mut().zip(d.densities()) {
            *p = self.params.pressure(f64::from(rho));
        }
        // Solids first, then the fluid (ids are kept: probe members are ids).
        let (solids, fluid): (Vec<u32>, Vec<u32>) =
            (0..d.len() as u32).partition(|&i| !d.kinds()[i as usize].is_fluid());
        let solid_count = solids.len();
        let mut order = solids;
        order.extend(fluid);
        state.reorder(&Permutation::from_order(order).expect("a partition is a permutation"));
        let local = self
            .fluid_search
            .update(&state.positions()[solid_count..])
            .map_err(|e| SceneError::Backend(format!("probe search over the GPU state: {e}")))?;
        let mut order: Vec<u32> = Vec::with_capacity(state.len());
        order.extend(local.order().iter().map(|&o| o + solid_count as u32));
        let solid_order = self
            .solid_search
            .update(&state.positions()[..solid_count])
            .map_err(|e| SceneError::Backend(format!("probe search over the GPU state: {e}")))?;
        let mut all: Vec<u32> = solid_order.order().to_vec();
        all.extend(order);
        state.reorder(&Permutation::from_order(all).expect("a permutation"));
        let pulls = self.solver.pulls_by_id();
        self.solid_tension.clear();
        if !pulls.is_empty() {
            self.solid_tension.extend(
                state.ids()[..solid_count]
                    .iter()
                    .map(|&id| pulls[id as usize]),
            );
        }
        self.wall_normals.clear();
        if !self.normals_by_id.is_empty() {
            let by_id = &self.normals_by_id;
            self.wall_normals.extend(
                state.ids()[..solid_count]
                    .iter()
                    .map(|&id| by_id[id as usize]),
            );
        }
        self.state = state;
        self.solid_count = solid_count;
        self.synced_steps = Some(self.solver.steps());
        Ok(())
    }
}

impl GpuEngine {
    /// The f32 solver on the device.
    pub fn solver(&self) -> &GpuSphSolver {
        &self.solver
    }

    /// The walls' normals of the downloaded state in its solid order, for the force probes'
    /// pair law (empty without the Riemann dissipation at walls, or when `D` is not 3).
    pub(crate) fn wall_normals<const D: usize>(&self) -> &[Vector<f64, D>] {
        (&self.wall_normals as &dyn std::any::Any)
            .downcast_ref::<Vec<Vector<f64, D>>>()
            .map_or(&[], |v| v.as_slice())
    }
}

fn state_error(e: SceneError) -> StateError {
    StateError::Unavailable {
        reason: e.to_string(),
    }
}

/// The GPU's failures stay [`GpuError`]s; the f64 view's own (a probe search that cannot be
/// built) are reported as [`GpuError::Runtime`].
fn gpu_side(e: SceneError) -> GpuError {
    GpuError::Runtime(e.to_string())
}

impl Solver<f64, 3> for GpuEngine {
    type Error = GpuError;

    fn name(&self) -> &str {
        "SPH (GPU)"
    }

    fn time(&self) -> f64 {
        self.solver.time_f64()
    }

    fn steps(&self) -> u64 {
        self.solver.steps()
    }

    fn step(&mut self) -> Result<StepReport<f64>, GpuError> {
        let r = Solver::step(&mut self.solver)?;
        Ok(StepReport {
            step: r.step,
            time: self.solver.time_f64(),
            dt: f64::from(r.dt),
        })
    }

    fn advance_to(&mut self, target: f64) -> Result<u64, GpuError> {
        self.solver.advance_to(target)
    }

    fn advance_past(&mut self, target: f64) -> Result<u64, GpuError> {
        self.solver.advance_past(target)
    }

    fn read_state(&mut self, out: &mut ParticleSet<f64, 3>) -> Result<(), GpuError> {
        self.sync().map_err(gpu_side)?;
        out.clone_from(&self.state);
        Ok(())
    }

    /// The downloaded state, solids first (through their search), then the fluid.
    fn probe_context(&mut self) -> Result<ProbeContext<'_, f64, 3>, GpuError> {
        self.sync().map_err(gpu_side)?;
        let this: &Self = self;
        let (solid, n) = (this.solid_count, this.state.len());
        Ok(ProbeContext::with_blocks(
            this.solver.time_f64(),
            &this.state,
            (&this.solid_search, 0..solid),
            (&this.fluid_search, solid..n),
        )
        .with_solver(this))
    }

    fn set_end_time(&mut self, end: Option<f64>) {
        self.solver.set_end_time(end)
    }

    fn end_time(&self) -> Option<f64> {
        self.solver.end_time()
    }

    fn escaped(&self) -> usize {
        self.solver.escaped()
    }

    fn warnings(&self) -> &[String] {
        self.solver.warnings()
    }

    fn checkpoint(&mut self) -> Option<&mut dyn Checkpoint> {
        Some(self)
    }
}

impl Checkpoint for GpuEngine {
    fn save_state(&mut self, record: &mut StateRecord) -> Result<(), StateError> {
        self.solver.save_state(record)
    }

    /// Replaces the device's state by a saved one and downloads it for the probes.
    fn restore_state(&mut self, record: &StateRecord) -> Result<(), StateError> {
        self.solver.restore_state(record)?;
        self.synced_steps = None;
        self.sync().map_err(state_error)
    }
}
