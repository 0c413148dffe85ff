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

/// The column's fluid plus one dense particle alone in the air (no neighbour within reach):
/// `ghost` says whether it is flagged a ghost.
fn column_with_a_lone_dense_particle(ghost: bool) -> SphSolver<f64, 2> {
    let mut solver = column();
    let solid = solver.solid_count();
    let mut fluid = ParticleSet::new();
    for i in solid..solver.particles.len() {
        fluid.push_state(solver.particles.state(i));
    }
    let mut lone = fluid.state(0);
    lone.id = 10_000;
    lone.position = Vector::from([0.15, 0.55]);
    // 1.25 ρ0 (inside the 30 % density guard): a sound speed 1.25³ ≈ 1.95 times c0 under
    // γ = 7, which would shorten the step.
    lone.density = 1250.0;
    fluid.push_state(lone);
    let mut flags = vec![false; solid + fluid.len()];
    *flags.last_mut().unwrap() = ghost;
    solver.replace_fluid(&fluid, &flags).unwrap();
    solver
}

#[test]
fn a_ghost_counts_in_no_time_step_criterion() {
    let mut alone = column();
    let mut counted = column_with_a_lone_dense_particle(false);
    let mut ghosted = column_with_a_lone_dense_particle(true);
    let (a, b, c) = (
        alone.step().unwrap().dt,
        counted.step().unwrap().dt,
        ghosted.step().unwrap().dt,
    );
    // The test can fail: counted, the lone particle's sound speed shortens the step.
    assert!(b < 0.7 * a, "counted: {b} vs {a}");
    assert_eq!(c, a, "a ghost's criteria count nowhere");
    // Its neighbours are none, so the fluid's own state is the same to the bit.
    let ids = |s: &SphSolver<f64, 2>| {
        let mut v: Vec<(u32, [u64; 2])> = (0..s.particles.len())
            .filter(|&i| s.particles.ids()[i] != 10_000)
            .map(|i| {
                let x = s.particles.positions()[i];
                (s.particles.ids()[i], [x.x.to_bits(), x.y.to_bits()])
            })
            .collect();
        v.sort();
        v
    };
    assert_eq!(ids(&alone), ids(&ghosted));
    assert_eq!(ghosted.ghosts().iter().filter(|&&g| g).count(), 1);
}

#[test]
fn replacing_the_fluid_refuses_solids_and_wrong_flag_counts() {
    let mut solver = column();
    let solid = solver.solid_count();
    let mut fluid = ParticleSet::new();
    fluid.push_state(solver.particles.state(solid));
    let e = solver.replace_fluid(&fluid, &[false; 1]).unwrap_err();
    assert!(e.to_string().contains("ghost flags"), "{e}");
    fluid.push_state(solver.particles.state(0));
    let e = solver
        .replace_fluid(&fluid, &vec![false; solid + 2])
        .unwrap_err();
    assert!(
        e.to_string().contains("solid particle in the fluid block"),
        "{e}"
    );
    // A rank may hold no fluid at all, and still step.
    solver
        .replace_fluid(&ParticleSet::new(), &vec![false; solid])
        .unwrap();
    solver.step().unwrap();
    assert_eq!(solver.particles.len(), solid);
}

#[test]
fn only_ghosts_may_be_idle() {
    // A solid whose density a step changes (DBC integrates it from the fluid next to it).
    let mut reference = column();
    let solid = reference.solid_count();
    let before: Vec<f64> = reference.particles.densities()[..solid].to_vec();
    reference.step().unwrap();
    let moved = (0..solid)
        .find(|&j| reference.particles.densities()[j] != before[j])
        .expect("a solid next to the water");

    let mut solver = column();
    let n = solver.particles.len();
    let mut ghost = vec![false; n];
    ghost[moved] = true;
    let mut fluid = ParticleSet::new();
    for i in solid..n {
        fluid.push_state(solver.particles.state(i));
    }
    solver.replace_fluid(&fluid, &ghost).unwrap();
    let mut idle = vec![false; n];
    idle[(moved + 1) % solid] = true;
    let e = solver.set_idle(&idle).unwrap_err();
    assert!(e.to_string().contains("idle flags"), "{e}");
    assert!(solver.set_idle(&[false; 2]).is_err());
    idle.fill(false);
    idle[moved] = true;
    solver.set_idle(&idle).unwrap();
    // Idle, it is skipped by every loop: its density stays as it was.
    solver.step().unwrap();
    assert_eq!(solver.particles.densities()[moved], before[moved]);
}
