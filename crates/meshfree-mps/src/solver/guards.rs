//! What the solver checks after each step: non-finite values and the run-time guards.

use super::*;

impl<const D: usize, W: MpsWeight<f64>, B: MpsBoundary<f64, D>, S: NeighbourSearch<f64, D>>
    MpsSolver<f64, D, W, B, S>
{
    /// The wall guard of the fixed solids (moving ones are left out: their cells move).
    pub(super) fn build_wall_guard(&mut self) {
        self.wall_guard = None;
        if !self.params.wall_guard {
            return;
        }
        let p = &self.particles;
        let fixed: Vec<Vector<f64, D>> = (0..p.len())
            .filter(|&i| {
                p.kinds()[i].is_solid() && self.fields.body.get(i).is_none_or(|&b| b == NO_BODY)
            })
            .map(|i| p.positions()[i])
            .collect();
        self.wall_guard = WallGuard::new(&fixed, self.params.l0);
    }

    /// The number-density and wall guards over the fluid after a step.
    pub(super) fn check_guards(&mut self) -> Result<(), MpsError> {
        let limit = self.params.number_density_limit;
        if limit.is_none() && self.wall_guard.is_none() {
            return Ok(());
        }
        let n0 = self.operators.n0();
        let p = &self.particles;
        let (density, surface) = (&self.fields.number_density, &self.fields.surface);
        let guard = self.wall_guard.as_ref();
        let GuardScan { worst, crossed } = (0..p.len())
            .into_par_iter()
            .with_min_len(4096)
            .filter(|&i| p.kinds()[i].is_fluid())
            .map(|i| {
                let compression = if surface[i] {
                    0.0
                } else {
                    density[i] / n0 - 1.0
                };
                GuardScan::of(
                    i,
                    compression,
                    guard.is_some_and(|g| g.penetrated(&p.positions()[i])),
                )
            })
            .reduce(GuardScan::none, GuardScan::merge);
        let (step, time) = (self.steps + 1, self.time);
        let tripped = if let Some(i) = crossed {
            Some(MpsError::WallPenetration {
                step,
                time,
                particle: p.ids()[i],
                position: p.positions()[i].iter().copied().collect(),
            })
        } else {
            match limit {
                Some(limit) if worst.0 > limit => Some(MpsError::NumberDensityRunaway {
                    step,
                    time,
                    particle: p.ids()[worst.1],
                    compression: worst.0,
                    limit,
                }),
                _ => None,
            }
        };
        self.params.guard_action.handle(tripped, &mut self.warnings)
    }

    pub(super) fn check_state(&self) -> Result<(), MpsError> {
        let p = &self.particles;
        let bad = (0..p.len()).into_par_iter().find_first(|&i| {
            !(p.positions()[i].iter().all(|c| c.is_finite())
                && p.velocities()[i].iter().all(|c| c.is_finite())
                && p.pressures()[i].is_finite())
        });
        match bad {
            None => Ok(()),
            Some(i) => Err(MpsError::NonFinite {
                step: self.steps + 1,
                time: self.time,
                particle: p.ids()[i],
                quantity: if !p.pressures()[i].is_finite() {
                    "pressure"
                } else {
                    "velocity or position"
                },
            }),
        }
    }
}
