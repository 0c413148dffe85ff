//! mDBC on the GPU (the `mdbc` kernel) against the CPU model (`meshfree-boundary`'s
//! ModifiedDynamicBoundary in an f32 SphSolver), on the first adapter wgpu finds (Mesa's
//! lavapipe in CI). Every test skips, and says so loudly, only when no adapter exists at all.

use meshfree_boundary::{ModifiedDynamicBoundary, Slip, TankBox, WallGeometry};
use meshfree_core::{ParticleKind, ParticleSet, Solver, Vector};
use meshfree_gpu::{GpuContext, GpuSphSolver};
use meshfree_kernels::WendlandC2;
use meshfree_sph::{SphParameters, SphSolver};
use std::collections::HashMap;

mod common;
use common::{context, tank_scene};

type V3 = Vector<f32, 3>;
type Cpu = SphSolver<f32, 3, WendlandC2<f32, 3>, ModifiedDynamicBoundary<f32, 3>>;

const TANK: [f32; 3] = [0.6, 0.2, 0.4];

/// The small 3D dam break of `gpu_sph.rs` (a 0.2 × 0.2 × 0.3 m column in a 0.6 × 0.2 m tank,
/// three boundary layers, hydrostatic densities), and its mDBC.
fn dam_break(
    dp: f32,
) -> (
    ParticleSet<f32, 3>,
    SphParameters<f32, 3>,
    ModifiedDynamicBoundary<f32, 3>,
) {
    let (particles, params) = tank_scene(dp, V3::new(0.2, 0.2, 0.3), V3::from(TANK));
    let geometry = WallGeometry {
        tank: Some(TankBox {
            min: Vector::zeros(),
            max: Vector::from(TANK.map(f64::from)),
            open_top: true,
        }),
        solids: vec![],
        moving_solids: vec![],
    };
    let mdbc =
        ModifiedDynamicBoundary::from_geometry(&particles, &geometry, dp, Slip::WallVelocity);
    (particles, params, mdbc)
}

fn cpu_solver(
    p: ParticleSet<f32, 3>,
    params: SphParameters<f32, 3>,
    mdbc: ModifiedDynamicBoundary<f32, 3>,
) -> Cpu {
    let kernel = WendlandC2::new(params.smoothing_length()).unwrap();
    SphSolver::with_kernel_and_boundary(p, params, kernel, mdbc).unwrap()
}

fn gpu_solver(
    ctx: GpuContext,
    p: ParticleSet<f32, 3>,
    params: SphParameters<f32, 3>,
    mdbc: &ModifiedDynamicBoundary<f32, 3>,
) -> GpuSphSolver {
    let mut gpu = GpuSphSolver::with_context(ctx, p, params).unwrap();
    gpu.use_mdbc(mdbc.ghost_offsets_by_id(), mdbc.tension())
        .unwrap();
    assert!(gpu.runs_mdbc());
    gpu
}

/// Largest difference of a per-particle scalar, matched by id, relative to `scale`.
fn worst(
    cpu: &ParticleSet<f32, 3>,
    gpu: &ParticleSet<f32, 3>,
    scale: f32,
    field: impl Fn(&ParticleSet<f32, 3>, usize) -> f32,
    only: impl Fn(ParticleKind) -> bool,
) -> f32 {
    let index: HashMap<u32, usize> = (0..gpu.len()).map(|i| (gpu.ids()[i], i)).collect();
    (0..cpu.len())
        .filter(|&i| only(cpu.kinds()[i]))
        .map(|i| (field(cpu, i) - field(gpu, index[&cpu.ids()[i]])).abs() / scale)
        .fold(0.0, f32::max)
}

