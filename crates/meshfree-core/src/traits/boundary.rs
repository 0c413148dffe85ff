use crate::particles::ParticleKind;
use crate::real::{Real, Vector};
use crate::traits::kernel::SphKernel;
use crate::traits::neighbour::PointQuery;

/// How a method represents solid walls with particles. Scene builders ask it which layers of
/// solid particles to generate; [`SphBoundary`] and [`MpsBoundary`] extend it with what each
/// method's solver asks of its walls. The models themselves live in `meshfree-boundary`.
///
/// # Example
/// The MPS wall of the reference paper: one wall layer and two dummy layers.
/// ```
/// use meshfree_core::{BoundaryModel, ParticleKind};
///
/// struct WallAndDummies;
/// impl BoundaryModel<f64, 3> for WallAndDummies {
///     fn name(&self) -> &str { "MPS wall + dummy" }
///     fn layer_kinds(&self, _support: f64, _spacing: f64) -> Vec<ParticleKind> {
///         vec![ParticleKind::Wall, ParticleKind::Dummy, ParticleKind::Dummy]
///     }
/// }
/// assert_eq!(WallAndDummies.layer_kinds(0.021, 0.01).len(), 3);
/// ```
pub trait BoundaryModel<T: Real, const D: usize>: Send + Sync {
    /// Name, for run summaries.
    fn name(&self) -> &str;
    /// Kinds of the solid particle layers this model needs, from the layer that touches the
    /// fluid outwards, for interaction radius `support` and particle spacing `spacing`.
    fn layer_kinds(&self, support: T, spacing: T) -> Vec<ParticleKind>;
}

/// An imposed rigid motion of a solid (a gate lifted at constant speed, a piston…).
///
/// # Example
/// ```
/// use meshfree_core::{Motion, Vector};
///
/// /// A gate lifted at 1.25 m/s (Case 2 of the reference paper).
/// struct Lift;
/// impl Motion<f64, 3> for Lift {
///     fn velocity(&self, _t: f64) -> Vector<f64, 3> { Vector::from([0.0, 0.0, 1.25]) }
///     fn displacement(&self, t: f64) -> Vector<f64, 3> { Vector::from([0.0, 0.0, 1.25 * t]) }
/// }
/// assert_eq!(Lift.displacement(2.0).z, 2.5);
/// ```
pub trait Motion<T: Real, const D: usize>: Send + Sync {
    /// Velocity at time `t`.
    fn velocity(&self, t: T) -> Vector<T, D>;
    /// Displacement from the initial position at time `t` (consistent with `velocity`).
    fn displacement(&self, t: T) -> Vector<T, D>;
}

/// How the density of SPH solid particles evolves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SolidDensity<T> {
    /// The solver integrates the continuity equation for solid particles with their fluid
    /// neighbours and keeps the result at or above `min` (dynamic boundary conditions).
    Continuity {
        /// Lower bound after each update (kg/m³).
        min: T,
    },
    /// The boundary model sets the densities in its pass
    /// ([`SphBoundary::before_interaction`]); the solver leaves them alone (mDBC).
    Imposed,
}

/// The physics of an SPH run, as a boundary model reads it ([`SphSolidPass::physics`],
/// [`SphWallForcePass::physics`]): spacing, smoothing length, the Tait equation of state of
/// Eq. (7), gravity and the viscosity of the momentum equation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphPhysics<T: Real, const D: usize> {
    /// Particle spacing `dp` (m).
    pub dp: T,
    /// Smoothing length `h` (m).
    pub smoothing_length: T,
    /// Reference density ρ0 (kg/m³).
    pub rho0: T,
    /// Speed of sound `c0` at ρ0 (m/s).
    pub sound_speed: T,
    /// Exponent γ of the Tait equation.
    pub gamma: T,
    /// Stiffness `B = c0² ρ0 / γ` of the Tait equation (Pa).
    pub tait_stiffness: T,
    /// Gravity (m/s²).
    pub gravity: Vector<T, D>,
    /// Coefficient α of the artificial viscosity of Eq. (4); 0 under laminar viscosity.
    pub artificial_viscosity: T,
    /// Kinematic viscosity ν of the laminar viscosity (m²/s); 0 under artificial viscosity.
    pub kinematic_viscosity: T,
}

impl<T: Real, const D: usize> SphPhysics<T, D> {
    /// The pressure of density `rho` by the Tait equation, Eq. (7): `B [(ρ/ρ0)^γ − 1]`.
    pub fn pressure(&self, rho: T) -> T {
        self.tait_stiffness * ((rho / self.rho0).powf(self.gamma) - T::one())
    }
}

