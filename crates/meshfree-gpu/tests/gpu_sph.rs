//! The GPU backend against the CPU solver, on the first adapter wgpu finds (Mesa's lavapipe in
//! CI). Every test skips, and says so loudly, only when no adapter exists at all.

use meshfree_boundary::{ModifiedDynamicBoundary, Slip};
use meshfree_core::motion::LinearMotion;
use meshfree_core::Backend;
use meshfree_core::{
    NeighbourSearch, ParticleKind, ParticleSet, Reorder, Solver, SphKernel, Vector,
};
use meshfree_gpu::{GpuBackend, GpuContext, GpuError, GpuKernel, GpuSphSolver};
use meshfree_kernels::{WendlandC2, WendlandC4};
use meshfree_neighbours::{BruteForce, CellList};
use meshfree_probes::{kernel_fraction, shepard_pressure, WaveGauge};
use meshfree_sph::{
    DynamicBoundary, EscapePolicy, SphCpuBackend, SphError, SphParameters, SphSetup, SphSolver,
};
use std::collections::HashMap;

mod common;
use common::{context, tank_scene};

type V3 = Vector<f32, 3>;

/// A small 3D dam break: a 0.2 × 0.2 × 0.3 m column at one end of a 0.6 × 0.2 m tank.
fn dam_break(dp: f32) -> (ParticleSet<f32, 3>, SphParameters<f32, 3>) {
    tank_scene(dp, V3::new(0.2, 0.2, 0.3), V3::new(0.6, 0.2, 0.4))
}

fn by_id(p: &ParticleSet<f32, 3>) -> HashMap<u32, usize> {
    (0..p.len()).map(|i| (p.ids()[i], i)).collect()
}

/// The GPU's cell list (with `cells_per_support` cells per support radius) visits exactly the
/// CPU cell list's neighbours.
fn neighbour_sets_match(ctx: &GpuContext, cells_per_support: u32) {
    let (mut particles, mut params) = dam_break(0.02);
    params.cells_per_support = cells_per_support;
    // Jitter every particle (±0.3 dp) so that no pair sits on the support radius by
    // construction (lattice neighbours at 3 dp = 2h would).
    let mut state = 12345u64;
    let mut jitter = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 33) as f32 / (1u64 << 31) as f32 - 0.5) * 0.6 * 0.02
    };
    for x in particles.positions_mut() {
        *x += V3::new(jitter(), jitter(), jitter());
    }
    let support = WendlandC2::<f32, 3>::new(params.smoothing_length())
        .unwrap()
        .support_radius();
    let mut gpu =
        GpuSphSolver::with_context(ctx.clone(), particles.clone(), params.clone()).unwrap();
    let lists = gpu.neighbour_ids(256).unwrap();

    let mut search = CellList::new(params.domain_min, params.domain_max, support).unwrap();
    let mut sorted = particles.clone();
    let perm = search.update(sorted.positions()).unwrap().clone();
    sorted.reorder(&perm);
    let original = by_id(&particles);
    let ids = sorted.ids();
    let (mut pairs, mut ambiguous) = (0usize, 0usize);
    let clear_of_radius = |r: f32| (r - support).abs() >= 1e-5 * support;
    for a in 0..sorted.len() {
        let xa = sorted.positions()[a];
        let mut expected = Vec::new();
        search.for_each_near_point(sorted.positions(), &xa, |nb| {
            // Pairs within f32 rounding of the radius may fall either way on either device.
            if !clear_of_radius(nb.distance) {
                ambiguous += 1;
            } else if nb.index != a && nb.distance < support {
                expected.push(ids[nb.index]);
            }
        });
        expected.sort_unstable();
        let got: Vec<u32> = lists[original[&ids[a]]]
            .iter()
            .copied()
            .filter(|&id| clear_of_radius((particles.positions()[original[&id]] - xa).norm()))
            .collect();
        assert_eq!(got, expected, "particle {}: GPU vs CPU neighbours", ids[a]);
        pairs += expected.len();
    }
    println!(
        "{cells_per_support} cell(s) per support: {} particles, {pairs} neighbour pairs identical ({ambiguous} within 1e-5 of the radius left out)",
        particles.len()
    );
    assert!(pairs > 50 * particles.len());
}

