//! Saving and restoring the state that evolves.

use super::*;

/// Checkpoints: [`save_state`](Checkpoint::save_state) downloads the state first; what the
/// set-up derives (motions, mDBC ghost nodes, the uniform block) is built again by whoever
/// builds the solver that [`restore_state`](Checkpoint::restore_state) is called on.
impl Checkpoint for GpuSphSolver {
    /// Saves the state (downloaded first) into `record`: the particles in host order, the
    /// removed ones, the two-float clock, the step and escape counters, the warnings. What
    /// the set-up derives (motions, mDBC ghost nodes, the uniform block) is built again by
    /// whoever builds the solver that [`restore_state`](Checkpoint::restore_state) is called on.
    fn save_state(&mut self, record: &mut StateRecord) -> Result<(), StateError> {
        let removed = self.sync_host().map_err(|e| StateError::Unavailable {
            reason: e.to_string(),
        })?;
        record.put_solver("sph-gpu");
        record.put_particles("particles", &self.host);
        record.put_u32s("removed", removed);
        record.put_u32s(
            "status",
            SAVED_STATUS.map(|slot| self.status.get(slot)).to_vec(),
        );
        record.put_f64("time", self.time);
        record.put_u64("steps", self.steps);
        record.put_lines("warnings", &self.warnings);
        Ok(())
    }

    /// Replaces the state by one [`save_state`](Checkpoint::save_state) wrote from a solver built the
    /// same way. The device order starts as the host order (the next step sorts it), so a
    /// restored run agrees with an uninterrupted one to f32 rounding, as two GPU runs do.
    fn restore_state(&mut self, record: &StateRecord) -> Result<(), StateError> {
        record.expect_solver("sph-gpu")?;
        let particles: ParticleSet<f32, 3> = record.particles("particles")?;
        if particles.ids() != self.host.ids() || particles.kinds() != self.host.kinds() {
            return Err(StateError::Mismatch {
                reason: format!(
                    "{} particles saved, {} here, or in another order or of other kinds",
                    particles.len(),
                    self.host.len()
                ),
            });
        }
        let removed = record.u32s("removed")?;
        if removed.iter().any(|&i| i as usize >= particles.len()) {
            return Err(StateError::Corrupt {
                reason: "a removed particle beyond the particle count".into(),
            });
        }
        let slots = record.u32s("status")?;
        meshfree_core::state::check_length("status", SAVED_STATUS.len(), slots.len())?;
        self.host = particles;
        self.upload_state();
        let body = |i: usize| self.body_of.get(i).copied().unwrap_or(NO_BODY);
        for &i in removed {
            let entry = [i, DEAD, body(i as usize), 0];
            self.context.queue.write_buffer(
                &self.buffers.info,
                16 * i as u64,
                bytemuck::cast_slice(&entry),
            );
        }
        for (&slot, &value) in SAVED_STATUS.iter().zip(slots) {
            self.status.set(slot, value);
        }
        self.time = record.f64("time")?;
        self.steps = record.u64("steps")?;
        self.status.set(status::STEPS, self.steps as u32);
        self.dt = self.status.f32(status::DT);
        self.probe_view = None;
        self.warnings = record.lines("warnings")?;
        Ok(())
    }
}