/// What a wall model that pushes the fluid sees, handed to [`SphBoundary::push_fluid`] after
/// every interaction pass (each stage), once the fluid's accelerations hold Eq. (3) and
/// gravity: the model adds its own to them (a repulsive wall of Monaghan & Kajtar 2009, a
/// Lennard-Jones wall). The solver takes the time step's force criterion from the sum.
///
/// Solid slices are in the solver's solid order, fluid slices in the fluid order, as in
/// [`SphSolidPass`].
pub struct SphWallForcePass<'a, T: Real, const D: usize> {
    /// Simulated time of the stage (s).
    pub time: T,
    /// Which interaction of the step this is (as in [`SphSolidPass::stage`]).
    pub stage: u32,
    /// The run's physics.
    pub physics: SphPhysics<T, D>,
    /// Solid particle ids.
    pub solid_ids: &'a [u32],
    /// Solid positions.
    pub solid_positions: &'a [Vector<T, D>],
    /// Velocity of each solid's imposed motion (zero for fixed solids).
    pub wall_velocities: &'a [Vector<T, D>],
    /// Solid masses.
    pub solid_masses: &'a [T],
    /// A search over `solid_positions` (radius: the kernel support plus the neighbour skin).
    pub solid_search: &'a dyn PointQuery<T, D>,
    /// Fluid positions.
    pub fluid_positions: &'a [Vector<T, D>],
    /// Fluid velocities.
    pub fluid_velocities: &'a [Vector<T, D>],
    /// Fluid densities.
    pub fluid_densities: &'a [T],
    /// Fluid masses.
    pub fluid_masses: &'a [T],
    /// The fluid's accelerations (m/s²): the model adds to them.
    pub fluid_accelerations: &'a mut [Vector<T, D>],
}

/// What an SPH boundary pass sees and may change, handed to
/// [`SphBoundary::before_interaction`] before every interaction pass (each stage of the
/// integrator), after the neighbour search is rebuilt and the imposed motions are applied.
///
/// Solid slices are in the solver's solid order (cell-sorted), the same order as
/// [`SphBoundary::solids_reordered`] last reported; fluid slices in the fluid order that
/// `fluid_search` was built for.
pub struct SphSolidPass<'a, T: Real, const D: usize> {
    /// Simulated time of the stage (s).
    pub time: T,
    /// Which interaction of the step this is: 0 for the first (the symplectic predictor's,
    /// or Verlet's only one), 1 for the corrector's.
    pub stage: u32,
    /// Reference density ρ0 (kg/m³; the same as `physics.rho0`).
    pub rho0: T,
    /// The run's physics: spacing, smoothing length, equation of state, gravity, viscosity.
    pub physics: SphPhysics<T, D>,
    /// Solid particle ids.
    pub solid_ids: &'a [u32],
    /// Solid positions.
    pub solid_positions: &'a [Vector<T, D>],
    /// Velocity of each solid's imposed motion (zero for fixed solids).
    pub wall_velocities: &'a [Vector<T, D>],
    /// Fluid positions.
    pub fluid_positions: &'a [Vector<T, D>],
    /// Fluid velocities.
    pub fluid_velocities: &'a [Vector<T, D>],
    /// Fluid densities.
    pub fluid_densities: &'a [T],
    /// Fluid masses.
    pub fluid_masses: &'a [T],
    /// The neighbour search over `fluid_positions`; its radius covers the kernel support.
    pub fluid_search: &'a dyn PointQuery<T, D>,
    /// Solids that no fluid of this process reads in this pass (in a run decomposed over MPI,
    /// the solids of other ranks beyond the halo): a model may skip them, whatever it leaves
    /// there is not read. Empty when every solid is read (one process).
    pub idle_solids: &'a [bool],
    /// The solids' densities: read and written by models with [`SolidDensity::Imposed`].
    pub solid_densities: &'a mut [T],
    /// The velocity the fluid sees at each solid particle (in the momentum, continuity and
    /// viscous terms): on entry the wall velocity; empty unless
    /// [`SphBoundary::imposes_velocity`] is `true`.
    pub interaction_velocities: &'a mut [Vector<T, D>],
    /// Whether each solid may pull the fluid (a negative `p_a + p_b` in Eq. (3)): on entry
    /// `true`; empty unless [`SphBoundary::wall_tension`] is [`WallTension::PerSolid`].
    pub solid_tension: &'a mut [bool],
}