#[test]
fn neighbour_sets_match_the_cpu_cell_list() {
    let Some(ctx) = context() else { return };
    for cells_per_support in [1, 2, 3] {
        neighbour_sets_match(&ctx, cells_per_support);
    }
}

/// The flowing state the one-step tests start from: the CPU solver in f32, 300 steps (about
/// 0.05 s) into the dam break at dp 0.02. Computed once for the whole binary (eight tests read
/// it; each computing its own was most of their time).
fn flowing_state() -> (ParticleSet<f32, 3>, SphParameters<f32, 3>) {
    static STATE: std::sync::OnceLock<(ParticleSet<f32, 3>, SphParameters<f32, 3>)> =
        std::sync::OnceLock::new();
    STATE
        .get_or_init(|| {
            let (particles, params) = dam_break(0.02);
            let mut cpu = SphSolver::new(particles, params.clone()).unwrap();
            for _ in 0..300 {
                cpu.step().unwrap();
            }
            (cpu.particles().clone(), params)
        })
        .clone()
}

/// Largest per-particle difference of `field` (GPU against CPU, matched by id), relative to
/// the CPU value's magnitude floored at `floor`.
fn worst_relative(
    cpu: &ParticleSet<f32, 3>,
    gpu: &ParticleSet<f32, 3>,
    floor: f32,
    field: impl Fn(&ParticleSet<f32, 3>, usize) -> V3,
) -> (f32, u32) {
    let gpu_index = by_id(gpu);
    let mut worst = (0.0f32, 0);
    for i in 0..cpu.len() {
        let id = cpu.ids()[i];
        let (a, b) = (field(cpu, i), field(gpu, gpu_index[&id]));
        let e = (a - b).norm() / a.norm().max(floor);
        if e > worst.0 {
            worst = (e, id);
        }
    }
    worst
}

/// One step from the same flowing state on the CPU (f32) and the GPU, compared per particle.
fn one_step_case(label: &str, configure: impl Fn(&mut SphParameters<f32, 3>)) {
    one_step_case_with_kernel(label, configure, WendlandC2::new);
}

/// The GPU state after [`one_step_case_with_kernel`]'s step (`None` without an adapter).
type GpuAfter = Option<ParticleSet<f32, 3>>;

/// [`one_step_case`] with any kernel the GPU runs, both solvers built by their backends from
/// the same [`SphSetup`].
fn one_step_case_with_kernel<K: GpuKernel>(
    label: &str,
    configure: impl Fn(&mut SphParameters<f32, 3>),
    kernel: impl Fn(f32) -> Result<K, meshfree_core::ParameterError>,
) -> GpuAfter {
    let ctx = context()?;
    let (state, mut params) = flowing_state();
    configure(&mut params);
    let kernel = kernel(params.smoothing_length()).unwrap();
    let setup = SphSetup::with(params, kernel, DynamicBoundary);
    let mut cpu = SphCpuBackend.build(state.clone(), setup.clone()).unwrap();
    let mut gpu = GpuBackend::with_context(ctx).build(state, setup).unwrap();
    let cpu_dt = cpu.step().unwrap().dt;
    let gpu_dt = gpu.step().unwrap().dt;
    let mut after = ParticleSet::new();
    gpu.read_state(&mut after).unwrap();
    let before = cpu.particles();
    assert_eq!(after.len(), before.len());
    let v_max = (0..before.len())
        .map(|i| before.velocities()[i].norm())
        .fold(0.0, f32::max);
    // Positions and densities relative to their own size; velocities relative to their own size
    // floored at 1 % of the fastest particle (a particle at rest has no relative scale).
    let x = worst_relative(before, &after, 0.0, |p, i| p.positions()[i]);
    let v = worst_relative(before, &after, 0.01 * v_max, |p, i| p.velocities()[i]);
    let rho = worst_relative(before, &after, 0.0, |p, i| {
        V3::new(p.densities()[i], 0.0, 0.0)
    });
    let dt = (cpu_dt - gpu_dt).abs() / cpu_dt;
    println!(
        "{label}: one step, {} particles: dt {cpu_dt:.6e} vs {gpu_dt:.6e} (rel {dt:.1e}); worst \
         relative differences: position {:.1e} (id {}), velocity {:.1e} (id {}), density {:.1e} (id {})",
        before.len(), x.0, x.1, v.0, v.1, rho.0, rho.1
    );
    // 1e-5: f32 rounding (6e-8) of sums over ~100 neighbours in a different order, a different
    // cell-list order and GPU division/sqrt (≤ 2.5 ulp), with room to spare.
    assert!(dt < 1e-5, "{label}: time step differs by {dt:e}");
    assert!(
        x.0 < 1e-5 && v.0 < 1e-5 && rho.0 < 1e-5,
        "{label}: state differs: x {x:?} v {v:?} rho {rho:?}"
    );
    Some(after)
}

