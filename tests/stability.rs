//! Numerical stability at the extremes (issue 7): one configuration just inside the stable
//! range passes the stability criterion, one well outside is stopped by a guard with its
//! specific error before any non-finite value appears; degenerate scenes run or fail cleanly.
//! The stable ranges are those measured by `examples/stability_sweep.rs` (docs/stability.md).

use crate::common;
use meshfree::cases::DamBreak2d;
use meshfree::core::{BoundaryModel, ParticleKind, ParticleSet, Vector};
use meshfree::mps::{MpsError, MpsParameters, MpsSolver, TimeStep, WallAndDummy};
use meshfree::sph::{DynamicBoundary, SphError, SphParameters, SphSolver};

/// Kinetic energy of the fluid over the potential-energy scale ρ g H² W / 2 of the tank.
fn kinetic_share(p: &ParticleSet<f64, 2>, depth: f64, width: f64) -> f64 {
    let ke: f64 = (0..p.len())
        .filter(|&i| p.kinds()[i].is_fluid())
        .map(|i| 0.5 * p.masses()[i] * p.velocities()[i].norm_squared())
        .sum();
    ke / (1000.0 * 9.81 * depth * depth * width / 2.0)
}

fn no_non_finite(p: &ParticleSet<f64, 2>) {
    assert_eq!(
        p.first_non_finite(),
        None,
        "the state holds a non-finite value"
    );
}

/// SPH tank at CFL 0.4 (twice the default; the sweep finds it stable): 0.3 s at rest, no guard
/// trips and the kinetic energy stays below 0.1 % of ρ g H² W / 2 (a tank that starts to
/// slosh or boil exceeds that within a few acoustic periods).
#[test]
fn sph_just_inside_the_stable_range_stays_at_rest() {
    let dp = 0.025;
    let (particles, mut params) = common::tank_scene(
        dp,
        Vector::zeros(),
        Vector::from([0.5, 0.5]),
        Vector::from([0.5, 0.8]),
    );
    params.cfl = 0.4;
    let mut solver = SphSolver::new(particles, params).unwrap();
    while solver.time() < 0.3 {
        solver.step().unwrap();
    }
    let share = kinetic_share(solver.particles(), 0.5, 0.5);
    assert!(share < 1e-3, "kinetic energy share {share}");
}

/// SPH dam break with a speed of sound barely above the flow's (coef_sound = 2, where the
/// front runs at 2 √(gH)): the density guard (or the wall guard) stops it with its error, and
/// the state it stopped on is still finite.
#[test]
fn sph_well_outside_the_stable_range_is_stopped_by_a_guard() {
    let dp = 0.05;
    let case = DamBreak2d::<f64>::koshizuka_oka();
    let layers = BoundaryModel::<f64, 2>::layer_kinds(&DynamicBoundary, 3.0 * dp, dp);
    let mut particles = case.particles(dp, &layers, 1000.0).unwrap();
    let (lo, hi) = case.domain(dp, layers.len());
    let mut params = SphParameters::new(dp, case.column_height, lo, hi);
    params.coef_sound = 2.0;
    params.dt_min = 1e-4 * params.smoothing_length() / params.sound_speed();
    for i in 0..particles.len() {
        let depth = case.depth_of_water_above(&particles.positions()[i], dp);
        particles.densities_mut()[i] = params.hydrostatic_density(depth);
    }
    let mut solver = SphSolver::new(particles, params).unwrap();
    let error = loop {
        match solver.step() {
            Ok(_) if solver.time() < 2.0 => {}
            Ok(_) => panic!("coef_sound = 2 ran to 2 s without tripping a guard"),
            Err(e) => break e,
        }
    };
    println!("{error}");
    assert!(
        matches!(
            error,
            SphError::DensityRunaway { .. } | SphError::WallPenetration { .. }
        ),
        "expected a guard, got: {error}"
    );
    assert!(
        error.to_string().contains("coef_sound"),
        "the message suggests the fix: {error}"
    );
    no_non_finite(solver.particles());
}

/// MPS tank at CFL 0.4 (the sweep's upper stable value): 1 s, no guard trips, kinetic energy
/// below 1 % of ρ g H² W / 2 (MPS tanks are noisier than SPH's; see docs/stability.md).
#[test]
fn mps_just_inside_the_stable_range_stays_at_rest() {
    let (particles, mut params) = common::mps_tank::<2>(0.025, 0.5, 0.5);
    if let TimeStep::Cfl { max_dt, .. } = params.time_step {
        params.time_step = TimeStep::Cfl {
            cfl: 0.4,
            max_dt: 2.0 * max_dt,
        };
    }
    let mut solver = MpsSolver::new(particles, params).unwrap();
    while solver.time() < 1.0 {
        solver.step().unwrap();
    }
    let share = kinetic_share(solver.particles(), 0.5, 0.5);
    assert!(share < 1e-2, "kinetic energy share {share}");
}

