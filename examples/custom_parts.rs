//! The library as a downstream crate uses it, through the public API only: a new SPH kernel
//! (Wendland C6), two new boundary models (solids take the density of the nearest fluid
//! particle; a repulsive wall of Monaghan & Kajtar 2009 that pushes the fluid through the
//! wall-force hook), a user-written probe (the surge front), and a `Vec` of boxed solvers — the
//! scene's SPH, the scene's MPS, and a user's solver that wraps an SPH solver with the new
//! kernel and boundary — each driven by the scene engine (`run_engine`) on the Kleefsman dam
//! break with the scene's own probes and outputs. The repulsive wall runs the 2D dam break of
//! Koshizuka & Oka next to DBC and mDBC ([`dam_break_walls`]).
//!
//! ```text
//! cargo run --release --features scene --example custom_parts -- [--out out/custom_parts]
//!     [--dp 0.1] [--t-end 0.3]
//! ```
//! `tests/custom_parts.rs` runs it in CI.

use meshfree::boundary::{ModifiedDynamicBoundary, Slip, SphWall, TankBox, WallGeometry};
use meshfree::cases::DamBreak2d;
use meshfree::core::measure::front_position;
use meshfree::core::{
    boxed, BoundaryModel, Checkpoint, DynSolver, Hooked, PairSchedule, ParticleKind, ParticleSet,
    Probe, ProbeContext, SearchHooks, SearchQuery, SolidDensity, Solver, SphBoundary, SphKernel,
    SphSolidPass, SphWallForcePass, StepReport, Vector, WallTension,
};
use meshfree::kernels::WendlandC2;
use meshfree::neighbours::CellList;
use meshfree::scene::{cases, run_engine, Engine, Method, ProbeSet, RunOptions, RunSummary};
use meshfree::sph::{DynamicBoundary, SphError, SphParameters, SphSolver};
use std::error::Error;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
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
/// pressure of the water touching it). It carries data: the passes it ran, shared, so that they
/// can be read after the engine has taken the solver.
pub struct NearestFluidWall {
    /// Interaction passes corrected so far.
    pub passes: Arc<AtomicU64>,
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
        self.passes.fetch_add(1, Ordering::Relaxed);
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

/// The repulsive wall of Monaghan & Kajtar (2009), written outside the library: every solid
/// particle `k` within the kernel's support pushes a fluid particle `a` away along the line
/// between them,
///
/// `a_a += (K / β) · r_ak / |r_ak|² · Φ(|r_ak|) · 2 m_k / (m_a + m_k)`,
///
/// with `Φ = W / W(0)` the run's kernel made dimensionless and β = dp / (wall spacing) = 1 (the
/// walls are laid at the fluid's spacing). The solids hold ρ0 (so their own pressure is 0) and
/// never pull: across the wall act the fluid particle's own pressure (half of what a wall at
/// the fluid's pressure would give) and the repulsion. `K` is set by the still column: at rest
/// the bottom row, one spacing above the first wall layer, carries the column's weight,
/// `g H / dp` per unit mass, and the repulsion gives the half that the solids' zero pressure
/// does not ([`MonaghanKajtarWall::for_water`]); a `K` of the order of the front's `v² = 2 g H`
/// (Monaghan & Kajtar's rule of thumb) lifts the bottom row at the start and runs the front
/// 0.4 m ahead at 0.3 s.
pub struct MonaghanKajtarWall {
    /// `K` (m²/s²).
    pub k: f64,
    /// Interaction passes (density passes before each interaction).
    pub passes: u64,
    /// Force passes (after each interaction).
    pub pushes: u64,
    /// The largest acceleration it added to one fluid particle (m/s²).
    pub largest_push: f64,
}

impl MonaghanKajtarWall {
    /// The wall that holds still water `height` m deep under gravity `g` at rest: `K` such that
    /// the repulsion on a fluid particle one spacing `dp` above a lattice wall of `layers`
    /// layers is `g H / (2 dp)`, with the run's `kernel`.
    pub fn for_water<K: SphKernel<f64, 2>>(
        kernel: &K,
        dp: f64,
        layers: usize,
        height: f64,
        g: f64,
    ) -> Self {
        // Σ over the wall's particles (i dp, −j dp) of Φ(r) · (j dp / r) / r, times dp: the
        // vertical repulsion per unit K, in 1/dp.
        let (support, w0) = (kernel.support_radius(), kernel.value(0.0));
        let reach = (support / dp).ceil() as i64;
        let mut per_k = 0.0;
        for i in -reach..=reach {
            for j in 1..=layers as i64 {
                let r = dp * ((i * i + j * j) as f64).sqrt();
                if r < support {
                    per_k += kernel.value(r) / w0 * (j as f64 * dp / r) / r * dp;
                }
            }
        }
        Self {
            k: g * height / (2.0 * per_k),
            passes: 0,
            pushes: 0,
            largest_push: 0.0,
        }
    }
}

impl BoundaryModel<f64, 2> for MonaghanKajtarWall {
    fn name(&self) -> &str {
        "Monaghan-Kajtar repulsive wall (custom_parts)"
    }
    /// As many layers as the kernel reaches, like DBC: the fluid's kernel sums see a full
    /// neighbourhood at the wall.
    fn layer_kinds(&self, support: f64, spacing: f64) -> Vec<ParticleKind> {
        vec![ParticleKind::Boundary; (support / spacing - 1e-6).ceil() as usize]
    }
}

impl SphBoundary<f64, 2> for MonaghanKajtarWall {
    fn solid_density(&self, _rho0: f64) -> SolidDensity<f64> {
        SolidDensity::Imposed
    }
    fn wall_tension(&self) -> WallTension {
        WallTension::Nowhere
    }
    fn before_interaction<K: SphKernel<f64, 2>>(&mut self, _k: &K, pass: SphSolidPass<'_, f64, 2>) {
        self.passes += 1;
        pass.solid_densities.fill(pass.physics.rho0);
    }
    fn pushes_fluid(&self) -> bool {
        true
    }
    fn push_fluid<K: SphKernel<f64, 2>>(&mut self, kernel: &K, pass: SphWallForcePass<'_, f64, 2>) {
        self.pushes += 1;
        let (support, w0, beta) = (kernel.support_radius(), kernel.value(0.0), 1.0);
        for (a, acceleration) in pass.fluid_accelerations.iter_mut().enumerate() {
            let m_a = pass.fluid_masses[a];
            let mut push = Vector::<f64, 2>::zeros();
            pass.solid_search.visit_near_point(
                pass.solid_positions,
                &pass.fluid_positions[a],
                &mut |nb| {
                    let r = nb.distance;
                    if r > 0.0 && r < support {
                        let m_k = pass.solid_masses[nb.index];
                        let shape = kernel.value(r) / w0;
                        push +=
                            nb.offset * (self.k / beta * shape / (r * r) * 2.0 * m_k / (m_a + m_k));
                    }
                },
            );
            self.largest_push = self.largest_push.max(push.norm());
            *acceleration += push;
        }
    }
}

/// One wall model's run of the 2D dam break ([`dam_break_walls`]).
pub struct WallRun {
    /// The wall model.
    pub wall: &'static str,
    /// The surge front `(t, x)` every 0.01 s (the farthest connected fluid particle).
    pub front: Vec<(f64, f64)>,
    /// Fluid particles at the start and at the end.
    pub fluid: (usize, usize),
    /// The lowest fluid particle's height above the floor's surface at the end (m).
    pub lowest: f64,
    /// For the repulsive wall: its passes, force passes and largest push (m/s²).
    pub repulsion: Option<(u64, u64, f64)>,
    /// For the counted search: its neighbour queries and rebuilds.
    pub search: Option<(u64, u64)>,
    /// Steps taken.
    pub steps: u64,
}

/// A user's search hooks: counts the queries of particles' neighbours and the rebuilds of the
/// search they wrap (a [`Hooked`] cell list: every query still goes to the cell list's own
/// fast path).
#[derive(Default)]
pub struct QueryCounter {
    /// Queries of a particle's neighbours (all, within a radius, or forward).
    pub queries: AtomicU64,
    /// Rebuilds.
    pub rebuilds: u64,
}

impl<const D: usize> SearchHooks<f64, D> for QueryCounter {
    fn before_update(&mut self, _positions: &[Vector<f64, D>]) {
        self.rebuilds += 1;
    }
    fn on_query(&self, query: SearchQuery) {
        if query != SearchQuery::NearPoint {
            self.queries.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// The 2D dam break of Koshizuka & Oka (a 1 m × 2 m column in a 4 m tank) at spacing `dp` to
/// `t_end`, with DBC, mDBC and [`MonaghanKajtarWall`], each from the particles its own
/// `layer_kinds` asks for, and DBC again with its fluid's cell list wrapped in a
/// [`QueryCounter`].
pub fn dam_break_walls(dp: f64, t_end: f64) -> Result<Vec<WallRun>, Box<dyn Error>> {
    let case = DamBreak2d::koshizuka_oka();
    let setup = |model: &dyn BoundaryModel<f64, 2>| -> Result<_, Box<dyn Error>> {
        let support = 3.0 * dp; // Wendland C2 with h = 1.5 dp
        let layers = model.layer_kinds(support, dp);
        let mut particles = case.particles(dp, &layers, 1000.0)?;
        let (lo, hi) = case.domain(dp, layers.len());
        let params = SphParameters::new(dp, case.column_height, lo, hi);
        for i in 0..particles.len() {
            let depth = case.depth_of_water_above(&particles.positions()[i], dp);
            particles.densities_mut()[i] = params.hydrostatic_density(depth);
        }
        let kernel = WendlandC2::new(params.smoothing_length())?;
        Ok((particles, params, kernel))
    };
    fn run<B: SphBoundary<f64, 2>, S: PairSchedule<f64, 2>>(
        wall: &'static str,
        mut solver: SphSolver<f64, 2, WendlandC2<f64, 2>, B, S>,
        t_end: f64,
        repulsion: impl Fn(&B) -> Option<(u64, u64, f64)>,
        counted: impl Fn(&S) -> Option<(u64, u64)>,
    ) -> Result<WallRun, Box<dyn Error>> {
        let fluid_before = solver.fluid_positions().len();
        let mut front = Vec::new();
        let mut next = 0.0;
        while solver.time() < t_end {
            if solver.time() >= next {
                let x = front_position(solver.fluid_positions(), solver.fluid_search(), 0)
                    .unwrap_or(f64::NAN);
                front.push((solver.time(), x));
                next += 0.01;
            }
            solver.step()?;
        }
        let lowest = solver
            .fluid_positions()
            .iter()
            .map(|x| x.y)
            .fold(f64::INFINITY, f64::min);
        Ok(WallRun {
            wall,
            front,
            fluid: (fluid_before, solver.fluid_positions().len()),
            lowest,
            repulsion: repulsion(solver.boundary()),
            search: counted(solver.fluid_search()),
            steps: solver.steps(),
        })
    }
    let mut runs = Vec::new();
    let (particles, params, kernel) = setup(&DynamicBoundary)?;
    let dbc = SphSolver::with_kernel_and_boundary(particles, params, kernel, DynamicBoundary)?;
    runs.push(run("DBC", dbc, t_end, |_| None, |_| None)?);

    let (particles, params, kernel) = setup(&DynamicBoundary)?;
    let tank = WallGeometry {
        tank: Some(TankBox {
            min: Vector::zeros(),
            max: Vector::from([case.tank_length, case.tank_height]),
            open_top: true,
        }),
        solids: vec![],
        moving_solids: vec![],
    };
    let mdbc = ModifiedDynamicBoundary::from_geometry(&particles, &tank, dp, Slip::WallVelocity);
    let mdbc =
        SphSolver::with_kernel_and_boundary(particles, params, kernel, SphWall::Modified(mdbc))?;
    runs.push(run("mDBC", mdbc, t_end, |_| None, |_| None)?);

    let kernel = WendlandC2::<f64, 2>::new(1.5 * dp)?;
    let layers =
        BoundaryModel::<f64, 2>::layer_kinds(&DynamicBoundary, kernel.support_radius(), dp).len();
    let wall = MonaghanKajtarWall::for_water(&kernel, dp, layers, case.column_height, 9.81);
    let (particles, params, kernel) = setup(&wall)?;
    let mk = SphSolver::with_kernel_and_boundary(particles, params, kernel, wall)?;
    runs.push(run(
        "Monaghan-Kajtar",
        mk,
        t_end,
        |w: &MonaghanKajtarWall| Some((w.passes, w.pushes, w.largest_push)),
        |_| None,
    )?);

    // DBC again, its fluid found by the cell list the solver would build, wrapped.
    let (particles, params, kernel) = setup(&DynamicBoundary)?;
    let radius = kernel.support_radius() + params.neighbour_skin;
    let cells = CellList::with_subdivision(
        params.domain_min,
        params.domain_max,
        radius,
        params.cells_per_support as usize,
    )?;
    let search = Hooked::new(cells, QueryCounter::default());
    let counted = SphSolver::with_search(particles, params, kernel, DynamicBoundary, search)?;
    runs.push(run(
        "DBC, counted search",
        counted,
        t_end,
        |_| None,
        |s: &Hooked<CellList<f64, 2>, QueryCounter>| {
            let hooks = s.hooks();
            Some((hooks.queries.load(Ordering::Relaxed), hooks.rebuilds))
        },
    )?);
    Ok(runs)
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
    /// The user's wall model's passes (the user's solver only).
    pub wall_passes: Option<u64>,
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
    let params = custom.sph_parameters();
    let kernel = WendlandC6::new(params.smoothing_length());
    let passes = Arc::new(AtomicU64::new(0));
    let wall = NearestFluidWall {
        passes: passes.clone(),
    };
    // The layers the user's wall asks for, for the user's kernel.
    let custom_particles = custom.initial_particles_with(&wall, kernel.support_radius())?;
    let inner = SphSolver::with_kernel_and_boundary(
        custom_particles.particles.clone(),
        params,
        kernel,
        wall,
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
        let custom = outcomes.len() == 2;
        outcomes.push(Outcome {
            solver: name,
            summary,
            dir: scene.output_dir(),
            wall_passes: custom.then(|| passes.load(Ordering::Relaxed)),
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
    for r in dam_break_walls(0.05, 0.62)? {
        let (t, x) = r.front.last().copied().unwrap_or((0.0, f64::NAN));
        println!(
            "2D dam break, {}: front {x:.3} m at t = {t:.2} s, fluid {} → {}, lowest {:.4} m, \
             {} steps{}",
            r.wall,
            r.fluid.0,
            r.fluid.1,
            r.lowest,
            r.steps,
            r.repulsion.map_or(String::new(), |(p, f, a)| format!(
                ", {p} passes, {f} force passes, largest push {a:.1} m/s²"
            )) + &r.search.map_or(String::new(), |(q, b)| format!(
                ", {q} neighbour queries, {b} rebuilds"
            ))
        );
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
