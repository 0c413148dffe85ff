//! Modified dynamic boundary conditions (mDBC, issue 12) against DBC on tanks at rest, a
//! stepped bed and a moving gate; and a boundary model written here, outside the solver
//! crates, with the public API only.

use crate::common;
use meshfree::boundary::{SolidShape, TankBox, WallGeometry};
use meshfree::core::{
    BoundaryModel, ParticleKind, ParticleSet, SolidDensity, SphBoundary, SphKernel, SphSolidPass,
    Vector,
};
use meshfree::kernels::WendlandC2;
use meshfree::probes::surface_pressure;
use meshfree::sph::{
    DynamicBoundary, ModifiedDynamicBoundary, PressureDissipation, Slip, SphParameters, SphSolver,
    SphWall, Tension,
};

const DP: f64 = 0.02;
const DEPTH: f64 = 0.2;
const WIDTH: f64 = 0.4;

fn geometry(
    tank_hi: Vector<f64, 2>,
    solids: Vec<SolidShape<2>>,
    moving_solids: Vec<SolidShape<2>>,
) -> WallGeometry<2> {
    WallGeometry {
        tank: Some(TankBox {
            min: Vector::zeros(),
            max: tank_hi,
            open_top: true,
        }),
        solids,
        moving_solids,
    }
}

fn still_tank() -> (ParticleSet<f64, 2>, SphParameters<f64, 2>, Vector<f64, 2>) {
    let tank_hi = Vector::from([WIDTH, DEPTH + 4.0 * DP]);
    let (particles, params) =
        common::tank_scene(DP, Vector::zeros(), Vector::from([WIDTH, DEPTH]), tank_hi);
    (particles, params, tank_hi)
}

/// What a still-tank run shows after `t_end`: mean height of the lowest fluid row above the
/// floor surface (z = 0) in spacings, the wall-surface pressures of `sensors` averaged over the
/// second half, and the fastest fluid particle over the run.
struct Still {
    bottom_row: f64,
    pressures: Vec<f64>,
    fastest: f64,
    fluid_mass: (f64, f64),
}

fn run_still<B: SphBoundary<f64, 2>>(
    particles: ParticleSet<f64, 2>,
    params: SphParameters<f64, 2>,
    boundary: B,
    t_end: f64,
    sensors: &[(Vector<f64, 2>, Vector<f64, 2>)],
) -> Still {
    let kernel = WendlandC2::new(params.smoothing_length()).unwrap();
    let mass_of = |p: &ParticleSet<f64, 2>| -> f64 {
        (0..p.len())
            .filter(|&i| p.kinds()[i].is_fluid())
            .map(|i| p.masses()[i])
            .sum()
    };
    let mass_before = mass_of(&particles);
    let mut solver =
        SphSolver::with_kernel_and_boundary(particles, params, kernel, boundary).unwrap();
    let (mut sums, mut samples, mut fastest) = (vec![0.0; sensors.len()], 0, 0.0f64);
    while solver.time() < t_end {
        solver.step().unwrap();
        let p = solver.particles();
        let solid = solver.solid_count();
        let (_, vmax) = p.velocities()[solid..]
            .iter()
            .map(|v| v.norm())
            .enumerate()
            .fold((0, 0.0), |a, (i, v)| if v > a.1 { (i, v) } else { a });
        fastest = fastest.max(vmax);
        if solver.time() > 0.5 * t_end && solver.steps() % 10 == 0 {
            for (sum, (point, normal)) in sums.iter_mut().zip(sensors) {
                *sum += surface_pressure(
                    solver.kernel(),
                    solver.fluid_search(),
                    solver.fluid_positions(),
                    |b| {
                        let rho = p.densities()[solid + b];
                        Some((
                            p.masses()[solid + b] / rho,
                            solver.parameters().pressure(rho),
                        ))
                    },
                    point,
                    normal,
                    0.5 * DP,
                )
                .unwrap();
            }
            samples += 1;
        }
    }
    let p = solver.particles();
    let mut z: Vec<f64> = p.positions()[solver.solid_count()..]
        .iter()
        .map(|x| x.y)
        .collect();
    z.sort_by(f64::total_cmp);
    let row = (WIDTH / DP).round() as usize;
    Still {
        bottom_row: z[..row].iter().sum::<f64>() / row as f64 / DP,
        pressures: sums.iter().map(|s| s / samples as f64).collect(),
        fastest,
        fluid_mass: (mass_before, mass_of(p)),
    }
}