#[test]
fn one_mdbc_step_matches_the_cpu_model_in_f32() {
    let Some(ctx) = context() else { return };
    // A flowing state: 300 CPU steps (about 0.05 s) into the dam break with mDBC.
    let (particles, params, mdbc) = dam_break(0.02);
    let mut warm = cpu_solver(particles, params.clone(), mdbc.clone());
    for _ in 0..300 {
        warm.step().unwrap();
    }
    let state = warm.particles().clone();
    let mut cpu = cpu_solver(state.clone(), params.clone(), mdbc.clone());
    let mut gpu = gpu_solver(ctx, state, params.clone(), &mdbc);
    let cpu_dt = cpu.step().unwrap().dt;
    let gpu_dt = gpu.step().unwrap().dt;
    let mut after = ParticleSet::new();
    gpu.read_state(&mut after).unwrap();
    let before = cpu.particles();
    let rho0 = params.rho0;
    // Boundary densities against ρ0 (their excess over ρ0 is what carries the pressure: 2e-2
    // at most here), fluid densities and velocities against their largest values.
    let solid_rho = worst(
        before,
        &after,
        rho0,
        |p, i| p.densities()[i],
        |k| !k.is_fluid(),
    );
    let fluid_rho = worst(
        before,
        &after,
        rho0,
        |p, i| p.densities()[i],
        |k| k.is_fluid(),
    );
    let v_max = before
        .velocities()
        .iter()
        .map(|v| v.norm())
        .fold(0.0, f32::max);
    // Speeds: a vector comparison would need the matched particle inside `field`.
    let velocity = worst(
        before,
        &after,
        v_max,
        |p, i| p.velocities()[i].norm(),
        |k| k.is_fluid(),
    );
    // Which walls may pull (the default tension: where the ghost node is resolved), as the
    // corrector's pass left them on both.
    let cpu_pulls: HashMap<u32, bool> = (0..cpu.solid_count())
        .map(|i| (before.ids()[i], cpu.solid_tension()[i]))
        .collect();
    let gpu_pulls = gpu.pulls_by_id();
    let differing = cpu_pulls
        .iter()
        .filter(|(&id, &pulls)| gpu_pulls[id as usize] != pulls)
        .count();
    let unresolved = cpu_pulls.values().filter(|&&pulls| !pulls).count();
    let dt = (cpu_dt - gpu_dt).abs() / cpu_dt;
    println!(
        "mDBC one step, {} particles: dt rel {dt:.1e}; worst differences: boundary density {solid_rho:.1e} ρ0, fluid density {fluid_rho:.1e} ρ0, speed {velocity:.1e} of v_max; {unresolved} of {} walls may not pull, {differing} differ",
        before.len(),
        cpu_pulls.len()
    );
    // The flags come from |det| ≥ 1e-3 of the same matrix in f32 and f64: only a matrix
    // within rounding of the limit may differ (none here), and both must see unresolved
    // ghosts (solids beside the dry tank walls) and resolved ones.
    assert!(
        differing <= cpu_pulls.len() / 1000,
        "{differing} pull flags differ"
    );
    assert!(unresolved > 0 && unresolved < cpu_pulls.len());
    // 1e-5: f32 rounding of the 4×4 correction (solved in f32 on the GPU, f64 on the CPU) and
    // of ~100-neighbour sums in another order, with room to spare.
    assert!(dt < 1e-5, "time step differs by {dt:e}");
    assert!(
        solid_rho < 1e-5 && fluid_rho < 1e-5 && velocity < 1e-5,
        "{solid_rho} {fluid_rho} {velocity}"
    );
}

