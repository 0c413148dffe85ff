//! Ready-made imposed motions (implementations of [`Motion`]).

use crate::real::{Real, Vector};
use crate::traits::Motion;

/// Translation at a constant velocity between `start` and `stop` (at rest before and after):
/// a gate lifted at 1.25 m/s (Case 2 of the reference paper), a piston stroke.
///
/// ```
/// use meshfree_core::{motion::LinearMotion, Motion, Vector};
///
/// let gate = LinearMotion::new(Vector::from([0.0, 0.0, 1.25]), 0.0, 0.4);
/// assert_eq!(gate.displacement(0.2).z, 0.25);
/// assert_eq!(gate.displacement(1.0).z, 0.5); // stopped at 0.4 s
/// assert_eq!(gate.velocity(1.0).z, 0.0);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearMotion<T: Real, const D: usize> {
    /// Velocity while moving.
    pub velocity: Vector<T, D>,
    /// Time the motion starts (s).
    pub start: T,
    /// Time the motion stops (s); `T::infinity()`-like large values keep it going.
    pub stop: T,
}

impl<T: Real, const D: usize> LinearMotion<T, D> {
    /// A translation at `velocity` from `start` to `stop`.
    pub fn new(velocity: Vector<T, D>, start: T, stop: T) -> Self {
        Self {
            velocity,
            start,
            stop,
        }
    }

    fn moving_time(&self, t: T) -> T {
        (t.min(self.stop) - self.start).max(T::zero())
    }
}

impl<T: Real, const D: usize> Motion<T, D> for LinearMotion<T, D> {
    fn velocity(&self, t: T) -> Vector<T, D> {
        if t >= self.start && t < self.stop {
            self.velocity
        } else {
            Vector::zeros()
        }
    }

    fn displacement(&self, t: T) -> Vector<T, D> {
        self.velocity * self.moving_time(t)
    }
}

/// Body index of a particle that follows no imposed motion (see [`assign_motion`]).
pub const NO_BODY: u32 = u32::MAX;

/// Why [`assign_motion`] refused a particle: its id and the reason.
pub type MotionRefusal = (u32, &'static str);

/// Marks the particles with the given `ids` as following motion number `body`: `body_of[i]`
/// becomes `body` and `origin[i]` the position at t = 0 (`x − displacement` now). Both vectors
/// are created (filled with [`NO_BODY`] / zeros) on first use, so solvers that never move a
/// solid keep them empty. Refuses unknown ids, fluid particles and particles already moving.
pub fn assign_motion<T: Real, const D: usize>(
    particles: &crate::ParticleSet<T, D>,
    ids: &[u32],
    body: u32,
    displacement: Vector<T, D>,
    body_of: &mut Vec<u32>,
    origin: &mut Vec<Vector<T, D>>,
) -> Result<(), MotionRefusal> {
    let n = particles.len();
    if body_of.is_empty() {
        *body_of = vec![NO_BODY; n];
        *origin = vec![Vector::zeros(); n];
    }
    let index_of_id: std::collections::HashMap<u32, usize> = particles
        .ids()
        .iter()
        .enumerate()
        .map(|(i, &id)| (id, i))
        .collect();
    for &id in ids {
        let &i = index_of_id
            .get(&id)
            .ok_or((id, "no particle has this id"))?;
        if !particles.kinds()[i].is_solid() {
            return Err((id, "only solid particles can follow an imposed motion"));
        }
        if body_of[i] != NO_BODY {
            return Err((id, "the particle already follows another motion"));
        }
        body_of[i] = body;
        origin[i] = particles.positions()[i] - displacement;
    }
    Ok(())
}