#[test]
fn mdbc_holds_still_water_against_the_wall_with_hydrostatic_wall_pressure() {
    let (particles, params, tank_hi) = still_tank();
    let rho_g = 1000.0 * 9.81;
    // On the side wall at two depths (the lower one a spacing from the corner) and on the floor.
    let sensors = [
        (Vector::from([0.0, 0.05]), Vector::from([1.0, 0.0])),
        (Vector::from([0.0, DP]), Vector::from([1.0, 0.0])),
        (Vector::from([0.2, 0.0]), Vector::from([0.0, 1.0])),
    ];
    let expected = [rho_g * (DEPTH - 0.05), rho_g * (DEPTH - DP), rho_g * DEPTH];
    let mdbc = ModifiedDynamicBoundary::from_geometry(
        &particles,
        &geometry(tank_hi, vec![], vec![]),
        DP,
        Slip::WallVelocity,
    );

    let m = run_still(particles.clone(), params.clone(), mdbc, 2.0, &sensors);
    let d = run_still(particles, params, DynamicBoundary, 2.0, &sensors);
    println!(
        "bottom row (dp above the floor surface): mDBC {:.3}, DBC {:.3}; fastest mDBC {:.4} DBC {:.4} m/s",
        m.bottom_row, d.bottom_row, m.fastest, d.fastest
    );
    for (k, e) in expected.iter().enumerate() {
        println!(
            "sensor {k}: mDBC {:.1} Pa, DBC {:.1} Pa, ρ g d {:.1} Pa",
            m.pressures[k], d.pressures[k], e
        );
    }
    // Wall-surface pressure within 1.5 % of ρ g d, next to the corner too. Measured: +1.0 to
    // +1.3 % (mDBC) where DBC reads +0.0 to +1.1 %: the goal of 1 % is NOT reached
    // (docs/validation-history.md); the bound keeps what was measured from getting worse.
    for (k, e) in expected.iter().enumerate() {
        let error = (m.pressures[k] - e) / e;
        assert!(
            error.abs() < 0.015,
            "sensor {k}: {} vs {e} ({:.2} %)",
            m.pressures[k],
            100.0 * error
        );
    }
    // Nearly at rest: the fastest particle is the free-surface one at the wall (the contact
    // line, where ghost nodes lose half their neighbours): 0.075 m/s measured, against 0.014
    // with DBC; bound 7.5 % of sqrt(g H).
    assert!(m.fastest < 0.075 * (9.81 * DEPTH).sqrt(), "{}", m.fastest);
    // Mass exact: particles keep their mass and none is lost.
    assert_eq!(m.fluid_mass.0, m.fluid_mass.1);
    // From a hydrostatic start neither model opens a gap (0.5 dp: the lattice's own).
    assert!(m.bottom_row < 0.6 && d.bottom_row < 0.6);
}

/// Median height, in spacings, of the lowest fluid particle of each floor column of width dp
/// above the floor surface (z = 0), over the columns that hold water (the median leaves out
/// columns where only a splash passes).
fn floor_clearance(positions: &[Vector<f64, 2>], width: f64, dp: f64) -> f64 {
    let columns = (width / dp).round() as usize;
    let mut lowest = vec![f64::INFINITY; columns];
    for x in positions {
        let c = ((x.x / dp) as usize).min(columns - 1);
        lowest[c] = lowest[c].min(x.y);
    }
    let mut wet: Vec<f64> = lowest.into_iter().filter(|z| z.is_finite()).collect();
    wet.sort_by(f64::total_cmp);
    wet[wet.len() / 2] / dp
}

