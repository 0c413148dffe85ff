use crate::permutation::{Permutation, Reorder};
use crate::real::{all_finite, Real, Vector};

/// What a particle represents. The boundary kinds differ per method: SPH's dynamic boundary
/// particles evolve density and pressure; MPS walls take part in the pressure Poisson equation,
/// MPS dummies only complete the number density of the walls.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
#[non_exhaustive]
pub enum ParticleKind {
    /// A fluid particle: moves, carries mass and momentum.
    Fluid = 0,
    /// An SPH boundary particle (dynamic boundary conditions): fixed or with imposed motion,
    /// density from the continuity equation.
    Boundary = 1,
    /// An MPS wall particle: fixed, its pressure is solved with the fluid.
    Wall = 2,
    /// An MPS dummy particle: fixed, no pressure, completes the number density of walls.
    Dummy = 3,
}

impl ParticleKind {
    /// `true` for [`ParticleKind::Fluid`].
    #[inline]
    pub fn is_fluid(self) -> bool {
        self == Self::Fluid
    }

    /// `true` for every solid kind (boundary, wall, dummy).
    #[inline]
    pub fn is_solid(self) -> bool {
        self != Self::Fluid
    }

    /// Lower-case name, as written in outputs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Fluid => "fluid",
            Self::Boundary => "boundary",
            Self::Wall => "wall",
            Self::Dummy => "dummy",
        }
    }
}

/// Particle storage as a structure of arrays: one `Vec` per field, all of the same length.
///
/// The fields that both methods share live here (position, velocity, density, pressure, mass,
/// kind and a stable identifier that survives reordering). Method-specific fields live in the
/// solvers and follow the same [`Permutation`] through [`Reorder`].
///
/// Lengths are kept equal by construction: particles are only added through [`push`](Self::push)
/// and fields are handed out as slices.
#[derive(Clone, Debug, Default)]
pub struct ParticleSet<T: Real, const D: usize> {
    pub(crate) position: Vec<Vector<T, D>>,
    pub(crate) velocity: Vec<Vector<T, D>>,
    pub(crate) density: Vec<T>,
    pub(crate) pressure: Vec<T>,
    pub(crate) mass: Vec<T>,
    pub(crate) kind: Vec<ParticleKind>,
    pub(crate) id: Vec<u32>,
    scratch_vector: Vec<Vector<T, D>>,
    scratch_scalar: Vec<T>,
    scratch_kind: Vec<ParticleKind>,
    scratch_id: Vec<u32>,
}

impl<T: Real, const D: usize> ParticleSet<T, D> {
    /// An empty set.
    pub fn new() -> Self {
        Self {
            position: Vec::new(),
            velocity: Vec::new(),
            density: Vec::new(),
            pressure: Vec::new(),
            mass: Vec::new(),
            kind: Vec::new(),
            id: Vec::new(),
            scratch_vector: Vec::new(),
            scratch_scalar: Vec::new(),
            scratch_kind: Vec::new(),
            scratch_id: Vec::new(),
        }
    }

    /// A set from its fields (all of one length; the state reader checks that).
    pub(crate) fn from_fields(
        position: Vec<Vector<T, D>>,
        velocity: Vec<Vector<T, D>>,
        density: Vec<T>,
        pressure: Vec<T>,
        mass: Vec<T>,
        kind: Vec<ParticleKind>,
        id: Vec<u32>,
    ) -> Self {
        Self {
            position,
            velocity,
            density,
            pressure,
            mass,
            kind,
            id,
            ..Self::new()
        }
    }

    /// An empty set with room for `n` particles.
    pub fn with_capacity(n: usize) -> Self {
        let mut set = Self::new();
        set.position.reserve(n);
        set.velocity.reserve(n);
        set.density.reserve(n);
        set.pressure.reserve(n);
        set.mass.reserve(n);
        set.kind.reserve(n);
        set.id.reserve(n);
        set
    }

    /// Adds a particle at rest with zero pressure and zero density (solvers set the initial
    /// density). Returns its identifier, which equals its index until the set is reordered.
    pub fn push(&mut self, kind: ParticleKind, position: Vector<T, D>, mass: T) -> u32 {
        let id = self.position.len() as u32;
        self.position.push(position);
        self.velocity.push(Vector::zeros());
        self.density.push(T::zero());
        self.pressure.push(T::zero());
        self.mass.push(mass);
        self.kind.push(kind);
        self.id.push(id);
        id
    }

