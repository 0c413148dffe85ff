//! SPH on the GPU, SPH on the CPU and MPS on the CPU on the same 3D dam breaks (the Kleefsman
//! case of `cases.md`, built by the scene layer as `dambreak_kleefsman` builds it, SPH with the
//! paper's pair law instead of the case's Riemann term and diffusion next to walls) at
//! several resolutions. Reports particle-steps per second (all particles, fluid and solid, ×
//! steps / wall second) and wall seconds per simulated second, which is what a user compares:
//! MPS takes ~10× larger steps.
//!
//! ```text
//! cargo bench --features gpu --bench backends                          # dp 0.05 (2.2e4 particles)
//! MESHFREE_BENCH_DP=0.05,0.025,0.0125 cargo bench --features gpu --bench backends
//! MESHFREE_BENCH_BACKENDS=sph-gpu cargo bench --features gpu --bench backends
//! MESHFREE_BENCH_SPH_BOUNDARY=mdbc cargo bench --features gpu --bench backends
//! ```
//!
//! SPH runs DBC unless `MESHFREE_BENCH_SPH_BOUNDARY` says `mdbc` (the main job's default since
//! issue 12), so the figures of docs/performance.md, measured with DBC, stay comparable.
//!
//! Each configuration is first advanced 5 steps (the column starts to fall), then timed over
//! batches of steps; a line per configuration gives the derived figures and the device.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use meshfree::scene::{cases, ComputeBackend, Engine, Method};
use std::time::{Duration, Instant};

fn list(var: &str, default: &str) -> Vec<String> {
    std::env::var(var)
        .unwrap_or_else(|_| default.into())
        .split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

fn bench(c: &mut Criterion) {
    let sph_boundary = list("MESHFREE_BENCH_SPH_BOUNDARY", "dbc")
        .pop()
        .unwrap_or_else(|| "dbc".into());
    let spacings: Vec<f64> = list("MESHFREE_BENCH_DP", "0.05")
        .iter()
        .map(|s| {
            s.parse()
                .expect("MESHFREE_BENCH_DP: numbers, e.g. 0.05,0.025")
        })
        .collect();
    let backends = list("MESHFREE_BENCH_BACKENDS", "sph-gpu,sph-cpu,mps-cpu");
    let mut group = c.benchmark_group("dambreak_3d");
    group.sample_size(10).warm_up_time(Duration::from_secs(1));
    for &dp in &spacings {
        for name in &backends {
            let (method, backend) = match name.as_str() {
                "sph-gpu" => (Method::Sph, ComputeBackend::Gpu),
                "sph-cpu" => (Method::Sph, ComputeBackend::Cpu),
                "mps-cpu" => (Method::Mps, ComputeBackend::Cpu),
                other => {
                    panic!("MESHFREE_BENCH_BACKENDS: unknown `{other}` (sph-gpu, sph-cpu, mps-cpu)")
                }
            };
            let mut scene = cases::kleefsman(method, dp, 10.0).unwrap();
            scene.sph.boundary = Some(sph_boundary.clone());
            // The paper's parameters (docs/performance.md's tables), not the case's options.
            scene.sph.use_paper_pair_law();
            // A speed measurement: a tripped guard is recorded, not fatal.
            scene.guards = meshfree::scene::Guards::Warn;
            let mut engine = match Engine::build_on(&scene, backend) {
                Ok((engine, _)) => engine,
                Err(e) => {
                    eprintln!("{name} at dp {dp}: skipped: {e}");
                    continue;
                }
            };
            // Start from a moving flow, not from rest.
            for _ in 0..5 {
                engine.step().unwrap();
            }
            let n = engine.particles().unwrap().len();
            // Steps per timed batch: about a second of work at the rate of a first batch.
            let probe = Instant::now();
            let (t0, s0) = (engine.time(), engine.steps());
            engine.advance_past(t0 + 1e-12).unwrap();
            engine.advance_past(engine.time() + 1e-12).unwrap();
            let per_step = probe.elapsed().as_secs_f64() / (engine.steps() - s0) as f64;
            let dt = (engine.time() - t0) / (engine.steps() - s0) as f64;
            let batch = ((1.0 / per_step) as u64).clamp(1, 2000);
            let (mut steps, mut simulated, mut wall) = (0u64, 0.0f64, 0.0f64);
            group
                .measurement_time(Duration::from_secs_f64(
                    (12.0 * per_step * batch as f64).max(5.0),
                ))
                .throughput(Throughput::Elements(n as u64 * batch));
            group.bench_function(BenchmarkId::new(format!("{name}/dp{dp}"), n), |b| {
                b.iter_custom(|iterations| {
                    let t0 = engine.time();
                    let start = Instant::now();
                    let s0 = engine.steps();
                    for _ in 0..iterations {
                        // About `batch` steps at the mean step so far (the variable Δt makes
                        // it approximate; the line printed below counts the steps taken).
                        engine
                            .advance_past(engine.time() + batch as f64 * dt)
                            .unwrap();
                    }
                    let elapsed = start.elapsed();
                    steps += engine.steps() - s0;
                    simulated += engine.time() - t0;
                    wall += elapsed.as_secs_f64();
                    elapsed
                })
            });
            println!(
                "{name} dp {dp}: {n} particles, {:.3e} particle-steps/s, {:.1} wall s per simulated s \
                 (mean dt {:.2e} s over {steps} steps, t = {:.3} s), on {} ({} threads)",
                n as f64 * steps as f64 / wall,
                wall / simulated,
                simulated / steps as f64,
                engine.time(),
                engine.backend_description(),
                rayon::current_num_threads()
            );
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
