//! The light run loop (`meshfree::run`, a default feature): a solver built by hand, driven to
//! its end with a library probe and a user's, writing `probes.csv` and VTU snapshots (with their
//! `snapshots.pvd`), in a build without the scene layer — no TOML, plots or geometry crates.
//! The same function runs in f64 and f32 (`--f32`).
//!
//! ```sh
//! cargo run --release --example light_loop -- --out out/light_loop --t-end 1.0
//! ```
//!
//! `tests/light_run.rs` runs it in CI.

use meshfree::cases::DamBreak2d;
use meshfree::kernels::WendlandC2;
use meshfree::prelude::*;
use meshfree::probes::{kernel_fraction, WaveGauge};
use meshfree::run::{RunLoop, RunReport};
use meshfree::sph::{DynamicBoundary, SphParameters, SphSolver};
use std::path::{Path, PathBuf};

/// The water height at x = 0.5 m (a library gauge with the solver's kernel) and the surge
/// front (the largest x of any fluid particle), in the solver's precision.
pub struct GaugeAndFront<T: Real> {
    gauge: WaveGauge<T, 2>,
    kernel: WendlandC2<T, 2>,
    volume: T,
}

impl<T: Real> Probe<T, 2> for GaugeAndFront<T> {
    fn columns(&self) -> Vec<String> {
        vec!["H_m".into(), "front_m".into()]
    }
    fn sample(&mut self, ctx: &ProbeContext<'_, T, 2>, out: &mut [f64]) {
        let p = ctx.particles;
        let fluid = |b: usize| {
            if p.kinds()[b].is_fluid() {
                self.volume
            } else {
                T::zero()
            }
        };
        out[0] = self
            .gauge
            .height(|x| kernel_fraction(&self.kernel, ctx, p.positions(), fluid, x))
            .to_f64();
        out[1] = (0..p.len())
            .filter(|&i| p.kinds()[i].is_fluid())
            .map(|i| p.positions()[i].x.to_f64())
            .fold(f64::NEG_INFINITY, f64::max);
    }
}

/// The 2D Koshizuka–Oka dam break at dp 0.05 (DBC), to `t_end`, through the light loop into
/// `dir`: rows every 0.01 s, a snapshot every 0.05 s. Returns the solver, its particle count and
/// what the loop reports.
pub fn dam_break<T: Real>(
    dir: &Path,
    t_end: f64,
) -> Result<(SphSolver<T, 2>, usize, RunReport), Box<dyn std::error::Error>> {
    let case = DamBreak2d::<T>::koshizuka_oka();
    let dp = T::of(0.05);
    let layers = BoundaryModel::<T, 2>::layer_kinds(&DynamicBoundary, T::of(0.15), dp);
    let mut particles = case.particles(dp, &layers, T::of(1000.0))?;
    let (lo, hi) = case.domain(dp, layers.len());
    let params = SphParameters::new(dp, case.column_height, lo, hi);
    for i in 0..particles.len() {
        let depth = case.depth_of_water_above(&particles.positions()[i], dp);
        particles.densities_mut()[i] = params.hydrostatic_density(depth);
    }
    let n = particles.len();
    let kernel = WendlandC2::<T, 2>::new(params.smoothing_length())?;
    let mut solver =
        SphSolver::with_kernel_and_boundary(particles, params, kernel, DynamicBoundary)?;
    let probe = GaugeAndFront {
        gauge: WaveGauge::new(
            Vector::from([T::of(0.5), T::zero()]),
            T::of(2.2),
            T::of(0.01),
        )?,
        kernel,
        volume: dp * dp,
    };
    let report = RunLoop::new(dir, t_end)?
        .probe(Box::new(probe))
        .probe_every(0.01)?
        .snapshot_every(0.05)?
        .run(&mut solver)?;
    Ok((solver, n, report))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (mut out, mut t_end, mut single) = (PathBuf::from("out/light_loop"), 1.0, false);
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        match flag.as_str() {
            "--out" => out = PathBuf::from(args.next().ok_or("--out needs a folder")?),
            "--t-end" => t_end = args.next().ok_or("--t-end needs seconds")?.parse()?,
            "--f32" => single = true,
            other => return Err(format!("unknown argument `{other}`").into()),
        }
    }
    let (n, report) = if single {
        let (_, n, report) = dam_break::<f32>(&out, t_end)?;
        (n, report)
    } else {
        let (_, n, report) = dam_break::<f64>(&out, t_end)?;
        (n, report)
    };
    println!(
        "{n} particles, {} steps to t = {:.3} s in {:.2} s ({:.3e} particle-steps/s, {} threads): \
         {} rows and {} snapshots in {}",
        report.steps,
        report.time,
        report.wall_s,
        report.particle_steps_per_s,
        rayon::current_num_threads(),
        report.rows,
        report.snapshots,
        out.display()
    );
    Ok(())
}
