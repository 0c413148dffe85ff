//! Probe rows at exact times: each row linearly interpolated between the states sampled around
//! its time.

use crate::schedule::Schedule;

/// The rows of a probe series at `k · interval`, `k = 0, 1, …`, each the linear interpolation,
/// column by column, between the last state sampled before its time and the first at or after
/// it (so that a row's time is its time, whatever the time step). A loop uses it in two
/// stages:
///
/// 1. within about a step of the next row's time, before each step: sample the state into
///    [`remember`](Self::remember) (the lower end of the interpolation);
/// 2. once the time is at or past it: sample into [`values_mut`](Self::values_mut), then
///    [`write_due`](Self::write_due) hands out every row due.
///
/// ```
/// use meshfree_run::ProbeRows;
///
/// let mut rows = ProbeRows::new(0.1, 1);
/// let mut written = Vec::new();
/// // States at t = 0, 0.08 and 0.13 of a probe that reads 10 t.
/// for t in [0.0, 0.08, 0.13_f64] {
///     if rows.due(t) {
///         rows.values_mut()[0] = 10.0 * t;
///         rows.write_due(t, 1.0, |ts, row| {
///             written.push((ts, row[0]));
///             Ok::<(), ()>(())
///         }).unwrap();
///     } else {
///         rows.remember(t, |v| v[0] = 10.0 * t);
///     }
/// }
/// assert_eq!(written.len(), 2);
/// assert!((written[1].0 - 0.1).abs() < 1e-15 && (written[1].1 - 1.0).abs() < 1e-12);
/// ```
#[derive(Clone, Debug)]
pub struct ProbeRows {
    samples: Schedule,
    /// The last values sampled before the next row's time, and their time.
    previous: Option<(f64, Vec<f64>)>,
    values: Vec<f64>,
    row: Vec<f64>,
}

impl ProbeRows {
    /// Rows every `interval` seconds (the first at t = 0) of `columns` values.
    pub fn new(interval: f64, columns: usize) -> Self {
        Self {
            samples: Schedule::new(interval),
            previous: None,
            values: vec![0.0; columns],
            row: vec![0.0; columns],
        }
    }

    /// The times of the rows.
    pub fn schedule(&self) -> &Schedule {
        &self.samples
    }

    /// The times of the rows, to restore the next one from a checkpoint.
    pub fn schedule_mut(&mut self) -> &mut Schedule {
        &mut self.samples
    }

    /// Whether a row is due at `t`.
    pub fn due(&self, t: f64) -> bool {
        self.samples.due(t)
    }

    /// The time of the next row.
    pub fn next_time(&self) -> f64 {
        self.samples.time()
    }

    /// Where a probe set samples the state a row is due at.
    pub fn values_mut(&mut self) -> &mut [f64] {
        &mut self.values
    }

    /// Hands `write` every row due at `t` (at most up to `last`, s) with its time: the values
    /// of [`values_mut`](Self::values_mut), sampled at `t`, interpolated back to the row's time
    /// from those [`remember`](Self::remember)ed before it. Then keeps them as the lower end of
    /// the next row. A row `write` refuses still counts as passed (it is not written twice);
    /// the error is returned and the values are not kept.
    pub fn write_due<E>(
        &mut self,
        t: f64,
        last: f64,
        mut write: impl FnMut(f64, &[f64]) -> Result<(), E>,
    ) -> Result<(), E> {
        let mut written = Ok(());
        while written.is_ok()
            && self.samples.due(t)
            && self.samples.time() <= last + Schedule::SLACK
        {
            let ts = self.samples.time().min(t);
            match &self.previous {
                Some((tp, before)) if *tp < ts && t > *tp => {
                    let w = (ts - tp) / (t - tp);
                    for ((r, b), a) in self.row.iter_mut().zip(before).zip(&self.values) {
                        *r = b + w * (a - b);
                    }
                }
                _ => self.row.copy_from_slice(&self.values),
            }
            written = write(ts, &self.row);
            self.samples.next += 1;
        }
        written?;
        let values = std::mem::take(&mut self.values);
        self.keep(t, &values);
        self.values = values;
        Ok(())
    }

    /// Whether the state at `t` is newer than the one kept as the next row's lower end (so a
    /// loop samples each state once).
    pub fn needs(&self, t: f64) -> bool {
        self.previous.as_ref().is_none_or(|(tp, _)| *tp < t)
    }

    /// Keeps the values `sample` writes, of the state at `t`, as the lower end of the next
    /// row's interpolation (the buffer is the last one's: `sample` may leave it as it was, as
    /// a rank that holds no probe does).
    pub fn remember(&mut self, t: f64, sample: impl FnOnce(&mut [f64])) {
        let mut before = self
            .previous
            .take()
            .map_or_else(|| self.values.clone(), |(_, v)| v);
        sample(&mut before);
        self.previous = Some((t, before));
    }

    fn keep(&mut self, t: f64, values: &[f64]) {
        match &mut self.previous {
            Some((tp, kept)) => {
                *tp = t;
                kept.copy_from_slice(values);
            }
            None => self.previous = Some((t, values.to_vec())),
        }
    }

    /// The kept lower end and its time (what a checkpoint records).
    pub fn previous(&self) -> Option<(f64, &[f64])> {
        self.previous.as_ref().map(|(t, v)| (*t, v.as_slice()))
    }

    /// Sets the kept lower end (from a checkpoint).
    pub fn set_previous(&mut self, previous: Option<(f64, Vec<f64>)>) {
        self.previous = previous;
    }
}
