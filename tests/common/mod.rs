//! Scene helpers shared by the integration tests.
#![allow(dead_code)]

use meshfree::core::{ParticleKind, ParticleSet, Real, Vector};
use meshfree::mps::MpsParameters;
use meshfree::sph::SphParameters;
use std::path::PathBuf;

/// `data/NAME` of the repository (the measured series, shipped with it; `data/README.md`
/// names their sources), or a panic that says where the data was expected.
pub fn measured_data(name: &str) -> PathBuf {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data")
        .join(name);
    assert!(
        path.exists(),
        "measured data {} is missing from the checkout",
        path.display()
    );
    path
}

/// Reads a two-column CSV with a header into (x, y) pairs.
pub fn read_pairs(path: &std::path::Path) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let mut it = l.split(',').map(|v| v.trim().parse::<f64>().unwrap());
            (it.next().unwrap(), it.next().unwrap())
        })
        .collect()
}

/// A fluid block `[lo, fluid_hi]` in an open tank `[lo, tank_hi]` with DBC walls, densities
/// hydrostatic under the block's free surface (and ρ0 elsewhere).
pub fn tank_scene<T: Real, const D: usize>(
    dp: T,
    lo: Vector<T, D>,
    fluid_hi: Vector<T, D>,
    tank_hi: Vector<T, D>,
) -> (ParticleSet<T, D>, SphParameters<T, D>) {
    let depth = fluid_hi[D - 1] - lo[D - 1];
    let mut particles = ParticleSet::new();
    let rho0 = T::of(1000.0);
    particles
        .fill_box(ParticleKind::Fluid, lo, fluid_hi, dp, rho0)
        .unwrap();
    particles
        .fill_tank_walls(&[ParticleKind::Boundary; 3], lo, tank_hi, dp, true, rho0)
        .unwrap();
    let margin = Vector::repeat(T::of(4.0) * dp);
    let mut domain_hi = tank_hi + margin;
    domain_hi[D - 1] += depth; // room for splashes above an open tank
    let params = SphParameters::new(dp, depth, lo - margin, domain_hi);
    let surface = fluid_hi[D - 1];
    for i in 0..particles.len() {
        let x = particles.positions()[i];
        // Under the block (walls beside it included): hydrostatic; elsewhere at rest density.
        let under = (0..D - 1).all(|k| x[k] <= fluid_hi[k] + T::of(0.5) * dp);
        let depth_i = if under { surface - x[D - 1] } else { T::zero() };
        particles.densities_mut()[i] = params.hydrostatic_density(depth_i);
    }
    (particles, params)
}

/// A fluid block `[0, width]^(D−1) × [0, depth]` filling an open tank with the MPS wall and two
/// dummy layers; the domain leaves a column height of room above for splashes.
pub fn mps_tank<const D: usize>(
    l0: f64,
    width: f64,
    depth: f64,
) -> (ParticleSet<f64, D>, MpsParameters<D>) {
    let lo = Vector::<f64, D>::zeros();
    let mut fluid_hi = Vector::<f64, D>::repeat(width);
    fluid_hi[D - 1] = depth;
    let mut tank_hi = fluid_hi;
    tank_hi[D - 1] = depth + 3.0 * l0;
    let mut particles = ParticleSet::new();
    particles
        .fill_box(ParticleKind::Fluid, lo, fluid_hi, l0, 1000.0)
        .unwrap();
    let layers = [ParticleKind::Wall, ParticleKind::Dummy, ParticleKind::Dummy];
    particles
        .fill_tank_walls(&layers, lo, tank_hi, l0, true, 1000.0)
        .unwrap();
    let margin = Vector::repeat(5.0 * l0);
    let mut domain_hi = tank_hi + margin;
    domain_hi[D - 1] += depth;
    (
        particles,
        MpsParameters::new(l0, depth, lo - margin, domain_hi),
    )
}

/// Compares a simulated front series `(t, x)` (sampled finely, linearly interpolated) with the
/// data points up to `t_max`; asserts every deviation is below `tolerance` and returns the
/// largest one.
pub fn assert_front_follows(
    method: &str,
    front: &[(f64, f64)],
    data: &[(f64, f64)],
    t_max: f64,
    tolerance: f64,
) -> f64 {
    let mut worst = 0.0f64;
    for &(t, x_exp) in data.iter().filter(|(t, _)| *t <= t_max) {
        let k = front.partition_point(|(ts, _)| *ts < t);
        let ((t0, x0), (t1, x1)) = (front[k - 1], front[k]);
        let x = x0 + (x1 - x0) * (t - t0) / (t1 - t0);
        println!(
            "t = {t:.3} s: experiment {x_exp:.3} m, {method} {x:.3} m ({:+.3})",
            x - x_exp
        );
        worst = worst.max((x - x_exp).abs());
        assert!(
            (x - x_exp).abs() < tolerance,
            "{method} front at t = {t}: {x} m vs {x_exp} m"
        );
    }
    println!("largest deviation {worst:.3} m");
    worst
}

/// Waits (at most `timeout`) until the run of `child` has written `dir/checkpoint.state`,
/// kills it with SIGKILL, and resumes it with `meshfree resume dir`; panics with the resumed
/// run's error output if that fails.
pub fn kill_at_checkpoint_and_resume(
    binary: &str,
    mut child: std::process::Child,
    dir: &std::path::Path,
    timeout: std::time::Duration,
) {
    let started = std::time::Instant::now();
    while !dir.join("checkpoint.state").exists() {
        assert!(started.elapsed() < timeout, "no checkpoint in {timeout:?}");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let resumed = std::process::Command::new(binary)
        .args(["resume", dir.to_str().unwrap(), "--quiet"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
}