#[test]
fn one_step_matches_the_cpu_solver_in_f32() {
    one_step_case("paper defaults (α = 0.01, Eq. (6) δ = 0.1)", |_| {});
}

/// The kernel seam: Wendland C4's WGSL on the GPU against the CPU's Wendland C4, same tolerance.
#[test]
fn one_step_with_the_wendland_c4_kernel_matches_the_cpu() {
    let Some(c4) = one_step_case_with_kernel("Wendland C4", |_| {}, WendlandC4::new) else {
        return;
    };
    // And it is C4 that ran: the step differs from Wendland C2's by far more than rounding.
    let (state, params) = flowing_state();
    let mut c2 = SphSolver::new(state, params).unwrap();
    c2.step().unwrap();
    let v_max = (0..c4.len())
        .map(|i| c4.velocities()[i].norm())
        .fold(0.0, f32::max);
    let v = worst_relative(c2.particles(), &c4, 0.01 * v_max, |p, i| p.velocities()[i]);
    println!(
        "Wendland C4 against C2 after one step: velocity {:.1e}",
        v.0
    );
    assert!(v.0 > 1e-4, "the C4 step is the C2 step: {v:?}");
}

/// A boundary model the GPU does not run is refused by name; mDBC settings it does not run by
/// what they are.
#[test]
fn the_gpu_backend_refuses_boundary_models_it_does_not_run_naming_them() {
    let Some(ctx) = context() else { return };
    #[derive(Clone)]
    struct Sponge;
    impl meshfree_core::BoundaryModel<f32, 3> for Sponge {
        fn name(&self) -> &str {
            "sponge (test)"
        }
        fn layer_kinds(&self, _: f32, _: f32) -> Vec<ParticleKind> {
            vec![ParticleKind::Boundary; 3]
        }
    }
    impl meshfree_core::SphBoundary<f32, 3> for Sponge {
        fn solid_density(&self, rho0: f32) -> meshfree_core::SolidDensity<f32> {
            meshfree_core::SolidDensity::Continuity { min: rho0 }
        }
    }
    let (particles, params) = dam_break(0.04);
    let kernel = WendlandC2::new(params.smoothing_length()).unwrap();
    let backend = GpuBackend::with_context(ctx);
    let e = backend
        .build(
            particles.clone(),
            SphSetup::with(params.clone(), kernel, Sponge),
        )
        .unwrap_err();
    assert!(matches!(&e, GpuError::UnsupportedBoundary { name } if name == "sponge (test)"));
    assert!(e.to_string().contains("sponge (test)") && e.to_string().contains("CPU"));
    let offsets = vec![None; particles.len()];
    let once = ModifiedDynamicBoundary::new(offsets, Slip::WallVelocity).with_every_stage(false);
    let e = backend
        .build(particles, SphSetup::with(params, kernel, once))
        .unwrap_err();
    assert!(e.to_string().contains("first stage"), "{e}");
}

