//! The solver seam: one driver, written against `Backend` and `Solver` only, runs SPH and MPS.

mod common;
use meshfree::core::{Backend, ParticleSet, Solver, Vector};

/// Builds a solver through `backend`, advances it to `t_end` and reads its state back.
fn drive<S, B: Backend<f64, 2, S>>(
    backend: &B,
    particles: ParticleSet<f64, 2>,
    setup: &S,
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
    let (sph_steps, _) = drive(&meshfree::sph::SphCpuBackend, particles, &params, 0.05);
    let (particles, params) = common::mps_tank::<2>(0.05, 0.3, 0.3);
    let (mps_steps, _) = drive(&meshfree::mps::MpsCpuBackend, particles, &params, 0.05);
    // MPS steps are limited by the flow speed, SPH's by the speed of sound: far fewer MPS steps.
    assert!(
        mps_steps * 3 < sph_steps,
        "MPS {mps_steps} steps, SPH {sph_steps}"
    );
}
