//! The solver a scene runs with, built from its settings and particles.

use crate::dims::project;
use crate::error::SceneError;
use crate::generate::SceneParticles;
use crate::spec::{Method, Scene};
use meshfree_boundary::SphWall;
use meshfree_core::motion::LinearMotion;
use meshfree_core::{
    BoundaryModel, DynSolver, ParticleKind, ParticleSet, ProbeContext, StepReport,
};
use meshfree_kernels::WendlandC2;
use meshfree_mps::{MpsSolver, WallAndDummy};
use meshfree_sph::{DynamicBoundary, SphSolver};

/// The CPU SPH solver of a scene: Wendland C2 and the scene's boundary model.
pub type SceneSphSolver<const D: usize = 3> =
    SphSolver<f64, D, WendlandC2<f64, D>, SphWall<f64, D>>;

/// A scene's solver, whatever it is: the built-in SPH (CPU or GPU) and MPS, or a user's
/// [`Solver`](meshfree_core::Solver) boxed with [`meshfree_core::boxed`] and handed to
/// [`Engine::from_solver`]. The run loop ([`crate::run_engine`]) drives it through
/// [`DynSolver`] only. `D` is the scene's dimensions.
pub struct Engine<const D: usize = 3> {
    solver: Box<dyn DynSolver<f64, D>>,
    /// `None` for a user's solver.
    backend: Option<ComputeBackend>,
    /// The run's end is reached on a whole step (MPS), see [`Engine::set_end_time`].
    whole_steps_only: bool,
    description: String,
    parameters: String,
}

/// Where a scene's solver runs (`--backend cpu|gpu`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ComputeBackend {
    /// The CPU solvers (f64, rayon): both methods.
    #[default]
    Cpu,
    /// The wgpu backend (f32): SPH only; needs the `gpu` feature and an adapter.
    Gpu,
}

impl ComputeBackend {
    /// `"cpu"` or `"gpu"`, as [`FromStr`](std::str::FromStr) reads it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Cpu => "cpu",
            Self::Gpu => "gpu",
        }
    }
}

impl std::str::FromStr for ComputeBackend {
    type Err = SceneError;
    fn from_str(s: &str) -> Result<Self, SceneError> {
        match s {
            "cpu" => Ok(Self::Cpu),
            "gpu" => Ok(Self::Gpu),
            other => Err(SceneError::field(
                "backend",
                format!("`{other}` is not a backend: expected `cpu` or `gpu`"),
            )),
        }
    }
}

impl Scene {
    /// The particles of a 3D scene as its method starts from them:
    /// [`initial_particles_in`](Self::initial_particles_in)`::<3>`.
    pub fn initial_particles(&self) -> Result<SceneParticles, SceneError> {
        self.initial_particles_in::<3>()
    }

    /// The scene's particles as its method starts from them, in `D` dimensions (the scene's,
    /// or an error): the lattice with the method's boundary layers, for SPH the
    /// hydrostatic density of Eq. (6) at each particle's depth, for MPS the hydrostatic
    /// pressure of fluid and wall particles (what [`Engine::build`] does
    /// before it builds the solver; a user's solver starts here).
    pub fn initial_particles_in<const D: usize>(&self) -> Result<SceneParticles<D>, SceneError> {
        match self.method {
            Method::Sph => {
                let support = 2.0 * self.sph_parameters_in::<D>().smoothing_length();
                self.initial_particles_with::<D, _>(&DynamicBoundary, support)
            }
            Method::Mps => {
                let support = self.mps_parameters_in::<D>().effective_radius();
                self.initial_particles_with::<D, _>(&WallAndDummy, support)
            }
        }
    }