#[test]
fn dbc_opens_a_gap_after_impacts_and_mdbc_does_not() {
    // A 2D dam break (column 0.2 × 0.2 m in a tank 0.6 m long, dp = 0.01 m) runs into the far
    // wall (at about 0.3 s) and back; after 1 s the water's lowest particles are measured
    // against the floor. DBC's boundary densities rise at the impact and, held at ρ ≥ ρ0 by
    // their own continuity equation, keep the water off the wall; mDBC's follow the fluid.
    // Measured at 0.8, 1, 1.2, 1.5 and 2 s: mDBC 0.52, 0.53, 0.52, 0.54, 0.51 dp, DBC 1.67,
    // 1.67, 1.68, 1.70, 1.68 dp — the gap is open by the first second and stays; the test ran
    // to 2 s before (twice the CI time for the same verdict).
    let dp = 0.01;
    let (width, column) = (0.6, 0.2);
    let tank_hi = Vector::from([width, 0.4]);
    let (particles, params) =
        common::tank_scene(dp, Vector::zeros(), Vector::from([column, column]), tank_hi);
    let run = |wall: SphWall<f64, 2>| {
        let kernel = WendlandC2::new(params.smoothing_length()).unwrap();
        let mut solver =
            SphSolver::with_kernel_and_boundary(particles.clone(), params.clone(), kernel, wall)
                .unwrap();
        while solver.time() < 1.0 {
            solver.step().unwrap();
        }
        floor_clearance(solver.fluid_positions(), width, dp)
    };
    let mdbc = ModifiedDynamicBoundary::from_geometry(
        &particles,
        &geometry(tank_hi, vec![], vec![]),
        dp,
        Slip::WallVelocity,
    );
    let m = run(SphWall::Modified(mdbc));
    let d = run(SphWall::Dynamic(DynamicBoundary));
    println!("floor clearance after 1 s (dp): mDBC {m:.3}, DBC {d:.3}");
    // No gap: within 0.6 dp of the floor surface (the lattice starts the water at 0.5 dp).
    assert!(m < 0.6, "mDBC clearance {m} dp");
    // DBC's gap, for contrast.
    assert!(d > m + 0.1, "DBC clearance {d} dp against mDBC's {m}");
}

/// Three boundary layers around the open tank `[0, tank_hi]` and a solid block `[lo, hi]` of
/// boundary particles; returns them and the index of the block's first particle.
fn walls_and_block(
    tank_hi: Vector<f64, 2>,
    (lo, hi): (Vector<f64, 2>, Vector<f64, 2>),
) -> (ParticleSet<f64, 2>, usize) {
    let mut particles = ParticleSet::<f64, 2>::new();
    let walls = particles
        .fill_tank_walls(
            &[ParticleKind::Boundary; 3],
            Vector::zeros(),
            tank_hi,
            DP,
            true,
            1000.0,
        )
        .unwrap();
    particles
        .fill_box(ParticleKind::Boundary, lo, hi, DP, 1000.0)
        .unwrap();
    (particles, walls)
}