#[test]
fn mdbc_dam_break_agrees_with_the_cpu_over_200_steps() {
    let Some(ctx) = context() else { return };
    let (particles, params, mdbc) = dam_break(0.02);
    let mut cpu = cpu_solver(particles.clone(), params.clone(), mdbc.clone());
    let mut gpu = gpu_solver(ctx, particles, params.clone(), &mdbc);
    let mut state = ParticleSet::new();
    let (mut front_err, mut energy_err, mut wall_err) = (0.0f32, 0.0f32, 0.0f32);
    let (mut front_max, mut energy_max, mut wall_max) = (0.0f32, 0.0f32, 0.0f32);
    let probes = |p: &ParticleSet<f32, 3>| {
        let front = (0..p.len())
            .filter(|&i| p.kinds()[i].is_fluid())
            .map(|i| p.positions()[i].x)
            .fold(0.0, f32::max);
        let energy: f32 = (0..p.len())
            .filter(|&i| p.kinds()[i].is_fluid())
            .map(|i| 0.5 * p.masses()[i] * p.velocities()[i].norm_squared())
            .sum();
        // Mean boundary density excess of the floor's first layer under the column.
        let floor: Vec<f32> = (0..p.len())
            .filter(|&i| {
                !p.kinds()[i].is_fluid()
                    && p.positions()[i].z < 0.0
                    && p.positions()[i].z > -0.02
                    && p.positions()[i].x < 0.2
            })
            .map(|i| p.densities()[i] - 1000.0)
            .collect();
        (
            front,
            energy,
            floor.iter().sum::<f32>() / floor.len() as f32,
        )
    };
    for _ in 0..10 {
        for _ in 0..20 {
            cpu.step().unwrap();
            gpu.step().unwrap();
        }
        gpu.read_state(&mut state).unwrap();
        let (a, b) = (probes(cpu.particles()), probes(&state));
        front_err = front_err.max((a.0 - b.0).abs());
        energy_err = energy_err.max((a.1 - b.1).abs());
        wall_err = wall_err.max((a.2 - b.2).abs());
        front_max = front_max.max(a.0);
        energy_max = energy_max.max(a.1);
        wall_max = wall_max.max(a.2.abs());
    }
    println!(
        "mDBC, 200 steps (t = {:.4} s): worst differences front {:.1e}, kinetic energy {:.1e}, floor density excess {:.1e} (of their series' largest values)",
        cpu.time(),
        front_err / front_max,
        energy_err / energy_max,
        wall_err / wall_max
    );
    // 2 %, as for DBC: series agree as series over 200 chaotic steps.
    assert!(
        front_err / front_max < 0.02
            && energy_err / energy_max < 0.02
            && wall_err / wall_max < 0.02
    );
    assert_eq!(cpu.steps(), gpu.steps());
}

#[test]
fn riemann_dissipation_at_mdbc_walls_matches_the_cpu_in_f32() {
    let Some(ctx) = context() else { return };
    // The collapsing column 300 steps in (about 0.05 s), with the Riemann term between fluid
    // pairs and at the walls along mDBC's normals.
    let (particles, mut params, mdbc) = dam_break(0.02);
    params.pressure_dissipation = meshfree_sph::PressureDissipation::Riemann {
        eta: 3.0,
        walls: true,
    };
    let mut warm = cpu_solver(particles, params.clone(), mdbc.clone());
    for _ in 0..300 {
        warm.step().unwrap();
    }
    // Everything thrown at the floor and the left wall at 1 m/s on top of the flow: a jump of
    // 2 m/s against both, the term 12 kPa (the column's hydrostatic pressure is 3 kPa).
    let mut state = warm.particles().clone();
    for i in 0..state.len() {
        if state.kinds()[i].is_fluid() {
            state.velocities_mut()[i] += V3::new(-1.0, 0.0, -1.0);
        }
    }
    let step_cpu = |params: &SphParameters<f32, 3>| {
        let mut cpu = cpu_solver(state.clone(), params.clone(), mdbc.clone());
        cpu.step().unwrap();
        cpu.particles().clone()
    };
    let cpu = step_cpu(&params);
    let mut fluid_pairs_only = params.clone();
    fluid_pairs_only.pressure_dissipation = meshfree_sph::PressureDissipation::Riemann {
        eta: 3.0,
        walls: false,
    };
    let without = step_cpu(&fluid_pairs_only);
    let mut gpu = gpu_solver(ctx, state, params.clone(), &mdbc);
    gpu.step().unwrap();
    let mut after = ParticleSet::new();
    gpu.read_state(&mut after).unwrap();
    let v_max = cpu
        .velocities()
        .iter()
        .map(|v| v.norm())
        .fold(0.0, f32::max);
    let speed = |p: &ParticleSet<f32, 3>, i: usize| p.velocities()[i].norm();
    let agreement = worst(&cpu, &after, v_max, speed, |k| k.is_fluid());
    let effect = worst(&cpu, &without, v_max, speed, |k| k.is_fluid());
    let rho = worst(
        &cpu,
        &after,
        params.rho0,
        |p, i| p.densities()[i],
        |k| k.is_fluid(),
    );
    println!(
        "Riemann at mDBC walls, one step: CPU-GPU worst speed {agreement:.1e} of v_max, density {rho:.1e} rho0; the wall term itself moves speeds by {effect:.1e} of v_max"
    );
    // 1e-5 as for mDBC alone (f32 rounding of the correction and of the sums); the term must
    // matter at least a hundred times more, or the agreement would prove nothing about it.
    assert!(agreement < 1e-5 && rho < 1e-5, "{agreement} {rho}");
    assert!(effect > 100.0 * 1e-5, "{effect}");
}