/// MPS dam break with a fixed time step 25 times the CFL cap: particles jump a spacing or more
/// per step, through the walls; a guard (wall, number density, pressure solve) stops the run
/// with its error before any value turns non-finite.
#[test]
fn mps_well_outside_the_stable_range_is_stopped_by_a_guard() {
    let l0 = 0.05;
    let case = DamBreak2d::<f64>::koshizuka_oka();
    let mut params =
        MpsParameters::<2>::new(l0, case.column_height, Vector::zeros(), Vector::repeat(1.0));
    let layers = BoundaryModel::<f64, 2>::layer_kinds(&WallAndDummy, params.effective_radius(), l0);
    let particles = case.particles(l0, &layers, 1000.0).unwrap();
    (params.domain_min, params.domain_max) = case.domain(l0, layers.len());
    params.time_step = TimeStep::Fixed(0.05);
    let mut solver = MpsSolver::new(particles, params).unwrap();
    let error = loop {
        match solver.step() {
            Ok(_) if solver.time() < 5.0 => {}
            Ok(_) => panic!("Δt = 0.05 s ran to 5 s without tripping a guard"),
            Err(e) => break e,
        }
    };
    println!("{error}");
    assert!(
        matches!(
            error,
            MpsError::WallPenetration { .. }
                | MpsError::NumberDensityRunaway { .. }
                | MpsError::PressureSolveFailed { .. }
                | MpsError::Escaped { .. }
        ),
        "expected a guard, got: {error}"
    );
    no_non_finite(solver.particles());
}

/// Degenerate scenes: each runs a few steps or fails with an error, never a panic or a hang.
fn degenerate_scenes() -> Vec<(&'static str, ParticleSet<f64, 2>)> {
    let dp = 0.05;
    let mass = 1000.0 * dp * dp;
    let mut one = ParticleSet::new();
    one.push(ParticleKind::Fluid, Vector::from([0.5, 0.5]), mass);
    let mut pair = ParticleSet::new();
    pair.push(ParticleKind::Fluid, Vector::from([0.5, 0.5]), mass);
    pair.push(
        ParticleKind::Fluid,
        Vector::from([0.5 + 0.05 * dp, 0.5]),
        mass,
    );
    let mut block = ParticleSet::new();
    block
        .fill_box(
            ParticleKind::Fluid,
            Vector::from([0.3, 0.3]),
            Vector::from([0.6, 0.6]),
            dp,
            1000.0,
        )
        .unwrap();
    vec![
        ("one fluid particle", one),
        ("two particles 0.05 dp apart", pair),
        ("a block in free fall, no walls", block),
    ]
}

#[test]
fn degenerate_sph_scenes_run_or_fail_cleanly() {
    let dp = 0.05;
    for (name, mut particles) in degenerate_scenes() {
        let params = SphParameters::new(dp, 0.3, Vector::zeros(), Vector::repeat(1.0));
        particles
            .densities_mut()
            .iter_mut()
            .for_each(|d| *d = 1000.0);
        let mut solver = SphSolver::new(particles, params).unwrap();
        let mut outcome = Ok(());
        // Free fall leaves the 1 m domain after ~0.3 s: Escaped is the expected end.
        for _ in 0..3000 {
            if let Err(e) = solver.step() {
                outcome = Err(e);
                break;
            }
        }
        println!("SPH, {name}: {outcome:?} at t = {:.3} s", solver.time());
        if let Err(e) = &outcome {
            assert!(!matches!(e, SphError::NonFinite { .. }), "{name}: {e}");
        }
        no_non_finite(solver.particles());
    }
}

#[test]
fn degenerate_mps_scenes_run_or_fail_cleanly() {
    let l0 = 0.05;
    for (name, particles) in degenerate_scenes() {
        let params = MpsParameters::<2>::new(l0, 0.3, Vector::zeros(), Vector::repeat(1.0));
        let mut solver = MpsSolver::new(particles, params).unwrap();
        let mut outcome = Ok(());
        for _ in 0..1000 {
            if let Err(e) = solver.step() {
                outcome = Err(e);
                break;
            }
        }
        println!("MPS, {name}: {outcome:?} at t = {:.3} s", solver.time());
        if let Err(e) = &outcome {
            assert!(!matches!(e, MpsError::NonFinite { .. }), "{name}: {e}");
        }
        no_non_finite(solver.particles());
    }
}
