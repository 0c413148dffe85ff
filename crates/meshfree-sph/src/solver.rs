use crate::error::SphError;
use crate::interaction::{
    fluid_pair, fluid_pair_once, Constants, FluidPartial, FluidSums, PairSide, PassLimits,
};
use crate::params::{EscapePolicy, Integrator, PairEvaluation, SphParameters, Viscosity};
use meshfree_boundary::DynamicBoundary;
use meshfree_core::guard::{GuardScan, WallGuard};
use meshfree_core::motion::{assign_motion, NO_BODY};
use meshfree_core::state::{self, Checkpoint, StateError, StateRecord};
use meshfree_core::{
    BoundaryError, Motion, NeighbourError, NeighbourSearch, ParticleKind, ParticleSet, Permutation,
    PointQuery, ProbeContext, Real, Reorder, SolidDensity, Solver, SphBoundary, SphKernel,
    SphSolidPass, StepReport, Vector, WallTension,
};
use meshfree_kernels::WendlandC2;
use meshfree_neighbours::CellList;
use rayon::prelude::*;

/// Per-particle fields of the solver that are not in [`ParticleSet`]. Vectors that the chosen
/// integrator does not need stay empty (and are skipped when reordering).
#[derive(Clone, Debug, Default)]
struct Fields<T: Real, const D: usize> {
    acceleration: Vec<Vector<T, D>>,
    density_rate: Vec<T>,
    /// What neighbours read of each particle, packed so that one neighbour costs one or two
    /// cache lines; rebuilt by the equation of state before every pass (never reordered).
    sides: Vec<PairSide<T, D>>,
    /// Moving solids only (empty otherwise): index of the particle's motion, or `NO_BODY`, and
    /// its position at t = 0.
    body: Vec<u32>,
    origin: Vec<Vector<T, D>>,
    /// Symplectic: state at the start of the step. Verlet: velocity and density one step back.
    position_start: Vec<Vector<T, D>>,
    velocity_start: Vec<Vector<T, D>>,
    density_start: Vec<T>,
    scratch_vector: Vec<Vector<T, D>>,
    scratch_scalar: Vec<T>,
    scratch_body: Vec<u32>,
    /// The velocity the fluid sees at each solid (the first `solid_count` particles), set by
    /// the boundary pass; empty unless the model imposes one. Rewritten before every pass, so
    /// never reordered.
    interaction_velocity: Vec<Vector<T, D>>,
    /// Whether each solid may pull the fluid ([`SphBoundary::wall_tension`]); empty when every
    /// solid may. Set by the boundary pass (`PerSolid`) or once (`Nowhere`), never reordered.
    solid_tension: Vec<bool>,
    /// The fluid–fluid sums of each fluid particle under [`PairEvaluation::Once`] (empty
    /// otherwise); scratch of the interaction pass, never reordered.
    partials: Vec<FluidPartial<T, D>>,
}

/// The fluid partial sums as the slab schedule of the once-per-pair pass writes them.
#[derive(Clone, Copy)]
struct SlabWrites<T: Real, const D: usize>(*mut FluidPartial<T, D>);
// SAFETY: shared only by the tasks of one colour of the slab schedule, which write disjoint
// particles (`CellList::for_each_slab_range`: a particle of slab k writes itself and its
// forward neighbours, all in slabs k and k + 1, and same-colour slabs are two apart).
unsafe impl<T: Real, const D: usize> Send for SlabWrites<T, D> {}
unsafe impl<T: Real, const D: usize> Sync for SlabWrites<T, D> {}

impl<T: Real, const D: usize> SlabWrites<T, D> {
    /// The partial sums of fluid particle `i` (a method, so that closures capture the whole
    /// `Sync` wrapper rather than its raw pointer).
    #[inline(always)]
    fn at(self, i: usize) -> *mut FluidPartial<T, D> {
        // SAFETY of the offset: `i` is below the length of the partials the pointer came from.
        unsafe { self.0.add(i) }
    }
}

impl<T: Real, const D: usize> Fields<T, D> {
    fn new(n: usize, integrator: Integrator) -> Self {
        let mut f = Self {
            acceleration: vec![Vector::zeros(); n],
            density_rate: vec![T::zero(); n],
            sides: vec![PairSide::default(); n],
            ..Self::default()
        };
        match integrator {
            Integrator::Symplectic => {
                f.position_start = vec![Vector::zeros(); n];
                f.velocity_start = vec![Vector::zeros(); n];
                f.density_start = vec![T::zero(); n];
            }
            Integrator::Verlet { .. } => {
                f.velocity_start = vec![Vector::zeros(); n];
                f.density_start = vec![T::zero(); n];
            }
        }
        f
    }

    fn truncate(&mut self, n: usize) {
        self.acceleration.truncate(n);
        self.density_rate.truncate(n);
        self.sides.truncate(n);
        self.body.truncate(n);
        self.origin.truncate(n);
        self.position_start.truncate(n);
        self.velocity_start.truncate(n);
        self.density_start.truncate(n);
    }
}

fn reorder_if_used<X: Copy + Send + Sync>(
    perm: &Permutation,
    field: &mut Vec<X>,
    scratch: &mut Vec<X>,
) {
    if !field.is_empty() {
        perm.apply(field, scratch);
    }
}

impl<T: Real, const D: usize> Reorder for Fields<T, D> {
    fn reorder(&mut self, perm: &Permutation) {
        reorder_if_used(perm, &mut self.acceleration, &mut self.scratch_vector);
        reorder_if_used(perm, &mut self.position_start, &mut self.scratch_vector);
        reorder_if_used(perm, &mut self.origin, &mut self.scratch_vector);
        if !self.body.is_empty() {
            perm.apply(&mut self.body, &mut self.scratch_body);
        }
        reorder_if_used(perm, &mut self.velocity_start, &mut self.scratch_vector);
        reorder_if_used(perm, &mut self.density_rate, &mut self.scratch_scalar);
        reorder_if_used(perm, &mut self.density_start, &mut self.scratch_scalar);
    }
}

