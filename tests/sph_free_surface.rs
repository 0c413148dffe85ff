//! The free-surface pressure floor (`FreeSurfacePressure::NonNegative`): which particles it
//! finds at the free surface, and that those, and only those, lose their tension.

use crate::common;
use meshfree::cases::DamBreak2d;
use meshfree::core::{measure::front_position, ParticleKind, Vector};
use meshfree::sph::{FreeSurfacePressure, SphError, SphParameters, SphSolver};

/// A 2D column 0.3 m wide and 0.2 m deep at dp 0.01 in a DBC tank, one step taken.
fn column(
    rule: FreeSurfacePressure<f64>,
    density_factor: f64,
) -> SphSolver<f64, 2, meshfree::kernels::WendlandC2<f64, 2>> {
    let dp = 0.01;
    let lo = Vector::<f64, 2>::zeros();
    let (mut particles, mut params) =
        common::tank_scene(dp, lo, Vector::from([0.3, 0.2]), Vector::from([0.3, 0.24]));
    for i in 0..particles.len() {
        if particles.kinds()[i] == ParticleKind::Fluid {
            particles.densities_mut()[i] *= density_factor;
        }
    }
    params.free_surface_pressure = rule;
    let mut solver = SphSolver::new(particles, params).unwrap();
    solver.step().unwrap();
    solver
}

/// The divergence of position finds the free surface and nothing else: every particle of the
/// top layer is flagged (its `∇·r` is about 1.2 of the bulk's 2, below the threshold 1.5), and
/// no particle farther than one support (3 dp) plus a layer below the surface is, walls
/// included (their particles complete the neighbourhood, so the bottom and the side walls are
/// not mistaken for a surface). A wrong sign, a missing solid sum or a wrong threshold fails.
#[test]
fn the_divergence_of_position_finds_the_free_surface_and_only_it() {
    let solver = column(FreeSurfacePressure::non_negative(2), 1.0);
    let p = solver.particles();
    let flags = solver.free_surface();
    let solids = p.len() - flags.len();
    assert!(solids > 0 && !flags.is_empty());
    let (mut top, mut top_flagged, mut deep, mut deep_flagged) = (0, 0, 0, 0);
    for (k, &flag) in flags.iter().enumerate() {
        let i = solids + k;
        assert!(
            p.kinds()[i].is_fluid(),
            "free-surface flags follow the solids"
        );
        let z = p.positions()[i][1];
        if z > 0.2 - 0.01 {
            top += 1;
            top_flagged += flag as usize;
        } else if z < 0.2 - 0.04 {
            deep += 1;
            deep_flagged += flag as usize;
        }
    }
    println!("top layer {top_flagged}/{top} flagged, deep {deep_flagged}/{deep}");
    assert_eq!(
        top_flagged, top,
        "every top-layer particle is at the free surface"
    );
    assert_eq!(deep_flagged, 0, "no particle below the surface's reach is");
}

/// Water stretched 1 % below ρ0 everywhere (the equation of state gives −5 to −8 kPa): with
/// the floor, the particles at the free surface carry exactly 0 and the rest keep the
/// equation of state's tension; without it no particle is floored (the control, so that a floor
/// applied everywhere, or nowhere, fails).
#[test]
fn only_free_surface_particles_lose_their_tension() {
    let floored = column(FreeSurfacePressure::non_negative(2), 0.99);
    let p = floored.particles();
    let flags = floored.free_surface();
    let solids = p.len() - flags.len();
    let (mut at_surface, mut in_bulk) = (0, 0);
    for (k, &flag) in flags.iter().enumerate() {
        let pressure = p.pressures()[solids + k];
        if flag {
            assert_eq!(pressure, 0.0, "a free-surface particle keeps no tension");
            at_surface += 1;
        } else {
            assert!(
                pressure < -100.0,
                "a bulk particle keeps its tension: {pressure} Pa"
            );
            in_bulk += 1;
        }
    }
    assert!(
        at_surface >= 25 && in_bulk > 4 * at_surface,
        "{at_surface} / {in_bulk}"
    );

    let unbounded = column(FreeSurfacePressure::Unbounded, 0.99);
    assert!(
        unbounded.free_surface().is_empty(),
        "nothing is computed unless asked"
    );
    let p = unbounded.particles();
    let fluid_in_tension = (0..p.len())
        .filter(|&i| p.kinds()[i].is_fluid() && p.pressures()[i] < -100.0)
        .count();
    assert_eq!(
        fluid_in_tension,
        at_surface + in_bulk,
        "every fluid particle in tension"
    );
}

