//! SPH on the CPU: particle-steps per second ((fluid + boundary particles) × steps / wall
//! second) of the Kleefsman 3D dam break (Case 1 of cases.md) at ~1e5 and ~1e6 particles, and
//! DualSPHysics' performance configuration (h = 2 dp, DBC, symplectic, Fourtakas density
//! diffusion 0.1, artificial viscosity) at dp = 0.025.
//!
//! ```text
//! cargo bench --features scene --bench sph                         # ~1e5 particles
//! MESHFREE_BENCH_LARGE=1 cargo bench --features scene --bench sph  # and ~1.2e6
//! ```

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use meshfree::core::{ParticleKind, Real};
use meshfree::scene::{cases, Method};
use meshfree::sph::{
    DensityDiffusion, EscapePolicy, PairEvaluation, PressureDissipation, SphSolver,
};
use std::time::Duration;

fn kleefsman<T: Real>(dp: f64, h_over_dp: f64, diffusion: DensityDiffusion<T>) -> SphSolver<T, 3> {
    kleefsman_with(dp, h_over_dp, diffusion, PressureDissipation::None)
}

fn kleefsman_with<T: Real>(
    dp: f64,
    h_over_dp: f64,
    diffusion: DensityDiffusion<T>,
    dissipation: PressureDissipation<T>,
) -> SphSolver<T, 3> {
    // The scene's own Kleefsman case (one builder per case), with DBC and `h_over_dp`.
    let mut scene = cases::kleefsman(Method::Sph, dp, 10.0).unwrap();
    scene.sph.boundary = Some("dbc".into());
    scene.sph.h_over_dp = Some(h_over_dp);
    let particles = scene.initial_particles().unwrap().particles.convert::<T>();
    let mut params = scene.sph_parameters().convert::<T>();
    params.density_diffusion = diffusion;
    params.pressure_dissipation = dissipation;
    params.escape = EscapePolicy::Remove;
    let mut solver = SphSolver::new(particles, params).unwrap();
    // Start from a moving flow, not from rest.
    for _ in 0..5 {
        solver.step().unwrap();
    }
    solver
}

fn bench_solver<T: Real>(
    c: &mut Criterion,
    group_name: &str,
    label: &str,
    mut solver: SphSolver<T, 3>,
) {
    let n = solver.particles().len();
    let fluid = solver.particles().count_of(ParticleKind::Fluid);
    let threads = rayon::current_num_threads();
    println!(
        "{label}: {n} particles ({fluid} fluid, {} boundary), {threads} threads",
        n - fluid
    );
    let mut group = c.benchmark_group(group_name);
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(if n > 500_000 { 40 } else { 10 }))
        .throughput(Throughput::Elements(n as u64));
    group.bench_function(BenchmarkId::new(label, n), |b| {
        b.iter(|| solver.step().unwrap())
    });
    group.finish();
}

fn sph(c: &mut Criterion) {
    let paper = DensityDiffusion::MolteniColagrossi { delta: 0.1 };
    bench_solver(
        c,
        "sph_cpu_kleefsman",
        "paper_h1.5dp_f64",
        kleefsman::<f64>(0.025, 1.5, paper),
    );
    // The same with the Riemann term between fluid pairs (its cost per step).
    bench_solver(
        c,
        "sph_cpu_kleefsman",
        "paper_h1.5dp_f64_riemann",
        kleefsman_with::<f64>(
            0.025,
            1.5,
            paper,
            PressureDissipation::Riemann {
                eta: 3.0,
                walls: false,
            },
        ),
    );
    bench_solver(
        c,
        "sph_cpu_kleefsman",
        "paper_h1.5dp_f32",
        kleefsman::<f32>(
            0.025,
            1.5,
            DensityDiffusion::MolteniColagrossi { delta: 0.1 },
        ),
    );
    bench_solver(
        c,
        "sph_cpu_kleefsman",
        "dualsphysics_h2dp_f32",
        kleefsman::<f32>(0.025, 2.0, DensityDiffusion::Fourtakas { delta: 0.1 }),
    );
    // The same with every fluid pair evaluated from both sides (the pass before issue 14).
    let mut both_sides = kleefsman::<f32>(0.025, 2.0, DensityDiffusion::Fourtakas { delta: 0.1 });
    both_sides.set_pair_evaluation(PairEvaluation::BothSides);
    bench_solver(
        c,
        "sph_cpu_kleefsman",
        "dualsphysics_h2dp_f32_both_sides",
        both_sides,
    );
    // ~1.2e6 particles each: minutes per benchmark on 2 cores, so only on request.
    if std::env::var_os("MESHFREE_BENCH_LARGE").is_some() {
        bench_solver(
            c,
            "sph_cpu_kleefsman",
            "dualsphysics_h2dp_f32",
            kleefsman::<f32>(0.01, 2.0, DensityDiffusion::Fourtakas { delta: 0.1 }),
        );
        bench_solver(
            c,
            "sph_cpu_kleefsman",
            "paper_h1.5dp_f32",
            kleefsman::<f32>(
                0.0095,
                1.5,
                DensityDiffusion::MolteniColagrossi { delta: 0.1 },
            ),
        );
    }
}

criterion_group!(benches, sph);
criterion_main!(benches);