/// Where a fluid–solid pair may pull the fluid particle towards the wall, i.e. keep a negative
/// pressure sum `p_a + p_b` in the momentum equation, Eq. (3). Where it may not, the sum is
/// clamped at zero, so the wall only ever pushes, and the solid's share of the fluid
/// particle's continuity sum may compress the particle but not stretch it below ρ0 (it is
/// dropped when negative and the particle is at or below ρ0).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WallTension {
    /// Every pair keeps its sum (DBC, and English et al.'s mDBC pair law).
    Everywhere,
    /// No pair pulls.
    Nowhere,
    /// The model's pass decides for each solid particle ([`SphSolidPass::solid_tension`]).
    PerSolid,
}

/// An SPH solid-boundary model: which solid layers to generate, how the solids' density
/// evolves, and a pass run before each interaction that may set the solids' density and the
/// velocity the fluid sees there. The fluid operators then treat solid particles as
/// neighbours with that density, the pressure of the equation of state and that velocity, so
/// a model written outside the solver crate (a mirror wall, mDBC, …) plugs in through
/// `SphSolver::with_kernel_and_boundary`.
///
/// # Example
/// Solids that always hold the reference density (a model the solver never heard of):
/// ```
/// use meshfree_core::{BoundaryModel, ParticleKind, Real, SolidDensity, SphBoundary, SphKernel, SphSolidPass};
///
/// struct RestWall;
/// impl BoundaryModel<f64, 2> for RestWall {
///     fn name(&self) -> &str { "rest wall" }
///     fn layer_kinds(&self, _support: f64, _spacing: f64) -> Vec<ParticleKind> {
///         vec![ParticleKind::Boundary; 3]
///     }
/// }
/// impl SphBoundary<f64, 2> for RestWall {
///     fn solid_density(&self, _rho0: f64) -> SolidDensity<f64> { SolidDensity::Imposed }
///     fn before_interaction<K: SphKernel<f64, 2>>(&mut self, _k: &K, pass: SphSolidPass<'_, f64, 2>) {
///         pass.solid_densities.fill(pass.rho0);
///     }
/// }
/// assert_eq!(RestWall.solid_density(1000.0), SolidDensity::Imposed);
/// ```
pub trait SphBoundary<T: Real, const D: usize>: BoundaryModel<T, D> {
    /// How the solids' density evolves.
    fn solid_density(&self, rho0: T) -> SolidDensity<T>;

    /// Where a fluid–solid pair may pull the fluid particle towards the wall (a negative
    /// `p_a + p_b` in Eq. (3)); elsewhere the pair's pressure sum is clamped at zero. DBC:
    /// everywhere. With [`WallTension::PerSolid`] the solver keeps one flag per solid and hands
    /// it to every pass.
    fn wall_tension(&self) -> WallTension {
        WallTension::Everywhere
    }

    /// Whether the pass sets [`SphSolidPass::interaction_velocities`] (the solver then keeps
    /// that buffer; otherwise the fluid sees the wall velocity and nothing is allocated).
    fn imposes_velocity(&self) -> bool {
        false
    }

    /// The solids were (re)ordered: `solid_ids[i]` is the id of solid `i` from now on. Called
    /// when the solver is built and whenever moving solids are re-sorted; a model that keeps
    /// per-particle data reorders it here. Errors name a particle the model cannot handle.
    fn solids_reordered(&mut self, solid_ids: &[u32]) -> Result<(), BoundaryError> {
        let _ = solid_ids;
        Ok(())
    }

    /// The wall's unit normal at each solid particle, pointing into the fluid, in the solver's
    /// solid order (as [`solids_reordered`](Self::solids_reordered) last reported); zero where
    /// the model knows none. Read by pair laws that act along the wall's normal (the Riemann
    /// dissipation at walls of `meshfree_sph::PressureDissipation`). The default knows none
    /// (an empty slice): DBC's particles carry no surface.
    fn solid_normals(&self) -> &[Vector<T, D>] {
        &[]
    }

    /// Runs before every interaction pass (the default does nothing).
    fn before_interaction<K: SphKernel<T, D>>(&mut self, kernel: &K, pass: SphSolidPass<'_, T, D>) {
        let _ = (kernel, pass);
    }

    /// Whether the model adds accelerations to the fluid ([`push_fluid`](Self::push_fluid)):
    /// the solver calls it only then. The GPU backend refuses models it does not know, so a
    /// model that pushes runs on the CPU.
    fn pushes_fluid(&self) -> bool {
        false
    }

