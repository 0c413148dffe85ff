use super::*;

fn column() -> SphSolver<f64, 2> {
    let dp = 0.05;
    let (lo, hi) = (Vector::zeros(), Vector::from([0.3, 0.3]));
    let mut particles = ParticleSet::new();
    particles
        .fill_box(ParticleKind::Fluid, lo, hi, dp, 1000.0)
        .unwrap();
    particles
        .fill_tank_walls(&[ParticleKind::Boundary; 3], lo, hi, dp, true, 1000.0)
        .unwrap();
    let params = SphParameters::new(dp, 0.3, lo - Vector::repeat(0.3), hi + Vector::repeat(0.3));
    for i in 0..particles.len() {
        let depth = 0.3 - particles.positions()[i].y;
        particles.densities_mut()[i] = params.hydrostatic_density(depth);
    }
    SphSolver::new(particles, params).unwrap()
}

#[test]
fn hydrostatic_series_matches_powf() {
    let solver = column();
    let c = solver.constants;
    assert!(c.hydrostatic_series.is_some());
    let exact = PairConstants {
        hydrostatic_series: None,
        ..c
    };
    for k in -10..=10 {
        let dz = c.support * k as f64 / 10.0;
        let (series, reference) = (
            c.hydrostatic_difference(dz),
            exact.hydrostatic_difference(dz),
        );
        // 1e-10 ρ0: inside the 3e-10 ρ0 bound of the truncation.
        assert!(
            (series - reference).abs() < 1e-10 * c.rho0,
            "dz = {dz}: {series} vs {reference}"
        );
    }
}

#[test]
fn a_non_finite_state_stops_the_run_with_step_and_particle() {
    let mut solver = column();
    solver.step().unwrap();
    let victim = (0..solver.particles.len())
        .find(|&i| solver.particles.kinds()[i].is_fluid())
        .unwrap();
    solver.particles.velocities_mut()[victim].x = f64::NAN;
    match solver.step() {
        Err(SphError::NonFinite {
            step: 2, quantity, ..
        }) => {
            assert!(
                quantity == "position" || quantity == "velocity",
                "{quantity}"
            );
        }
        other => panic!("expected NonFinite at step 2, got {other:?}"),
    }
}

#[test]
fn verlet_and_symplectic_both_keep_a_column_at_rest() {
    // Same rates, different integrators: after 0.05 s of a column at rest both keep it at
    // rest to the same level (the schemes differ at O(dt²)).
    let mut symplectic = column();
    let mut verlet = column();
    verlet.params.integrator = Integrator::Verlet { euler_interval: 40 };
    verlet.fields = Fields::new(verlet.particles.len(), verlet.params.integrator);
    while symplectic.time() < 0.05 {
        symplectic.step().unwrap();
    }
    while verlet.time() < 0.05 {
        verlet.step().unwrap();
    }
    let (a, b) = (symplectic.kinetic_energy(), verlet.kinetic_energy());
    assert!(a < 1e-3 && b < 1e-3, "{a} {b}");
}
