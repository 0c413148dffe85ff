//! The library as a downstream crate uses it, through the public API only: a new SPH kernel
//! (Wendland C6), a new boundary model (solids take the density of the nearest fluid
//! particle), a user-written probe (the surge front), and a `Vec` of boxed solvers — the scene's
//! SPH, the scene's MPS, and a user's solver that wraps an SPH solver with the new kernel and
//! boundary — each driven by the scene engine (`run_engine`) on the Kleefsman dam break with
//! the scene's own probes and outputs.
//!
//! ```text
//! cargo run --release --features scene --example custom_parts -- [--out out/custom_parts]
//!     [--dp 0.1] [--t-end 0.3]
//! ```
//! `tests/custom_parts.rs` runs it in CI.

use meshfree::core::{
    boxed, BoundaryModel, Checkpoint, DynSolver, ParticleKind, ParticleSet, Probe, ProbeContext,
    SolidDensity, Solver, SphBoundary, SphKernel, SphSolidPass, StepReport,
};
use meshfree::scene::{cases, run_engine, Engine, Method, ProbeSet, RunOptions, RunSummary};
use meshfree::sph::{SphError, SphSolver};
use std::error::Error;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The Wendland C6 kernel in 3D (support `2h`): `W = α (1 − q/2)⁸ (4q³ + 25q²/4 + 4q + 1)`,
/// `q = r/h`, `α = 1365 / (512 π h³)`. Not in the library: written here as a user would.
#[derive(Clone, Copy, Debug)]
pub struct WendlandC6 {
    h: f64,
    alpha: f64,
}

impl WendlandC6 {
    /// The kernel of smoothing length `h`.
    pub fn new(h: f64) -> Self {
        Self {
            h,
            alpha: 1365.0 / (512.0 * std::f64::consts::PI * h.powi(3)),
        }
    }
}

impl SphKernel<f64, 3> for WendlandC6 {
    fn smoothing_length(&self) -> f64 {
        self.h
    }
    fn support_radius(&self) -> f64 {
        2.0 * self.h
    }
    fn normalisation(&self) -> f64 {
        self.alpha
    }
    fn value(&self, r: f64) -> f64 {
        let q = r / self.h;
        if q >= 2.0 {
            return 0.0;
        }
        let u = 1.0 - 0.5 * q;
        self.alpha * u.powi(8) * (((4.0 * q + 6.25) * q + 4.0) * q + 1.0)
    }
    fn derivative(&self, r: f64) -> f64 {
        r * self.gradient_factor(r)
    }
    /// `dW/dr / r = −(11/2) α (1 − q/2)⁷ (4q² + 7q/2 + 1) / h²`, finite at `r = 0`.
    fn gradient_factor(&self, r: f64) -> f64 {
        let q = r / self.h;
        if q >= 2.0 {
            return 0.0;
        }
        let u = 1.0 - 0.5 * q;
        -5.5 * self.alpha * u.powi(7) * ((4.0 * q + 3.5) * q + 1.0) / (self.h * self.h)
    }
}

/// A boundary model written outside the library: each solid particle takes the density of
/// the nearest fluid particle within the kernel's support, never below ρ0 (the wall sees the
/// pressure of the water touching it). It carries data: the passes it ran.
pub struct NearestFluidWall {
    /// Interaction passes corrected so far.
    pub passes: u64,
}

impl BoundaryModel<f64, 3> for NearestFluidWall {
    fn name(&self) -> &str {
        "nearest-fluid wall (custom_parts)"
    }
    /// As many layers as DBC lays down for the kernel's support.
    fn layer_kinds(&self, support: f64, spacing: f64) -> Vec<ParticleKind> {
        vec![ParticleKind::Boundary; (support / spacing).ceil() as usize]
    }
}

impl SphBoundary<f64, 3> for NearestFluidWall {
    fn solid_density(&self, _rho0: f64) -> SolidDensity<f64> {
        SolidDensity::Imposed
    }
    fn before_interaction<K: SphKernel<f64, 3>>(
        &mut self,
        kernel: &K,
        pass: SphSolidPass<'_, f64, 3>,
    ) {
        self.passes += 1;
        let support = kernel.support_radius();
        for (x, rho) in pass
            .solid_positions
            .iter()
            .zip(pass.solid_densities.iter_mut())
        {
            let mut nearest = (support, pass.rho0);
            pass.fluid_search
                .visit_near_point(pass.fluid_positions, x, &mut |nb| {
                    if nb.distance < nearest.0 {
                        nearest = (nb.distance, pass.fluid_densities[nb.index]);
                    }
                });
            *rho = nearest.1.max(pass.rho0);
        }
    }
}

/// A user's probe: the surge front, the smallest x of any fluid particle (the Kleefsman
/// water runs towards x = 0).
pub struct SurgeFront;

impl Probe<f64, 3> for SurgeFront {
    fn columns(&self) -> Vec<String> {
        vec!["front_m".into()]
    }
    fn sample(&mut self, ctx: &ProbeContext<'_, f64, 3>, out: &mut [f64]) {
        let p = ctx.particles;
        out[0] = (0..p.len())
            .filter(|&i| p.kinds()[i].is_fluid())
            .map(|i| p.positions()[i].x)
            .fold(f64::INFINITY, f64::min);
    }
}

/// A user's probe of the clock: the time of the state it samples. Rows are written at exact
/// multiples of the probe interval, linearly interpolated between the steps around them, so
/// this column repeats the row's time.
pub struct StateTime;