    /// Adds the model's own accelerations to the fluid particles, after every interaction pass
    /// (see [`SphWallForcePass`]); called only where [`pushes_fluid`](Self::pushes_fluid) says
    /// so. The default adds nothing.
    fn push_fluid<K: SphKernel<T, D>>(&mut self, kernel: &K, pass: SphWallForcePass<'_, T, D>) {
        let _ = (kernel, pass);
    }
}

/// The geometric surface of a scene's fixed walls (a tank's inner faces, the faces of fixed
/// solid bodies), for boundary conditions that need to know where the wall really is rather
/// than where its particles are: MPS's wall collision, which a lattice of wall particles alone
/// cannot provide (a simple cubic wall lattice is porous along its axes, with a clearance of
/// `l0/√2` at the centre of each square of four wall particles).
///
/// # Example
/// A floor at height 0 (a model of the trait, not one the library ships):
/// ```
/// use meshfree_core::{Vector, WallSurface};
///
/// struct Floor;
/// impl WallSurface<2> for Floor {
///     fn visit_surfaces(&self, q: &Vector<f64, 2>, reach: f64, visit: &mut dyn FnMut(f64, Vector<f64, 2>)) {
///         if q.y < reach {
///             visit(q.y, Vector::from([0.0, 1.0]));
///         }
///     }
/// }
/// let mut seen = Vec::new();
/// Floor.visit_surfaces(&Vector::from([0.3, -0.01]), 0.02, &mut |d, n| seen.push((d, n)));
/// assert_eq!(seen, vec![(-0.01, Vector::from([0.0, 1.0]))]);
/// ```
pub trait WallSurface<const D: usize>: Send + Sync {
    /// Calls `visit(distance, normal)` for each wall surface nearer to the point `q` than
    /// `reach`: `normal` is the unit normal of the surface pointing into the fluid, `distance`
    /// the signed distance of `q` from the surface along it (negative: `q` is inside the
    /// wall).
    fn visit_surfaces(
        &self,
        q: &Vector<f64, D>,
        reach: f64,
        visit: &mut dyn FnMut(f64, Vector<f64, D>),
    );
}

/// What an MPS wall model decides for each solid kind. The operators and the pressure Poisson
/// equation only ask these questions, so another wall model can replace the wall + dummy
/// model of the reference paper without touching them.
///
/// # Example
/// Walls of wall particles only (no dummy layers), every one of them in the Poisson equation:
/// ```
/// use meshfree_core::{BoundaryModel, MpsBoundary, ParticleKind};
///
/// struct WallsOnly;
/// impl BoundaryModel<f64, 2> for WallsOnly {
///     fn name(&self) -> &str { "walls only" }
///     fn layer_kinds(&self, support: f64, spacing: f64) -> Vec<ParticleKind> {
///         vec![ParticleKind::Wall; (support / spacing).ceil() as usize]
///     }
/// }
/// impl MpsBoundary<f64, 2> for WallsOnly {
///     fn solves_pressure(&self, kind: ParticleKind) -> bool {
///         matches!(kind, ParticleKind::Fluid | ParticleKind::Wall)
///     }
///     fn extrapolates_hydrostatic(&self, _kind: ParticleKind) -> bool { false }
/// }
/// assert_eq!(WallsOnly.layer_kinds(0.021, 0.01), vec![ParticleKind::Wall; 3]);
/// assert!(WallsOnly.solves_pressure(ParticleKind::Wall));
/// ```
pub trait MpsBoundary<T: Real, const D: usize>: BoundaryModel<T, D> + Sync {
    /// Whether particles of `kind` get a pressure from the Poisson equation.
    fn solves_pressure(&self, kind: ParticleKind) -> bool;

    /// Whether neighbours of `kind` that have no pressure of their own enter the Laplacian of
    /// Eq. (13) with the hydrostatic extrapolation `P_j = P_i + ρ g·(r_j − r_i)` (a known term,
    /// moved to the source), so that walls see a full neighbourhood.
    fn extrapolates_hydrostatic(&self, kind: ParticleKind) -> bool;
}

/// A boundary model that cannot handle a solid particle (e.g. mDBC without a ghost node for it).
#[derive(Clone, Debug, PartialEq)]
pub struct BoundaryError {
    /// The particle's id.
    pub particle: u32,
    /// Why.
    pub reason: String,
}

impl std::fmt::Display for BoundaryError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "boundary model: particle {}: {}",
            self.particle, self.reason
        )
    }
}

impl std::error::Error for BoundaryError {}