/// Result of an integration pass: fastest speed (for the neighbour skin) and the first particle
/// with a non-finite state.
#[derive(Clone, Copy, Debug)]
struct PassHealth<T> {
    speed: T,
    first_bad: Option<(usize, &'static str)>,
}

impl<T: Real> PassHealth<T> {
    fn of<const D: usize>(i: usize, x: &Vector<T, D>, v: &Vector<T, D>, rho: T) -> Self {
        let finite = |w: &Vector<T, D>| w.iter().all(|c| c.finite());
        let first_bad = if !finite(x) {
            Some((i, "position"))
        } else if !finite(v) {
            Some((i, "velocity"))
        } else if !rho.finite() {
            Some((i, "density"))
        } else {
            None
        };
        Self {
            speed: if first_bad.is_none() {
                v.norm()
            } else {
                T::zero()
            },
            first_bad,
        }
    }
    fn ok() -> Self {
        Self {
            speed: T::zero(),
            first_bad: None,
        }
    }
    fn merge(self, o: Self) -> Self {
        let first_bad = match (self.first_bad, o.first_bad) {
            (Some(a), Some(b)) => Some(if a.0 <= b.0 { a } else { b }),
            (a, b) => a.or(b),
        };
        Self {
            speed: self.speed.max(o.speed),
            first_bad,
        }
    }
}

/// Checks what an SPH solver needs of its particles (any backend): some fluid, only fluid and
/// boundary kinds, finite positive masses and densities, finite positions and velocities. The
/// error names the first particle that fails and why.
pub fn check_particles<T: Real, const D: usize>(
    particles: &ParticleSet<T, D>,
) -> Result<(), SphError> {
    if particles.count_of(ParticleKind::Fluid) == 0 {
        return Err(SphError::NoFluid);
    }
    for i in 0..particles.len() {
        let id = particles.ids()[i];
        let bad = |reason: String| {
            Err(SphError::InvalidParticle {
                particle: id,
                reason,
            })
        };
        let kind = particles.kinds()[i];
        if !(kind.is_fluid() || kind == ParticleKind::Boundary) {
            return bad(format!(
                "kind `{}` is not an SPH particle kind (fluid or boundary)",
                kind.name()
            ));
        }
        let m = particles.masses()[i];
        if !(m.finite() && m > T::zero()) {
            return bad(format!("mass = {m}: expected a finite value > 0"));
        }
        let rho = particles.densities()[i];
        if !(rho.finite() && rho > T::zero()) {
            return bad(format!(
                "density = {rho}: expected a finite value > 0 (set it, e.g. to the hydrostatic density)"
            ));
        }
        let x = &particles.positions()[i];
        if !x.iter().all(|c| c.finite()) || !particles.velocities()[i].iter().all(|c| c.finite()) {
            return bad("non-finite position or velocity".into());
        }
    }
    Ok(())
}

/// Force of the fluid on the solid particles for which `is_member(id)` holds, for a state held
/// outside a solver (one downloaded from the GPU backend, say): the same sum as
/// [`SphSolver::force_on_solids`]. `particles` holds the solids first (`solid_count` of them),
/// then the fluid; `query` finds neighbours among all of `particles` (a
/// [`ProbeContext`](meshfree_core::ProbeContext) is such a query);
/// `solid_tension[b]` says whether solid `b` may pull (see [`SphBoundary::wall_tension`];
/// empty: every solid may, [`SphSolver::solid_tension`] gives the solver's).
pub fn force_on_solids<T: Real, const D: usize, K: SphKernel<T, D>, Q>(
    params: &SphParameters<T, D>,
    kernel: &K,
    solid_tension: &[bool],
    particles: &ParticleSet<T, D>,
    solid_count: usize,
    query: &Q,
    is_member: &(dyn Fn(u32) -> bool + Sync),
) -> Vector<T, D>
where
    Q: PointQuery<T, D> + ?Sized,
{
    let c = Constants::new(params, kernel);
    let kernel = *kernel;
    let (p, solid) = (particles, solid_count);
    let positions = p.positions();
    let side = |i: usize| {
        let rho = p.densities()[i];
        let ratio = rho / c.rho0;
        PairSide {
            velocity: p.velocities()[i],
            density: rho,
            inverse_density: T::one() / rho,
            pressure: c.tait_b * (c.tait_power.of(ratio) - T::one()),
            sound_speed: c.c0 * c.sound_power.of(ratio),
            mass: p.masses()[i],
            pulls: solid_tension.get(i).copied().unwrap_or(true),
        }
    };
    (0..solid)
        .into_par_iter()
        .filter(|&b| is_member(p.ids()[b]))
        .map(|b| {
            let solid_side = side(b);
            let mut force = Vector::<T, D>::zeros();
            query.visit_near_point(positions, &positions[b], &mut |nb| {
                if nb.index >= solid && nb.distance < c.support && nb.distance > T::zero() {
                    let a = nb.index;
                    let fluid_side = side(a);
                    let mut sums = FluidSums {
                        acceleration: Vector::zeros(),
                        density_rate: T::zero(),
                        push_only_rate: T::zero(),
                        diffusion: T::zero(),
                        near_solid: false,
                        viscous_rate: T::zero(),
                    };
                    // The pair law seen from the fluid particle; Newton's third law
                    // gives the solid the opposite force.
                    fluid_pair(
                        &c,
                        &kernel,
                        &fluid_side,
                        &solid_side,
                        &(-nb.offset),
                        nb.distance,
                        false,
                        &mut sums,
                    );
                    force -= sums.acceleration * fluid_side.mass;
                }
            });
            force
        })
        .reduce(Vector::zeros, |x, y| x + y)
}

/// A boundary model's refusal of a particle, as a run error.
fn boundary_failure(e: BoundaryError) -> SphError {
    SphError::InvalidParticle {
        particle: e.particle,
        reason: e.reason,
    }
}

/// Writes `order = [0, offset) followed by offset + local` into `out`, reusing its buffer.
fn lift_permutation(local: &Permutation, offset: usize, out: &mut Permutation) {
    let order = out.order_mut_unchecked();
    order.clear();
    order.extend(0..offset as u32);
    order.extend(local.order().iter().map(|&o| o + offset as u32));
}

/// Weakly-compressible SPH on the CPU, in the formulation of DualSPHysics and Section 2.2 of
/// the reference paper: momentum Eq. (3) with artificial viscosity Eq. (4) (or laminar
/// viscosity), continuity with density diffusion Eq. (6) (or Fourtakas', or none), the Tait
/// equation of state Eq. (7), a kernel of your choice (Wendland C2, Eq. (5), by default) and a
/// solid-boundary model: dynamic boundary conditions by default, mDBC
/// ([`ModifiedDynamicBoundary`](meshfree_boundary::ModifiedDynamicBoundary)) or any
/// [`SphBoundary`], whose pass runs before every interaction and may set the solids' density
/// and the velocity the fluid sees there.
///
/// Each interaction pass runs in parallel (rayon) over particles sorted by cell; every pair is
/// evaluated from both sides, so no atomics or locks are needed, and nothing is allocated in the
/// step loop once the solver is built.
///
/// Precision: the solver computes in the `T` it is instantiated with, `f32` or `f64`; the
/// examples use `f64`, the GPU backend `f32`.
pub struct SphSolver<T: Real, const D: usize, K = WendlandC2<T, D>, B = DynamicBoundary>
where
    K: SphKernel<T, D>,
    B: SphBoundary<T, D>,
{
    params: SphParameters<T, D>,
    constants: Constants<T, D>,
    kernel: K,
    boundary: B,
    particles: ParticleSet<T, D>,
    fields: Fields<T, D>,
    /// Fluid particles (the last `len − solid_count`), cell-sorted after every rebuild; its
    /// indices are relative to `solid_count`.
    fluid_search: CellList<T, D>,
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
        mut particles: ParticleSet<T, D>,
        params: SphParameters<T, D>,
        kernel: K,
        boundary: B,
    ) -> Result<Self, SphError> {
        // The boundary model sees the solids once they are sorted (below).
        params.validate()?;
        let h = params.smoothing_length();
        let kh = kernel.smoothing_length();
        if (kh - h).abs() > T::of(1e-6) * h {
            return Err(SphError::Parameter(
                meshfree_core::ParameterError::Invalid {
                    name: "kernel smoothing length",
                    value: kh.to_f64(),
                    expected: "the smoothing length h_over_dp · dp of the parameters",
                },
            ));
        }
        check_particles(&particles)?;

        let constants = Constants::new(&params, &kernel);
        let support = kernel.support_radius();
        let (lo, hi) = (params.domain_min, params.domain_max);
        let k = params.cells_per_support as usize;
        let fluid_search = CellList::with_subdivision(lo, hi, support + params.neighbour_skin, k)
            .map_err(SphError::Neighbour)?;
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

    /// Switches how the fluid–fluid pairs are evaluated (the answers agree to rounding).
    pub fn set_pair_evaluation(&mut self, evaluation: PairEvaluation) {
        self.params.pair_evaluation = evaluation;
    }

    /// The particles, in the solver's current order: solids first, then the fluid, each block
    /// sorted by cell. Positions, velocities and densities are those at the end of the last
    /// step; the stored pressures are those the last interaction pass used (the symplectic
    /// corrector's, from the mid-step densities), so a probe that wants the pressure of the
    /// current state evaluates Eq. (6) on `densities()`, as the scene's probes do.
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
    pub fn fluid_search(&self) -> &CellList<T, D> {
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

    /// Force of the fluid on the solid particles for which `is_member(id)` holds (N, or N/m in
    /// 2D): `Σ_b m_b a_b` with `a_b` the acceleration that the momentum equation, Eq. (3) with
    /// the solver's viscosity, gives boundary particle `b` from its fluid neighbours. This is
    /// DualSPHysics' force on a fixed or moving solid (Section 3.2 of the reference paper); the
    /// solver never moves solids by it. Pressures and sound speeds are taken from the current
    /// densities, so the force belongs to the state at [`time`](Self::time).
    pub fn force_on_solids(&self, is_member: &(dyn Fn(u32) -> bool + Sync)) -> Vector<T, D> {
        force_on_solids(
            &self.params,
            &self.kernel,
            &self.fields.solid_tension,
            &self.particles,
            self.solid_count,
            &self.query(),
            is_member,
        )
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
    }

    /// Makes the solid particles with the given ids follow `motion` (a gate, a piston…): from
    /// then on their position is `x(0) + motion.displacement(t)` and their velocity
    /// `motion.velocity(t)`, at every stage of the integrator. Returns how many particles move.
    ///
    /// Errors if an id is unknown, not a solid particle, or already moving. Solids that move
    /// make the solid grid be rebuilt with the fluid one; a scene without motions pays nothing.
    pub fn set_motion(
        &mut self,
        ids: &[u32],
        motion: impl Motion<T, D> + 'static,
    ) -> Result<usize, SphError> {
        let body = self.motions.len() as u32;
        let displacement = motion.displacement(self.time);
        assign_motion(
            &self.particles,
            ids,
            body,
            displacement,
            &mut self.fields.body,
            &mut self.fields.origin,
        )
        .map_err(|(particle, reason)| SphError::InvalidParticle {
            particle,
            reason: reason.to_string(),
        })?;
        self.motions.push(Box::new(motion));
        self.apply_motion(self.time);
        self.fresh = true;
        self.build_wall_guard();
        Ok(ids.len())
    }

    /// The wall guard of the fixed solids (moving ones are left out: their cells move).
    fn build_wall_guard(&mut self) {
        self.wall_guard = None;
        if !self.params.wall_guard {
            return;
        }
        let fixed: Vec<Vector<T, D>> = (0..self.solid_count)
            .filter(|&i| self.fields.body.get(i).is_none_or(|&b| b == NO_BODY))
            .map(|i| self.particles.positions()[i])
            .collect();
        self.wall_guard = WallGuard::new(&fixed, self.params.dp);
    }

    /// Warnings of guards that tripped under [`GuardAction::Warn`](meshfree_core::guard::GuardAction::Warn)
    /// (at most 100 are kept).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The density and wall guards over the fluid after a step.
    fn check_guards(&mut self) -> Result<(), SphError> {
        let limit = self.params.density_error_limit;
        if limit.is_none() && self.wall_guard.is_none() {
            return Ok(());
        }
        let rho0 = self.constants.rho0;
        let p = &self.particles;
        let solid = self.solid_count;
        let guard = self.wall_guard.as_ref();
        let GuardScan { worst, crossed } = (solid..p.len())
            .into_par_iter()
            .with_min_len(4096)
            .map(|i| {
                let error = (p.densities()[i] / rho0 - T::one()).abs();
                GuardScan::of(
                    i,
                    error,
                    guard.is_some_and(|g| g.penetrated(&p.positions()[i])),
                )
            })
            .reduce(GuardScan::none, GuardScan::merge);
        let (step, time) = (self.steps + 1, self.time.to_f64());
        let tripped = if let Some(i) = crossed {
            Some(SphError::WallPenetration {
                step,
                time,
                particle: p.ids()[i],
                position: p.positions()[i].iter().map(|c| c.to_f64()).collect(),
            })
        } else {
            match limit {
                Some(limit) if worst.0 > limit => Some(SphError::DensityRunaway {
                    step,
                    time,
                    particle: p.ids()[worst.1],
                    error: (p.densities()[worst.1] / rho0 - T::one()).to_f64(),
                    limit: limit.to_f64(),
                }),
                _ => None,
            }
        };
        self.params.guard_action.handle(tripped, &mut self.warnings)
    }

    /// Puts every moving solid where its motion says it is at time `t`.
    fn apply_motion(&mut self, t: T) {
        if self.motions.is_empty() {
            return;
        }
        self.motion_frames.clear();
        self.motion_frames.extend(
            self.motions
                .iter()
                .map(|m| (m.displacement(t), m.velocity(t))),
        );
        let frames = &self.motion_frames;
        let solid = self.solid_count;
        let p = self.particles.split_mut();
        p.position[..solid]
            .par_iter_mut()
            .zip(p.velocity[..solid].par_iter_mut())
            .zip(self.fields.body[..solid].par_iter())
            .zip(self.fields.origin[..solid].par_iter())
            .for_each(|(((x, v), &body), origin)| {
                if body != NO_BODY {
                    let (displacement, velocity) = frames[body as usize];
                    *x = origin + displacement;
                    *v = velocity;
                }
            });
    }

    /// Re-sorts the solid block after its particles moved (moving solids only).
    fn refresh_solids(&mut self) -> Result<(), SphError> {
        let solid = self.solid_count;
        match self
            .solid_search
            .update(&self.particles.positions()[..solid])
        {
            Ok(local) => {
                lift_permutation(local, 0, &mut self.full_permutation);
                let n = self.particles.len() as u32;
                self.full_permutation
                    .order_mut_unchecked()
                    .extend(solid as u32..n);
                self.particles.reorder(&self.full_permutation);
                self.fields.reorder(&self.full_permutation);
                self.boundary
                    .solids_reordered(&self.particles.ids()[..solid])
                    .map_err(boundary_failure)
            }
            Err(e) => Err(self.search_failure(e, 0)),
        }
    }

    /// The run error for a failed update of a search over the block of particles starting at
    /// `offset`: escaped particles, a non-finite position, or another search failure.
    fn search_failure(&self, error: NeighbourError, offset: usize) -> SphError {
        let (step, time) = (self.steps + 1, self.time.to_f64());
        match error {
            NeighbourError::OutsideGrid {
                count,
                first_index,
                position,
            } => SphError::Escaped {
                step,
                time,
                count,
                particle: self.particles.ids()[offset + first_index],
                position,
            },
            NeighbourError::NonFinitePosition { index } => SphError::NonFinite {
                step,
                time,
                particle: self.particles.ids()[offset + index],
                quantity: "position",
            },
            e => SphError::Neighbour(e),
        }
    }

    /// Rebuilds the neighbour search and the memory order if the interval or the skin asks for
    /// it; removes or reports escaped particles.
    fn refresh_neighbours(&mut self) -> Result<(), SphError> {
        let due = self.fresh
            || self.passes_since_rebuild + 1 >= self.params.rebuild_interval
            || T::of(2.0) * self.drift_since_rebuild >= self.params.neighbour_skin;
        if !due {
            self.passes_since_rebuild += 1;
            return Ok(());
        }
        if !self.motions.is_empty() {
            self.refresh_solids()?;
        }
        loop {
            let solid = self.solid_count;
            match self
                .fluid_search
                .update(&self.particles.positions()[solid..])
            {
                Ok(local) => {
                    lift_permutation(local, solid, &mut self.full_permutation);
                    self.particles.reorder(&self.full_permutation);
                    self.fields.reorder(&self.full_permutation);
                    break;
                }
                Err(NeighbourError::OutsideGrid { .. })
                    if self.params.escape == EscapePolicy::Remove =>
                {
                    self.remove_outside_domain();
                    if self.particles.count_of(ParticleKind::Fluid) == 0 {
                        return Err(SphError::AllFluidEscaped {
                            step: self.steps + 1,
                        });
                    }
                }
                Err(e) => return Err(self.search_failure(e, solid)),
            }
        }
        self.fresh = false;
        self.passes_since_rebuild = 0;
        self.drift_since_rebuild = T::zero();
        Ok(())
    }

    /// Moves the particles outside the domain to the end, stably, and drops them (only fluid
    /// particles move, so the solids stay first). A rare event, so it may allocate.
    fn remove_outside_domain(&mut self) {
        let (lo, hi) = (self.params.domain_min, self.params.domain_max);
        let inside = |x: &Vector<T, D>| (0..D).all(|k| x[k] >= lo[k] && x[k] <= hi[k]);
        let positions = self.particles.positions();
        let (mut kept, removed): (Vec<u32>, Vec<u32>) =
            (0..positions.len() as u32).partition(|&i| inside(&positions[i as usize]));
        let n_kept = kept.len();
        self.escaped += removed.len();
        kept.extend(removed);
        let perm = Permutation::from_order(kept).expect("a partition of 0..n is a permutation");
        self.particles.reorder(&perm);
        self.fields.reorder(&perm);
        self.particles.truncate(n_kept);
        self.fields.truncate(n_kept);
    }

    /// Equation of state, Eq. (7), and the sound speed `c = c0 (ρ/ρ0)^((γ−1)/2)` of every
    /// particle.
    fn update_pressure(&mut self) {
        let c = self.constants;
        let fields = self.particles.split_mut();
        fields
            .pressure
            .par_iter_mut()
            .zip(self.fields.sides.par_iter_mut())
            .zip(fields.density.par_iter())
            .zip(fields.velocity.par_iter())
            .zip(fields.mass.par_iter())
            .with_min_len(1024)
            .for_each(|((((p, side), &rho), &velocity), &mass)| {
                let ratio = rho / c.rho0;
                *p = c.tait_b * (c.tait_power.of(ratio) - T::one());
                *side = PairSide {
                    velocity,
                    density: rho,
                    inverse_density: T::one() / rho,
                    pressure: *p,
                    sound_speed: c.c0 * c.sound_power.of(ratio),
                    mass,
                    pulls: true,
                };
            });
        let imposed = &self.fields.interaction_velocity;
        if !imposed.is_empty() {
            self.fields.sides[..imposed.len()]
                .par_iter_mut()
                .zip(imposed.par_iter())
                .with_min_len(1024)
                .for_each(|(side, &v)| side.velocity = v);
        }
        let tension = &self.fields.solid_tension;
        if !tension.is_empty() {
            self.fields.sides[..tension.len()]
                .par_iter_mut()
                .zip(tension.par_iter())
                .with_min_len(1024)
                .for_each(|(side, &pulls)| side.pulls = pulls);
        }
    }

    /// The boundary model's pass (before the equation of state, so the solids' pressures come
    /// from the densities it sets).
    fn boundary_pass(&mut self) {
        let solid = self.solid_count;
        if solid == 0 {
            return;
        }
        let p = self.particles.split_mut();
        let interaction_velocities = &mut self.fields.interaction_velocity[..];
        if !interaction_velocities.is_empty() {
            interaction_velocities.copy_from_slice(&p.velocity[..solid]);
        }
        let solid_tension: &mut [bool] = if self.boundary.wall_tension() == WallTension::PerSolid {
            self.fields.solid_tension.fill(true);
            &mut self.fields.solid_tension
        } else {
            &mut []
        };
        let (solid_densities, fluid_densities) = p.density.split_at_mut(solid);
        let pass = SphSolidPass {
            time: self.stage_time,
            stage: self.stage_index,
            rho0: self.constants.rho0,
            solid_ids: &p.id[..solid],
            solid_positions: &p.position[..solid],
            wall_velocities: &p.velocity[..solid],
            fluid_positions: &p.position[solid..],
            fluid_velocities: &p.velocity[solid..],
            fluid_densities,
            fluid_masses: &p.mass[solid..],
            fluid_search: &self.fluid_search,
            solid_densities,
            interaction_velocities,
            solid_tension,
        };
        self.boundary.before_interaction(&self.kernel, pass);
    }

    /// One interaction pass: accelerations (Eq. (3) + gravity) of fluid particles and density
    /// rates (Eq. (6)) of fluid and, under DBC, solid particles. A fluid particle scans the
    /// fluid and the solid cells around it, a solid one only the fluid cells (solid–solid pairs
    /// do not interact). Returns what the time-step criteria need.
    fn interact(&mut self) -> PassLimits<T> {
        if self.params.pair_evaluation == PairEvaluation::Once {
            self.fluid_pairs_once();
        } else {
            self.fields.partials.clear();
        }
        let partials = &self.fields.partials;
        let c = self.constants;
        let kernel = self.kernel;
        let solid_integrates = matches!(
            self.boundary.solid_density(c.rho0),
            SolidDensity::Continuity { .. }
        );
        let solid = self.solid_count;
        let (fluid_search, solid_search) = (&self.fluid_search, &self.solid_search);
        let p = &self.particles;
        let pos = p.positions();
        let (solid_pos, fluid_pos) = pos.split_at(solid);
        let sides = &self.fields.sides;

        self.fields
            .acceleration
            .par_iter_mut()
            .zip(self.fields.density_rate.par_iter_mut())
            .enumerate()
            .with_min_len(256)
            .map(|(a, (acc_out, drho_out))| {
                let this = sides[a];
                let xa = pos[a];
                if a >= solid {
                    let fluid_fluid = partials.get(a - solid).copied().unwrap_or_default();
                    let mut sums = FluidSums {
                        acceleration: fluid_fluid.acceleration,
                        density_rate: fluid_fluid.density_rate,
                        push_only_rate: T::zero(),
                        diffusion: fluid_fluid.diffusion,
                        near_solid: false,
                        viscous_rate: fluid_fluid.viscous_rate,
                    };
                    if partials.is_empty() {
                        fluid_search.for_each_neighbour(fluid_pos, a - solid, |nb| {
                            if nb.distance < c.support {
                                let b = sides[solid + nb.index];
                                fluid_pair(
                                    &c,
                                    &kernel,
                                    &this,
                                    &b,
                                    &nb.offset,
                                    nb.distance,
                                    true,
                                    &mut sums,
                                );
                            }
                        });
                    }
                    solid_search.for_each_near_point(solid_pos, &xa, |nb| {
                        if nb.distance < c.support {
                            let b = sides[nb.index];
                            fluid_pair(
                                &c,
                                &kernel,
                                &this,
                                &b,
                                &nb.offset,
                                nb.distance,
                                false,
                                &mut sums,
                            );
                        }
                    });
                    let mut drho = sums.density_rate;
                    if sums.push_only_rate > T::zero() || this.density > c.rho0 {
                        // A wall that may not pull may not stretch the particle either: its
                        // share of the continuity sum only compresses, or relaxes towards ρ0
                        // (a drop sliding off a wall keeps its density).
                        drho += sums.push_only_rate;
                    }
                    if let Some(d) = c.diffusion {
                        if !(sums.near_solid && d.off_near_boundary) {
                            drho += d.coefficient * sums.diffusion;
                        }
                    }
                    let acc = sums.acceleration + c.gravity;
                    *acc_out = acc;
                    *drho_out = drho;
                    PassLimits {
                        acceleration2: acc.norm_squared(),
                        viscous_rate: sums.viscous_rate,
                        sound_speed: this.sound_speed,
                    }
                } else {
                    let (mut drho, mut viscous_rate) = (T::zero(), T::zero());
                    if solid_integrates {
                        fluid_search.for_each_near_point(fluid_pos, &xa, |nb| {
                            let r = nb.distance;
                            if r < c.support {
                                let b = &sides[solid + nb.index];
                                let grad = nb.offset * kernel.gradient_factor(r);
                                let vab = this.velocity - b.velocity;
                                viscous_rate =
                                    viscous_rate.max(vab.dot(&nb.offset) / (r * r + c.eta2));
                                drho += b.mass * vab.dot(&grad);
                            }
                        });
                    }
                    *acc_out = Vector::zeros();
                    *drho_out = drho;
                    PassLimits {
                        acceleration2: T::zero(),
                        viscous_rate,
                        sound_speed: this.sound_speed,
                    }
                }
            })
            .reduce(PassLimits::zero, PassLimits::merge)
    }

    /// The fluid–fluid sums of every fluid particle, each pair evaluated once
    /// ([`PairEvaluation::Once`]): the even slabs of the fluid cell list in parallel, then the
    /// odd ones.
    fn fluid_pairs_once(&mut self) {
        let c = self.constants;
        let kernel = self.kernel;
        let solid = self.solid_count;
        let fluid_search = &self.fluid_search;
        let fluid_pos = &self.particles.positions()[solid..];
        let sides = &self.fields.sides[solid..];
        let partials = &mut self.fields.partials;
        partials.resize(fluid_pos.len(), FluidPartial::default());
        partials
            .par_iter_mut()
            .with_min_len(4096)
            .for_each(|p| *p = FluidPartial::default());
        let writes = SlabWrites(partials.as_mut_ptr());
        let slabs = fluid_search.slab_count();
        for colour in 0..2 {
            (colour..slabs)
                .into_par_iter()
                .step_by(2)
                .with_max_len(1)
                .for_each(|slab| {
                    fluid_search.for_each_slab_range(slab, |range| {
                        for i in range {
                            let a = &sides[i];
                            let mut own = FluidPartial::default();
                            fluid_search.for_each_forward_neighbour(fluid_pos, i, |nb| {
                                if nb.distance < c.support {
                                    // SAFETY: `nb.index` is a forward neighbour of a particle
                                    // of this slab, which no other task of this colour writes
                                    // (see `SlabWrites`); no other reference to it is alive.
                                    let other = unsafe { &mut *writes.at(nb.index) };
                                    fluid_pair_once(
                                        &c,
                                        &kernel,
                                        a,
                                        &sides[nb.index],
                                        &nb.offset,
                                        nb.distance,
                                        &mut own,
                                        other,
                                    );
                                }
                            });
                            // SAFETY: `i` is in this slab (as above).
                            unsafe { (*writes.at(i)).add(&own) };
                        }
                    });
                });
        }
    }

    /// Time step from the force and the CFL/viscous criteria (DualSPHysics):
    /// `Δt = CFL · min(√(h/|a|max), h / (c_max + h · max v_ab·r_ab/(r²+η²)))`, and under laminar
    /// viscosity also `0.125 h²/ν` (Morris et al. 1997).
    fn time_step(&self, limits: PassLimits<T>) -> T {
        let h = self.constants.h;
        let force = if limits.acceleration2 > T::zero() {
            (h / limits.acceleration2.sqrt()).sqrt()
        } else {
            T::max_value().unwrap_or(T::of(f64::MAX))
        };
        let acoustic = h / (limits.sound_speed + h * limits.viscous_rate.max(T::zero()));
        let mut dt = self.params.cfl * force.min(acoustic);
        if let Viscosity::Laminar { nu } = self.params.viscosity {
            if nu > T::zero() {
                dt = dt.min(T::of(0.125) * h * h / nu);
            }
        }
        dt
    }

    /// Runs the refresh, equation of state and interaction of one stage.
    fn stage(&mut self, time: T, stage: u32) -> Result<PassLimits<T>, SphError> {
        self.refresh_neighbours()?;
        self.stage_time = time;
        self.stage_index = stage;
        self.boundary_pass();
        self.update_pressure();
        Ok(self.interact())
    }

    fn check(&self, health: PassHealth<T>) -> Result<(), SphError> {
        match health.first_bad {
            None => Ok(()),
            Some((i, quantity)) => Err(SphError::NonFinite {
                step: self.steps + 1,
                time: self.time.to_f64(),
                particle: self.particles.ids()[i],
                quantity,
            }),
        }
    }

    /// Symplectic step (DualSPHysics): predictor to `n + ½` with the rates at `n`, corrector
    /// with the rates at `n + ½`.
    fn step_symplectic(&mut self) -> Result<T, SphError> {
        let limits = self.stage(self.time, 0)?;
        let dt = self.time_step(limits);
        self.check_dt(dt)?;
        let dt = self.clip_to_end(dt);
        let half = T::of(0.5) * dt;
        let (boundary_integrates, rho_min) = self.solid_density_rule();

        // Predictor.
        let f = &mut self.fields;
        let p = self.particles.split_mut();
        let health = p
            .position
            .par_iter_mut()
            .zip(p.velocity.par_iter_mut())
            .zip(p.density.par_iter_mut())
            .zip(f.position_start.par_iter_mut())
            .zip(f.velocity_start.par_iter_mut())
            .zip(f.density_start.par_iter_mut())
            .enumerate()
            .with_min_len(1024)
            .map(|(i, (((((x, v), rho), x0), v0), rho0))| {
                *x0 = *x;
                *v0 = *v;
                *rho0 = *rho;
                if p.kind[i].is_fluid() {
                    *rho += half * f.density_rate[i];
                    *x += *v * half;
                    *v += f.acceleration[i] * half;
                } else if boundary_integrates {
                    *rho = (*rho + half * f.density_rate[i]).max(rho_min);
                }
                PassHealth::of(i, x, v, *rho)
            })
            .reduce(PassHealth::ok, PassHealth::merge);
        self.check(health)?;
        self.drift_since_rebuild += half * health.speed;
        self.apply_motion(self.time + half);

        // Corrector.
        self.stage(self.time + half, 1)?;
        let two = T::of(2.0);
        let f = &mut self.fields;
        let p = self.particles.split_mut();
        let health = p
            .position
            .par_iter_mut()
            .zip(p.velocity.par_iter_mut())
            .zip(p.density.par_iter_mut())
            .enumerate()
            .with_min_len(1024)
            .map(|(i, ((x, v), rho))| {
                let is_fluid = p.kind[i].is_fluid();
                if is_fluid || boundary_integrates {
                    let epsilon = -f.density_rate[i] / *rho * dt;
                    let updated = f.density_start[i] * (two - epsilon) / (two + epsilon);
                    *rho = if is_fluid {
                        updated
                    } else {
                        updated.max(rho_min)
                    };
                }
                if is_fluid {
                    let v0 = f.velocity_start[i];
                    *v = v0 + f.acceleration[i] * dt;
                    *x = f.position_start[i] + (v0 + *v) * half;
                }
                PassHealth::of(i, x, v, *rho)
            })
            .reduce(PassHealth::ok, PassHealth::merge);
        self.check(health)?;
        self.drift_since_rebuild += dt * health.speed;
        self.apply_motion(self.time + dt);
        Ok(dt)
    }

    /// Verlet step (Monaghan 1992) with an Euler step every `euler_interval` steps.
    fn step_verlet(&mut self, euler_interval: u32) -> Result<T, SphError> {
        let limits = self.stage(self.time, 0)?;
        let dt = self.time_step(limits);
        self.check_dt(dt)?;
        let dt = self.clip_to_end(dt);
        let euler = self.steps.is_multiple_of(euler_interval as u64);
        let (boundary_integrates, rho_min) = self.solid_density_rule();
        let (half_dt2, two_dt) = (T::of(0.5) * dt * dt, T::of(2.0) * dt);
        let f = &mut self.fields;
        let p = self.particles.split_mut();
        let health = p
            .position
            .par_iter_mut()
            .zip(p.velocity.par_iter_mut())
            .zip(p.density.par_iter_mut())
            .zip(f.velocity_start.par_iter_mut())
            .zip(f.density_start.par_iter_mut())
            .enumerate()
            .with_min_len(1024)
            .map(|(i, ((((x, v), rho), v_prev), rho_prev))| {
                let is_fluid = p.kind[i].is_fluid();
                if is_fluid || boundary_integrates {
                    let base = if euler { *rho } else { *rho_prev };
                    let factor = if euler { dt } else { two_dt };
                    let updated = base + factor * f.density_rate[i];
                    *rho_prev = *rho;
                    *rho = if is_fluid {
                        updated
                    } else {
                        updated.max(rho_min)
                    };
                }
                if is_fluid {
                    let a = f.acceleration[i];
                    let base = if euler { *v } else { *v_prev };
                    let factor = if euler { dt } else { two_dt };
                    *x += *v * dt + a * half_dt2;
                    *v_prev = *v;
                    *v = base + a * factor;
                }
                PassHealth::of(i, x, v, *rho)
            })
            .reduce(PassHealth::ok, PassHealth::merge);
        self.check(health)?;
        self.drift_since_rebuild += dt * health.speed;
        self.apply_motion(self.time + dt);
        Ok(dt)
    }

    /// Whether solids integrate the continuity equation, and their density floor.
    fn solid_density_rule(&self) -> (bool, T) {
        match self.boundary.solid_density(self.constants.rho0) {
            SolidDensity::Continuity { min } => (true, min),
            SolidDensity::Imposed => (false, T::zero()),
        }
    }

    /// The step `dt`, shortened to land on the end time if it would pass it.
    fn clip_to_end(&mut self, dt: T) -> T {
        match self.end_time {
            Some(end) if end > self.time && self.time + dt >= end => {
                self.landing = Some(end);
                end - self.time
            }
            _ => dt,
        }
    }

    fn check_dt(&self, dt: T) -> Result<(), SphError> {
        if dt.finite() && dt >= self.params.dt_min {
            Ok(())
        } else {
            Err(SphError::TimeStepCollapsed {
                step: self.steps + 1,
                time: self.time.to_f64(),
                dt: dt.to_f64(),
                dt_min: self.params.dt_min.to_f64(),
            })
        }
    }

    /// Advances one time step with the configured integrator.
    pub fn step(&mut self) -> Result<StepReport<T>, SphError> {
        let dt = match self.params.integrator {
            Integrator::Symplectic => self.step_symplectic()?,
            Integrator::Verlet { euler_interval } => self.step_verlet(euler_interval)?,
        };
        self.check_guards()?;
        self.steps += 1;
        self.time = self.landing.take().unwrap_or(self.time + dt);
        self.dt = dt;
        Ok(StepReport {
            step: self.steps,
            time: self.time,
            dt,
        })
    }
}

/// The state that carries from step to step: the particles in memory order, the clock and
/// counters, the moving solids' bodies and origins, Verlet's previous velocity and density, and
/// the walls' tension flags. The neighbour grids are rebuilt at the first stage after a
/// restore, which is what every stage does under the default `rebuild_interval` of 1: a
/// restored run then takes the same steps bit for bit (with a longer interval, the same to
/// rounding).
impl<T: Real, const D: usize, K: SphKernel<T, D>, B: SphBoundary<T, D>> Checkpoint
    for SphSolver<T, D, K, B>
{
    fn save_state(&mut self, record: &mut StateRecord) -> Result<(), StateError> {
        record.put_solver("sph");
        record.put_particles("particles", &self.particles);
        record.put_f64("time", self.time.to_f64());
        record.put_f64("dt", self.dt.to_f64());
        record.put_u64("steps", self.steps);
        record.put_u64("escaped", self.escaped as u64);
        record.put_u64("solid_count", self.solid_count as u64);
        record.put_lines("warnings", &self.warnings);
        let f = &self.fields;
        if !f.body.is_empty() {
            record.put_u32s("body", f.body.clone());
            record.put_vectors("origin", &f.origin);
        }
        if matches!(self.params.integrator, Integrator::Verlet { .. }) {
            record.put_vectors("velocity_start", &f.velocity_start);
            record.put_reals("density_start", &f.density_start);
        }
        if !f.solid_tension.is_empty() {
            record.put_bytes(
                "solid_tension",
                f.solid_tension.iter().map(|&t| t as u8).collect(),
            );
        }
        Ok(())
    }

    fn restore_state(&mut self, record: &StateRecord) -> Result<(), StateError> {
        record.expect_solver("sph")?;
        let particles: ParticleSet<T, D> = record.particles("particles")?;
        let (n, solid) = (particles.len(), self.solid_count);
        if record.u64("solid_count")? != solid as u64 || n > self.particles.len() || n < solid {
            return Err(StateError::Mismatch {
                reason: format!(
                    "{n} particles with {} solids saved, {} with {solid} solids here",
                    record.u64("solid_count")?,
                    self.particles.len()
                ),
            });
        }
        let mut saved_solids: Vec<u32> = particles.ids()[..solid].to_vec();
        let mut own_solids: Vec<u32> = self.particles.ids()[..solid].to_vec();
        saved_solids.sort_unstable();
        own_solids.sort_unstable();
        if saved_solids != own_solids
            || particles.kinds()[..solid].iter().any(|k| k.is_fluid())
            || particles.kinds()[solid..].iter().any(|k| k.is_solid())
        {
            return Err(StateError::Mismatch {
                reason: "the saved solids are not this solver's".into(),
            });
        }
        let mut fields = Fields::new(self.particles.len(), self.params.integrator);
        fields.truncate(n);
        if !self.fields.body.is_empty() {
            fields.body = record.u32s("body")?.to_vec();
            state::check_length("body", n, fields.body.len())?;
            fields.origin = record.vectors("origin", n)?;
        }
        if matches!(self.params.integrator, Integrator::Verlet { .. }) {
            fields.velocity_start = record.vectors("velocity_start", n)?;
            fields.density_start = record.reals("density_start", n)?;
        }
        fields.interaction_velocity = std::mem::take(&mut self.fields.interaction_velocity);
        fields.solid_tension = std::mem::take(&mut self.fields.solid_tension);
        if !fields.solid_tension.is_empty() {
            let tension = record.bytes("solid_tension")?;
            state::check_length("solid_tension", solid, tension.len())?;
            fields.solid_tension = tension.iter().map(|&t| t != 0).collect();
        }
        self.boundary
            .solids_reordered(&particles.ids()[..solid])
            .map_err(|e| StateError::Mismatch {
                reason: format!("the boundary model refused the saved solids: {e}"),
            })?;
        self.particles = particles;
        self.fields = fields;
        self.time = T::of(record.f64("time")?);
        self.dt = T::of(record.f64("dt")?);
        self.steps = record.u64("steps")?;
        self.escaped = record.u64("escaped")? as usize;
        self.warnings = record.lines("warnings")?;
        self.landing = None;
        self.fresh = true;
        self.passes_since_rebuild = 0;
        self.drift_since_rebuild = T::zero();
        Ok(())
    }
}

/// The CPU backend of SPH: builds an [`SphSolver`] with the Wendland kernel and dynamic
/// boundaries from a particle set and [`SphParameters`] (the GPU backend implements the same
/// [`Backend`](meshfree_core::Backend) for the same setup).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SphCpuBackend;

impl<T: Real, const D: usize> meshfree_core::Backend<T, D, SphParameters<T, D>> for SphCpuBackend {
    type Solver = SphSolver<T, D>;
    type Error = SphError;

    fn name(&self) -> &str {
        "cpu"
    }

    fn build(
        &self,
        particles: ParticleSet<T, D>,
        setup: &SphParameters<T, D>,
    ) -> Result<SphSolver<T, D>, SphError> {
        SphSolver::new(particles, setup.clone())
    }
}

/// The probe context is over all particles: the solid block through the solids' search, the
/// fluid through the fluid's; it carries the solver itself (for the SPH force probe).
impl<T: Real, const D: usize, K: SphKernel<T, D> + 'static, B: SphBoundary<T, D> + 'static>
    Solver<T, D> for SphSolver<T, D, K, B>
{
    type Error = SphError;

    fn name(&self) -> &str {
        "SPH (CPU)"
    }

    fn time(&self) -> T {
        self.time
    }

    fn steps(&self) -> u64 {
        self.steps
    }

    fn step(&mut self) -> Result<StepReport<T>, SphError> {
        SphSolver::step(self)
    }

    fn read_state(&mut self, out: &mut ParticleSet<T, D>) -> Result<(), SphError> {
        out.clone_from(&self.particles);
        Ok(())
    }

    fn probe_context(&mut self) -> Result<ProbeContext<'_, T, D>, SphError> {
        let this: &Self = self;
        Ok(this.query().with_solver(this))
    }

    fn set_end_time(&mut self, end: Option<T>) {
        SphSolver::set_end_time(self, end)
    }

    fn escaped(&self) -> usize {
        self.escaped
    }

    fn warnings(&self) -> &[String] {
        &self.warnings
    }

    fn checkpoint(&mut self) -> Option<&mut dyn Checkpoint> {
        Some(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn column() -> SphSolver<f64, 2> {
        let dp = 0.05;
        let (lo, hi) = (Vector::zeros(), Vector::from([0.3, 0.3]));
        let mut particles = ParticleSet::new();
        particles
            .fill_box(ParticleKind::Fluid, lo, hi, dp, 1000.0)
            .unwrap();
        particles
            .fill_tank_walls(&[ParticleKind::Boundary; 3], lo, hi, dp, true, 1000.0)
            .unwrap();
        let params =
            SphParameters::new(dp, 0.3, lo - Vector::repeat(0.3), hi + Vector::repeat(0.3));
        for i in 0..particles.len() {
            let depth = 0.3 - particles.positions()[i].y;
            particles.densities_mut()[i] = params.hydrostatic_density(depth);
        }
        SphSolver::new(particles, params).unwrap()
    }

    #[test]
    fn hydrostatic_series_matches_powf() {
        let solver = column();
        let c = solver.constants;
        assert!(c.hydrostatic_series.is_some());
        let exact = Constants {
            hydrostatic_series: None,
            ..c
        };
        for k in -10..=10 {
            let dz = c.support * k as f64 / 10.0;
            let (series, reference) = (
                c.hydrostatic_difference(dz),
                exact.hydrostatic_difference(dz),
            );
            // 1e-10 ρ0: inside the 3e-10 ρ0 bound of the truncation.
            assert!(
                (series - reference).abs() < 1e-10 * c.rho0,
                "dz = {dz}: {series} vs {reference}"
            );
        }
    }

    #[test]
    fn a_non_finite_state_stops_the_run_with_step_and_particle() {
        let mut solver = column();
        solver.step().unwrap();
        let victim = (0..solver.particles.len())
            .find(|&i| solver.particles.kinds()[i].is_fluid())
            .unwrap();
        solver.particles.velocities_mut()[victim].x = f64::NAN;
        match solver.step() {
            Err(SphError::NonFinite {
                step: 2, quantity, ..
            }) => {
                assert!(
                    quantity == "position" || quantity == "velocity",
                    "{quantity}"
                );
            }
            other => panic!("expected NonFinite at step 2, got {other:?}"),
        }
    }

    #[test]
    fn verlet_and_symplectic_both_keep_a_column_at_rest() {
        // Same rates, different integrators: after 0.05 s of a column at rest both keep it at
        // rest to the same level (the schemes differ at O(dt²)).
        let mut symplectic = column();
        let mut verlet = column();
        verlet.params.integrator = Integrator::Verlet { euler_interval: 40 };
        verlet.fields = Fields::new(verlet.particles.len(), verlet.params.integrator);
        while symplectic.time() < 0.05 {
            symplectic.step().unwrap();
        }
        while verlet.time() < 0.05 {
            verlet.step().unwrap();
        }
        let (a, b) = (symplectic.kinetic_energy(), verlet.kinetic_energy());
        assert!(a < 1e-3 && b < 1e-3, "{a} {b}");
    }
}
