//! The solver a scene runs with, built from its settings and particles.

use crate::error::SceneError;
use crate::generate::SceneParticles;
use crate::spec::{Method, Scene, Shape, DEFAULT_SPH_BOUNDARY};
use meshfree_boundary::{
    ModifiedDynamicBoundary, Slip, SolidShape, SphWall, TankBox, Tension, WallGeometry,
};
use meshfree_core::motion::LinearMotion;
use meshfree_core::{BoundaryModel, ParticleSet, Vector};
use meshfree_kernels::WendlandC2;
use meshfree_mps::{
    MpsParameters, MpsSolver, Preconditioner, PressureGradient, SourceTerm, SurfacePressure,
    TimeStep, WallAndDummy,
};
use meshfree_sph::{
    DensityDiffusion, DynamicBoundary, EscapePolicy, PairEvaluation, SphParameters, SphSolver,
    Viscosity,
};

/// The CPU SPH solver of a scene: Wendland C2 and the scene's boundary model.
pub type SceneSphSolver = SphSolver<f64, 3, WendlandC2<f64, 3>, SphWall<f64, 3>>;

/// A scene's solver: SPH or MPS on the CPU, both in f64.
pub enum Engine {
    /// Weakly-compressible SPH.
    Sph(Box<SceneSphSolver>),
    /// MPS.
    Mps(Box<MpsSolver<3>>),
    /// SPH on the GPU backend (f32), with the f64 view its probes read.
    #[cfg(feature = "gpu")]
    SphGpu(Box<crate::gpu_engine::GpuEngine>),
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

fn vector(p: [f64; 3]) -> Vector<f64, 3> {
    Vector::from(p)
}

impl Scene {
    /// Water height of the sound speed (SPH) and of the MPS time-step cap: the highest top of
    /// a fluid block above the tank floor (or above the block's own bottom without a tank).
    pub fn water_height(&self) -> f64 {
        let floor = self.tank.as_ref().map(|t| t.min[2]);
        self.fluid_blocks
            .iter()
            .map(|b| {
                let (lo, hi) = b.shape.bounds();
                hi[2] - floor.unwrap_or(lo[2])
            })
            .fold(0.0, f64::max)
    }

    /// The SPH parameters of the scene: the library defaults, overridden by `[sph]`.
    pub fn sph_parameters(&self) -> SphParameters<f64, 3> {
        let (lo, hi) = self.domain_bounds();
        let s = &self.sph;
        let height = s.reference_height.unwrap_or_else(|| self.water_height());
        let mut p = SphParameters::new(self.dp, height, vector(lo), vector(hi));
        p.rho0 = self.fluid.rho0;
        p.gravity = vector(self.fluid.gravity);
        if let Some(v) = s.h_over_dp {
            p.h_over_dp = v;
        }
        if let Some(v) = s.coef_sound {
            p.coef_sound = v;
        }
        if let Some(v) = s.cfl {
            p.cfl = v;
        }
        if let Some(alpha) = s.alpha {
            p.viscosity = Viscosity::Artificial { alpha };
        }
        if s.laminar == Some(true) {
            p.viscosity = Viscosity::Laminar { nu: self.fluid.nu };
        }
        if s.pair_evaluation.as_deref() == Some("both_sides") {
            p.pair_evaluation = PairEvaluation::BothSides;
        }
        let delta = s.delta.unwrap_or(0.1);
        p.density_diffusion = match s.diffusion.as_deref() {
            Some("none") => DensityDiffusion::None,
            Some("fourtakas") => DensityDiffusion::Fourtakas { delta },
            Some("fourtakas_full") => DensityDiffusion::FourtakasFull { delta },
            _ => DensityDiffusion::MolteniColagrossi { delta },
        };
        p.escape = if s.remove_escaped.unwrap_or(true) {
            EscapePolicy::Remove
        } else {
            EscapePolicy::Stop
        };
        p.dt_min = 1e-4 * p.smoothing_length() / p.sound_speed();
        p.guard_action = self.guard_action();
        p
    }

    /// The SPH boundary model the scene asks for (`sph.boundary`, `sph.slip`).
    pub fn sph_boundary_name(&self) -> &str {
        self.sph.boundary.as_deref().unwrap_or(DEFAULT_SPH_BOUNDARY)
    }