    /// Adds a particle with all its fields (its id too: e.g. one that arrived from another
    /// process of a decomposed run, whose ids are global).
    pub fn push_state(&mut self, state: ParticleState<T, D>) {
        self.position.push(state.position);
        self.velocity.push(state.velocity);
        self.density.push(state.density);
        self.pressure.push(state.pressure);
        self.mass.push(state.mass);
        self.kind.push(state.kind);
        self.id.push(state.id);
    }

    /// Every field of particle `i`.
    #[inline]
    pub fn state(&self, i: usize) -> ParticleState<T, D> {
        ParticleState {
            id: self.id[i],
            kind: self.kind[i],
            position: self.position[i],
            velocity: self.velocity[i],
            density: self.density[i],
            pressure: self.pressure[i],
            mass: self.mass[i],
        }
    }

    /// Appends every particle of `other`, ids kept.
    pub fn extend_from(&mut self, other: &Self) {
        self.position.extend_from_slice(&other.position);
        self.velocity.extend_from_slice(&other.velocity);
        self.density.extend_from_slice(&other.density);
        self.pressure.extend_from_slice(&other.pressure);
        self.mass.extend_from_slice(&other.mass);
        self.kind.extend_from_slice(&other.kind);
        self.id.extend_from_slice(&other.id);
    }

    /// Number of particles.
    #[inline]
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// `true` when the set holds no particle.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Number of particles of `kind`.
    pub fn count_of(&self, kind: ParticleKind) -> usize {
        self.kind.iter().filter(|&&k| k == kind).count()
    }

    /// Positions.
    #[inline]
    pub fn positions(&self) -> &[Vector<T, D>] {
        &self.position
    }
    /// Positions, mutable.
    #[inline]
    pub fn positions_mut(&mut self) -> &mut [Vector<T, D>] {
        &mut self.position
    }
    /// Velocities.
    #[inline]
    pub fn velocities(&self) -> &[Vector<T, D>] {
        &self.velocity
    }
    /// Velocities, mutable.
    #[inline]
    pub fn velocities_mut(&mut self) -> &mut [Vector<T, D>] {
        &mut self.velocity
    }
    /// Densities (kg/m³).
    #[inline]
    pub fn densities(&self) -> &[T] {
        &self.density
    }
    /// Densities, mutable.
    #[inline]
    pub fn densities_mut(&mut self) -> &mut [T] {
        &mut self.density
    }
    /// Pressures (Pa).
    #[inline]
    pub fn pressures(&self) -> &[T] {
        &self.pressure
    }
    /// Pressures, mutable.
    #[inline]
    pub fn pressures_mut(&mut self) -> &mut [T] {
        &mut self.pressure
    }
    /// Masses (kg).
    #[inline]
    pub fn masses(&self) -> &[T] {
        &self.mass
    }
    /// Masses, mutable.
    #[inline]
    pub fn masses_mut(&mut self) -> &mut [T] {
        &mut self.mass
    }
    /// Kinds.
    #[inline]
    pub fn kinds(&self) -> &[ParticleKind] {
        &self.kind
    }
    /// Stable identifiers: the index each particle had when it was pushed.
    #[inline]
    pub fn ids(&self) -> &[u32] {
        &self.id
    }

    /// The same particles in another precision (ids, kinds and every field kept): how a
    /// state moves between an f64 CPU solver and the f32 GPU backend.
    pub fn convert<U: Real>(&self) -> ParticleSet<U, D> {
        let vectors = |v: &[Vector<T, D>]| v.iter().map(|x| x.map(|c| U::of(c.to_f64()))).collect();
        let scalars = |v: &[T]| v.iter().map(|&c| U::of(c.to_f64())).collect();
        ParticleSet {
            position: vectors(&self.position),
            velocity: vectors(&self.velocity),
            density: scalars(&self.density),
            pressure: scalars(&self.pressure),
            mass: scalars(&self.mass),
            kind: self.kind.clone(),
            id: self.id.clone(),
            ..ParticleSet::new()
        }
    }

    /// Every field at once, the state ones mutable: lets a solver update several fields in
    /// one parallel pass without fighting the borrow checker.
    pub fn split_mut(&mut self) -> ParticleFieldsMut<'_, T, D> {
        ParticleFieldsMut {
            position: &mut self.position,
            velocity: &mut self.velocity,
            density: &mut self.density,
            pressure: &mut self.pressure,
            mass: &self.mass,
            kind: &self.kind,
            id: &self.id,
        }
    }

    /// Index of the first particle whose position, velocity, density, pressure or mass is not
    /// finite, if any.
    pub fn first_non_finite(&self) -> Option<usize> {
        (0..self.len()).find(|&i| {
            !(all_finite(&self.position[i])
                && all_finite(&self.velocity[i])
                && self.density[i].finite()
                && self.pressure[i].finite()
                && self.mass[i].finite())
        })
    }
}

