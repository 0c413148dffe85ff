//! The scene's settings as the solvers' parameters: `[sph]`, `[mps]` and `[fluid]` over the
//! library defaults, the wall surfaces, and the SPH boundary model the scene asks for.

use crate::dims::project;
use crate::spec::{Scene, Shape, DEFAULT_SPH_BOUNDARY};
use meshfree_boundary::{
    ModifiedDynamicBoundary, Slip, SolidShape, SphWall, TankBox, Tension, WallGeometry,
};
use meshfree_core::ParticleSet;
use meshfree_mps::{
    MpsParameters, Preconditioner, PressureGradient, SourceTerm, SurfacePressure, TimeStep,
};
use meshfree_sph::{
    DensityDiffusion, DynamicBoundary, EscapePolicy, FreeSurfacePressure, PairEvaluation,
    PressureDissipation, SphParameters, Viscosity,
};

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

    /// The SPH parameters of a 3D scene: [`sph_parameters_in`](Self::sph_parameters_in)`::<3>`.
    pub fn sph_parameters(&self) -> SphParameters<f64, 3> {
        self.sph_parameters_in::<3>()
    }

    /// The SPH parameters of the scene in `D` dimensions: the library defaults, overridden by
    /// `[sph]`.
    pub fn sph_parameters_in<const D: usize>(&self) -> SphParameters<f64, D> {
        let (lo, hi) = self.domain_bounds();
        let s = &self.sph;
        let height = s.reference_height.unwrap_or_else(|| self.water_height());
        let mut p = SphParameters::new(self.dp, height, project(lo), project(hi));
        p.rho0 = self.fluid.rho0;
        p.gravity = project(self.fluid.gravity);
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
        if s.riemann == Some(true) {
            p.pressure_dissipation = PressureDissipation::Riemann {
                eta: s.riemann_eta.unwrap_or(3.0),
                walls: s.riemann_walls.unwrap_or(false),
            };
        }
        if s.free_surface_pressure.as_deref() == Some("non_negative") {
            p.free_surface_pressure = FreeSurfacePressure::non_negative(D);
        }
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

    /// The wall surfaces of a 3D scene: [`wall_geometry_in`](Self::wall_geometry_in)`::<3>`.
    pub fn wall_geometry(&self) -> WallGeometry<3> {
        self.wall_geometry_in::<3>()
    }

    /// The wall surfaces of the scene (tank and solids) in `D` dimensions, where mDBC mirrors
    /// its ghost nodes.
    pub fn wall_geometry_in<const D: usize>(&self) -> WallGeometry<D> {
        let (moving, fixed): (Vec<_>, Vec<_>) =
            self.solids.iter().partition(|s| s.motion.is_some());
        let shapes = |solids: Vec<&crate::spec::Solid>| {
            solids.iter().map(|s| s.shape.wall_shape()).collect()
        };
        WallGeometry {
            tank: self.tank.as_ref().map(|t| TankBox {
                min: project(t.min),
                max: project(t.max),
                open_top: t.open_top,
            }),
            solids: shapes(fixed),
            moving_solids: shapes(moving),
        }
    }
}

impl Shape {
    /// The shape as the boundary models see it.
    fn wall_shape<const D: usize>(&self) -> SolidShape<D> {
        match *self {
            Shape::Cuboid { min, max } => SolidShape::Cuboid {
                min: project(min),
                max: project(max),
            },
            Shape::Ball { centre, radius } => SolidShape::Ball {
                centre: project(centre),
                radius,
            },
            Shape::Cylinder {
                base,
                radius,
                height,
            } => SolidShape::Cylinder {
                base: project(base),
                radius,
                height,
            },
        }
    }
}

impl Scene {
    pub(crate) fn sph_wall<const D: usize>(
        &self,
        particles: &ParticleSet<f64, D>,
    ) -> SphWall<f64, D> {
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
                        &self.wall_geometry_in::<D>(),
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

    /// The MPS parameters of a 3D scene: [`mps_parameters_in`](Self::mps_parameters_in)`::<3>`.
    pub fn mps_parameters(&self) -> MpsParameters<3> {
        self.mps_parameters_in::<3>()
    }

    /// The MPS parameters of the scene in `D` dimensions: the library defaults, overridden by
    /// `[mps]`.
    pub fn mps_parameters_in<const D: usize>(&self) -> MpsParameters<D> {
        let (lo, hi) = self.domain_bounds();
        let s = &self.mps;
        let l0 = self.mean_fluid_spacing::<D>();
        let mut p = MpsParameters::new(l0, self.water_height(), project(lo), project(hi));
        p.rho = self.fluid.rho0;
        p.nu = self.fluid.nu;
        p.gravity = project(self.fluid.gravity);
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
            Some("mixed") => p.source = SourceTerm::Mixed,
            _ => {}
        }
        if s.pressure_gradient.as_deref() == Some("symmetric") {
            p.pressure_gradient = PressureGradient::Symmetric;
        }
        // Scenes default to the surface condition that measured better on the Kleefsman case
        // (docs/validation-history.md, "MPS walls and sensors"); the solver's own default is the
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
