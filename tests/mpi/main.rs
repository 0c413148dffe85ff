//! SPH and MPS decomposed over MPI (issue 33) against the same runs in one process. Each test
//! starts `mpirun -np N` on this test binary's own `rank_entry` (ignored in a plain `cargo
//! test`), which runs one case on every rank and writes what rank 0 gathered; the test compares
//! it with the case run here, without MPI.
//!
//! Needs OpenMPI's `mpirun` on the PATH (`scripts/test` installs it).

mod launch;
mod mps;
#[cfg(feature = "scene")]
mod scene;
mod sph;

use meshfree::mpi::rsmpi;
use std::path::PathBuf;

/// Runs on every rank under `mpirun` (see the file's header); ignored otherwise.
#[test]
#[ignore = "run by the other tests under mpirun"]
fn rank_entry() {
    let case = std::env::var(launch::CASE).expect("started by a test, which names the case");
    let out =
        PathBuf::from(std::env::var(launch::OUT).expect("started by a test, which names the file"));
    let (universe, _) = rsmpi::initialize_with_threading(rsmpi::Threading::Serialized).unwrap();
    match case.split_once(':') {
        Some(("sph", case)) => sph::run_case(&universe, case, &out),
        Some(("mps", case)) => mps::run_case(&universe, case, &out),
        _ => panic!("unknown case {case}"),
    }
}
