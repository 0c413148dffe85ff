//! MPS on the CPU: particle-steps per second (fluid + wall + dummy particles × steps / wall
//! second), pressure solve included, for the Kleefsman 3D dam break at ~1e5 and ~5e5
//! particles, with Jacobi, IC(0) and smoothed-aggregation multigrid preconditioning, and with the collision acting on the
//! walls' geometric surface (the scenes' default); prints the mean PPE iterations per step.
//!
//! ```text
//! cargo bench --features scene --bench mps                         # ~1e5 particles
//! MESHFREE_BENCH_LARGE=1 cargo bench --features scene --bench mps  # and ~5e5
//! ```

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use meshfree::core::{ParticleKind, Vector};
use meshfree::mps::{MpsParameters, MpsSolver, Preconditioner};
use meshfree::scene::{cases, Method};
use std::time::Duration;

fn kleefsman(l0: f64, preconditioner: Preconditioner, wall_surface: bool) -> MpsSolver<f64, 3> {
    // The scene's own Kleefsman case (one builder per case), with the solver's own defaults.
    let scene = cases::kleefsman(Method::Mps, l0, 10.0).unwrap();
    let (lo, hi) = scene.domain_bounds();
    let mut params =
        MpsParameters::<3>::new(l0, scene.water_height(), Vector::from(lo), Vector::from(hi));
    params.preconditioner = preconditioner;
    let particles = scene.initial_particles().unwrap().particles;
    let mut solver = MpsSolver::new(particles, params).unwrap();
    if wall_surface {
        solver = solver.with_wall_surface(scene.wall_geometry());
    }
    // Start from a moving flow, not from rest.
    for _ in 0..20 {
        solver.step().unwrap();
    }
    solver
}

/// Whether the command line's filter may select `label` (so that the 20 warm-up steps of the
/// other configurations are skipped; a filter with regex characters selects everything).
fn wanted(label: &str) -> bool {
    // Positional arguments: not flags, nor the values of options (`--profile-time 5`).
    let args: Vec<String> = std::env::args().collect();
    let filters: Vec<&String> = args
        .windows(2)
        .filter(|w| !w[1].starts_with('-') && (w[0] == "--bench" || !w[0].starts_with('-')))
        .map(|w| &w[1])
        .collect();
    filters.is_empty()
        || filters.iter().any(|f| {
            f.contains(|c: char| "|^$()[]*+?.\\".contains(c))
                || label.contains(f.as_str())
                || f.contains(label)
        })
}

fn bench_solver(c: &mut Criterion, label: &str, solver: impl FnOnce() -> MpsSolver<f64, 3>) {
    if !wanted(label) {
        return;
    }
    let mut solver = solver();
    let n = solver.particles().len();
    let fluid = solver.particles().count_of(ParticleKind::Fluid);
    let mut group = c.benchmark_group("mps_cpu_kleefsman");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(if n > 300_000 { 30 } else { 10 }))
        .throughput(Throughput::Elements(n as u64));
    let (mut steps, mut iterations) = (0usize, 0usize);
    group.bench_function(BenchmarkId::new(label, n), |b| {
        b.iter(|| {
            solver.step().unwrap();
            steps += 1;
            iterations += solver.last_step_info().iterations;
        })
    });
    group.finish();
    println!(
        "{label}: {n} particles ({fluid} fluid), {} threads, {:.1} PPE iterations per step, dt = {:.2e} s",
        rayon::current_num_threads(),
        iterations as f64 / steps.max(1) as f64,
        solver.last_dt()
    );
}

fn mps(c: &mut Criterion) {
    let mut sizes = vec![0.025];
    if std::env::var_os("MESHFREE_BENCH_LARGE").is_some() {
        sizes.push(0.0135);
    }
    for l0 in sizes {
        bench_solver(c, "jacobi", || kleefsman(l0, Preconditioner::Jacobi, false));
        for blocks in [1, 2] {
            let label = format!("ic0_{blocks}blocks");
            bench_solver(c, &label, || {
                kleefsman(l0, Preconditioner::IncompleteCholesky { blocks }, false)
            });
        }
        bench_solver(c, "multigrid", || {
            kleefsman(l0, Preconditioner::Multigrid { sweeps: 1 }, false)
        });
        // The scenes' default: the collision also acts on the walls' geometric surface.
        let ic0 = Preconditioner::IncompleteCholesky { blocks: 2 };
        bench_solver(c, "ic0_2blocks_wall_surface", || kleefsman(l0, ic0, true));
    }
}

criterion_group!(benches, mps);
criterion_main!(benches);
