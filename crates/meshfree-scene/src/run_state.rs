//! Everything of a run that is not the solver: the sample, snapshot and checkpoint schedules,
//! the outputs and counters, and how they go into a checkpoint and come back from one.

use crate::error::SceneError;
use crate::output::{ProbeCsv, Snapshots};
use meshfree_core::StateRecord;
use meshfree_run::ProbeRows;
pub(crate) use meshfree_run::Schedule;
use std::path::Path;

/// Checkpoints are written at the first step at or past their time, but at most one a step
/// and at most one per this many seconds of wall time (an interval below the time step, or
/// one of 1e-22 s, then gives a checkpoint a second, not a checkpoint every pass of the loop);
/// the stop checkpoint of SIGINT/SIGTERM is written whatever the last one's age.
pub(crate) const MIN_CHECKPOINT_WALL_S: f64 = 1.0;

/// Everything of a run that is not the solver: outputs, schedules, counters.
pub(crate) struct RunState {
    pub(crate) csv: Option<ProbeCsv>,
    /// The probe rows: their times, the values sampled at the last state before the next
    /// one (the lower end of its interpolation).
    pub(crate) rows: ProbeRows,
    /// The step and wall instant of the last checkpoint this process wrote (see
    /// [`MIN_CHECKPOINT_WALL_S`]).
    pub(crate) last_checkpoint_at: Option<(u64, std::time::Instant)>,
    /// The last step's length, s (the mean of the last batch on the GPU): how early before a
    /// sample time the loop starts sampling every step (kept in checkpoints, so that a resumed
    /// run samples the same steps).
    pub(crate) recent_dt: f64,
    /// The snapshot series and its times (when the scene asks for snapshots).
    pub(crate) snapshots: Option<(Snapshots, Schedule)>,
    pub(crate) checkpoint_times: Option<Schedule>,
    /// Which of the two alternating sets of part files a decomposed run's next checkpoint
    /// goes to (0 or 1), so that the set the last `checkpoint.state` names stays whole.
    pub(crate) checkpoint_generation: u64,
    pub(crate) particle_steps: f64,
    /// Wall seconds of earlier parts of a resumed run.
    pub(crate) wall_before: f64,
    pub(crate) resumed_from: Vec<f64>,
    pub(crate) last_checkpoint: Option<f64>,
    pub(crate) write_errors: Vec<String>,
    pub(crate) files: Vec<String>,
}

impl RunState {
    /// Adds the run's own state to a checkpoint: output lengths, schedules, counters. Probe
    /// rows are flushed first, so the recorded length is what the file holds.
    pub(crate) fn save_into(
        &mut self,
        record: &mut StateRecord,
        wall_s: f64,
    ) -> Result<(), SceneError> {
        if let Some(csv) = self.csv.as_mut() {
            csv.flush()?;
            record.put_u64("run.csv_bytes", csv.bytes());
            record.put_u64("run.csv_hash", csv.content_hash());
        }
        record.put_u64("run.next_sample", self.rows.schedule().next);
        record.put_f64("run.recent_dt", self.recent_dt);
        if let Some((t, values)) = self.rows.previous() {
            record.put_f64("run.previous_sample_time", t);
            record.put_f64s("run.previous_sample", values.to_vec());
        }
        if let Some((series, times)) = &self.snapshots {
            record.put_u64("run.next_snapshot", times.next);
            let lines: Vec<String> = series
                .series()
                .iter()
                .map(|(t, name)| format!("{t:?}\t{name}"))
                .collect();
            record.put_lines("run.snapshots", &lines);
        }
        if let Some(times) = &self.checkpoint_times {
            record.put_u64("run.next_checkpoint", times.next);
        }
        record.put_f64("run.particle_steps", self.particle_steps);
        record.put_f64("run.wall_s", wall_s);
        record.put_f64s("run.resumed_from", self.resumed_from.clone());
        Ok(())
    }

    /// Takes back what [`save_into`](Self::save_into) recorded, the probe file cut back to its
    /// recorded length, for a run resumed at `time`.
    pub(crate) fn restore_from(
        &mut self,
        record: &StateRecord,
        dir: &Path,
        csv_columns: &[String],
        time: f64,
    ) -> Result<(), SceneError> {
        if !csv_columns.is_empty() {
            self.csv = Some(ProbeCsv::resume(
                &dir.join("probes.csv"),
                csv_columns,
                record.u64("run.csv_bytes")?,
                record.u64("run.csv_hash")?,
            )?);
        }
        self.rows.schedule_mut().next = record.u64("run.next_sample")?;
        self.recent_dt = record.f64("run.recent_dt")?;
        let previous = match record.f64("run.previous_sample_time") {
            Ok(t) => Some((t, record.f64s("run.previous_sample")?.to_vec())),
            // Checkpoints written before rows were interpolated.
            Err(meshfree_core::StateError::Missing { .. }) => None,
            Err(e) => return Err(e.into()),
        };
        self.rows.set_previous(previous);
        if let Some((series, times)) = self.snapshots.as_mut() {
            times.next = record.u64("run.next_snapshot")?;
            let saved = record
                .lines("run.snapshots")?
                .iter()
                .filter_map(|l| {
                    let (t, name) = l.split_once('\t')?;
                    Some((t.parse().ok()?, name.to_string()))
                })
                .collect();
            *series = Snapshots::resume(dir, saved);
        }
        if let Some(times) = self.checkpoint_times.as_mut() {
            times.next = record.u64("run.next_checkpoint")?;
        }
        // A decomposed run's checkpoint: the next one goes to the other set of parts.
        self.checkpoint_generation = match record.u64("run.parts_generation") {
            Ok(g) => 1 - g.min(1),
            Err(meshfree_core::StateError::Missing { .. }) => 0,
            Err(e) => return Err(e.into()),
        };
        self.particle_steps = record.f64("run.particle_steps")?;
        self.wall_before = record.f64("run.wall_s")?;
        self.resumed_from = record.f64s("run.resumed_from")?.to_vec();
        self.resumed_from.push(time);
        self.last_checkpoint = Some(time);
        Ok(())
    }
}
