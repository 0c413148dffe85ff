//! The variable time step: the CFL, force and viscous criteria, and its floor.

use super::*;

impl<T: Real, const D: usize, K: SphKernel<T, D>, B: SphBoundary<T, D>, S: PairSchedule<T, D>>
    SphSolver<T, D, K, B, S>
{
    /// The time step of the last pass's criteria ([`PassLimits::time_step`]).
    pub(super) fn time_step(&self, limits: PassLimits<T>) -> T {
        limits.time_step(&self.constants, self.params.cfl)
    }

    pub(super) fn check_dt(&self, dt: T) -> Result<(), SphError> {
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
}
