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