    /// The wall surfaces of the scene (tank and solids), where mDBC mirrors its ghost nodes.
    pub fn wall_geometry(&self) -> WallGeometry<3> {
        let (moving, fixed): (Vec<_>, Vec<_>) =
            self.solids.iter().partition(|s| s.motion.is_some());
        let shapes = |solids: Vec<&crate::spec::Solid>| {
            solids.iter().map(|s| s.shape.wall_shape()).collect()
        };
        WallGeometry {
            tank: self.tank.as_ref().map(|t| TankBox {
                min: vector(t.min),
                max: vector(t.max),
                open_top: t.open_top,
            }),
            solids: shapes(fixed),
            moving_solids: shapes(moving),
        }
    }
}

impl Shape {
    /// The shape as the boundary models see it.
    fn wall_shape(&self) -> SolidShape<3> {
        match *self {
            Shape::Cuboid { min, max } => SolidShape::Cuboid {
                min: vector(min),
                max: vector(max),
            },
            Shape::Ball { centre, radius } => SolidShape::Ball {
                centre: vector(centre),
                radius,
            },
            Shape::Cylinder {
                base,
                radius,
                height,
            } => SolidShape::Cylinder {
                base: vector(base),
                radius,
                height,
            },
        }
    }
}

impl Scene {
    fn sph_wall(&self, particles: &ParticleSet<f64, 3>) -> SphWall<f64, 3> {
        match self.sph_boundary_name() {
            "mdbc" => {
                let slip = match self.sph.slip.as_deref() {
                    Some("no_slip") => Slip::NoSlip,
                    Some("free_slip") => Slip::FreeSlip,
                    _ => Slip::WallVelocity,
                };
                SphWall::Modified(
                    ModifiedDynamicBoundary::from_geometry(
                        particles,
                        &self.wall_geometry(),
                        self.dp,
                        slip,
                    )
                    .with_wall_tension(match self.sph.wall_tension.as_deref() {
                        Some("everywhere") => Tension::Everywhere,
                        Some("nowhere") => Tension::Nowhere,
                        _ => Tension::WhereResolved,
                    })
                    .with_every_stage(self.sph.mdbc_every_stage.unwrap_or(true)),
                )
            }
            _ => SphWall::Dynamic(DynamicBoundary),
        }
    }

    fn guard_action(&self) -> meshfree_core::guard::GuardAction {
        match self.guards {
            crate::spec::Guards::Stop => meshfree_core::guard::GuardAction::Stop,
            crate::spec::Guards::Warn => meshfree_core::guard::GuardAction::Warn,
        }
    }

    /// The MPS parameters of the scene: the library defaults, overridden by `[mps]`.
    pub fn mps_parameters(&self) -> MpsParameters<3> {
        let (lo, hi) = self.domain_bounds();
        let s = &self.mps;
        let mut p = MpsParameters::new(self.dp, self.water_height(), vector(lo), vector(hi));
        p.rho = self.fluid.rho0;
        p.nu = self.fluid.nu;
        p.gravity = vector(self.fluid.gravity);
        if let Some(v) = s.re_over_l0 {
            p.re_over_l0 = v;
        }
        if let Some(v) = s.compressibility {
            p.compressibility = v;
        }
        if let Some(v) = s.relaxation {
            p.relaxation = v;
        }
        if s.collision == Some(false) {
            p.collision = None;
        }
        if let Some(v) = s.tolerance {
            p.tolerance = v;
        }
        match s.preconditioner.as_deref() {
            Some("ic0") => p.preconditioner = Preconditioner::IncompleteCholesky { blocks: 2 },
            Some("jacobi") => p.preconditioner = Preconditioner::Jacobi,
            _ => {}
        }
        match s.source.as_deref() {
            Some("higher_order") => p.source = SourceTerm::HigherOrder,
            Some("error_compensating") => p.source = SourceTerm::ErrorCompensating,
            _ => {}
        }
        if s.pressure_gradient.as_deref() == Some("symmetric") {
            p.pressure_gradient = PressureGradient::Symmetric;
        }
        // Scenes default to the surface condition that measured better on the Kleefsman case
        // (docs/validation.md, "MPS walls and sensors"); the solver's own default is the
        // paper's P = 0.
        if s.surface_pressure.as_deref() != Some("zero") {
            p.surface_pressure = SurfacePressure::HalfSpacingHydrostatic;
        }
        if let TimeStep::Cfl { cfl, max_dt } = p.time_step {
            p.time_step = TimeStep::Cfl {
                cfl: s.cfl.unwrap_or(cfl),
                max_dt: s.max_dt.unwrap_or(max_dt),
            };
        }
        p.remove_escaped = true;
        p.guard_action = self.guard_action();
        p
    }
}

impl Engine {
    /// Generates the scene's particles for its method, sets the initial state (hydrostatic
    /// densities for SPH), builds the solver and starts the imposed motions.
    pub fn build(scene: &Scene) -> Result<(Self, SceneParticles), SceneError> {
        Self::build_on(scene, ComputeBackend::Cpu)
    }

