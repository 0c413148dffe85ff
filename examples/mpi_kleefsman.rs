//! Throughput of SPH decomposed over MPI on the Kleefsman dam break (issue 33's measurement):
//! the scene's particles and SPH parameters at `--dp`, with DBC walls (the decomposed boundary
//! model; the scene's default is mDBC), stepped `--steps` times after `--warm-up` steps.
//! Rank 0 prints particles, steps, wall time, particle-steps/s, the share of the wall time the
//! slowest rank spent inside MPI, and the halo's bytes and messages per step.
//!
//! ```text
//! cargo build --release --features scene,mpi --example mpi_kleefsman
//! RAYON_NUM_THREADS=2 mpirun -np 1 target/release/examples/mpi_kleefsman --dp 0.025
//! RAYON_NUM_THREADS=1 mpirun -np 2 target/release/examples/mpi_kleefsman --dp 0.025
//! ```
//!
//! `--start T` first runs to T s on every rank (the same run as one process), so that the
//! measured steps see the surge, not the column at rest.

use meshfree::core::ParticleKind;
use meshfree::kernels::WendlandC2;
use meshfree::mpi::rsmpi;
use meshfree::mpi::rsmpi::traits::Communicator;
use meshfree::mpi::{DecompositionSettings, DistributedSph};
use meshfree::scene::{cases, Method};
use meshfree::sph::{DynamicBoundary, SphSolver};
use std::error::Error;
use std::time::Instant;

fn main() -> Result<(), Box<dyn Error>> {
    let (mut dp, mut steps, mut warm_up, mut start) = (0.025, 40u64, 5u64, 0.0);
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value: f64 = it
            .next()
            .ok_or_else(|| format!("missing value after {flag}"))?
            .parse()
            .map_err(|_| format!("{flag}: expected a number"))?;
        match flag.as_str() {
            "--dp" => dp = value,
            "--steps" => steps = value as u64,
            "--warm-up" => warm_up = value as u64,
            "--start" => start = value,
            _ => {
                return Err(format!(
                    "unknown argument {flag} (expected --dp, --steps, --warm-up, --start)"
                )
                .into())
            }
        }
    }
    let (universe, _) = rsmpi::initialize_with_threading(rsmpi::Threading::Serialized)
        .ok_or("MPI could not be initialised")?;
    let world = universe.world();
    let (rank, ranks) = (world.rank(), world.size());

    let scene = cases::kleefsman(Method::Sph, dp, 6.0)?;
    let particles = scene.initial_particles()?.particles;
    let total = particles.len();
    let fluid = particles.count_of(ParticleKind::Fluid);
    let params = scene.sph_parameters();
    let kernel = WendlandC2::new(params.smoothing_length())?;
    let solver = SphSolver::with_kernel_and_boundary(particles, params, kernel, DynamicBoundary)?;
    let mut run = DistributedSph::new(world, solver, DecompositionSettings::default())?;
    if start > 0.0 {
        run.advance_to(start)?;
    }
    for _ in 0..warm_up {
        run.step()?;
    }
    let before = run.total_stats();
    let started = Instant::now();
    for _ in 0..steps {
        run.step()?;
    }
    let wall = started.elapsed().as_secs_f64();
    let after = run.total_stats();
    let owned = run.owned_fluid();
    let threads = rayon::current_num_threads();
    if rank == 0 {
        let per_step = |a: u64, b: u64| (a - b) as f64 / steps as f64;
        println!(
            "Kleefsman SPH (DBC), dp = {dp} m: {total} particles ({fluid} fluid), {ranks} rank(s) \
             x {threads} thread(s), t = {:.4} s",
            run.time()
        );
        println!(
            "{steps} steps in {wall:.2} s: {:.3e} particle-steps/s; slowest rank in MPI {:.1} % of \
             the wall time; {:.0} bytes and {:.1} messages a step (all ranks), {:.1} collectives \
             a step (a rank), {} rebalance(s), {} migrations in all; rank 0 owns {owned} fluid",
            total as f64 * steps as f64 / wall,
            100.0 * (after.seconds - before.seconds) / wall,
            per_step(after.bytes, before.bytes),
            per_step(after.messages, before.messages),
            per_step(after.collectives, before.collectives) / ranks as f64,
            after.rebalances,
            after.migrated,
        );
    }
    Ok(())
}
