//! The solver seam: one driver, written against `Backend` and `Solver` only, runs SPH and MPS.

use crate::common;
use meshfree::core::{Backend, ParticleSet, Solver, Vector};

/// Builds a solver through `backend`, advances it to `t_end` and reads its state back.
fn drive<S, B: Backend<f64, 2, S>>(
    backend: &B,
    particles: ParticleSet<f64, 2>,
    setup: S,
    t_end: f64,
) -> (u64, ParticleSet<f64, 2>) {
    let n = particles.len();
    let mut solver = backend.build(particles, setup).unwrap();
    let mut steps = 0;
    while solver.time() < t_end {
        let report = solver.step().unwrap();
        assert!(report.dt > 0.0 && report.time == solver.time());
        steps += 1;
    }
    let mut state = ParticleSet::new();
    solver.read_state(&mut state).unwrap();
    assert_eq!(state.len(), n, "{} lost particles", solver.name());
    (steps, state)
}

#[test]
fn one_driver_runs_both_methods() {
    let (particles, params) = common::tank_scene(
        0.05,
        Vector::zeros(),
        Vector::from([0.3, 0.3]),
        Vector::from([0.3, 0.5]),
    );
    let (sph_steps, _) = drive(&meshfree::sph::SphCpuBackend, particles, params, 0.05);
    let (particles, params) = common::mps_tank::<2>(0.05, 0.3, 0.3);
    let (mps_steps, _) = drive(&meshfree::mps::MpsCpuBackend, particles, params, 0.05);
    // MPS steps are limited by the flow speed, SPH's by the speed of sound: far fewer MPS steps.
    assert!(
        mps_steps * 3 < sph_steps,
        "MPS {mps_steps} steps, SPH {sph_steps}"
    );
}

/// The backends take the whole setup: the same driver runs SPH with the cubic spline kernel
/// and MPS with the smooth weight, and each differs from its default-setup run (so the kernel
/// and the weight reached the solver).
#[test]
fn the_driver_passes_kernel_weight_and_wall_models_through_the_backends() {
    use meshfree::kernels::{CubicSpline, SmoothStandardWeight};
    use meshfree::mps::{MpsCpuBackend, MpsSetup, WallAndDummy};
    use meshfree::sph::{DynamicBoundary, SphCpuBackend, SphSetup};
    let difference = |a: &ParticleSet<f64, 2>, b: &ParticleSet<f64, 2>| {
        let mut at = vec![Vector::zeros(); a.len()];
        for i in 0..a.len() {
            at[a.ids()[i] as usize] = a.positions()[i];
        }
        (0..b.len())
            .map(|i| (b.positions()[i] - at[b.ids()[i] as usize]).norm())
            .fold(0.0, f64::max)
    };
    let (particles, params) = common::tank_scene(
        0.05,
        Vector::zeros(),
        Vector::from([0.3, 0.3]),
        Vector::from([0.6, 0.5]),
    );
    let kernel = CubicSpline::new(params.smoothing_length()).unwrap();
    let default = drive(&SphCpuBackend, particles.clone(), params.clone(), 0.05).1;
    let setup = SphSetup::with(params, kernel, DynamicBoundary);
    let cubic = drive(&SphCpuBackend, particles, setup, 0.05).1;
    // A dam break of 5 cm spacing moves ~1 cm in 0.05 s; another kernel moves it differently.
    let sph_difference = difference(&default, &cubic);
    assert!(
        sph_difference > 1e-6,
        "cubic spline = Wendland: {sph_difference}"
    );

    let (particles, params) = common::mps_tank::<2>(0.05, 0.3, 0.3);
    let weight = SmoothStandardWeight::new(params.effective_radius()).unwrap();
    let default = drive(&MpsCpuBackend, particles.clone(), params.clone(), 0.05).1;
    let setup = MpsSetup::with(params, weight, WallAndDummy);
    let smooth = drive(&MpsCpuBackend, particles, setup, 0.05).1;
    let mps_difference = difference(&default, &smooth);
    assert!(
        mps_difference > 1e-9,
        "smooth weight = Eq. (8): {mps_difference}"
    );
    println!("SPH cubic vs Wendland {sph_difference:.2e} m, MPS smooth vs Eq. (8) {mps_difference:.2e} m");
}