    /// The solver of `scene` on `backend`. The GPU backend runs SPH only, without moving
    /// solids; anything else is a [`SceneError::Backend`] that says what to use instead.
    pub fn build_on(
        scene: &Scene,
        backend: ComputeBackend,
    ) -> Result<(Self, SceneParticles), SceneError> {
        scene.validate()?;
        scene.check_resources()?;
        if backend == ComputeBackend::Gpu {
            if scene.method == Method::Mps {
                return Err(SceneError::Backend(
                    "MPS has no GPU backend (its pressure Poisson equation is solved on the CPU); \
                     run it with `--backend cpu`"
                        .into(),
                ));
            }
            if !cfg!(feature = "gpu") {
                return Err(SceneError::Backend(
                    "this build has no GPU backend: rebuild with `--features gpu`, or run with \
                     `--backend cpu`"
                        .into(),
                ));
            }
        }
        match scene.method {
            Method::Sph => {
                let params = scene.sph_parameters();
                let support = 2.0 * params.smoothing_length();
                let layers =
                    BoundaryModel::<f64, 3>::layer_kinds(&DynamicBoundary, support, scene.dp);
                let mut generated = scene.generate(&layers)?;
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
                #[cfg(feature = "gpu")]
                if backend == ComputeBackend::Gpu {
                    if scene.sph.mdbc_every_stage == Some(false) {
                        return Err(SceneError::Backend(
                            "the GPU backend's mDBC corrects before every interaction \
                             (`mdbc_every_stage = true`): run once-per-step mDBC with \
                             `--backend cpu`"
                                .into(),
                        ));
                    }
                    if scene.sph.slip.as_deref().is_some_and(|s| s != "wall") {
                        return Err(SceneError::Backend(
                            "the GPU backend's mDBC gives boundaries the wall's velocity only \
                             (`sph.slip = \"wall\"`): run other slip conditions with \
                             `--backend cpu`"
                                .into(),
                        ));
                    }
                    let mut engine =
                        crate::gpu_engine::GpuEngine::new(&generated.particles, params)?;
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
                            .map_err(crate::gpu_engine::gpu_error)?;
                    }
                    return Ok((Self::SphGpu(Box::new(engine)), generated));
                }
                let wall = scene.sph_wall(&generated.particles);
                let kernel = WendlandC2::new(params.smoothing_length())?;
                let mut solver = SphSolver::with_kernel_and_boundary(
                    generated.particles.clone(),
                    params,
                    kernel,
                    wall,
                )?;
                for (s, solid) in scene.solids.iter().enumerate() {
                    if let Some(m) = &solid.motion {
                        let ids = generated.solid_ids(s);
                        solver.set_motion(&ids, linear(m))?;
                    }
                }
                Ok((Self::Sph(Box::new(solver)), generated))
            }
            Method::Mps => {
                let params = scene.mps_parameters();
                let layers = BoundaryModel::<f64, 3>::layer_kinds(
                    &WallAndDummy,
                    params.effective_radius(),
                    scene.dp,
                );
                let generated = scene.generate(&layers)?;
                let mut solver = MpsSolver::new(generated.particles.clone(), params)?;
                if scene.mps.wall_surface_collision.unwrap_or(true) {
                    solver = solver.with_wall_surface(scene.wall_geometry());
                }
                for (s, solid) in scene.solids.iter().enumerate() {
                    if let Some(m) = &solid.motion {
                        let ids = generated.solid_ids(s);
                        solver.set_motion(&ids, linear(m))?;
                    }
                }
                Ok((Self::Mps(Box::new(solver)), generated))
            }
        }
    }

    /// Advances one step.
    pub fn advance(&mut self) -> Result<(), SceneError> {
        match self {
            Self::Sph(s) => s.advance().map(|_| ()).map_err(SceneError::Sph),
            Self::Mps(s) => s.advance().map(|_| ()).map_err(SceneError::Mps),
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => {
                use meshfree_core::Solver;
                g.solver
                    .step()
                    .map(|_| ())
                    .map_err(crate::gpu_engine::gpu_error)
            }
        }
    }

    /// Advances towards `target` (s): one step on the CPU, as many as reach it in one batch
    /// on the GPU (which needs no read-back in between). Returns the steps taken.
    pub fn advance_toward(&mut self, target: f64) -> Result<u64, SceneError> {
        match self {
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => g
                .solver
                .advance_until(target)
                .map_err(crate::gpu_engine::gpu_error),
            _ if self.time() >= target => Ok(0),
            _ => self.advance().map(|()| 1),
        }
    }

    /// Takes `steps` steps (batched on the GPU). Returns the steps taken.
    pub fn advance_steps(&mut self, steps: u64) -> Result<u64, SceneError> {
        match self {
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => g
                .solver
                .advance_steps(steps)
                .map_err(crate::gpu_engine::gpu_error),
            _ => {
                for _ in 0..steps {
                    self.advance()?;
                }
                Ok(steps)
            }
        }
    }