/// One particle with every field of a [`ParticleSet`] ([`ParticleSet::state`],
/// [`ParticleSet::push_state`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleState<T: Real, const D: usize> {
    /// Stable identifier.
    pub id: u32,
    /// Kind.
    pub kind: ParticleKind,
    /// Position (m).
    pub position: Vector<T, D>,
    /// Velocity (m/s).
    pub velocity: Vector<T, D>,
    /// Density (kg/m³).
    pub density: T,
    /// Pressure (Pa).
    pub pressure: T,
    /// Mass (kg, or kg/m in 2D).
    pub mass: T,
}

/// Simultaneous access to the fields of a [`ParticleSet`] (see [`ParticleSet::split_mut`]).
pub struct ParticleFieldsMut<'a, T: Real, const D: usize> {
    /// Positions.
    pub position: &'a mut [Vector<T, D>],
    /// Velocities.
    pub velocity: &'a mut [Vector<T, D>],
    /// Densities.
    pub density: &'a mut [T],
    /// Pressures.
    pub pressure: &'a mut [T],
    /// Masses.
    pub mass: &'a [T],
    /// Kinds.
    pub kind: &'a [ParticleKind],
    /// Stable identifiers.
    pub id: &'a [u32],
}

impl<T: Real, const D: usize> Reorder for ParticleSet<T, D> {
    fn reorder(&mut self, perm: &Permutation) {
        perm.apply(&mut self.position, &mut self.scratch_vector);
        perm.apply(&mut self.velocity, &mut self.scratch_vector);
        perm.apply(&mut self.density, &mut self.scratch_scalar);
        perm.apply(&mut self.pressure, &mut self.scratch_scalar);
        perm.apply(&mut self.mass, &mut self.scratch_scalar);
        perm.apply(&mut self.kind, &mut self.scratch_kind);
        perm.apply(&mut self.id, &mut self.scratch_id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reorder_moves_every_field_together() {
        let mut set = ParticleSet::<f64, 2>::new();
        for i in 0..4 {
            let x = i as f64;
            set.push(ParticleKind::Fluid, Vector::from([x, -x]), 10.0 + x);
            set.pressures_mut()[i] = 100.0 * x;
        }
        let perm = Permutation::from_order(vec![3, 1, 0, 2]).unwrap();
        set.reorder(&perm);
        for (new, &old) in perm.order().iter().enumerate() {
            let x = old as f64;
            assert_eq!(set.ids()[new], old);
            assert_eq!(set.positions()[new], Vector::from([x, -x]));
            assert_eq!(set.masses()[new], 10.0 + x);
            assert_eq!(set.pressures()[new], 100.0 * x);
        }
    }

    #[test]
    fn a_state_pushed_back_is_the_same_particle() {
        let mut set = ParticleSet::<f64, 3>::new();
        set.push(ParticleKind::Fluid, Vector::from([1.0, 2.0, 3.0]), 0.5);
        set.push(ParticleKind::Boundary, Vector::from([4.0, 5.0, 6.0]), 0.25);
        set.velocities_mut()[1] = Vector::from([-1.0, 0.0, 1.0]);
        set.densities_mut()[1] = 1001.0;
        set.pressures_mut()[1] = 7.0;
        let perm = Permutation::from_order(vec![1, 0]).unwrap();
        set.reorder(&perm);
        let mut copy = ParticleSet::new();
        copy.push_state(set.state(1));
        copy.extend_from(&set);
        assert_eq!(copy.len(), 3);
        for (i, j) in [(0, 1), (1, 0), (2, 1)] {
            assert_eq!(copy.state(i), set.state(j));
        }
        assert_eq!(copy.ids(), &[0, 1, 0]);
    }

    #[test]
    fn non_finite_values_are_found() {
        let mut set = ParticleSet::<f32, 3>::new();
        set.push(ParticleKind::Fluid, Vector::zeros(), 1.0);
        set.push(ParticleKind::Wall, Vector::zeros(), 1.0);
        assert_eq!(set.first_non_finite(), None);
        set.velocities_mut()[1].y = f32::NAN;
        assert_eq!(set.first_non_finite(), Some(1));
    }

    #[test]
    fn invalid_orders_are_rejected() {
        assert!(Permutation::from_order(vec![0, 0]).is_none());
        assert!(Permutation::from_order(vec![0, 2]).is_none());
        assert!(Permutation::from_order(vec![1, 0]).is_some());
    }
}