#[test]
fn mdbc_keeps_water_at_rest_over_a_sharp_step_in_the_bed() {
    // A step 4 spacings high and 8 long on the tank floor, water 10 spacings deep over it.
    let tank_hi = Vector::from([WIDTH, DEPTH + 4.0 * DP]);
    let step = (Vector::from([0.1, 0.0]), Vector::from([0.26, 4.0 * DP]));
    let (mut particles, _) = walls_and_block(tank_hi, step);
    let mut fluid = ParticleSet::<f64, 2>::new();
    fluid
        .fill_box(
            ParticleKind::Fluid,
            Vector::zeros(),
            Vector::from([WIDTH, DEPTH]),
            DP,
            1000.0,
        )
        .unwrap();
    for i in 0..fluid.len() {
        let x = fluid.positions()[i];
        if !(x.x > step.0.x && x.x < step.1.x && x.y < step.1.y) {
            particles.push(ParticleKind::Fluid, x, fluid.masses()[i]);
        }
    }
    let mut params = SphParameters::new(DP, DEPTH, Vector::repeat(-0.1), Vector::from([0.5, 0.6]));
    params.wall_guard = true;
    for i in 0..particles.len() {
        let x = particles.positions()[i];
        particles.densities_mut()[i] = params.hydrostatic_density((DEPTH - x.y).max(0.0));
    }
    let mdbc = ModifiedDynamicBoundary::from_geometry(
        &particles,
        &geometry(
            tank_hi,
            vec![SolidShape::Cuboid {
                min: step.0,
                max: step.1,
            }],
            vec![],
        ),
        DP,
        Slip::WallVelocity,
    );
    let sensors = [
        (Vector::from([0.18, 4.0 * DP]), Vector::from([0.0, 1.0])),
        (Vector::from([0.1, 0.04]), Vector::from([-1.0, 0.0])),
    ];
    let expected = [9810.0 * (DEPTH - 4.0 * DP), 9810.0 * (DEPTH - 0.04)];
    let r = run_still(particles, params, mdbc, 1.0, &sensors);
    println!(
        "step: fastest {:.4} m/s, pressures {:?} vs {expected:?}",
        r.fastest, r.pressures
    );
    // The contact line moves as in the flat tank (0.084 m/s measured; DBC: 0.006): bound
    // 7.5 % of sqrt(g H), as there.
    assert!(r.fastest < 0.075 * (9.81 * DEPTH).sqrt(), "{}", r.fastest);
    // On the step's top and on its side, in the concave corner's reach: 2 % (one second: the
    // start's acoustic waves average out less than over the tank's two). Measured +1.2 % and
    // +1.1 % (before floor particles under the step's edge were mirrored through the edge,
    // the side read −6 %).
    for (k, e) in expected.iter().enumerate() {
        assert!(
            ((r.pressures[k] - e) / e).abs() < 0.02,
            "sensor {k}: {} vs {e}",
            r.pressures[k]
        );
    }
}

#[test]
fn mdbc_runs_a_gate_that_lifts_and_follows_it_exactly() {
    // A column 0.2 m wide held by a gate 3 spacings thick at x = 0.2; the gate lifts at
    // 1.25 m/s (Aureli's speed) from t = 0, guards on. Without mDBC's density floor at ρ0 a
    // particle of the thin surge goes through the floor at 0.28 s; with it the run completes.
    let tank_hi = Vector::from([0.8, 0.4]);
    let gate = (
        Vector::from([0.2, 0.0]),
        Vector::from([0.2 + 3.0 * DP, 0.4]),
    );
    let (mut particles, gate_first) = walls_and_block(tank_hi, gate);
    let gate_ids: Vec<u32> = (gate_first as u32..particles.len() as u32).collect();
    particles
        .fill_box(
            ParticleKind::Fluid,
            Vector::zeros(),
            Vector::from([0.2, DEPTH]),
            DP,
            1000.0,
        )
        .unwrap();
    let mut params = SphParameters::new(DP, DEPTH, Vector::repeat(-0.1), Vector::from([0.9, 1.5]));
    params.wall_guard = true;
    for i in 0..particles.len() {
        let x = particles.positions()[i];
        let wet = x.x < 0.2 + 3.0 * DP;
        particles.densities_mut()[i] =
            params.hydrostatic_density(if wet { (DEPTH - x.y).max(0.0) } else { 0.0 });
    }
    let start: Vec<(u32, Vector<f64, 2>)> = gate_ids
        .iter()
        .map(|&id| (id, particles.positions()[id as usize]))
        .collect();
    let mdbc = ModifiedDynamicBoundary::from_geometry(
        &particles,
        &geometry(
            tank_hi,
            vec![],
            vec![SolidShape::Cuboid {
                min: gate.0,
                max: gate.1,
            }],
        ),
        DP,
        Slip::WallVelocity,
    );
    let kernel = WendlandC2::new(params.smoothing_length()).unwrap();
    let mut solver = SphSolver::with_kernel_and_boundary(particles, params, kernel, mdbc).unwrap();
    let lift = meshfree::core::motion::LinearMotion::new(Vector::from([0.0, 1.25]), 0.0, f64::MAX);
    solver.set_motion(&gate_ids, lift).unwrap();
    let mut front = 0.0f64;
    while solver.time() < 0.3 {
        solver.step().unwrap();
    }
    let p = solver.particles();
    for i in 0..p.len() {
        if let Some(&(_, x0)) = start.iter().find(|(id, _)| *id == p.ids()[i]) {
            let expected = x0 + Vector::from([0.0, 1.25 * solver.time()]);
            assert!(
                (p.positions()[i] - expected).norm() < 1e-12,
                "gate particle off its path"
            );
        }
        if p.kinds()[i].is_fluid() {
            front = front.max(p.positions()[i].x);
        }
    }
    // The water passes under the lifted gate (0.375 m up at 0.3 s) and runs on.
    println!("front at {front:.3} m after {} steps", solver.steps());
    assert!(front > 0.3, "front {front}");
}