    /// The scene's particles as [`initial_particles_in`](Self::initial_particles_in) lays
    /// them, but with the solid layers that `model` asks for an interaction radius `support`
    /// ([`BoundaryModel::layer_kinds`]): for a solver built by hand with another kernel or
    /// boundary model (a kernel of support 4.5 dp needs five DBC layers, where the scene's
    /// Wendland C2 needs three).
    pub fn initial_particles_with<const D: usize, M: BoundaryModel<f64, D> + ?Sized>(
        &self,
        model: &M,
        support: f64,
    ) -> Result<SceneParticles<D>, SceneError> {
        if !(support.is_finite() && support > 0.0) {
            return Err(SceneError::field(
                "support",
                format!("{support} m: expected a finite interaction radius > 0"),
            ));
        }
        let layers = model.layer_kinds(support, self.dp);
        match self.method {
            Method::Sph => {
                let params = self.sph_parameters_in::<D>();
                let mut generated = self.generate_in::<D>(&layers)?;
                let depths: Vec<f64> = (0..generated.particles.len())
                    .map(|i| {
                        let x = generated.particles.positions()[i];
                        let fluid = generated.particles.kinds()[i].is_fluid();
                        generated.depth_of_water_above(&x, fluid)
                    })
                    .collect();
                for (i, depth) in depths.into_iter().enumerate() {
                    generated.particles.densities_mut()[i] = params.hydrostatic_density(depth);
                }
                Ok(generated)
            }
            Method::Mps => {
                let params = self.mps_parameters_in::<D>();
                let mut generated = self.generate_in::<D>(&layers)?;
                // The pressure of still water, ρ0 |g| depth, where MPS solves one (fluid and
                // wall particles): what the probes read at t = 0, before the first Poisson
                // solve, and that solve's warm start.
                let weight = self.fluid.rho0 * params.gravity.norm();
                for i in 0..generated.particles.len() {
                    let kind = generated.particles.kinds()[i];
                    if matches!(kind, ParticleKind::Fluid | ParticleKind::Wall) {
                        let x = generated.particles.positions()[i];
                        let depth = generated.depth_of_water_above(&x, kind.is_fluid());
                        generated.particles.pressures_mut()[i] = weight * depth;
                    }
                }
                Ok(generated)
            }
        }
    }

    /// The scene's CPU SPH solver on `particles` (from [`initial_particles`]): its
    /// parameters, Wendland C2, its boundary model and its imposed motions.
    ///
    /// [`initial_particles`]: Self::initial_particles
    pub fn sph_solver<const D: usize>(
        &self,
        particles: &SceneParticles<D>,
    ) -> Result<SceneSphSolver<D>, SceneError> {
        let params = self.sph_parameters_in::<D>();
        let wall = self.sph_wall(&particles.particles);
        let kernel = WendlandC2::new(params.smoothing_length())?;
        let mut solver =
            SphSolver::with_kernel_and_boundary(particles.particles.clone(), params, kernel, wall)?;
        for (s, solid) in self.solids.iter().enumerate() {
            if let Some(m) = &solid.motion {
                solver.set_motion(&particles.solid_ids(s), linear(m))?;
            }
        }
        Ok(solver)
    }

    /// The scene's MPS solver on `particles` (from [`initial_particles`]): its parameters,
    /// wall + dummy particles, the wall surfaces' collision and its imposed motions.
    ///
    /// [`initial_particles`]: Self::initial_particles
    pub fn mps_solver<const D: usize>(
        &self,
        particles: &SceneParticles<D>,
    ) -> Result<MpsSolver<f64, D>, SceneError> {
        let mut solver =
            MpsSolver::new(particles.particles.clone(), self.mps_parameters_in::<D>())?;
        if self.mps.wall_surface_collision.unwrap_or(true) {
            solver = solver.with_wall_surface(self.wall_geometry_in::<D>());
        }
        for (s, solid) in self.solids.iter().enumerate() {
            if let Some(m) = &solid.motion {
                solver.set_motion(&particles.solid_ids(s), linear(m))?;
            }
        }
        Ok(solver)
    }
}

