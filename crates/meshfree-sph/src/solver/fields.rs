//! Per-particle fields of the solver beyond the particle set, kept in the particles' order.

use super::*;

/// Per-particle fields of the solver that are not in [`ParticleSet`]. Vectors that the chosen
/// integrator does not need stay empty (and are skipped when reordering).
#[derive(Clone, Debug, Default)]
pub(super) struct Fields<T: Real, const D: usize> {
    pub(super) acceleration: Vec<Vector<T, D>>,
    pub(super) density_rate: Vec<T>,
    /// What neighbours read of each particle, packed so that one neighbour costs one or two
    /// cache lines; rebuilt by the equation of state before every pass (never reordered).
    pub(super) sides: Vec<PairSide<T, D>>,
    /// Moving solids only (empty otherwise): index of the particle's motion, or `NO_BODY`, and
    /// its position at t = 0.
    pub(super) body: Vec<u32>,
    pub(super) origin: Vec<Vector<T, D>>,
    /// Symplectic: state at the start of the step. Verlet: velocity and density one step back.
    pub(super) position_start: Vec<Vector<T, D>>,
    pub(super) velocity_start: Vec<Vector<T, D>>,
    pub(super) density_start: Vec<T>,
    pub(super) scratch_vector: Vec<Vector<T, D>>,
    pub(super) scratch_scalar: Vec<T>,
    pub(super) scratch_body: Vec<u32>,
    /// The velocity the fluid sees at each solid (the first `solid_count` particles), set by
    /// the boundary pass; empty unless the model imposes one. Rewritten before every pass, so
    /// never reordered.
    pub(super) interaction_velocity: Vec<Vector<T, D>>,
    /// Whether each solid may pull the fluid ([`SphBoundary::wall_tension`]); empty when every
    /// solid may. Set by the boundary pass (`PerSolid`) or once (`Nowhere`), never reordered.
    pub(super) solid_tension: Vec<bool>,
    /// The fluid–fluid sums of each fluid particle under [`PairEvaluation::Once`] (empty
    /// otherwise); scratch of the interaction pass, never reordered.
    pub(super) partials: Vec<FluidPartial<T, D>>,
    /// Whether each fluid particle is at the free surface, under
    /// [`FreeSurfacePressure::NonNegative`] (empty otherwise); found afresh before every pass,
    /// never reordered.
    pub(super) free_surface: Vec<bool>,
    /// Whether each particle is a ghost (a copy of another rank's, [`SphHalo`]); empty in a
    /// run of one process.
    pub(super) ghost: Vec<bool>,
    /// Whether each particle is idle: a ghost that nothing local reads this step (a solid of
    /// another rank beyond the halo), skipped by every loop; empty when none is.
    pub(super) idle: Vec<bool>,
    pub(super) scratch_flag: Vec<bool>,
}

/// The fluid partial sums as the slab schedule of the once-per-pair pass writes them.
#[derive(Clone, Copy)]
pub(super) struct SlabWrites<T: Real, const D: usize>(pub(super) *mut FluidPartial<T, D>);
// SAFETY: shared only by the tasks of one colour of the slab schedule, which write disjoint
// particles (`CellList::for_each_slab_range`: a particle of slab k writes itself and its
// forward neighbours, all in slabs k and k + 1, and same-colour slabs are two apart).
unsafe impl<T: Real, const D: usize> Send for SlabWrites<T, D> {}
unsafe impl<T: Real, const D: usize> Sync for SlabWrites<T, D> {}

impl<T: Real, const D: usize> SlabWrites<T, D> {
    /// The partial sums of fluid particle `i` (a method, so that closures capture the whole
    /// `Sync` wrapper rather than its raw pointer).
    #[inline(always)]
    pub(super) fn at(self, i: usize) -> *mut FluidPartial<T, D> {
        // SAFETY of the offset: `i` is below the length of the partials the pointer came from.
        unsafe { self.0.add(i) }
    }
}

impl<T: Real, const D: usize> Fields<T, D> {
    /// Whether particle `i` is a ghost by `flags` ([`Fields::ghost`]; empty: none is).
    #[inline(always)]
    pub(super) fn is_ghost(flags: &[bool], i: usize) -> bool {
        flags.get(i) == Some(&true)
    }

    /// Whether particle `i` (solids first, `solid` of them) is fluid flagged at the free surface
    /// in `flags` ([`Fields::free_surface`]; empty: none is).
    #[inline(always)]
    pub(super) fn at_free_surface(flags: &[bool], solid: usize, i: usize) -> bool {
        i >= solid && flags.get(i - solid) == Some(&true)
    }

    pub(super) fn new(n: usize, integrator: Integrator) -> Self {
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

    /// Makes the per-particle vectors that `integrator` uses `n` long (new entries zero),
    /// keeping their buffers.
    pub(super) fn resize(&mut self, n: usize, integrator: Integrator) {
        self.acceleration.resize(n, Vector::zeros());
        self.density_rate.resize(n, T::zero());
        self.sides.resize(n, PairSide::default());
        if integrator == Integrator::Symplectic {
            self.position_start.resize(n, Vector::zeros());
        }
        self.velocity_start.resize(n, Vector::zeros());
        self.density_start.resize(n, T::zero());
    }

    pub(super) fn truncate(&mut self, n: usize) {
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
        reorder_if_used(perm, &mut self.ghost, &mut self.scratch_flag);
        reorder_if_used(perm, &mut self.idle, &mut self.scratch_flag);
    }
}