/// A boundary model written outside the solver crates: solids take the Shepard average of
/// their fluid neighbours' densities (a zeroth-order mDBC without geometry), and count their
/// passes in a field (models may carry data).
struct ShepardWall {
    passes: usize,
    last_mean: f64,
}

impl BoundaryModel<f64, 2> for ShepardWall {
    fn name(&self) -> &str {
        "Shepard wall (test)"
    }
    fn layer_kinds(&self, _support: f64, _spacing: f64) -> Vec<ParticleKind> {
        vec![ParticleKind::Boundary; 3]
    }
}

impl SphBoundary<f64, 2> for ShepardWall {
    fn solid_density(&self, _rho0: f64) -> SolidDensity<f64> {
        SolidDensity::Imposed
    }
    fn before_interaction<K: SphKernel<f64, 2>>(
        &mut self,
        kernel: &K,
        pass: SphSolidPass<'_, f64, 2>,
    ) {
        self.passes += 1;
        let support = kernel.support_radius();
        for (i, rho) in pass.solid_densities.iter_mut().enumerate() {
            let (mut weighted, mut weights) = (0.0, 0.0);
            pass.fluid_search.visit_near_point(
                pass.fluid_positions,
                &pass.solid_positions[i],
                &mut |nb| {
                    if nb.distance < support {
                        let w = kernel.value(nb.distance);
                        weighted += pass.fluid_densities[nb.index] * w;
                        weights += w;
                    }
                },
            );
            *rho = if weights > 0.0 {
                (weighted / weights).max(pass.rho0)
            } else {
                pass.rho0
            };
        }
        self.last_mean =
            pass.solid_densities.iter().sum::<f64>() / pass.solid_densities.len() as f64;
    }
}

#[test]
fn a_boundary_model_from_outside_the_library_runs_in_the_solver() {
    let (particles, params, _) = still_tank();
    let kernel = WendlandC2::new(params.smoothing_length()).unwrap();
    let wall = ShepardWall {
        passes: 0,
        last_mean: 0.0,
    };
    let mut solver = SphSolver::with_kernel_and_boundary(particles, params, kernel, wall).unwrap();
    for _ in 0..200 {
        solver.step().unwrap();
    }
    // Two passes per symplectic step, each before its interaction.
    assert_eq!(solver.boundary().passes, 400);
    // The solids hold the densities the model set (above ρ0 where water presses on them).
    let solid_mean = solver.particles().densities()[..solver.solid_count()]
        .iter()
        .sum::<f64>()
        / solver.solid_count() as f64;
    assert!((solid_mean - solver.boundary().last_mean).abs() < 1e-9);
    assert!(solid_mean > 1000.0);
    // And the water stays in the tank, at rest.
    let fastest = solver.particles().velocities()[solver.solid_count()..]
        .iter()
        .map(|v| v.norm())
        .fold(0.0, f64::max);
    assert!(fastest < 0.05 * (9.81 * DEPTH).sqrt(), "{fastest}");
}