#[test]
fn one_step_matches_the_cpu_with_other_diffusion_viscosity_and_dissipation() {
    one_step_case("Fourtakas δ = 0.1, artificial α = 0.1", |p| {
        p.density_diffusion = meshfree_sph::DensityDiffusion::Fourtakas { delta: 0.1 };
        p.viscosity = meshfree_sph::Viscosity::Artificial { alpha: 0.1 };
    });
    one_step_case(
        "Fourtakas (full), laminar ν0 = α h c0 / 10 of α = 0.01",
        |p| {
            p.density_diffusion = meshfree_sph::DensityDiffusion::FourtakasFull { delta: 0.1 };
            let nu = p.equivalent_laminar_viscosity(0.01);
            p.viscosity = meshfree_sph::Viscosity::Laminar { nu };
        },
    );
    one_step_case("no diffusion, free-slip-like α = 0", |p| {
        p.density_diffusion = meshfree_sph::DensityDiffusion::None;
        p.viscosity = meshfree_sph::Viscosity::Artificial { alpha: 0.0 };
    });
    // The Riemann dissipation: the GPU agrees with the CPU, and the term changes the step by
    // far more than that agreement (so a GPU that left it out would fail).
    let riemann = one_step_case_with_kernel(
        "the Riemann dissipation, η = 3",
        |p| {
            p.pressure_dissipation = meshfree_sph::PressureDissipation::Riemann {
                eta: 3.0,
                walls: false,
            }
        },
        WendlandC2::new,
    );
    let plain = one_step_case_with_kernel("no Riemann dissipation", |_| {}, WendlandC2::new);
    if let (Some(riemann), Some(plain)) = (riemann, plain) {
        let v_max = (0..plain.len())
            .map(|i| plain.velocities()[i].norm())
            .fold(0.0, f32::max);
        let (effect, _) = worst_relative(&plain, &riemann, 0.01 * v_max, |p, i| p.velocities()[i]);
        assert!(
            effect > 1e-3,
            "the dissipation moved velocities by only {effect:e}"
        );
    }
}

/// The probes of the small dam break on one state: a gauge at x = 0.1 m (in the column), the
/// surge front (largest x of the fluid), the Shepard pressure on the floor under the column,
/// and the kinetic energy of the fluid.
fn dam_break_probes(state: &ParticleSet<f32, 3>, params: &SphParameters<f32, 3>) -> [f32; 4] {
    let kernel = WendlandC2::<f32, 3>::new(params.smoothing_length()).unwrap();
    let fluid: Vec<usize> = (0..state.len())
        .filter(|&i| state.kinds()[i].is_fluid())
        .collect();
    let positions: Vec<V3> = fluid.iter().map(|&i| state.positions()[i]).collect();
    let search = BruteForce::new(kernel.support_radius()).unwrap();
    let volume = |b: usize| state.masses()[fluid[b]] / state.densities()[fluid[b]];
    let gauge = |x: f32| {
        WaveGauge::new(V3::new(x, 0.1, 0.0), 0.45, 0.25 * params.dp)
            .unwrap()
            .height(|p| kernel_fraction(&kernel, &search, &positions, volume, p))
    };
    let floor = shepard_pressure(
        &kernel,
        &search,
        &positions,
        |b| Some(params.pressure(state.densities()[fluid[b]])),
        &V3::new(0.1, 0.1, 0.5 * params.dp),
    )
    .unwrap_or(0.0);
    let energy = fluid
        .iter()
        .map(|&i| 0.5 * state.masses()[i] * state.velocities()[i].norm_squared())
        .sum();
    let front = positions.iter().map(|x| x.x).fold(0.0, f32::max);
    [gauge(0.1), front, floor, energy]
}