    /// Makes no step pass `end` (s): the last step is shortened to land on it (on the GPU, to
    /// its two-float clock's rounding).
    pub fn set_end_time(&mut self, end: f64) {
        match self {
            Self::Sph(s) => s.set_end_time(Some(end)),
            Self::Mps(s) => s.set_end_time(Some(end)),
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => g.solver.set_end_time(Some(end)),
        }
    }

    /// Adds the solver's state to `record` (see [`meshfree_core::Checkpoint`]; the GPU
    /// backend downloads its state first).
    pub fn save_state(
        &mut self,
        record: &mut meshfree_core::StateRecord,
    ) -> Result<(), SceneError> {
        use meshfree_core::Checkpoint;
        match self {
            Self::Sph(s) => s.save_state(record),
            Self::Mps(s) => s.save_state(record),
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => g
                .solver
                .save_state(record)
                .map_err(crate::gpu_engine::gpu_error)?,
        }
        Ok(())
    }

    /// Replaces the solver's state by the one saved in `record`.
    pub fn restore_state(&mut self, record: &meshfree_core::StateRecord) -> Result<(), SceneError> {
        use meshfree_core::Checkpoint;
        match self {
            Self::Sph(s) => s.restore_state(record)?,
            Self::Mps(s) => s.restore_state(record)?,
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => g.restore_state(record)?,
        }
        Ok(())
    }

    /// Brings [`particles`](Self::particles) up to date (the GPU backend downloads its state
    /// here; the CPU solvers always are).
    pub fn sync(&mut self) -> Result<(), SceneError> {
        match self {
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => g.sync(),
            _ => Ok(()),
        }
    }

    /// Where the solver runs.
    pub fn backend(&self) -> ComputeBackend {
        match self {
            #[cfg(feature = "gpu")]
            Self::SphGpu(_) => ComputeBackend::Gpu,
            _ => ComputeBackend::Cpu,
        }
    }

    /// The backend and device, e.g. "cpu" or "gpu: NVIDIA H100 (DiscreteGpu, Vulkan)".
    pub fn backend_description(&self) -> String {
        match self {
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => format!("gpu: {}", g.solver.context().description()),
            _ => "cpu".into(),
        }
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        match self {
            Self::Sph(s) => s.time(),
            Self::Mps(s) => s.time(),
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => g.solver.time_f64(),
        }
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        match self {
            Self::Sph(s) => s.steps(),
            Self::Mps(s) => s.steps(),
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => g.solver.steps(),
        }
    }

    /// The last time step, s.
    pub fn last_dt(&self) -> f64 {
        match self {
            Self::Sph(s) => s.last_dt(),
            Self::Mps(s) => s.last_dt(),
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => g.solver.last_dt() as f64,
        }
    }

    /// The current particles (cell-sorted).
    pub fn particles(&self) -> &ParticleSet<f64, 3> {
        match self {
            Self::Sph(s) => s.particles(),
            Self::Mps(s) => s.particles(),
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => &g.state,
        }
    }

    /// Particles simulated now (the GPU's count, which the downloaded
    /// [`particles`](Self::particles) may lag behind).
    pub fn particle_count(&self) -> usize {
        match self {
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => g.solver.len(),
            _ => self.particles().len(),
        }
    }

    /// Fluid particles removed after leaving the domain.
    pub fn escaped(&self) -> usize {
        match self {
            Self::Sph(s) => s.escaped(),
            Self::Mps(s) => s.escaped(),
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => g.solver.escaped(),
        }
    }

    /// Warnings of guards that tripped under `guards = "warn"`.
    pub fn warnings(&self) -> &[String] {
        match self {
            Self::Sph(s) => s.warnings(),
            Self::Mps(s) => s.warnings(),
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => g.solver.warnings(),
        }
    }

    /// The method's parameters, as Rust writes them (for run summaries).
    pub fn parameters_description(&self) -> String {
        match self {
            Self::Sph(s) => format!(
                "{:?}, boundary: {}",
                s.parameters(),
                meshfree_core::BoundaryModel::<f64, 3>::name(s.boundary())
            ),
            Self::Mps(s) => format!("{:?}", s.parameters()),
            #[cfg(feature = "gpu")]
            Self::SphGpu(g) => format!("{:?}", g.solver.parameters()),
        }
    }
}

fn linear(m: &crate::spec::LinearMotionSpec) -> LinearMotion<f64, 3> {
    LinearMotion::new(vector(m.velocity), m.start, m.stop.unwrap_or(f64::MAX))
}
