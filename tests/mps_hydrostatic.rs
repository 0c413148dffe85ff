//! MPS hydrostatic tank: after the column settles, the pressure of the wall particles at depth
//! d (their mean over the last quarter of the run) is within 5 % of ρ g d, and no particle
//! crosses a wall.

use crate::common;
use meshfree::core::ParticleKind;
use meshfree::mps::{MpsParameters, MpsSolver, SourceTerm, TimeStep};

/// Runs the tank and returns the worst relative error of the side walls' mean pressures, and
/// the worst RMS of their step-by-step deviation from ρ g d (relative): the noise.
fn hydrostatic<const D: usize>(
    l0: f64,
    width: f64,
    depth: f64,
    t_end: f64,
    configure: impl Fn(&mut MpsParameters<D>),
) -> (f64, f64) {
    let (particles, mut params) = common::mps_tank::<D>(l0, width, depth);
    configure(&mut params);
    let mut solver = MpsSolver::new(particles, params).unwrap();
    // MPS pressures fluctuate from step to step; wall pressures are read as their mean over the
    // last quarter of the run (by particle id: the order changes with every sort).
    let mut iterations = 0;
    let mut sums = std::collections::HashMap::<u32, (f64, f64, usize)>::new();
    while solver.time() < t_end {
        solver.step().unwrap();
        iterations += solver.last_step_info().iterations;
        if solver.time() >= 0.75 * t_end {
            let p = solver.particles();
            for i in (0..p.len()).filter(|&i| p.kinds()[i] == ParticleKind::Wall) {
                let entry = sums.entry(p.ids()[i]).or_insert((0.0, 0.0, 0));
                entry.0 += p.pressures()[i];
                entry.1 += p.pressures()[i] * p.pressures()[i];
                entry.2 += 1;
            }
        }
    }
    let p = solver.particles();
    // MPS imposes P = 0 on the surface particles, so depth is measured from them: the mean
    // height of the fluid particles flagged as surface (their centres sit l0/2 below the water
    // surface of the initial lattice, where a continuum would have P = ρ g l0/2).
    let surface: Vec<f64> = (0..p.len())
        .filter(|&i| p.kinds()[i].is_fluid() && solver.surface_flags()[i])
        .map(|i| p.positions()[i][D - 1])
        .collect();
    let surface_z = surface.iter().sum::<f64>() / surface.len() as f64;
    println!(
        "{D}D: surface particles at z = {surface_z:.4} (initial top layer {:.4})",
        depth - 0.5 * l0
    );
    // Wall particles of the side walls (first layer, x just below 0) between 20 % and 80 % of
    // the depth, against ρ g d.
    let mut worst = 0.0f64;
    let mut noise = 0.0f64;
    let mut checked = 0;
    for i in 0..p.len() {
        let x = p.positions()[i];
        if p.kinds()[i] != ParticleKind::Wall || x[0] > 0.0 {
            continue;
        }
        let d = surface_z - x[D - 1];
        if d < 0.2 * depth || d > 0.8 * depth {
            continue;
        }
        let expected = 1000.0 * 9.81 * d;
        let (sum, squares, count) = sums[&p.ids()[i]];
        let pressure = sum / count as f64;
        // Mean of (P − expected)² = mean P² − 2 expected mean P + expected².
        let mean_square = squares / count as f64 - 2.0 * expected * pressure + expected * expected;
        noise = noise.max(mean_square.max(0.0).sqrt() / expected);
        let error = (pressure - expected) / expected;
        if std::env::var_os("MPS_DEBUG").is_some() {
            println!(
                "wall z={:.3} p={pressure:.1} expected {expected:.1}",
                x[D - 1]
            );
        }
        worst = worst.max(error.abs());
        checked += 1;
    }
    println!(
        "{D}D: {} particles, {} steps, mean {:.1} PPE iterations, worst wall pressure error {:.2} % over {checked} wall particles",
        p.len(),
        solver.steps(),
        iterations as f64 / solver.steps() as f64,
        100.0 * worst
    );
    assert!(checked > 0);
    // Crossing a wall: passing the centres of its first particle layer (l0/2 outside the face).
    // (Measured: the lowest fluid coordinate stays 0.006 m inside the face in 2D and 3D.)
    let mut deepest = f64::INFINITY;
    for i in (0..p.len()).filter(|&i| p.kinds()[i].is_fluid()) {
        let x = p.positions()[i];
        for k in 0..D {
            deepest = deepest.min(x[k]);
            assert!(
                x[k] > -0.5 * l0,
                "fluid particle {} through the wall: {x:?}",
                p.ids()[i]
            );
            if k < D - 1 {
                assert!(
                    x[k] < width + 0.5 * l0,
                    "fluid particle {} through the wall: {x:?}",
                    p.ids()[i]
                );
            }
        }
    }
    println!(
        "{D}D: lowest fluid coordinate {deepest:.5} m (wall face at 0, wall layer at {:.4})",
        -0.5 * l0
    );
    (worst, noise)
}

