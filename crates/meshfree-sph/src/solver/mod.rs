//! The CPU step loop of SPH, split by job: [`fields`] (per-particle bookkeeping), [`blocks`]
//! (the solid and fluid blocks, their grids and motions), [`interaction`] (one pass),
//! [`integration`] (the integrators), [`time_step`], [`guards`], [`forces`], [`checkpoint`]
//! and [`backend`]. The pair physics they evaluate is the public [`crate::operators`].

use crate::error::SphError;
use crate::operators::{
    fluid_pair, FluidLanes, FluidPartial, FluidSums, Neighbour, PairConstants, PairSide, PassLimits,
};
use crate::params::{EscapePolicy, FreeSurfacePressure, Integrator, PairEvaluation, SphParameters};
use meshfree_boundary::DynamicBoundary;
use meshfree_core::guard::{GuardScan, WallGuard};
use meshfree_core::motion::{assign_motion, NO_BODY};
use meshfree_core::state::{self, Checkpoint, StateError, StateRecord};
use meshfree_core::{
    BoundaryError, Motion, NeighbourError, NeighbourSearch, PairSchedule, ParticleKind,
    ParticleSet, Permutation, PointQuery, ProbeContext, Real, Reorder, SolidDensity, Solver,
    SphBoundary, SphKernel, SphSolidPass, SphWallForcePass, StepReport, Vector, WallTension,
};
use meshfree_kernels::WendlandC2;
use meshfree_neighbours::CellList;
use rayon::prelude::*;

mod backend;
mod blocks;
mod checkpoint;
mod fields;
mod forces;
mod guards;
mod halo;
mod integration;
mod interaction;
#[cfg(test)]
mod tests;
mod time_step;

use crate::check::check_particles;
pub use backend::SphCpuBackend;
use blocks::lift_permutation;
use fields::{Fields, SlabWrites};
pub use forces::force_on_solids;
use guards::{boundary_failure, PassHealth};
pub use halo::{GhostFields, SphHalo};

/// Weakly-compressible SPH on the CPU, in the formulation of DualSPHysics and Section 2.2 of
/// the reference paper: momentum Eq. (3) with artificial viscosity Eq. (4) (or laminar
/// viscosity), continuity with density diffusion Eq. (6) (or Fourtakas', or none), the Tait
/// equation of state Eq. (7), a kernel of your choice (Wendland C2, Eq. (5), by default) and a
/// solid-boundary model: dynamic boundary conditions by default, mDBC
/// ([`ModifiedDynamicBoundary`](meshfree_boundary::ModifiedDynamicBoundary)) or any
/// [`SphBoundary`], whose pass runs before every interaction and may set the solids' density
/// and the velocity the fluid sees there.
///
/// Each interaction pass runs in parallel (rayon) over particles sorted by cell. Fluid–fluid
/// pairs are evaluated once ([`PairEvaluation::Once`], the default: the even slabs of the
/// cell list in parallel, then the odd ones, so no two tasks write one particle) or from both
/// sides ([`PairEvaluation::BothSides`]); fluid–solid pairs are gathered per particle. No
/// atomics or locks are needed, and nothing is allocated in the step loop once the solver is
/// built.
///
/// Precision: the solver computes in the `T` it is instantiated with, `f32` or `f64`; the
/// examples use `f64`, the GPU backend `f32`.
pub struct SphSolver<
    T: Real,
    const D: usize,
    K = WendlandC2<T, D>,
    B = DynamicBoundary,
    S = CellList<T, D>,