/// The free-surface pressure floor (`FreeSurfacePressure::NonNegative`, the `free_surface`
/// kernel) against the CPU model in f32: water stretched 0.5 % below its hydrostatic density
/// (tension everywhere), 20 steps. At the free surface the floor holds the density at ρ0, so
/// the number of fluid particles at or above ρ0 counts what it did; the GPU must agree on the
/// densities to 1e-4 of ρ0 (f32 rounding over 20 steps; the two floors differ only where a
/// particle's ∇·r lies within rounding of the threshold), and a GPU run without the floor must
/// not (the control: a kernel that is never dispatched fails).
#[test]
fn the_free_surface_floor_matches_the_cpu_in_f32() {
    let Some(ctx) = context() else { return };
    let (mut particles, mut params, mdbc) = dam_break(0.02);
    for i in 0..particles.len() {
        if particles.kinds()[i].is_fluid() {
            particles.densities_mut()[i] *= 0.995;
        }
    }
    params.free_surface_pressure = meshfree_sph::FreeSurfacePressure::non_negative(3);
    let mut cpu = cpu_solver(particles.clone(), params.clone(), mdbc.clone());
    let mut gpu = gpu_solver(ctx.clone(), particles.clone(), params.clone(), &mdbc);
    let mut unfloored = params.clone();
    unfloored.free_surface_pressure = meshfree_sph::FreeSurfacePressure::Unbounded;
    let mut control = gpu_solver(ctx, particles, unfloored, &mdbc);
    for _ in 0..20 {
        cpu.step().unwrap();
        gpu.step().unwrap();
        control.step().unwrap();
    }
    let (mut state, mut control_state) = (ParticleSet::new(), ParticleSet::new());
    gpu.read_state(&mut state).unwrap();
    control.read_state(&mut control_state).unwrap();
    let at_rho0 = |p: &ParticleSet<f32, 3>| {
        (0..p.len())
            .filter(|&i| p.kinds()[i].is_fluid() && p.densities()[i] >= 1000.0)
            .count()
    };
    let fluid = |k: ParticleKind| k == ParticleKind::Fluid;
    let density = |p: &ParticleSet<f32, 3>, i: usize| p.densities()[i];
    let floored = worst(cpu.particles(), &state, 1000.0, density, fluid);
    let not_floored = worst(cpu.particles(), &control_state, 1000.0, density, fluid);
    let flagged = cpu.free_surface().iter().filter(|&&f| f).count();
    println!(
        "free-surface floor, 20 steps: {flagged} particles at the surface; at or above ρ0: CPU {}, GPU {}, GPU without the floor {}; worst density difference {floored:.1e} of ρ0 (without the floor {not_floored:.1e})",
        at_rho0(cpu.particles()),
        at_rho0(&state),
        at_rho0(&control_state)
    );
    assert!(
        flagged > 100,
        "the column's top and front are at the surface"
    );
    assert!(
        floored < 1e-4,
        "GPU and CPU floors differ by {floored:e} of ρ0"
    );
    assert!(
        not_floored > 1e-3,
        "the control must differ: {not_floored:e}"
    );
}