impl Engine {
    /// An engine around the GPU solver (built for a scene, [`GpuEngine::for_scene`], or by
    /// hand, [`GpuEngine::new`]), for [`crate::run_engine`]: the run loop records its steps in
    /// batches, as `--backend gpu` does, and the summary names the adapter.
    ///
    /// [`GpuEngine::for_scene`]: crate::GpuEngine::for_scene
    /// [`GpuEngine::new`]: crate::GpuEngine::new
    #[cfg(feature = "gpu")]
    pub fn from_gpu(engine: crate::GpuEngine) -> Self {
        let description = format!("gpu: {}", engine.solver().context().description());
        let parameters = format!("{:?}", engine.solver().parameters());
        Self {
            solver: meshfree_core::boxed(engine),
            backend: Some(ComputeBackend::Gpu),
            whole_steps_only: false,
            description,
            parameters,
        }
    }

    /// Generates the particles of a 3D scene for its method, sets the initial state
    /// (hydrostatic densities for SPH), builds the solver and starts the imposed motions.
    pub fn build(scene: &Scene) -> Result<(Self, SceneParticles), SceneError> {
        Self::build_on(scene, ComputeBackend::Cpu)
    }

    /// The solver of a 3D `scene` on `backend`: [`build_in`](Engine::build_in)`::<3>`.
    pub fn build_on(
        scene: &Scene,
        backend: ComputeBackend,
    ) -> Result<(Self, SceneParticles), SceneError> {
        Engine::<3>::build_in(scene, backend)
    }
}

impl<const D: usize> Engine<D> {
    /// The solver of `scene`, in `D` dimensions (the scene's, or an error), on `backend`. The
    /// GPU backend runs 3D SPH only; anything else is a [`SceneError::Backend`] that says
    /// what to use instead.
    pub fn build_in(
        scene: &Scene,
        backend: ComputeBackend,
    ) -> Result<(Self, SceneParticles<D>), SceneError> {
        scene.validate()?;
        scene.check_dimensions::<D>()?;
        scene.check_resources()?;
        if backend == ComputeBackend::Gpu {
            if scene.method == Method::Mps {
                return Err(SceneError::Backend(
                    "MPS has no GPU backend (its pressure Poisson equation is solved on the CPU); \
                     run it with `--backend cpu`"
                        .into(),
                ));
            }
            if D != 3 {
                return Err(SceneError::Backend(format!(
                    "the GPU backend runs 3D scenes; this one is {D}D: run it with `--backend cpu`"
                )));
            }
            if !cfg!(feature = "gpu") {
                return Err(SceneError::Backend(
                    "this build has no GPU backend: rebuild with `--features gpu`, or run with \
                     `--backend cpu`"
                        .into(),
                ));
            }
        }
        let generated = scene.initial_particles_in::<D>()?;
        let engine = match (scene.method, backend) {
            #[cfg(feature = "gpu")]
            (Method::Sph, ComputeBackend::Gpu) => {
                let (solver, description, parameters) = gpu_solver(scene, &generated)?;
                Self {
                    solver,
                    backend: Some(ComputeBackend::Gpu),
                    whole_steps_only: false,
                    description,
                    parameters,
                }
            }
            (Method::Sph, _) => {
                let solver = scene.sph_solver(&generated)?;
                let parameters = format!(
                    "{:?}, boundary: {}",
                    solver.parameters(),
                    BoundaryModel::<f64, D>::name(solver.boundary())
                );
                Self {
                    solver: meshfree_core::boxed(solver),
                    backend: Some(ComputeBackend::Cpu),
                    whole_steps_only: false,
                    description: "cpu".into(),
                    parameters,
                }
            }
            (Method::Mps, _) => {
                let solver = scene.mps_solver(&generated)?;
                let parameters = format!("{:?}", solver.parameters());
                Self {
                    solver: meshfree_core::boxed(solver),
                    backend: Some(ComputeBackend::Cpu),
                    whole_steps_only: true,
                    description: "cpu".into(),
                    parameters,
                }
            }
        };
        Ok((engine, generated))
    }