> where
    K: SphKernel<T, D>,
    B: SphBoundary<T, D>,
    S: PairSchedule<T, D>,
{
    params: SphParameters<T, D>,
    constants: PairConstants<T, D>,
    kernel: K,
    /// Whether the kernel falls off monotonically over its support (`(dW/dr)/r ≤ 0`, every
    /// kernel of meshfree-kernels; checked on 256 radii, as a user's kernel need not): the
    /// free-surface detection may then stop adding terms once its sum reaches the threshold.
    kernel_falls_off: bool,
    boundary: B,
    particles: ParticleSet<T, D>,
    fields: Fields<T, D>,
    /// Fluid particles (the last `len − solid_count`), cell-sorted after every rebuild; its
    /// indices are relative to `solid_count`.
    fluid_search: S,
    /// Solid particles (the first `solid_count`), sorted once: they do not move.
    solid_search: CellList<T, D>,
    solid_count: usize,
    /// Buffer of the whole-set permutation that lifts a block's sort to all particles.
    full_permutation: Permutation,
    /// Imposed motions of solid bodies (none unless [`SphSolver::set_motion`] was called), and
    /// a buffer for their displacement and velocity at the current stage.
    motions: Vec<Box<dyn Motion<T, D>>>,
    motion_frames: Vec<(Vector<T, D>, Vector<T, D>)>,
    time: T,
    /// Time and index (0: the step's first) of the stage being computed, for the boundary pass.
    stage_time: T,
    stage_index: u32,
    steps: u64,
    dt: T,
    escaped: usize,
    passes_since_rebuild: u32,
    drift_since_rebuild: T,
    fresh: bool,
    /// Cells behind the first layer of the fixed solids (`params.wall_guard`).
    wall_guard: Option<WallGuard<T, D>>,
    /// Guards that tripped under `GuardAction::Warn` (the first 100).
    warnings: Vec<String>,
    /// No step passes this time ([`SphSolver::set_end_time`]); the time a shortened step
    /// lands on, until the step is counted.
    end_time: Option<T>,
    landing: Option<T>,
    /// The collective points of a decomposed run ([`SphSolver::set_halo`]); none by default.
    halo: Option<Box<dyn SphHalo<T, D>>>,
}

impl<T: Real, const D: usize> SphSolver<T, D> {
    /// A solver with the Wendland C2 kernel of Eq. (5) (`h = h_over_dp · dp`) and dynamic
    /// boundary conditions.
    pub fn new(
        particles: ParticleSet<T, D>,
        params: SphParameters<T, D>,
    ) -> Result<Self, SphError> {
        params.validate()?;
        let kernel = WendlandC2::new(params.smoothing_length())?;
        Self::with_kernel_and_boundary(particles, params, kernel, DynamicBoundary)
    }
}

impl<T: Real, const D: usize, K: SphKernel<T, D>, B: SphBoundary<T, D>> SphSolver<T, D, K, B> {
    /// A solver with any kernel and boundary model. The kernel's smoothing length must equal
    /// `params.smoothing_length()`.
    ///
    /// Particle densities must be set (e.g. with [`SphParameters::hydrostatic_density`] so that
    /// a column at rest stays at rest); pressures are computed from them.
    pub fn with_kernel_and_boundary(
        particles: ParticleSet<T, D>,
        params: SphParameters<T, D>,
        kernel: K,
        boundary: B,
    ) -> Result<Self, SphError> {
        params.validate()?;
        let radius = kernel.support_radius() + params.neighbour_skin;
        let k = params.cells_per_support as usize;
        let fluid_search =
            CellList::with_subdivision(params.domain_min, params.domain_max, radius, k)
                .map_err(SphError::Neighbour)?;
        Self::with_search(particles, params, kernel, boundary, fluid_search)
    }
}