/// One step of `particles` in a tank up to `tank_hi` with mDBC at `tension`: the velocity and
/// density of particle `id` after it.
fn one_mdbc_step(
    particles: ParticleSet<f64, 2>,
    params: &SphParameters<f64, 2>,
    tank_hi: Vector<f64, 2>,
    tension: Tension,
    id: u32,
) -> (Vector<f64, 2>, f64) {
    let mdbc = ModifiedDynamicBoundary::from_geometry(
        &particles,
        &geometry(tank_hi, vec![], vec![]),
        DP,
        Slip::WallVelocity,
    )
    .with_wall_tension(tension);
    let kernel = WendlandC2::new(params.smoothing_length()).unwrap();
    let mut solver =
        SphSolver::with_kernel_and_boundary(particles, params.clone(), kernel, mdbc).unwrap();
    solver.step().unwrap();
    let p = solver.particles();
    let i = (0..p.len()).find(|&i| p.ids()[i] == id).unwrap();
    (p.velocities()[i], p.densities()[i])
}

/// The still tank with its water expanded to 0.99 ρ0: negative pressure everywhere, beside
/// walls at ρ0 (p = 0).
fn expanded_still_tank() -> (ParticleSet<f64, 2>, SphParameters<f64, 2>, Vector<f64, 2>) {
    let (mut particles, params, tank_hi) = still_tank();
    for i in 0..particles.len() {
        if particles.kinds()[i].is_fluid() {
            particles.densities_mut()[i] = 990.0;
        }
    }
    (particles, params, tank_hi)
}

/// The id of the fluid particle within a quarter spacing of `(x, y)`.
fn fluid_id_near(particles: &ParticleSet<f64, 2>, x: f64, y: f64) -> u32 {
    let at = Vector::from([x, y]);
    (0..particles.len())
        .find(|&i| {
            particles.kinds()[i].is_fluid() && (particles.positions()[i] - at).norm() < 0.25 * DP
        })
        .map(|i| particles.ids()[i])
        .unwrap()
}

#[test]
fn wall_tension_decides_whether_a_wall_pulls_water_under_tension() {
    // Water expanded to 0.99 ρ0 (negative pressure everywhere) beside a wall at ρ0 (p = 0):
    // with English et al.'s pair law the wall pulls the next particle towards itself; with
    // `Tension::Nowhere` it does not, and only the water behind pulls the particle away. The
    // default (`WhereResolved`) pulls as English et al. do: the water is a resolved body.
    let (particles, params, tank_hi) = expanded_still_tank();
    let probe_id = fluid_id_near(&particles, 0.5 * DP, 0.11);
    let push = |tension: Tension| {
        one_mdbc_step(particles.clone(), &params, tank_hi, tension, probe_id)
            .0
            .x
    };
    let (pulled, free) = (push(Tension::Everywhere), push(Tension::Nowhere));
    let resolved = push(Tension::WhereResolved);
    println!(
        "x-velocity after one step next to the wall: with tension {pulled:.3e}, without {free:.3e}, where resolved {resolved:.3e}"
    );
    // Every ghost node within reach of the particle lies in the water: same sums, to rounding.
    assert!(
        (resolved - pulled).abs() <= 1e-12 * pulled.abs(),
        "{resolved} vs {pulled}"
    );
    // Measured: +0.035 m/s with tension, +0.070 without — the water behind pulls harder
    // than the wall, so the difference is the wall's pull: it must halve the outward speed
    // (bound: a quarter less), and the outward pull itself must be there.
    assert!(free > 0.0 && pulled < 0.75 * free, "{pulled} vs {free}");
}