impl Probe<f64, 3> for StateTime {
    fn columns(&self) -> Vec<String> {
        vec!["state_time_s".into()]
    }
    fn sample(&mut self, ctx: &ProbeContext<'_, f64, 3>, out: &mut [f64]) {
        out[0] = ctx.time;
    }
}

/// A user's solver that wraps another and keeps the wall time of its steps.
pub struct Timed<S> {
    /// The solver wrapped.
    pub inner: S,
    /// Wall time spent stepping.
    pub stepping: Duration,
}

impl<S: Solver<f64, 3>> Solver<f64, 3> for Timed<S> {
    type Error = S::Error;
    fn name(&self) -> &str {
        "timed SPH, Wendland C6 and a nearest-fluid wall"
    }
    fn time(&self) -> f64 {
        self.inner.time()
    }
    fn steps(&self) -> u64 {
        self.inner.steps()
    }
    fn step(&mut self) -> Result<StepReport<f64>, S::Error> {
        let start = Instant::now();
        let report = self.inner.step();
        self.stepping += start.elapsed();
        report
    }
    fn read_state(&mut self, out: &mut ParticleSet<f64, 3>) -> Result<(), S::Error> {
        self.inner.read_state(out)
    }
    /// The inner solver's context: probes that look for the solver find the inner one.
    fn probe_context(&mut self) -> Result<ProbeContext<'_, f64, 3>, S::Error> {
        self.inner.probe_context()
    }
    fn set_end_time(&mut self, end: Option<f64>) {
        self.inner.set_end_time(end)
    }
    fn end_time(&self) -> Option<f64> {
        self.inner.end_time()
    }
    fn escaped(&self) -> usize {
        self.inner.escaped()
    }
    fn warnings(&self) -> &[String] {
        self.inner.warnings()
    }
    fn checkpoint(&mut self) -> Option<&mut dyn Checkpoint> {
        self.inner.checkpoint()
    }
}

/// What one run of [`run_all`] gave.
pub struct Outcome {
    /// The solver's name.
    pub solver: String,
    /// The run's summary.
    pub summary: RunSummary,
    /// Its output folder.
    pub dir: PathBuf,
}

/// Runs the three solvers on the Kleefsman dam break at spacing `dp` to `t_end`, each into
/// `out/<name>`, with the scene's probes, [`SurgeFront`] and [`StateTime`].
pub fn run_all(out: &Path, dp: f64, t_end: f64) -> Result<Vec<Outcome>, Box<dyn Error>> {
    let scene_for = |method, name: &str| -> Result<_, Box<dyn Error>> {
        let mut scene = cases::kleefsman(method, dp, t_end)?;
        scene.name = name.into();
        scene.output.dir = Some(out.join(name).display().to_string());
        scene.output.snapshot_interval = None;
        scene.output.compare.clear();
        Ok(scene)
    };
    let sph = scene_for(Method::Sph, "sph")?;
    let mps = scene_for(Method::Mps, "mps")?;
    let custom = scene_for(Method::Sph, "custom")?;

    let sph_particles = sph.initial_particles()?;
    let mps_particles = mps.initial_particles()?;
    let custom_particles = custom.initial_particles()?;
    let params = custom.sph_parameters();
    let kernel = WendlandC6::new(params.smoothing_length());
    let inner = SphSolver::with_kernel_and_boundary(
        custom_particles.particles.clone(),
        params,
        kernel,
        NearestFluidWall { passes: 0 },
    )
    .map_err(|e: SphError| Box::new(e) as Box<dyn Error>)?;

    // SPH, MPS and a user's solver, side by side in one Vec.
    let solvers: Vec<Box<dyn DynSolver<f64, 3>>> = vec![
        boxed(sph.sph_solver(&sph_particles)?),
        boxed(mps.mps_solver(&mps_particles)?),
        boxed(Timed {
            inner,
            stepping: Duration::ZERO,
        }),
    ];
    let runs = [
        (sph, sph_particles),
        (mps, mps_particles),
        (custom, custom_particles),
    ];
    let options = RunOptions {
        progress: false,
        ..RunOptions::default()
    };
    let mut outcomes = Vec::new();
    for (solver, (scene, particles)) in solvers.into_iter().zip(runs) {
        let name = solver.name().to_string();
        let mut probes = ProbeSet::new(&scene, &particles)?;
        probes.push(Box::new(SurgeFront));
        probes.push(Box::new(StateTime));
        let engine = Engine::from_solver(solver, name.clone());
        let summary = run_engine(&scene, engine, particles, probes, &options)?;
        outcomes.push(Outcome {
            solver: name,
            summary,
            dir: scene.output_dir(),
        });
    }
    Ok(outcomes)
}

fn main() -> Result<(), Box<dyn Error>> {
    let mut out = PathBuf::from("out/custom_parts");
    let (mut dp, mut t_end) = (0.1, 0.3);
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || args.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--out" => out = PathBuf::from(value()?),
            "--dp" => dp = value()?.parse()?,
            "--t-end" => t_end = value()?.parse()?,
            other => return Err(format!("unknown argument `{other}`").into()),
        }
    }
    for o in run_all(&out, dp, t_end)? {
        let s = &o.summary;
        println!(
            "{}: {} particles, {} steps to t = {:.3} s in {:.2} s ({:.3e} particle-steps/s, {} threads), outputs in {}",
            o.solver,
            s.particles,
            s.steps,
            s.simulated_time_s,
            s.wall_time_s,
            s.particle_steps_per_s,
            s.threads,
            o.dir.display()
        );
    }
    Ok(())
}
