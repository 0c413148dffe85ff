//! The light run loop: a solver, its probes and snapshots to an end time, in three stages.

use crate::csv::ProbeCsv;
use crate::error::{OutputError, RunError};
use crate::rows::ProbeRows;
use crate::schedule::Schedule;
use crate::vtu::Snapshots;
use meshfree_core::{Probe, Real, Solver, SolverError};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The probes of a loop, their rows and their file.
struct Sampling<T: Real, const D: usize> {
    probes: Vec<Box<dyn Probe<T, D>>>,
    /// Each probe's number of columns, in order.
    widths: Vec<usize>,
    rows: ProbeRows,
    csv: ProbeCsv,
}

/// What a [`RunLoop`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct RunReport {
    /// Steps taken by this loop.
    pub steps: u64,
    /// The solver's time at the end (s).
    pub time: f64,
    /// Probe rows written.
    pub rows: u64,
    /// Snapshots written.
    pub snapshots: usize,
    /// Wall seconds of the loop.
    pub wall_s: f64,
    /// Particles × steps / wall second (the particle count of the solver's state at the start).
    pub particle_steps_per_s: f64,
}

/// Drives any [`Solver`] (f64 or f32: the GPU solver is driven as it is) to an end time,
/// writing `probes.csv` and VTU snapshots, with none of the scene layer (no TOML, plots,
/// geometry or progress bars).
///
/// Each pass of the loop is three stages, in this order:
/// 1. **outputs** ([`ProbeRows`]): at a row's time, the probes sample the state and every row
///    due is written, interpolated between the states around its time; at a snapshot's time,
///    the particles are written;
/// 2. **stop**: at the end time, the loop ends;
/// 3. **advance**: the solver steps to the next time anything is read (within about a step
///    and a half of a row's time it goes one step at a time, sampling each state, so that
///    the row's interpolation has both ends), never past the end (the solver's
///    [`Solver::set_end_time`]).
///
/// ```no_run
/// use meshfree_run::RunLoop;
/// # fn demo<S: meshfree_core::Solver<f64, 3>>(solver: &mut S,
/// #        gauge: Box<dyn meshfree_core::Probe<f64, 3>>) -> Result<(), meshfree_run::RunError> {
/// let report = RunLoop::new("out/tank", 1.0)?
///     .probe(gauge)
///     .probe_every(0.01)?
///     .snapshot_every(0.1)?
///     .run(solver)?;
/// println!("{} steps, {} rows", report.steps, report.rows);
/// # Ok(()) }
/// ```
pub struct RunLoop<T: Real, const D: usize> {
    dir: PathBuf,
    end: f64,
    probes: Vec<Box<dyn Probe<T, D>>>,
    probe_interval: f64,
    snapshot_interval: Option<f64>,
}

fn positive(field: &'static str, value: f64) -> Result<f64, RunError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(RunError::Setting {
            field,
            message: format!("{value} s: expected a finite time > 0"),
        })
    }
}

impl<T: Real, const D: usize> RunLoop<T, D> {
    /// A loop that writes into `dir` (made if missing) and ends at `end` seconds; probe rows
    /// every 0.01 s once a probe is added, no snapshots until asked.
    pub fn new(dir: impl AsRef<Path>, end: f64) -> Result<Self, RunError> {
        if !end.is_finite() || end < 0.0 {
            return Err(RunError::Setting {
                field: "end",
                message: format!("{end} s: expected a finite time ≥ 0"),
            });
        }
        Ok(Self {
            dir: dir.as_ref().to_path_buf(),
            end,
            probes: Vec::new(),
            probe_interval: 0.01,
            snapshot_interval: None,
        })
    }

    /// Adds a probe: its columns follow those of the probes added before it in `probes.csv`.
    pub fn probe(mut self, probe: Box<dyn Probe<T, D>>) -> Self {
        self.probes.push(probe);
        self
    }

    /// Rows every `interval` seconds (the first at t = 0).
    pub fn probe_every(mut self, interval: f64) -> Result<Self, RunError> {
        self.probe_interval = positive("probe_interval", interval)?;
        Ok(self)
    }

    /// A VTU snapshot every `interval` seconds (the first at t = 0), listed in
    /// `snapshots.pvd`.
    pub fn snapshot_every(mut self, interval: f64) -> Result<Self, RunError> {
        self.snapshot_interval = Some(positive("snapshot_interval", interval)?);
        Ok(self)
    }