    /// An engine around any solver (a user's, or a built-in one wrapped), for
    /// [`crate::run_engine`]. `description` names it in the run summary (its `backend` and
    /// `parameters`). Its checkpoints, when it has them, record the backend as `custom`:
    /// `meshfree resume` refuses them, since it cannot rebuild the solver.
    pub fn from_solver(solver: Box<dyn DynSolver<f64, D>>, description: impl Into<String>) -> Self {
        let description = description.into();
        Self {
            parameters: description.clone(),
            description,
            solver,
            backend: None,
            whole_steps_only: false,
        }
    }

    /// The solver, as the run loop drives it.
    pub fn solver(&mut self) -> &mut dyn DynSolver<f64, D> {
        self.solver.as_mut()
    }

    /// Takes one step.
    pub fn step(&mut self) -> Result<StepReport<f64>, SceneError> {
        self.solver.step().map_err(solver_error)
    }

    /// Steps until the time reaches `target` (s), never past it ([`Solver::advance_to`](
    /// meshfree_core::Solver::advance_to)); batched on the GPU. Returns the steps taken.
    pub fn advance_to(&mut self, target: f64) -> Result<u64, SceneError> {
        self.solver.advance_to(target).map_err(solver_error)
    }

    /// Steps until the time reaches `target` (s), the last step possibly past it (never past
    /// the end time); batched on the GPU. Returns the steps taken.
    pub fn advance_past(&mut self, target: f64) -> Result<u64, SceneError> {
        self.solver.advance_past(target).map_err(solver_error)
    }

    /// Makes no step pass `end` (s): the last step is shortened to land on it (on the GPU, to
    /// its two-float clock's rounding). MPS is the exception: its steps are never shortened,
    /// and its last step ends at or just past `end` (less than one step).
    ///
    /// Why: MPS's pressure is the solution of a Poisson equation whose source is divided by
    /// Δt² (Eq. (13) of the reference paper), so a short last step reads a different pressure
    /// from the same flow (in still water at dp 0.1: 6,056 Pa on the floor when the run ends
    /// at 0.1 s, 5,188 Pa when it goes on). The run loop interpolates each row between the
    /// steps either side of its time, so a row at `t` is the same whether the run ends at `t`
    /// or goes on. SPH's explicit step is shortened as before.
    pub fn set_end_time(&mut self, end: f64) {
        if !self.whole_steps_only {
            self.solver.set_end_time(Some(end));
        }
    }

    /// Adds the solver's state to `record` (see [`meshfree_core::Checkpoint`]; the GPU
    /// backend downloads its state first). A solver without checkpoints is a
    /// [`SceneError::Backend`].
    pub fn save_state(
        &mut self,
        record: &mut meshfree_core::StateRecord,
    ) -> Result<(), SceneError> {
        Ok(self.checkpoint()?.save_state(record)?)
    }

    /// Replaces the solver's state by the one saved in `record`.
    pub fn restore_state(&mut self, record: &meshfree_core::StateRecord) -> Result<(), SceneError> {
        Ok(self.checkpoint()?.restore_state(record)?)
    }

    /// The solver's checkpoint; a solver without one is a [`SceneError::Backend`].
    fn checkpoint(&mut self) -> Result<&mut dyn meshfree_core::Checkpoint, SceneError> {
        let name = self.solver.name().to_string();
        self.solver.checkpoint().ok_or_else(|| {
            SceneError::Backend(format!(
                "the solver `{name}` keeps no checkpoints (its `Solver::checkpoint` is `None`)"
            ))
        })
    }

