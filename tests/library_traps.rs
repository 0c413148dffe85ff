//! Issue 35, item 2: the traps a downstream developer fell into, each with a test that failed
//! on the code before it: `advance_to` stepping past its target, stale stored pressures,
//! `run_engine` running a solver of another scene, the scene's probes reading every solver with
//! Wendland C2, and a kernel reaching past the wall layers accepted.

use crate::common;

use meshfree::boundary::DynamicBoundary;
use meshfree::core::{boxed, ProbeContext, Solver, SphKernel, Vector};
use meshfree::kernels::{QuinticSpline, WendlandC2, WendlandC4};
use meshfree::scene::{cases, run_engine, Engine, Method, ProbeSet, RunOptions, SceneError};
use meshfree::sph::SphSolver;

/// A 2D dam break (water 0.2 × 0.3 m in a 0.6 m tank), DBC walls, dp 0.02.
fn sph_dam_break() -> SphSolver<f64, 2> {
    let (particles, params) = common::tank_scene(
        0.02,
        Vector::zeros(),
        Vector::from([0.2, 0.3]),
        Vector::from([0.6, 0.4]),
    );
    SphSolver::new(particles, params).unwrap()
}

#[test]
fn advance_to_lands_on_its_target_and_puts_the_end_time_back() {
    let mut solver = sph_dam_break();
    let target = 0.0123;
    let steps = Solver::advance_to(&mut solver, target).unwrap();
    assert!(steps > 1);
    // Before issue 35 the last step ended past the target unless set_end_time was called.
    assert_eq!(solver.time(), target, "after {steps} steps");
    assert_eq!(
        solver.end_time(),
        None,
        "advance_to left its target as the end time"
    );
    // A user's end time survives the call and still stops the steps after it.
    solver.set_end_time(Some(0.05));
    Solver::advance_to(&mut solver, 0.02).unwrap();
    assert_eq!((solver.time(), solver.end_time()), (0.02, Some(0.05)));
    // The same through a boxed solver; advance_past may end past its target, by less than a step.
    let mut boxed = boxed(sph_dam_break());
    boxed.advance_to(0.0071).unwrap();
    assert_eq!(boxed.time(), 0.0071);
    boxed.advance_past(0.0102).unwrap();
    assert!(boxed.time() >= 0.0102, "{}", boxed.time());
}

#[test]
fn mps_advance_to_lands_without_a_sliver_of_a_last_step() {
    let (particles, params) = common::mps_tank::<2>(0.02, 0.2, 0.2);
    let mut solver = meshfree::mps::MpsSolver::new(particles, params).unwrap();
    let first = solver.step().unwrap().dt;
    // What is left is 1.3 steps: two steps of 0.65 each, not one whole step and a 0.3 sliver
    // (the Poisson source divides by Δt², so a sliver reads another pressure).
    let target = solver.time() + 1.3 * first;
    let steps = Solver::advance_to(&mut solver, target).unwrap();
    assert_eq!(solver.time(), target);
    assert_eq!(steps, 2);
    let last = solver.last_dt();
    // The still tank's step rule barely moves between steps: 0.65 of it to within 5 %.
    assert!(
        (last / first - 0.65).abs() < 0.05 * 0.65,
        "last {last} of {first}"
    );
    assert_eq!(solver.end_time(), None);
}

#[test]
fn stored_pressures_after_a_step_are_those_of_the_states_densities() {
    let mut solver = sph_dam_break();
    for _ in 0..20 {
        solver.step().unwrap();
    }
    let (p, params) = (solver.particles(), solver.parameters());
    let mut largest_gap = 0.0f64;
    for i in 0..p.len() {
        let fresh = params.pressure(p.densities()[i]);
        // Eq. (7) through the solver's precomputed constants and through the parameters: the
        // same formula, rounded in another order (1e-9 of the hydrostatic 3 kPa).
        largest_gap = largest_gap.max((p.pressures()[i] - fresh).abs());
    }
    // Before issue 35 the stored pressures were the corrector's, from the mid-step densities:
    // tens of Pa away in a collapsing column.
    assert!(
        largest_gap < 1e-6,
        "stored pressures differ by up to {largest_gap} Pa"
    );
}

