//! A column of water at rest in a tank must stay at rest: after 1 s the pressure near the
//! bottom is hydrostatic within 3 %, no fluid particle has crossed a wall and none has moved
//! noticeably; a column released from a non-hydrostatic state comes to rest.

use crate::common;
use meshfree::core::{ParticleKind, Real, Vector};
use meshfree::sph::{DensityDiffusion, SphSolver};

/// The hydrostatic tank in precision `T` (the checks read everything back as f64).
fn hydrostatic<T: Real, const D: usize>(
    dp: f64,
    width: f64,
    depth: f64,
    diffusion: DensityDiffusion<T>,
) {
    let lo = Vector::<T, D>::zeros();
    let mut fluid_hi = Vector::<T, D>::repeat(T::of(width));
    fluid_hi[D - 1] = T::of(depth);
    let mut tank_hi = fluid_hi;
    tank_hi[D - 1] = T::of(depth + 4.0 * dp);
    let (particles, mut params) = common::tank_scene(T::of(dp), lo, fluid_hi, tank_hi);
    params.density_diffusion = diffusion;
    let mut solver = SphSolver::new(particles, params).unwrap();

    // The column must stay at rest: the fastest fluid particle over the run stays below 5 % of
    // the gravity-wave speed sqrt(g H) (a dam break of this depth reaches 2 sqrt(g H)).
    let speed_bound = 0.05 * (9.81 * depth).sqrt();
    let mut fastest = 0.0f64;
    while solver.time().to_f64() < 1.0 {
        solver.step().unwrap();
        let p = solver.particles();
        let v = (0..p.len())
            .filter(|&i| p.kinds()[i].is_fluid())
            .map(|i| p.velocities()[i].norm().to_f64())
            .fold(0.0, f64::max);
        fastest = fastest.max(v);
    }
    assert!(
        fastest < speed_bound,
        "fluid moved at {fastest} m/s (bound {speed_bound})"
    );

    let p = solver.particles();
    let rho_g = 1000.0 * 9.81;
    // Particles of the lowest fluid layer: their mean pressure against ρ0 g (H − z̄).
    let bottom: Vec<usize> = (0..p.len())
        .filter(|&i| p.kinds()[i].is_fluid() && p.positions()[i][D - 1].to_f64() < dp)
        .collect();
    assert!(!bottom.is_empty());
    let mean_p = bottom
        .iter()
        .map(|&i| p.pressures()[i].to_f64())
        .sum::<f64>()
        / bottom.len() as f64;
    let mean_z = bottom
        .iter()
        .map(|&i| p.positions()[i][D - 1].to_f64())
        .sum::<f64>()
        / bottom.len() as f64;
    let expected = rho_g * (depth - mean_z);
    let error = (mean_p - expected) / (rho_g * depth);
    println!(
        "{D}D {diffusion:?}: {} particles, {} steps, bottom p = {mean_p:.1} Pa vs {expected:.1} (error {:.2} % of ρ0 g H), z̄ = {mean_z:.4}",
        p.len(),
        solver.steps(),
        100.0 * error
    );
    assert!(
        error.abs() < 0.03,
        "bottom pressure off by {:.2} %",
        100.0 * error
    );

    // No fluid particle through a wall (the wall faces are the box faces).
    for i in (0..p.len()).filter(|&i| p.kinds()[i] == ParticleKind::Fluid) {
        let x = p.positions()[i].map(|c| c.to_f64());
        for k in 0..D {
            assert!(
                x[k] > 0.0,
                "particle {} crossed the wall at {k} = 0: {x:?}",
                p.ids()[i]
            );
            if k < D - 1 {
                assert!(
                    x[k] < width,
                    "particle {} crossed the wall at {k} = {width}",
                    p.ids()[i]
                );
            }
        }
    }

    println!("   fastest fluid particle {fastest:.4} m/s (bound {speed_bound:.3})");
}

/// A column released from uniform density ρ0 (not hydrostatic) first falls and compresses;
/// the acoustic oscillation that follows must be damped: the kinetic energy over the last
/// 0.2 s of 1 s is below a quarter of its peak.
#[test]
fn kinetic_energy_of_a_released_column_decays() {
    let (dp, width, depth) = (0.02, 0.4, 0.4);
    let lo = Vector::<f64, 2>::zeros();
    let (fluid_hi, tank_hi) = (
        Vector::from([width, depth]),
        Vector::from([width, depth + 4.0 * dp]),
    );
    let (mut particles, params) = common::tank_scene(dp, lo, fluid_hi, tank_hi);
    particles
        .densities_mut()
        .iter_mut()
        .for_each(|rho| *rho = 1000.0);
    let mut solver = SphSolver::new(particles, params).unwrap();
    let mut energies = Vec::new();
    while solver.time() < 1.0 {
        solver.step().unwrap();
        energies.push((solver.time(), solver.kinetic_energy()));
    }
    let peak = energies.iter().map(|e| e.1).fold(0.0, f64::max);
    let late: Vec<f64> = energies
        .iter()
        .filter(|e| e.0 >= 0.8)
        .map(|e| e.1)
        .collect();
    let late = late.iter().sum::<f64>() / late.len() as f64;
    println!("released column: peak KE {peak:.3e} J, mean over the last 0.2 s {late:.3e} J");
    assert!(
        peak > 0.0 && late < 0.25 * peak,
        "KE did not decay: peak {peak:e}, late {late:e}"
    );
}

#[test]
fn hydrostatic_tank_2d() {
    hydrostatic::<f64, 2>(
        0.02,
        0.4,
        0.4,
        DensityDiffusion::MolteniColagrossi { delta: 0.1 },
    );
}

/// The same tank in f32, the precision of the GPU backend and the fast CPU path.
#[test]
fn hydrostatic_tank_2d_f32() {
    hydrostatic::<f32, 2>(
        0.02,
        0.4,
        0.4,
        DensityDiffusion::MolteniColagrossi { delta: 0.1 },
    );
}

#[test]
fn hydrostatic_tank_2d_fourtakas() {
    hydrostatic::<f64, 2>(0.02, 0.4, 0.4, DensityDiffusion::Fourtakas { delta: 0.1 });
}

#[test]
fn hydrostatic_tank_3d() {
    hydrostatic::<f64, 3>(
        0.025,
        0.2,
        0.25,
        DensityDiffusion::MolteniColagrossi { delta: 0.1 },
    );
}