#[test]
fn a_wall_does_not_pull_a_lone_drop_unless_told_to() {
    // One particle under tension (0.99 ρ0) half a spacing from the surface of the right-hand
    // wall, well above the still water: its ghost nodes see one fluid particle, a singular
    // correction. English et al.'s pair law lets the wall pull it in (how a splash particle
    // crossed the Kleefsman tank's wall at dp 0.05); the default (`WhereResolved`) does not.
    // A taller tank than `still_tank`'s: no ghost node within reach of the drop may see the
    // water below (at 3 dp the walls beside the drop would have resolved ghosts and pull a
    // little: measured 5e-5 m/s).
    let tank_hi = Vector::from([WIDTH, DEPTH + 10.0 * DP]);
    let (mut particles, params) =
        common::tank_scene(DP, Vector::zeros(), Vector::from([WIDTH, DEPTH]), tank_hi);
    let drop = particles.push(
        ParticleKind::Fluid,
        Vector::from([WIDTH - 0.5 * DP, DEPTH + 7.0 * DP]),
        1000.0 * DP * DP,
    );
    particles.densities_mut()[drop as usize] = 990.0;
    let run_drop = |tension: Tension, velocity: Vector<f64, 2>| {
        let mut particles = particles.clone();
        particles.velocities_mut()[drop as usize] = velocity;
        let (v, rho) = one_mdbc_step(particles, &params, tank_hi, tension, drop);
        (v.x, rho)
    };
    let at_rest = Vector::zeros();
    let (pulled, resolved) = (
        run_drop(Tension::Everywhere, at_rest).0,
        run_drop(Tension::WhereResolved, at_rest).0,
    );
    println!("x-velocity of the drop after one step: everywhere {pulled:.3e}, where resolved {resolved:.3e}");
    // Pulled: towards the wall (+x) by p = B((0.99)^7 − 1) ≈ −0.07 B over a spacing
    // (measured 3.4e-2 m/s). Not pulled: the wall pairs' pressure sums are clamped at zero;
    // what is left along x is the artificial viscosity of the drop's fall past the wall
    // particles (measured 3e-7 m/s, 1e-5 of the pull; bound 1e-3 of it).
    assert!(pulled > 1e-2, "{pulled}");
    assert!(resolved.abs() < 1e-3 * pulled, "{resolved}");

    // Leaving the wall at 1 m/s: the continuity sum over the wall stretches the drop (how a
    // lone splash particle sliding off the Kleefsman tank's side wall fell to 0.7 ρ0 at dp
    // 0.04). A wall that may not pull may not stretch either: the density stays 990 exactly
    // (no other neighbour changes it); with tension everywhere it falls.
    let leaving = Vector::from([-1.0, 0.0]);
    let (stretched, kept) = (
        run_drop(Tension::Everywhere, leaving).1,
        run_drop(Tension::WhereResolved, leaving).1,
    );
    println!("density of the drop leaving the wall after one step: everywhere {stretched:.4}, where resolved {kept:.4}");
    assert_eq!(kept, 990.0);
    assert!(stretched < 990.0 - 1e-3, "{stretched}");
}

#[test]
fn a_resolved_wall_does_not_hold_water_that_runs_into_it() {
    // The expanded water of the test above (0.99 ρ0, negative pressure everywhere), moving as
    // a whole at 0.5 m/s towards the left wall or away from it. With English et al.'s pair
    // law the wall pulls the particle beside it either way. Where resolved, it holds the
    // water that leaves it (the sums of `Everywhere`, to rounding: every ghost node within
    // reach lies in the water) but not water that runs into it: the left wall's pairs'
    // negative pressure sums are clamped, and only the water behind pulls the particle
    // (away from the wall). The floor, along which the water slides, still holds it.
    let (particles, params, tank_hi) = expanded_still_tank();
    let probe_id = fluid_id_near(&particles, 0.5 * DP, 0.11);
    let floor_id = fluid_id_near(&particles, 0.21, 0.5 * DP);
    let step = |tension: Tension, vx: f64, id: u32| {
        let mut particles = particles.clone();
        for i in 0..particles.len() {
            if particles.kinds()[i].is_fluid() {
                particles.velocities_mut()[i] = Vector::from([vx, 0.0]);
            }
        }
        one_mdbc_step(particles, &params, tank_hi, tension, id).0
    };
    let leaving = (
        step(Tension::Everywhere, 0.5, probe_id).x - 0.5,
        step(Tension::WhereResolved, 0.5, probe_id).x - 0.5,
    );
    let arriving = (
        step(Tension::Everywhere, -0.5, probe_id).x + 0.5,
        step(Tension::WhereResolved, -0.5, probe_id).x + 0.5,
    );
    let sliding = (
        step(Tension::Everywhere, -0.5, floor_id).y,
        step(Tension::WhereResolved, -0.5, floor_id).y,
    );
    println!(
        "one step beside the left wall, x-velocity change: leaving {:.4e} / {:.4e}, arriving {:.4e} / {:.4e}; on the floor, y-velocity sliding {:.4e} / {:.4e} (everywhere / where resolved)",
        leaving.0, leaving.1, arriving.0, arriving.1, sliding.0, sliding.1
    );
    assert!(
        (leaving.1 - leaving.0).abs() <= 1e-9 * leaving.0.abs(),
        "leaving: {leaving:?}"
    );
    assert!(
        (sliding.1 - sliding.0).abs() <= 1e-9 * sliding.0.abs(),
        "sliding: {sliding:?}"
    );
    // Arriving, the wall's pull (towards −x; 0.035 m/s at rest in the test above) is gone:
    // the change is more positive by at least a quarter of it.
    assert!(arriving.1 > arriving.0 + 0.009, "arriving: {arriving:?}");
}

