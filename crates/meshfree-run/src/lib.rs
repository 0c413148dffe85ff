//! The run loop of **meshfree** and the files it writes, without the scene layer.
//!
//! A solver built by hand (any [`meshfree_core::Solver`], f64 or f32: the GPU solver
//! included) is driven to an end time by [`RunLoop`], which writes what a scene run writes
//! of it: `probes.csv` (one row at each multiple of the probe interval, interpolated linearly
//! between the states around it: [`ProbeRows`]) and VTU snapshots with their PVD index
//! ([`Snapshots`], ParaView opens the series as one dataset). Nothing here needs TOML, plots,
//! geometry crates or serde; the scene layer (`meshfree-scene`) builds its loop (checkpoints,
//! MPI ranks, progress, plots) on the same writers and stages.
//!
//! Every file is written so that a run that stops (an error, a full disk, Ctrl-C) leaves it
//! readable: probe rows end on a whole row, snapshots and their index are replaced atomically
//! ([`write_atomic`]), and no output is written through a symbolic link.
//!
//! ```
//! use meshfree_core::{Probe, ProbeContext};
//! # use meshfree_core::{ParticleSet, ParticleKind, Solver, StepReport, Vector};
//! # use std::convert::Infallible;
//! # /// One particle falling freely.
//! # struct FreeFall { time: f64, steps: u64, end: Option<f64>, p: ParticleSet<f64, 2> }
//! # impl Solver<f64, 2> for FreeFall {
//! #     type Error = Infallible;
//! #     fn name(&self) -> &str { "free fall" }
//! #     fn time(&self) -> f64 { self.time }
//! #     fn steps(&self) -> u64 { self.steps }
//! #     fn step(&mut self) -> Result<StepReport<f64>, Infallible> {
//! #         let dt = self.end.map_or(0.003, |e| (e - self.time).min(0.003));
//! #         let v = self.p.velocities()[0].y;
//! #         self.p.positions_mut()[0].y += v * dt - 4.905 * dt * dt;
//! #         self.p.velocities_mut()[0].y -= 9.81 * dt;
//! #         self.time += dt; self.steps += 1;
//! #         Ok(StepReport { step: self.steps, time: self.time, dt })
//! #     }
//! #     fn read_state(&mut self, out: &mut ParticleSet<f64, 2>) -> Result<(), Infallible> {
//! #         *out = self.p.clone(); Ok(())
//! #     }
//! #     fn probe_context(&mut self) -> Result<ProbeContext<'_, f64, 2>, Infallible> {
//! #         Ok(ProbeContext::exhaustive(self.time, &self.p, 1.0))
//! #     }
//! #     fn set_end_time(&mut self, end: Option<f64>) { self.end = end }
//! #     fn end_time(&self) -> Option<f64> { self.end }
//! # }
//! # let mut p = ParticleSet::new();
//! # p.push(ParticleKind::Fluid, Vector::from([0.0, 10.0]), 1.0);
//! # let mut solver = FreeFall { time: 0.0, steps: 0, end: None, p };
//! use meshfree_run::RunLoop;
//!
//! /// The height of the first particle.
//! struct Height;
//! impl Probe<f64, 2> for Height {
//!     fn columns(&self) -> Vec<String> { vec!["height_m".into()] }
//!     fn sample(&mut self, ctx: &ProbeContext<'_, f64, 2>, out: &mut [f64]) {
//!         out[0] = ctx.particles.positions()[0].y;
//!     }
//! }
//!
//! let dir = std::env::temp_dir().join(format!("meshfree-run-doc-{}", std::process::id()));
//! let report = RunLoop::new(&dir, 0.1)?
//!     .probe(Box::new(Height))
//!     .probe_every(0.01)?
//!     .snapshot_every(0.05)?
//!     .run(&mut solver)?;
//! assert_eq!((report.rows, report.snapshots), (11, 3));
//! let csv = std::fs::read_to_string(dir.join("probes.csv"))?;
//! assert!(csv.starts_with("time_s,height_m\n0.000000,1.000000e1\n"));
//! assert!(dir.join("snapshots.pvd").exists() && dir.join("snapshot_00002.vtu").exists());
//! # std::fs::remove_dir_all(&dir)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

mod csv;
mod error;
mod files;
mod rows;
mod run_loop;
mod schedule;
mod vtu;

pub use csv::ProbeCsv;
pub use error::{OutputError, RunError};
pub use files::{clear_output_path, create_fresh, is_plain_file, write_atomic, Fnv64};
pub use rows::ProbeRows;
pub use run_loop::{RunLoop, RunReport};
pub use schedule::Schedule;
pub use vtu::Snapshots;