#[test]
fn hydrostatic_tank_2d() {
    let (worst, _) = hydrostatic::<2>(0.02, 0.4, 0.4, 1.0, |_| {});
    assert!(worst < 0.05, "wall pressure off by {:.2} %", 100.0 * worst);
}

#[test]
fn hydrostatic_tank_3d() {
    let (worst, _) = hydrostatic::<3>(0.025, 0.2, 0.25, 1.5, |_| {});
    assert!(worst < 0.05, "wall pressure off by {:.2} %", 100.0 * worst);
}

/// The source terms across the time step: a 2D tank at CFL 0.05, 0.2 and 0.4 (the cap
/// `max_dt` scaled with it, or it would hide the Courant number). Measured (l0 = 0.02 m, 0.4 m
/// deep, last quarter of 1 s; mean error / step-by-step noise of the side-wall pressures):
///
/// | source | CFL 0.05 | 0.2 | 0.4 |
/// |---|---|---|---|
/// | Eq. (13) | 2.7 % / 12.4 % | 1.4 % / 5.1 % | 1.4 % / 11.2 % |
/// | higher order | 2.3 % / 3.1 % | 2.9 % / 5.7 % | 1.9 % / 43.7 % |
/// | error-compensating | 2.4 % / 3.0 % | 2.9 % / 4.8 % | 1.0 % / 41.8 % |
/// | mixed (Tanaka & Masunaga) | 1.6 % / 4.5 % | 0.8 % / 3.9 % | 1.7 % / 3.3 % |
///
/// Every mean is within 3.5 % of ρ g d (d from MPS's own surface particles; 3.5 % is the
/// measured worst with room for rounding-level changes, and fails a tank that sinks or
/// boils). The higher-order sources remove the 1/Δt² noise at small steps: at CFL 0.05 their
/// noise must be under half of Eq. (13)'s (measured a quarter), which fails a source term that
/// is not used or has the wrong sign. At CFL 0.4 they are noisier than Eq. (13): the paper's
/// source stays the library's default (docs/stability.md). The mixed source keeps Eq. (13)'s
/// density term and adds the divergence term: its noise must stay below Eq. (13)'s at every
/// step (measured 0.30–0.76 of it), which fails a mixed source whose divergence term is lost
/// or whose density term takes over.
#[test]
fn source_terms_across_the_time_step() {
    let mut noise_at_small_steps = Vec::new();
    let mut eq13_noise = Vec::new();
    for source in [
        SourceTerm::NumberDensity,
        SourceTerm::HigherOrder,
        SourceTerm::ErrorCompensating,
        SourceTerm::Mixed,
    ] {
        for cfl in [0.05, 0.2, 0.4] {
            let (worst, noise) = hydrostatic::<2>(0.02, 0.4, 0.4, 1.0, |p| {
                p.source = source;
                if let TimeStep::Cfl { max_dt, .. } = p.time_step {
                    p.time_step = TimeStep::Cfl {
                        cfl,
                        max_dt: max_dt * cfl / 0.2,
                    };
                }
            });
            println!(
                "{source:?} at CFL {cfl}: mean error {:.2} %, noise {:.2} %",
                100.0 * worst,
                100.0 * noise
            );
            assert!(
                worst < 0.035,
                "{source:?} at CFL {cfl}: wall pressure off by {:.2} %",
                100.0 * worst
            );
            match source {
                SourceTerm::NumberDensity => eq13_noise.push(noise),
                SourceTerm::Mixed => {
                    let standard =
                        eq13_noise[[0.05, 0.2, 0.4].iter().position(|&c| c == cfl).unwrap()];
                    assert!(
                        noise < standard,
                        "mixed source at CFL {cfl}: noise {noise} against Eq. (13)'s {standard}"
                    );
                }
                _ => {}
            }
            if cfl == 0.05 && source != SourceTerm::Mixed {
                noise_at_small_steps.push(noise);
            }
        }
    }
    let standard = noise_at_small_steps[0];
    for noise in &noise_at_small_steps[1..] {
        assert!(
            *noise < 0.5 * standard,
            "noise at CFL 0.05: {noise} against Eq. (13)'s {standard}"
        );
    }
}