/// 200 steps of the small dam break on both devices, the column released by a gate (three
/// layers of boundary particles in front of it) lifted at 1.25 m/s, as in Case 2 of the
/// reference paper: on the GPU the gate rises exactly as its motion says, and the four probes
/// of the flow under it follow the CPU solver's as series. One run for both checks: on
/// lavapipe a 200-step series is a minute and a half of CI.
#[test]
fn a_gated_dam_break_follows_the_gate_s_motion_and_the_cpu_s_probes_over_200_steps() {
    let Some(ctx) = context() else { return };
    let dp = 0.02f32;
    let (mut particles, params) = dam_break(dp);
    let mut gate = Vec::new();
    for i in 0..3 {
        for j in 0..10 {
            for k in 0..20 {
                let x = V3::new(
                    0.2 + (i as f32 + 0.5) * dp,
                    (j as f32 + 0.5) * dp,
                    (k as f32 + 0.5) * dp,
                );
                gate.push(particles.push(ParticleKind::Boundary, x, 1000.0 * dp * dp * dp));
            }
        }
    }
    for &id in &gate {
        particles.densities_mut()[id as usize] = 1000.0;
    }
    let motion = LinearMotion::new(V3::new(0.0, 0.0, 1.25), 0.0, 0.02);
    let mut cpu = SphSolver::new(particles.clone(), params.clone()).unwrap();
    cpu.set_motion(&gate, motion).unwrap();
    let mut gpu = GpuSphSolver::with_context(ctx, particles.clone(), params.clone()).unwrap();
    assert_eq!(gpu.set_motion(&gate, motion).unwrap(), gate.len());
    let names = [
        "gauge x=0.10 (m)",
        "surge front (m)",
        "floor pressure (Pa)",
        "kinetic energy (J)",
    ];
    let mut series: Vec<([f32; 4], [f32; 4])> = Vec::new();
    let mut state = ParticleSet::new();
    for _ in 0..10 {
        for _ in 0..20 {
            cpu.step().unwrap();
            gpu.step().unwrap();
        }
        gpu.read_state(&mut state).unwrap();
        let index = by_id(&state);
        let lift = 1.25 * gpu.time().min(0.02);
        for &id in &gate {
            let (x, x0) = (
                state.positions()[index[&id]],
                particles.positions()[id as usize],
            );
            assert!(
                (x - x0 - V3::new(0.0, 0.0, lift)).norm() < 1e-5,
                "gate particle {id} at {x:?}"
            );
        }
        series.push((
            dam_break_probes(cpu.particles(), &params),
            dam_break_probes(&state, &params),
        ));
    }
    println!(
        "200 steps: CPU t = {:.5} s, GPU t = {:.5} s, gate lifted {:.4} m",
        cpu.time(),
        gpu.time(),
        1.25 * gpu.time().min(0.02)
    );
    for (k, name) in names.iter().enumerate() {
        let scale = series.iter().map(|s| s.0[k].abs()).fold(0.0, f32::max);
        let worst = series
            .iter()
            .map(|s| (s.0[k] - s.1[k]).abs() / scale)
            .fold(0.0, f32::max);
        let (first, last) = (series[0], series[series.len() - 1]);
        println!(
            "  {name}: CPU {:.5} → {:.5}, GPU {:.5} → {:.5}; worst difference {:.2e} of the series' largest value",
            first.0[k], last.0[k], first.1[k], last.1[k], worst
        );
        // 2 %: the series must agree as series; f32 rounding differences grow over 200
        // chaotic steps but stay orders of magnitude below this.
        assert!(scale > 0.0 && worst < 0.02, "{name} differs by {worst:e}");
    }
    assert_eq!(cpu.steps(), gpu.steps());
    // Motions are set before stepping.
    assert!(gpu.set_motion(&gate[..1], motion).is_err());
}