/// The 2D dam break of `sph_solver.rs` at dp 0.04, with and without the floor: the floor acts
/// at the surface only, so the front may not move by more than 0.1 m (2.5 dp) at any of Koshizuka
/// & Oka's times to 0.6 s (measured: the floored front ahead by 0.001 m at 0.09 s growing to
/// 0.076 m at 0.59 s: the tip's thin layer no longer holds back on tension), and no particle is
/// lost or trips the density guard. Against the data, whose front starts late behind its gate
/// (see `sph_solver.rs`), the floored front leads by up to 0.28 m (at 0.41 and 0.50 s) where
/// the unbounded one leads by up to 0.22 m: past that test's 0.25 m, so it is not asserted here.
#[test]
fn the_floor_moves_the_dam_break_front_by_less_than_a_tenth_of_a_metre() {
    let data = common::read_pairs(&common::measured_data("koshizuka_oka_1996_front.csv"));
    let case = DamBreak2d::koshizuka_oka();
    let dp = 0.04;
    let front_with = |rule: FreeSurfacePressure<f64>| {
        let mut particles = case
            .particles(dp, &[ParticleKind::Boundary; 3], 1000.0)
            .unwrap();
        let (lo, hi) = case.domain(dp, 3);
        let mut params = SphParameters::new(dp, case.column_height, lo, hi);
        params.free_surface_pressure = rule;
        for i in 0..particles.len() {
            let depth = case.depth_of_water_above(&particles.positions()[i], dp);
            particles.densities_mut()[i] = params.hydrostatic_density(depth);
        }
        let count = particles.len();
        let mut solver = SphSolver::new(particles, params).unwrap();
        let mut front = Vec::new();
        let mut k = 0;
        while k < data.len() && data[k].0 <= 0.6 {
            solver.set_end_time(Some(data[k].0));
            while solver.time() < data[k].0 {
                solver.step().unwrap();
            }
            front.push(front_position(solver.fluid_positions(), solver.fluid_search(), 0).unwrap());
            k += 1;
        }
        assert_eq!(solver.particles().len(), count);
        front
    };
    let floored = front_with(FreeSurfacePressure::non_negative(2));
    let unbounded = front_with(FreeSurfacePressure::Unbounded);
    let mut worst = 0.0f64;
    for ((t, x_data), (a, b)) in data.iter().zip(floored.iter().zip(&unbounded)) {
        println!(
            "t = {t:.3} s: data {x_data:.3} m, floored {a:.3} m, unbounded {b:.3} m ({:+.3})",
            a - b
        );
        worst = worst.max((a - b).abs());
    }
    assert!(worst < 0.1, "the floor moved the front by {worst} m");
}

/// A threshold outside `(0, D]` is refused naming it (0 would flag nothing, above `D` every
/// particle of a full neighbourhood).
#[test]
fn a_divergence_threshold_out_of_range_is_refused_by_name() {
    for bad in [0.0, -1.0, 2.5, f64::NAN] {
        let mut params = SphParameters::<f64, 2>::new(
            0.01,
            0.2,
            Vector::from([-1.0, -1.0]),
            Vector::from([1.0, 1.0]),
        );
        params.free_surface_pressure = FreeSurfacePressure::NonNegative {
            divergence_threshold: bad,
        };
        match params.validate() {
            Err(e @ SphError::Parameter(_)) => {
                assert!(e.to_string().contains("divergence_threshold"), "{e}")
            }
            other => panic!("threshold {bad}: {other:?}"),
        }
    }
}
