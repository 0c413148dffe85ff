//! What the solver checks: the particles it is given, the state after each pass (non-finite
//! values), and the run-time guards after each step (density runaway, particles through walls).

use super::*;

/// Result of an integration pass: fastest speed (for the neighbour skin) and the first particle
/// with a non-finite state.
#[derive(Clone, Copy, Debug)]
pub(super) struct PassHealth<T> {
    pub(super) speed: T,
    pub(super) first_bad: Option<(usize, &'static str)>,
}

impl<T: Real> PassHealth<T> {
    pub(super) fn of<const D: usize>(i: usize, x: &Vector<T, D>, v: &Vector<T, D>, rho: T) -> Self {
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
    pub(super) fn ok() -> Self {
        Self {
            speed: T::zero(),
            first_bad: None,
        }
    }
    pub(super) fn merge(self, o: Self) -> Self {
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

/// A boundary model's refusal of a particle, as a run error.
pub(super) fn boundary_failure(e: BoundaryError) -> SphError {
    SphError::InvalidParticle {
        particle: e.particle,
        reason: e.reason,
    }
}

impl<T: Real, const D: usize, K: SphKernel<T, D>, B: SphBoundary<T, D>, S: PairSchedule<T, D>>
    SphSolver<T, D, K, B, S>
{
    /// The wall guard of the fixed solids (moving ones are left out: their cells move).
    pub(super) fn build_wall_guard(&mut self) {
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

    /// The density and wall guards over the fluid after a step.
    pub(super) fn check_guards(&mut self) -> Result<(), SphError> {
        let limit = self.params.density_error_limit;
        if limit.is_none() && self.wall_guard.is_none() {
            return Ok(());
        }
        let rho0 = self.constants.rho0;
        let p = &self.particles;
        let solid = self.solid_count;
        let guard = self.wall_guard.as_ref();
        let ghost = &self.fields.ghost;
        let GuardScan { worst, crossed } = (solid..p.len())
            .into_par_iter()
            .with_min_len(4096)
            .filter(|&i| !Fields::<T, D>::is_ghost(ghost, i))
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

    pub(super) fn check(&self, health: PassHealth<T>) -> Result<(), SphError> {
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
}