/// One step of the still tank (water at ρ0 g-hydrostatic, mDBC) with every fluid particle at
/// `velocity`, with or without the Riemann dissipation at walls: the velocity of particle `id`
/// after it.
fn one_riemann_step(velocity: Vector<f64, 2>, walls: bool, id: u32) -> Vector<f64, 2> {
    let (mut particles, mut params, tank_hi) = still_tank();
    for i in 0..particles.len() {
        if particles.kinds()[i].is_fluid() {
            particles.velocities_mut()[i] = velocity;
        }
    }
    params.pressure_dissipation = PressureDissipation::Riemann { eta: 3.0, walls };
    one_mdbc_step(particles, &params, tank_hi, Tension::default(), id).0
}

#[test]
fn riemann_dissipation_at_walls_stops_water_running_in_and_spares_water_sliding_along() {
    // Water moving as a whole at 0.5 m/s. Running into the left wall, the particle beside it
    // is pushed back harder with the wall's share of the Riemann term (its normal is the
    // wall's, the jump u = 2 × 0.5 m/s). Sliding along the floor (normal ⊥ velocity, jump
    // ~ 0), the particle on the floor moves as without it: the drag along the wall that the
    // line-of-centres variant caused (docs/validation-history.md) is not there.
    let (particles, _, _) = still_tank();
    let beside_wall = fluid_id_near(&particles, 0.5 * DP, 0.11);
    let on_floor = fluid_id_near(&particles, 0.21, 0.5 * DP);
    let running_in = Vector::from([-0.5, 0.0]);
    let pushed = one_riemann_step(running_in, true, beside_wall).x
        - one_riemann_step(running_in, false, beside_wall).x;
    let sliding = Vector::from([0.5, 0.0]);
    let (with, without) = (
        one_riemann_step(sliding, true, on_floor),
        one_riemann_step(sliding, false, on_floor),
    );
    let drag = (with - without).norm();
    println!(
        "one step: the wall's Riemann term pushes water running in by {pushed:.3e} m/s; water sliding along the floor changes by {drag:.3e} m/s"
    );
    // Pushed back (+x) by the term's ρ0 min(η u, c0) u = 3 kPa over a spacing for one step:
    // well above the rounding of the comparison (bound 1e-4 m/s).
    assert!(pushed > 1e-4, "{pushed}");
    // Sliding, the only normal jump is the fluid's settling within the step, and the term
    // grows like its square (measured: nothing at all): a thousand times smaller at most.
    assert!(drag < 1e-3 * pushed, "{drag} vs {pushed}");
}

#[test]
fn riemann_dissipation_at_walls_needs_a_model_with_wall_normals() {
    // DBC's particles carry no surface: the solver refuses the option instead of dropping
    // the wall's share silently, and names it.
    let (particles, mut params, _) = still_tank();
    params.pressure_dissipation = PressureDissipation::Riemann {
        eta: 3.0,
        walls: true,
    };
    let kernel = WendlandC2::new(params.smoothing_length()).unwrap();
    let refused =
        SphSolver::with_kernel_and_boundary(particles, params, kernel, DynamicBoundary).err();
    let message = refused.map(|e| e.to_string()).unwrap_or_default();
    assert!(message.contains("Riemann walls"), "{message}");
}
