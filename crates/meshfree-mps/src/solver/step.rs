//! One time step, in the order of Section 2.3 of the reference paper.

use super::*;

impl<const D: usize, W: MpsWeight<f64>, B: MpsBoundary<f64, D>, S: NeighbourSearch<f64, D>>
    MpsSolver<f64, D, W, B, S>
{
    /// Advances one time step.
    pub fn step(&mut self) -> Result<StepReport<f64>, MpsError> {
        let dt = self.time_step();
        let cfl_rule = matches!(self.params.time_step, TimeStep::Cfl { .. });
        if !(dt.is_finite() && (dt >= self.params.dt_min || !cfl_rule)) {
            return Err(MpsError::TimeStepCollapsed {
                step: self.steps + 1,
                time: self.time,
                dt,
                dt_min: self.params.dt_min,
            });
        }
        let (dt, landing) = match self.end_time {
            Some(end) if end > self.time && self.time + dt >= end => (end - self.time, Some(end)),
            _ => (dt, None),
        };
        self.apply_motion(self.time + dt);
        let refreshed = self.refresh_neighbours();
        self.after_sort(refreshed)?;
        self.viscous_and_gravity(dt);
        let predicted_move = self.apply_velocity_change(dt, true);
        self.refresh_ghost_motion();
        if let Some(collision) = self.params.collision {
            // A ghost may have moved farther than any particle here.
            let predicted_move = self.global_maximum(predicted_move);
            self.collisions(collision, predicted_move);
            self.apply_velocity_change(dt, false);
            self.refresh_ghost_motion();
        }
        let refreshed = self.refresh_neighbours();
        self.after_sort(refreshed)?;
        // Positions stay fixed until the pressure gradient is applied: the five passes in
        // between (number density and NPCD, surface pressure, row sizes, assembly, gradient)
        // read stored neighbour lists instead of searching.
        let (boundary, kinds) = (&self.boundary, self.particles.kinds());
        self.search.cache(self.particles.positions(), |i| {
            boundary.solves_pressure(kinds[i])
        });
        self.detect_surface();
        let report = self.solve_pressure(dt)?;
        self.pressure_gradient(dt);
        self.search.clear_cache();
        self.apply_velocity_change(dt, false);
        let checked = self.check_state().and_then(|()| self.check_guards());
        self.agree(checked)?;
        self.info = MpsStepInfo {
            iterations: report.iterations,
            residual: report.residual,
            surface_particles: (0..self.fields.surface.len())
                .filter(|&i| self.fields.surface[i] && !self.is_ghost(i))
                .count(),
            unknowns: self.info.unknowns,
            fell_back_to_jacobi: report.fell_back_to_jacobi,
        };
        self.steps += 1;
        self.time = landing.unwrap_or(self.time + dt);
        self.dt = dt;
        Ok(StepReport {
            step: self.steps,
            time: self.time,
            dt,
        })
    }
}