/// The 3D hydrostatic tank of the CPU tests (`tests/sph_hydrostatic.rs`) on the GPU: after
/// 0.1 s the mean pressure of the lowest fluid layer is hydrostatic within 3 % of ρ0 g H, the
/// column has stayed at rest and no fluid particle has crossed a wall. A tenth of the CPU
/// test's second (six sound crossings of the column; the CPU test holds the long run): on
/// lavapipe a step of these 3,076 particles costs 60–200 ms, nearly whatever the particle count
/// (the 200-step series tests took 77 and 78 s at dp 0.025 against 80 and 83 s at dp 0.02), so
/// what a GPU test costs in CI is its step count; the test read the same at
/// 0.25, 0.5 and 1 s (bottom pressure −1.56, −1.6 and −1.8 % of ρ0 g H, fastest fluid particle
/// 0.026 m/s each time), minutes of CI less.
#[test]
fn hydrostatic_tank_on_the_gpu() {
    let Some(ctx) = context() else { return };
    let (dp, width, depth) = (0.025f32, 0.2f32, 0.25f32);
    let (particles, params) = tank_scene(
        dp,
        V3::new(width, width, depth),
        V3::new(width, width, depth + 4.0 * dp),
    );
    let mut gpu = GpuSphSolver::with_context(ctx, particles, params.clone()).unwrap();
    let speed_bound = 0.05 * (9.81 * depth).sqrt();
    let mut state = ParticleSet::new();
    let mut fastest = 0.0f32;
    // 0.1 s, read every 0.02 s: 425 steps, the test's whole cost on a software adapter.
    for k in 1..=5 {
        gpu.advance_to(0.02 * k as f64).unwrap();
        // advance_to lands on its target (to the two-float clock's rounding, ~1e-15 s).
        assert!(
            (gpu.time_f64() - 0.02 * k as f64).abs() < 1e-12,
            "{}",
            gpu.time_f64()
        );
        gpu.read_state(&mut state).unwrap();
        let v = (0..state.len())
            .filter(|&i| state.kinds()[i].is_fluid())
            .map(|i| state.velocities()[i].norm())
            .fold(0.0, f32::max);
        fastest = fastest.max(v);
    }
    assert!(
        fastest < speed_bound,
        "fluid moved at {fastest} m/s (bound {speed_bound})"
    );
    let bottom: Vec<usize> = (0..state.len())
        .filter(|&i| state.kinds()[i].is_fluid() && state.positions()[i].z < dp)
        .collect();
    let mean =
        |f: &dyn Fn(usize) -> f64| bottom.iter().map(|&i| f(i)).sum::<f64>() / bottom.len() as f64;
    let mean_p = mean(&|i| state.pressures()[i] as f64);
    let mean_z = mean(&|i| state.positions()[i].z as f64);
    let rho_g = 1000.0 * 9.81;
    let expected = rho_g * (depth as f64 - mean_z);
    let error = (mean_p - expected) / (rho_g * depth as f64);
    println!(
        "GPU tank: {} particles, {} steps to t = {:.4} s, bottom p = {mean_p:.1} Pa vs {expected:.1} \
         (error {:.2} % of ρ0 g H), fastest fluid particle {fastest:.4} m/s",
        state.len(),
        gpu.steps(),
        gpu.time_f64(),
        100.0 * error
    );
    assert!(
        (gpu.time_f64() - 0.1).abs() < 1e-3,
        "stopped at {}",
        gpu.time_f64()
    );
    assert!(
        error.abs() < 0.03,
        "bottom pressure off by {:.2} %",
        100.0 * error
    );
    for i in (0..state.len()).filter(|&i| state.kinds()[i].is_fluid()) {
        let x = state.positions()[i];
        assert!(
            x.x > 0.0 && x.y > 0.0 && x.z > 0.0 && x.x < width && x.y < width,
            "particle {} crossed a wall: {x:?}",
            state.ids()[i]
        );
    }
}

/// The front of the water (the largest x of any fluid particle), in f32 as the GPU holds it.
struct Front;

impl meshfree_core::Probe<f32, 3> for Front {
    fn columns(&self) -> Vec<String> {
        vec!["front_m".into()]
    }
    fn sample(&mut self, ctx: &meshfree_core::ProbeContext<'_, f32, 3>, out: &mut [f64]) {
        let p = ctx.particles;
        out[0] = (0..p.len())
            .filter(|&i| p.kinds()[i].is_fluid())
            .map(|i| f64::from(p.positions()[i].x))
            .fold(f64::NEG_INFINITY, f64::max);
    }
}