    /// The current state as probes read it (the GPU backend downloads its state here).
    pub fn probe_context(&mut self) -> Result<ProbeContext<'_, f64, D>, SceneError> {
        self.solver.probe_context().map_err(solver_error)
    }

    /// The solver's particles into `out` ([`Solver::read_state`](meshfree_core::Solver::read_state);
    /// a rank of a decomposed run gives its own).
    pub(crate) fn read_state(&mut self, out: &mut ParticleSet<f64, D>) -> Result<(), SceneError> {
        self.solver.read_state(out).map_err(solver_error)
    }

    /// An engine of the scene layer around `solver` (a rank of a decomposed run).
    #[cfg_attr(not(feature = "mpi"), allow(dead_code))]
    pub(crate) fn from_parts(
        solver: Box<dyn DynSolver<f64, D>>,
        whole_steps_only: bool,
        description: String,
        parameters: String,
    ) -> Self {
        Self {
            solver,
            backend: Some(ComputeBackend::Cpu),
            whole_steps_only,
            description,
            parameters,
        }
    }

    /// The current particles (the GPU backend downloads them first).
    pub fn particles(&mut self) -> Result<&ParticleSet<f64, D>, SceneError> {
        Ok(self.probe_context()?.particles)
    }

    /// Where the solver runs; `None` for a user's solver ([`from_solver`](Self::from_solver)).
    pub fn backend(&self) -> Option<ComputeBackend> {
        self.backend
    }

    /// The backend and device, e.g. "cpu" or "gpu: NVIDIA H100 (DiscreteGpu, Vulkan)".
    pub fn backend_description(&self) -> &str {
        &self.description
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.solver.time()
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.solver.steps()
    }

    /// Fluid particles removed after leaving the domain.
    pub fn escaped(&self) -> usize {
        self.solver.escaped()
    }

    /// Warnings of guards that tripped under `guards = "warn"`.
    pub fn warnings(&self) -> &[String] {
        self.solver.warnings()
    }

    /// The method's parameters, as Rust writes them (for run summaries).
    pub fn parameters_description(&self) -> &str {
        &self.parameters
    }
}

/// The GPU solver of a 3D scene, boxed for an engine of `D` dimensions (the caller has checked
/// that `D` is 3, so the casts through `Any` are identities), with its description and
/// parameters.
#[cfg(feature = "gpu")]
#[allow(clippy::type_complexity)]
fn gpu_solver<const D: usize>(
    scene: &Scene,
    generated: &SceneParticles<D>,
) -> Result<(Box<dyn DynSolver<f64, D>>, String, String), SceneError> {
    use std::any::Any;
    let not_3d =
        || SceneError::Backend(format!("the GPU backend runs 3D scenes; this one is {D}D"));
    let generated = (generated as &dyn Any)
        .downcast_ref::<SceneParticles<3>>()
        .ok_or_else(not_3d)?;
    let engine = Engine::from_gpu(crate::gpu_engine::GpuEngine::for_scene(scene, generated)?);
    let (description, parameters) = (engine.description, engine.parameters);
    let solver: Box<dyn Any> = Box::new(engine.solver);
    let solver = solver
        .downcast::<Box<dyn DynSolver<f64, D>>>()
        .map_err(|_| not_3d())?;
    Ok((*solver, description, parameters))
}

/// A solver's failure as a scene error: the built-in solvers' own variants, anything else as
/// [`SceneError::Solver`].
pub(crate) fn solver_error(e: meshfree_core::SolverError) -> SceneError {
    let e = match e.downcast::<meshfree_sph::SphError>() {
        Ok(e) => return SceneError::Sph(e),
        Err(e) => e,
    };
    let e = match e.downcast::<meshfree_mps::MpsError>() {
        Ok(e) => return SceneError::Mps(e),
        Err(e) => e,
    };
    #[cfg(feature = "gpu")]
    let e = match e.downcast::<meshfree_gpu::GpuError>() {
        Ok(e) => return crate::gpu_engine::gpu_error(e),
        Err(e) => e,
    };
    SceneError::Solver(e)
}

fn linear<const D: usize>(m: &crate::spec::LinearMotionSpec) -> LinearMotion<f64, D> {
    LinearMotion::new(project(m.velocity), m.start, m.stop.unwrap_or(f64::MAX))
}