impl<T: Real, const D: usize, K: SphKernel<T, D>, B: SphBoundary<T, D>, S: PairSchedule<T, D>>
    SphSolver<T, D, K, B, S>
{
    /// A solver with any kernel, boundary model and fluid neighbour search that schedules
    /// pairs ([`PairSchedule`]; the cell list of
    /// [`with_kernel_and_boundary`](SphSolver::with_kernel_and_boundary) by default). Its
    /// radius must cover the kernel's support plus `params.neighbour_skin`; the solver updates
    /// it with the fluid's positions and applies the order it returns. The solids keep a cell
    /// list of their own.
    pub fn with_search(
        mut particles: ParticleSet<T, D>,
        params: SphParameters<T, D>,
        kernel: K,
        boundary: B,
        fluid_search: S,
    ) -> Result<Self, SphError> {
        // The boundary model sees the solids once they are sorted (below).
        params.validate()?;
        let needed = kernel.support_radius() + params.neighbour_skin;
        if fluid_search.radius() < needed * (T::one() - T::of(1e-6)) {
            return Err(SphError::Parameter(
                meshfree_core::ParameterError::Invalid {
                    name: "fluid neighbour search radius",
                    value: fluid_search.radius().to_f64(),
                    expected: "at least the kernel support plus neighbour_skin",
                },
            ));
        }
        params.check_kernel(&kernel)?;
        check_particles(&particles)?;

        let constants = PairConstants::new(&params, &kernel);
        let support = kernel.support_radius();
        let kernel_falls_off = (1..=256)
            .all(|k| kernel.gradient_factor(support * T::of(k as f64 / 256.0)) <= T::zero());
        let (lo, hi) = (params.domain_min, params.domain_max);
        let k = params.cells_per_support as usize;
        let mut solid_search =
            CellList::with_subdivision(lo, hi, support + params.neighbour_skin, k)
                .map_err(SphError::Neighbour)?;

        // Solids first, then fluid; each block is then kept sorted by cell.
        let n = particles.len();
        let kinds = particles.kinds();
        let order: Vec<u32> = (0..n as u32)
            .filter(|&i| kinds[i as usize].is_solid())
            .chain((0..n as u32).filter(|&i| kinds[i as usize].is_fluid()))
            .collect();
        let solid_count = n - particles.count_of(ParticleKind::Fluid);
        particles.reorder(&Permutation::from_order(order).expect("a partition is a permutation"));
        let mut full_permutation = Permutation::identity(n);
        match solid_search.update(&particles.positions()[..solid_count]) {
            Ok(local) => {
                lift_permutation(local, 0, &mut full_permutation);
                full_permutation
                    .order_mut_unchecked()
                    .extend(solid_count as u32..n as u32);
                particles.reorder(&full_permutation);
            }
            Err(NeighbourError::OutsideGrid {
                first_index,
                position,
                ..
            }) => {
                return Err(SphError::InvalidParticle {
                    particle: particles.ids()[first_index],
                    reason: format!("boundary particle at {position:?} lies outside the domain"),
                })
            }
            Err(e) => return Err(SphError::Neighbour(e)),
        }
        for i in 0..n {
            let rho = particles.densities()[i];
            particles.pressures_mut()[i] = params.pressure(rho);
        }
        let mut boundary = boundary;
        boundary
            .solids_reordered(&particles.ids()[..solid_count])
            .map_err(boundary_failure)?;
        if constants.riemann_walls && boundary.solid_normals().len() != solid_count {
            return Err(SphError::Parameter(
                meshfree_core::ParameterError::Invalid {
                    name: "pressure_dissipation (Riemann walls)",
                    value: boundary.solid_normals().len() as f64,
                    expected: "a boundary model with a wall normal for every solid (mDBC; \
                               DBC has none)",
                },
            ));
        }
        let mut fields = Fields::new(n, params.integrator);
        if boundary.imposes_velocity() {
            fields.interaction_velocity = vec![Vector::zeros(); solid_count];
        }
        match boundary.wall_tension() {
            WallTension::Everywhere => {}
            WallTension::Nowhere => fields.solid_tension = vec![false; solid_count],
            WallTension::PerSolid => fields.solid_tension = vec![true; solid_count],
        }
        let mut solver = Self {
            fields,
            params,
            constants,
            kernel,
            kernel_falls_off,
            boundary,
            particles,
            fluid_search,
            solid_search,
            solid_count,
            full_permutation,
            motions: Vec::new(),
            motion_frames: Vec::new(),
            time: T::zero(),
            stage_time: T::zero(),
            stage_index: 0,
            steps: 0,
            dt: T::zero(),
            escaped: 0,
            passes_since_rebuild: 0,
            drift_since_rebuild: T::zero(),
            fresh: true,
            wall_guard: None,
            warnings: Vec::new(),
            end_time: None,
            landing: None,
            halo: None,
        };
        solver.build_wall_guard();
        // Sorts the particles and validates their positions against the domain at once, so the
        // neighbour search is usable (e.g. by probes) before the first step.
        solver.refresh_neighbours()?;
        solver.fresh = true;
        Ok(solver)
    }

    /// Makes no step pass `end` (s): the step that would is shortened to land on it exactly
    /// (its criteria still set the step before; a shortened step is exempt from `dt_min`).
    /// `None` (the default) lets steps run past any time.
    pub fn set_end_time(&mut self, end: Option<T>) {
        self.end_time = end;
    }

    /// The time no step passes ([`set_end_time`](Self::set_end_time)).
    pub fn end_time(&self) -> Option<T> {
        self.end_time
    }

    /// Switches how the fluid–fluid pairs are evaluated (the answers agree to rounding).
    pub fn set_pair_evaluation(&mut self, evaluation: PairEvaluation) {
        self.params.pair_evaluation = evaluation;
    }

    /// The particles, in the solver's current order: solids first, then the fluid, each block
    /// sorted by cell. Positions, velocities, densities and pressures are those at the end of
    /// the last step (each pressure from its density by Eq. (7), not the mid-step one the
    /// symplectic corrector used).
    pub fn particles(&self) -> &ParticleSet<T, D> {
        &self.particles
    }

    /// The parameters the solver runs with.
    pub fn parameters(&self) -> &SphParameters<T, D> {
        &self.params
    }

    /// The kernel.
    pub fn kernel(&self) -> &K {
        &self.kernel
    }

    /// The boundary model.
    pub fn boundary(&self) -> &B {
        &self.boundary
    }

    /// Whether each solid may pull the fluid, in solid order, as the last pass left it (empty:
    /// every solid may; see [`SphBoundary::wall_tension`]).
    pub fn solid_tension(&self) -> &[bool] {
        &self.fields.solid_tension
    }

    /// Whether each fluid particle (in fluid order, after the solids) was at the free surface
    /// in the last pass, under [`FreeSurfacePressure::NonNegative`] (empty otherwise).
    pub fn free_surface(&self) -> &[bool] {
        &self.fields.free_surface
    }

    /// The walls' normals that the pair law reads, in solid order: the boundary model's
    /// ([`SphBoundary::solid_normals`]) under the Riemann dissipation at walls, else empty.
    pub fn wall_normals(&self) -> &[Vector<T, D>] {
        wall_normals_read(&self.constants, &self.boundary)
    }

    /// Number of solid (boundary) particles; they come first in [`particles`](Self::particles).
    pub fn solid_count(&self) -> usize {
        self.solid_count
    }

    /// Positions of the fluid particles (the last ones of [`particles`](Self::particles)).
    pub fn fluid_positions(&self) -> &[Vector<T, D>] {
        &self.particles.positions()[self.solid_count..]
    }

    /// The neighbour search over [`fluid_positions`](Self::fluid_positions), valid after any
    /// step (particles have moved by at most the time step since it was built).
    pub fn fluid_search(&self) -> &S {
        &self.fluid_search
    }

    /// The neighbour search over the solid particles (the first
    /// [`solid_count`](Self::solid_count) particles).
    pub fn solid_search(&self) -> &CellList<T, D> {
        &self.solid_search
    }

    /// Simulated time (s).
    pub fn time(&self) -> T {
        self.time
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The last time step (s); 0 before the first step.
    pub fn last_dt(&self) -> T {
        self.dt
    }

    /// Particles removed because they left the domain (with [`EscapePolicy::Remove`]).
    pub fn escaped(&self) -> usize {
        self.escaped
    }

    /// Kinetic energy of the fluid, `Σ m v² / 2` (J, or J/m in 2D).
    pub fn kinetic_energy(&self) -> T {
        let p = &self.particles;
        (0..p.len())
            .into_par_iter()
            .filter(|&i| p.kinds()[i].is_fluid())
            .map(|i| T::of(0.5) * p.masses()[i] * p.velocities()[i].norm_squared())
            .reduce(T::zero, |a, b| a + b)
    }

    /// A point query over all particles: solids through their search, fluid through its own.
    fn query(&self) -> ProbeContext<'_, T, D> {
        let (solid, n) = (self.solid_count, self.particles.len());
        ProbeContext::with_blocks(
            self.time,
            &self.particles,
            (&self.solid_search, 0..solid),
            (&self.fluid_search, solid..n),
        )
        .with_kernel(&self.kernel)
    }

    /// Warnings of guards that tripped under [`GuardAction::Warn`](meshfree_core::guard::GuardAction::Warn)
    /// (at most 100 are kept).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }
}

/// The boundary model's wall normals when the pair law reads them (the Riemann dissipation at
/// walls), else none: a function of the two fields, so a pass can hold it beside mutable
/// borrows of the others.
fn wall_normals_read<'a, T: Real, const D: usize, B: SphBoundary<T, D>>(
    c: &PairConstants<T, D>,
    boundary: &'a B,
) -> &'a [Vector<T, D>] {
    if c.riemann_walls && c.riemann.is_some() {
        boundary.solid_normals()
    } else {
        &[]
    }
}