fn kleefsman(dp: f64, name: &str) -> meshfree::scene::Scene {
    let mut scene = cases::kleefsman(Method::Sph, dp, 0.01).unwrap();
    scene.name = name.into();
    let dir = std::env::temp_dir().join(format!("meshfree-traps-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    scene.output.dir = Some(dir.display().to_string());
    scene.output.snapshot_interval = None;
    scene.output.compare.clear();
    scene
}

#[test]
fn run_engine_refuses_a_solver_built_for_another_dp_and_writes_nothing() {
    let coarse = kleefsman(0.1, "coarse");
    let fine = kleefsman(0.08, "fine");
    let solver = coarse
        .sph_solver(&coarse.initial_particles().unwrap())
        .unwrap();
    let generated = fine.initial_particles().unwrap();
    let probes = ProbeSet::new(&fine, &generated).unwrap();
    let engine = Engine::from_solver(boxed(solver), "the coarse solver");
    let e = run_engine(&fine, engine, generated, probes, &RunOptions::default()).unwrap_err();
    let message = e.to_string();
    assert!(
        matches!(&e, SceneError::Field { field, .. } if field == "solver")
            && message.contains("particle count")
            && message.contains("dp 0.08"),
        "{message}"
    );
    assert!(
        !fine.output_dir().exists(),
        "a refused run left {:?}",
        fine.output_dir()
    );
}

/// The probe values of the Kleefsman scene at t = 0 read through `ctx`.
fn sample(probes: &mut ProbeSet, ctx: &ProbeContext<'_, f64, 3>) -> Vec<f64> {
    let mut out = vec![0.0; probes.columns().len()];
    probes.sample(ctx, &mut out);
    out
}

#[test]
fn the_scenes_probes_read_with_the_solvers_kernel() {
    let scene = kleefsman(0.1, "kernel");
    let generated = scene.initial_particles().unwrap();
    let params = scene.sph_parameters_in::<3>();
    let h = params.smoothing_length();
    let c2 = SphSolver::with_kernel_and_boundary(
        generated.particles.clone(),
        params.clone(),
        WendlandC2::new(h).unwrap(),
        DynamicBoundary,
    )
    .unwrap();
    let c4 = SphSolver::with_kernel_and_boundary(
        generated.particles.clone(),
        params,
        WendlandC4::new(h).unwrap(),
        DynamicBoundary,
    )
    .unwrap();
    let mut probes = ProbeSet::new(&scene, &generated).unwrap();
    let h4 = probes.columns().iter().position(|c| c == "H4_m").unwrap();
    let mut c2_probes = ProbeSet::new(&scene, &generated).unwrap();
    let mut c2_solver = c2;
    let from_c2 = sample(&mut c2_probes, &c2_solver.probe_context().unwrap());
    let mut c4_solver = c4;
    let from_c4 = sample(&mut probes, &c4_solver.probe_context().unwrap());
    // The scene's kernel read the same from a context that lends none: same values.
    let ctx = c2_solver.probe_context().unwrap();
    let plain = ProbeContext::new(0.0, ctx.particles, &ctx);
    let mut plain_probes = ProbeSet::new(&scene, &generated).unwrap();
    assert_eq!(sample(&mut plain_probes, &plain), from_c2);
    // H4 stands in the still column (0.55 m): both kernels find it within a spacing, but
    // weight the particles differently (before issue 35 both read with Wendland C2: equal).
    assert!((from_c2[h4] - 0.55).abs() < 0.1 && (from_c4[h4] - 0.55).abs() < 0.1);
    assert_ne!(from_c2[h4], from_c4[h4], "H4 read the same with C2 and C4");
}

#[test]
fn a_kernel_that_reaches_past_the_wall_layers_is_refused_by_both_lengths() {
    let scene = kleefsman(0.1, "quintic");
    let generated = scene.initial_particles().unwrap();
    assert_eq!(generated.wall_layers(), 3);
    let params = scene.sph_parameters_in::<3>();
    // The quintic spline's support is 3h = 4.5 dp: past the three layers of Wendland C2's 3 dp.
    let quintic = QuinticSpline::new(params.smoothing_length()).unwrap();
    let support = quintic.support_radius();
    let solver = SphSolver::with_kernel_and_boundary(
        generated.particles.clone(),
        params,
        quintic,
        DynamicBoundary,
    )
    .unwrap();
    let probes = ProbeSet::new(&scene, &generated).unwrap();
    let engine = Engine::from_solver(boxed(solver), "quintic");
    let e = run_engine(&scene, engine, generated, probes, &RunOptions::default()).unwrap_err();
    match &e {
        SceneError::KernelBeyondWalls {
            support: s,
            layers: 3,
            thickness,
        } => {
            assert!(
                (s - support).abs() < 1e-12 && (thickness - 0.3).abs() < 1e-12,
                "{e}"
            );
        }
        other => panic!("expected KernelBeyondWalls, got {other}"),
    }
    assert!(
        e.to_string().contains("0.45") && e.to_string().contains("0.3"),
        "{e}"
    );
    // The layers that kernel needs: ceil(4.5) = 5.
    let enough = scene
        .initial_particles_with::<3, _>(&DynamicBoundary, support)
        .unwrap();
    assert_eq!(enough.wall_layers(), 5);
    enough.check_kernel_support(support).unwrap();
}

#[test]
fn a_run_its_backend_refuses_writes_nothing() {
    // MPS has no GPU backend: refused by name, before the output folder is made (before
    // issue 35 the folder was made and locked first, and stayed behind empty).
    let mut scene = cases::kleefsman(Method::Mps, 0.1, 0.01).unwrap();
    let dir = std::env::temp_dir().join(format!("meshfree-traps-refused-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    scene.output.dir = Some(dir.display().to_string());
    let options = RunOptions {
        backend: meshfree::scene::ComputeBackend::Gpu,
        progress: false,
        ..RunOptions::default()
    };
    let e = meshfree::scene::run(&scene, &options).unwrap_err();
    assert!(matches!(e, SceneError::Backend(_)), "{e}");
    assert!(!dir.exists(), "the refused run left {dir:?}");
}
