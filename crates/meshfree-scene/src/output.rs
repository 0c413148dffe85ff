//! Files a run writes: `probes.csv`, VTU snapshots with their `.pvd` series (the writers of
//! `meshfree-run`, which a run loop without the scene layer uses too), the run summary. Each is
//! flushed as it goes, so what was written survives a later failure or Ctrl-C.

pub(crate) use meshfree_run::{clear_output_path, Fnv64};
pub use meshfree_run::{write_atomic, ProbeCsv, Snapshots};