/// The light run loop (`meshfree-run`) drives the GPU solver as it is, in f32, as it drives the
/// CPU solver: rows at exact times, the snapshots, and the same front as the CPU's f32 run.
///
/// Tolerance: 0.03 s of a small dam break (dp 0.025, ~110 steps); the GPU and CPU f32 fronts
/// differ by summation order only, which this short a run keeps below 1 % of a spacing
/// (2.5e-4 m).
#[test]
fn the_light_run_loop_drives_the_gpu_solver_in_f32() {
    let Some(ctx) = context() else { return };
    let (particles, params) = dam_break(0.025);
    let n = particles.len();
    let mut fronts = Vec::new();
    for backend in ["gpu", "cpu"] {
        let dir = std::env::temp_dir().join(format!(
            "meshfree-gpu-light-loop-{backend}-{}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        let run = meshfree_run::RunLoop::<f32, 3>::new(&dir, 0.03)
            .unwrap()
            .probe(Box::new(Front))
            .probe_every(0.01)
            .unwrap()
            .snapshot_every(0.03)
            .unwrap();
        let report = if backend == "gpu" {
            let mut gpu =
                GpuSphSolver::with_context(ctx.clone(), particles.clone(), params.clone()).unwrap();
            run.run(&mut gpu).unwrap()
        } else {
            let kernel = WendlandC2::new(params.smoothing_length()).unwrap();
            let mut cpu = SphSolver::with_kernel_and_boundary(
                particles.clone(),
                params.clone(),
                kernel,
                DynamicBoundary,
            )
            .unwrap();
            run.run(&mut cpu).unwrap()
        };
        assert_eq!((report.rows, report.snapshots), (4, 2), "{backend}");
        assert!(
            (report.time - 0.03).abs() < 1e-6,
            "{backend}: {}",
            report.time
        );
        let csv = std::fs::read_to_string(dir.join("probes.csv")).unwrap();
        let rows: Vec<Vec<f64>> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        for (k, r) in rows.iter().enumerate() {
            assert!((r[0] - 0.01 * k as f64).abs() < 1e-9, "{backend}: row {k}");
        }
        let vtu = std::fs::read(dir.join("snapshot_00001.vtu")).unwrap();
        let head = String::from_utf8_lossy(&vtu[..400]).to_string();
        assert!(head.contains(&format!("NumberOfPoints=\"{n}\"")), "{head}");
        fronts.push(rows);
        let _ = std::fs::remove_dir_all(&dir);
    }
    for (g, c) in fronts[0].iter().zip(&fronts[1]) {
        assert!(
            (g[1] - c[1]).abs() < 2.5e-4,
            "t = {}: GPU front {} against the CPU's {}",
            g[0],
            g[1],
            c[1]
        );
    }
}

#[test]
fn no_adapter_is_a_clear_error_that_names_the_fallback() {
    // No backend at all: what a machine without any GPU driver sees.
    let e = GpuContext::with_backends(meshfree_gpu::wgpu::Backends::empty()).unwrap_err();
    let message = e.to_string();
    println!("{message}");
    assert!(matches!(e, GpuError::NoAdapter { .. }), "{e:?}");
    assert!(
        message.contains("--backend cpu") && message.contains("backends tried"),
        "{message}"
    );
}

#[test]
fn unsupported_settings_and_bad_particles_are_refused_with_their_names() {
    let Some(ctx) = context() else { return };
    let (particles, params) = dam_break(0.05);
    let mut verlet = params.clone();
    verlet.integrator = meshfree_sph::Integrator::Verlet { euler_interval: 40 };
    let e = GpuSphSolver::with_context(ctx.clone(), particles.clone(), verlet).unwrap_err();
    assert!(e.to_string().contains("Verlet"), "{e}");
    let mut dry = particles.clone();
    dry.densities_mut()[3] = 0.0;
    let e = GpuSphSolver::with_context(ctx.clone(), dry, params.clone()).unwrap_err();
    assert!(e.to_string().contains("density = 0"), "{e}");
    let mut bad = params.clone();
    bad.cfl = 2.0;
    let e = GpuSphSolver::with_context(ctx.clone(), particles.clone(), bad).unwrap_err();
    assert!(e.to_string().contains("cfl"), "{e}");
    // A domain of 1 km³ at dp 5 cm: more grid cells than the scan handles.
    let mut huge = params;
    huge.domain_max = Vector::repeat(1000.0);
    let e = GpuSphSolver::with_context(ctx, particles, huge).unwrap_err();
    assert!(matches!(e, GpuError::TooLarge { .. }), "{e}");
    println!("{e}");
}

#[test]
fn run_failures_name_step_time_and_particle() {
    let Some(ctx) = context() else { return };
    // A particle thrown out of the domain: Escaped at step 1 (stop policy), its id named.
    let (mut particles, mut params) = dam_break(0.04);
    params.escape = EscapePolicy::Stop;
    let victim = (0..particles.len())
        .find(|&i| particles.kinds()[i].is_fluid())
        .unwrap();
    particles.positions_mut()[victim] = params.domain_max + V3::repeat(0.01);
    let id = particles.ids()[victim];
    let mut gpu =
        GpuSphSolver::with_context(ctx.clone(), particles.clone(), params.clone()).unwrap();
    match gpu.step() {
        Err(GpuError::Sph(SphError::Escaped {
            step: 1,
            particle,
            count: 1,
            ..
        })) => {
            assert_eq!(particle, id)
        }
        other => panic!("expected Escaped at step 1, got {other:?}"),
    }
    // The same with the remove policy: the particle is dropped and counted, the run goes on.
    params.escape = EscapePolicy::Remove;
    let mut gpu =
        GpuSphSolver::with_context(ctx.clone(), particles.clone(), params.clone()).unwrap();
    gpu.advance_to(0.01).unwrap();
    let mut state = ParticleSet::new();
    gpu.read_state(&mut state).unwrap();
    assert_eq!((gpu.escaped(), state.len()), (1, particles.len() - 1));
    assert!(!state.ids().contains(&id));

    // A non-finite velocity: NonFinite at the step it appears, with the particle.
    let (mut particles, params) = dam_break(0.04);
    particles.velocities_mut()[victim].x = f32::MAX;
    let mut gpu = GpuSphSolver::with_context(ctx.clone(), particles, params.clone()).unwrap();
    let e = gpu.advance_to(0.01).unwrap_err();
    println!("{e}");
    assert!(
        matches!(
            e,
            GpuError::Sph(SphError::NonFinite { .. })
                | GpuError::Sph(SphError::TimeStepCollapsed { .. })
        ),
        "{e:?}"
    );

    // Far too soft a fluid (coef_sound 2): the density guard stops the run, as on the CPU.
    let (particles, mut soft) = dam_break(0.04);
    soft.coef_sound = 2.0;
    soft.dt_min = 1e-4 * soft.smoothing_length() / soft.sound_speed();
    // Under GuardAction::Warn the same run goes on and records what tripped.
    let mut warn = soft.clone();
    warn.guard_action = meshfree_sph::GuardAction::Warn;
    warn.escape = EscapePolicy::Remove;
    let mut gpu = GpuSphSolver::with_context(ctx.clone(), particles.clone(), warn).unwrap();
    gpu.advance_to(0.3).unwrap();
    assert!(!gpu.warnings().is_empty(), "no guard warning recorded");
    println!("warned: {}", gpu.warnings()[0]);
    let mut gpu = GpuSphSolver::with_context(ctx, particles, soft).unwrap();
    let e = gpu.advance_to(1.0).unwrap_err();
    println!("{e}");
    match e {
        GpuError::Sph(SphError::DensityRunaway {
            step, error, limit, ..
        }) => {
            assert!(step > 1 && error.abs() > limit, "{step} {error} {limit}")
        }
        GpuError::Sph(SphError::WallPenetration { step, .. }) => assert!(step > 1),
        other => panic!("expected a guard to trip, got {other:?}"),
    }
}