    /// Runs `solver` from its current time to the end. The solver's end time is set to the
    /// loop's (so its last step lands there) and put back afterwards.
    pub fn run<S: Solver<T, D> + ?Sized>(self, solver: &mut S) -> Result<RunReport, RunError> {
        std::fs::create_dir_all(&self.dir).map_err(|e| OutputError::at(&self.dir, e))?;
        let failed = |e: S::Error| RunError::Solver(SolverError::new(e));
        let mut sampling = if self.probes.is_empty() {
            None
        } else {
            let widths: Vec<usize> = self.probes.iter().map(|p| p.columns().len()).collect();
            let columns: Vec<String> = self.probes.iter().flat_map(|p| p.columns()).collect();
            let csv = ProbeCsv::create(&self.dir.join("probes.csv"), &columns)?;
            Some(Sampling {
                rows: ProbeRows::new(self.probe_interval, columns.len()),
                probes: self.probes,
                widths,
                csv,
            })
        };
        let mut snapshots = self
            .snapshot_interval
            .map(|every| (Snapshots::new(&self.dir), Schedule::new(every)));
        let previous_end = solver.end_time();
        solver.set_end_time(Some(T::of(self.end)));
        // The end as the solver's scalar holds it: an f32 solver stops at the f32 nearest the
        // end, and the rows up to the end are written from its state there.
        let solver_end = T::of(self.end).to_f64();
        let particles = match solver.probe_context() {
            Ok(ctx) => ctx.particles.len(),
            Err(e) => {
                solver.set_end_time(previous_end);
                return Err(failed(e));
            }
        };
        let started = Instant::now();
        let first_step = solver.steps();
        let mut rows = 0;
        let mut recent_dt = 0.0;
        let outcome = loop {
            let t = solver.time().to_f64();
            let t = if t >= solver_end { t.max(self.end) } else { t };
            // 1. Outputs.
            let row_due = sampling.as_ref().is_some_and(|s| s.rows.due(t));
            let snapshot_due = snapshots.as_ref().is_some_and(|(_, at)| at.due(t));
            if row_due || snapshot_due {
                let ctx = match solver.probe_context() {
                    Ok(ctx) => ctx,
                    Err(e) => break Err(failed(e)),
                };
                if let Some(s) = sampling.as_mut().filter(|_| row_due) {
                    sample(&mut s.probes, &s.widths, &ctx, s.rows.values_mut());
                    let csv = &mut s.csv;
                    let written = s.rows.write_due(t, self.end, |ts, row| {
                        rows += 1;
                        csv.row(ts, row)
                    });
                    if let Err(e) = written {
                        break Err(e.into());
                    }
                }
                if let Some((series, at)) = snapshots.as_mut().filter(|_| snapshot_due) {
                    if let Err(e) = series.write(t, ctx.particles) {
                        break Err(e.into());
                    }
                    at.passed(t);
                }
            }
            // 2. Stop.
            if t >= self.end {
                break Ok(());
            }
            // 3. Advance.
            let mut target = self.end;
            if let Some((_, at)) = &snapshots {
                target = target.min(at.time());
            }
            if let Some(s) = sampling.as_mut() {
                let approach = s.rows.next_time() - 1.5 * recent_dt;
                if t >= approach {
                    if s.rows.needs(t) {
                        let ctx = match solver.probe_context() {
                            Ok(ctx) => ctx,
                            Err(e) => break Err(failed(e)),
                        };
                        let (probes, widths) = (&mut s.probes, &s.widths);
                        s.rows
                            .remember(t, |before| sample(probes, widths, &ctx, before));
                    }
                    target = t; // one step
                } else {
                    target = target.min(approach);
                }
            }
            let before = solver.time().to_f64();
            let stepped = if target <= before {
                solver.step().map(|_| 1)
            } else {
                solver.advance_past(T::of(target))
            };
            match stepped {
                Ok(steps) if steps > 0 => {
                    recent_dt = (solver.time().to_f64() - before) / steps as f64;
                }
                Ok(_) => {
                    if let Err(e) = solver.step() {
                        break Err(failed(e));
                    }
                    recent_dt = solver.time().to_f64() - before;
                }
                Err(e) => break Err(failed(e)),
            }
        };
        solver.set_end_time(previous_end);
        let flushed = match sampling.as_mut() {
            Some(s) => s.csv.flush().map_err(RunError::from),
            None => Ok(()),
        };
        outcome.and(flushed)?;
        let wall_s = started.elapsed().as_secs_f64();
        let steps = solver.steps() - first_step;
        Ok(RunReport {
            steps,
            time: solver.time().to_f64(),
            rows,
            snapshots: snapshots.map_or(0, |(s, _)| s.series().len()),
            wall_s,
            particle_steps_per_s: particles as f64 * steps as f64 / wall_s.max(1e-9),
        })
    }
}

/// Each probe's columns (`widths` of them), in order, from the same state.
fn sample<T: Real, const D: usize>(
    probes: &mut [Box<dyn Probe<T, D>>],
    widths: &[usize],
    ctx: &meshfree_core::ProbeContext<'_, T, D>,
    out: &mut [f64],
) {
    let mut start = 0;
    for (p, &n) in probes.iter_mut().zip(widths) {
        p.sample(ctx, &mut out[start..start + n]);
        start += n;
    }
}
