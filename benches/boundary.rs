//! The cost of the SPH boundary model: particle-steps per second ((fluid + boundary particles)
//! × steps / wall second) of the Kleefsman 3D dam break (the scene of `scenes/kleefsman.toml`)
//! with DBC, with mDBC (corrected before each of the two interactions of a symplectic step)
//! and with mDBC once per step (DualSPHysics' default), same particles, same parameters, 5
//! steps into the flow.
//!
//! ```text
//! cargo bench --bench boundary                          # dp = 0.025 (~1e5 particles)
//! MESHFREE_BENCH_DP=0.05,0.025 cargo bench --bench boundary
//! ```

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use meshfree::scene::{cases, Engine, Method};
use std::time::Duration;

fn engine(dp: f64, model: &str) -> Engine {
    let mut scene = cases::kleefsman(Method::Sph, dp, 6.0).unwrap();
    let (boundary, every_stage) = match model {
        "mdbc_once_per_step" => ("mdbc", false),
        m => (m, true),
    };
    scene.sph.boundary = Some(boundary.into());
    scene.sph.mdbc_every_stage = Some(every_stage);
    // The paper's pair law, as docs/performance.md measured this bench before the case took
    // the Riemann term and Fourtakas' diffusion next to walls.
    scene.sph.use_paper_pair_law();
    let (mut engine, _) = Engine::build(&scene).unwrap();
    for _ in 0..5 {
        engine.step().unwrap();
    }
    engine
}

fn boundary(c: &mut Criterion) {
    let sizes: Vec<f64> = std::env::var("MESHFREE_BENCH_DP")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![0.025]);
    let threads = rayon::current_num_threads();
    let mut group = c.benchmark_group("sph_boundary_kleefsman");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(15));
    for dp in sizes {
        for model in ["dbc", "mdbc", "mdbc_once_per_step"] {
            let mut e = engine(dp, model);
            let n = e.particles().unwrap().len();
            println!("{model} dp {dp}: {n} particles, {threads} threads");
            group.throughput(Throughput::Elements(n as u64));
            group.bench_function(BenchmarkId::new(model, n), |b| b.iter(|| e.step().unwrap()));
        }
    }
    group.finish();
}

criterion_group!(benches, boundary);
criterion_main!(benches);
