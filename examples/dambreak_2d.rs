//! 2D dam break of Koshizuka & Oka (1996): a 1 m × 2 m water column collapsing in a 4 m long
//! tank. Writes the surge-front position every 0.01 s to `DIR/front.csv`
//! (`time_s,front_x_m`, comparable with `data/koshizuka_oka_1996_front.csv`).
//!
//! ```text
//! cargo run --release --example dambreak_2d -- [--method sph] [--dp 0.02] [--t-end 0.8]
//!     [--out out/dambreak_2d] [--alpha 0.01] [--integrator symplectic|verlet]
//! ```

use meshfree::cases::DamBreak2d;
use meshfree::core::{measure::front_position, BoundaryModel, Vector};
use meshfree::measure::fluid_front;
use meshfree::mps::{MpsParameters, MpsSolver, WallAndDummy};
use meshfree::sph::{DynamicBoundary, Integrator, SphParameters, SphSolver, Viscosity};
use std::error::Error;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

struct Args {
    method: String,
    dp: f64,
    t_end: f64,
    out: PathBuf,
    alpha: f64,
    integrator: Integrator,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        method: "sph".into(),
        dp: 0.02,
        t_end: 0.8,
        out: PathBuf::from("out/dambreak_2d"),
        alpha: 0.01,
        integrator: Integrator::Symplectic,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it
            .next()
            .ok_or_else(|| format!("missing value after {flag}"))?;
        let number = || {
            value
                .parse::<f64>()
                .map_err(|_| format!("{flag}: `{value}` is not a number"))
        };
        match flag.as_str() {
            "--method" => args.method = value.clone(),
            "--dp" => args.dp = number()?,
            "--t-end" => args.t_end = number()?,
            "--out" => args.out = PathBuf::from(&value),
            "--alpha" => args.alpha = number()?,
            "--integrator" => {
                args.integrator = match value.as_str() {
                    "symplectic" => Integrator::Symplectic,
                    "verlet" => Integrator::Verlet { euler_interval: 40 },
                    _ => return Err(format!("--integrator: `{value}` (expected symplectic or verlet)")),
                }
            }
            _ => {
                return Err(format!(
                    "unknown argument {flag} (expected --method, --dp, --t-end, --out, --alpha, --integrator)"
                ))
            }
        }
    }
    if !(args.t_end > 0.0 && args.t_end.is_finite()) {
        return Err(format!("--t-end: {} (expected a time > 0)", args.t_end));
    }
    Ok(args)
}

fn run_sph(args: &Args) -> Result<(), Box<dyn Error>> {
    let case = DamBreak2d::<f64>::koshizuka_oka();
    let boundary = DynamicBoundary;
    let support = 3.0 * args.dp;
    let layers = BoundaryModel::<f64, 2>::layer_kinds(&boundary, support, args.dp);
    let mut particles = case.particles(args.dp, &layers, 1000.0)?;
    let (lo, hi) = case.domain(args.dp, layers.len());
    let mut params = SphParameters::new(args.dp, case.column_height, lo, hi);
    params.viscosity = Viscosity::Artificial { alpha: args.alpha };
    params.integrator = args.integrator;
    for i in 0..particles.len() {
        let depth = case.depth_of_water_above(&particles.positions()[i], args.dp);
        particles.densities_mut()[i] = params.hydrostatic_density(depth);
    }
    let n = particles.len();
    let fluid = particles.count_of(meshfree::core::ParticleKind::Fluid);
    let mut solver = SphSolver::new(particles, params)?;

    std::fs::create_dir_all(&args.out)?;
    let path = args.out.join("front.csv");
    let mut csv = std::io::BufWriter::new(std::fs::File::create(&path)?);
    writeln!(csv, "time_s,front_x_m")?;
    let interval = 0.01;
    let mut next_output = 0.0;
    let started = Instant::now();
    loop {
        if solver.time() >= next_output - 1e-12 {
            let front = front_position(solver.fluid_positions(), solver.fluid_search(), 0)
                .unwrap_or(f64::NAN);
            writeln!(csv, "{:.4},{:.5}", solver.time(), front)?;
            csv.flush()?; // what was written survives a later failure
            next_output += interval;
        }
        if solver.time() >= args.t_end {
            break;
        }
        solver.step()?;
    }
    let wall = started.elapsed().as_secs_f64();
    let steps = solver.steps();
    println!(
        "SPH 2D dam break: {n} particles ({fluid} fluid, {} boundary), dp = {} m, {steps} steps to t = {:.3} s",
        n - fluid,
        args.dp,
        solver.time()
    );
    println!(
        "wall time {wall:.2} s, {:.3e} particle-steps/s on {} threads; front written to {}",
        n as f64 * steps as f64 / wall,
        rayon_threads(),
        path.display()
    );
    Ok(())
}

fn run_mps(args: &Args) -> Result<(), Box<dyn Error>> {
    let case = DamBreak2d::<f64>::koshizuka_oka();
    let boundary = WallAndDummy;
    let mut params_probe = MpsParameters::<2>::new(
        args.dp,
        case.column_height,
        Vector::zeros(),
        Vector::repeat(1.0),
    );
    let layers =
        BoundaryModel::<f64, 2>::layer_kinds(&boundary, params_probe.effective_radius(), args.dp);
    let particles = case.particles(args.dp, &layers, 1000.0)?;
    let (lo, hi) = case.domain(args.dp, layers.len());
    params_probe.domain_min = lo;
    params_probe.domain_max = hi;
    let n = particles.len();
    let fluid = particles.count_of(meshfree::core::ParticleKind::Fluid);
    let mut solver = MpsSolver::new(particles, params_probe)?;

    std::fs::create_dir_all(&args.out)?;
    let path = args.out.join("front.csv");
    let mut csv = std::io::BufWriter::new(std::fs::File::create(&path)?);
    writeln!(csv, "time_s,front_x_m")?;
    let mut next_output = 0.0;
    let mut iterations = 0usize;
    let started = Instant::now();
    loop {
        if solver.time() >= next_output - 1e-12 {
            // The same front definition as SPH's: fluid neighbours within 3 dp.
            let front = fluid_front(solver.particles(), 3.0 * args.dp, 0)?.unwrap_or(f64::NAN);
            writeln!(csv, "{:.4},{:.5}", solver.time(), front)?;
            csv.flush()?;
            next_output += 0.01;
        }
        if solver.time() >= args.t_end {
            break;
        }
        solver.step()?;
        iterations += solver.last_step_info().iterations;
    }
    let wall = started.elapsed().as_secs_f64();
    let steps = solver.steps();
    println!(
        "MPS 2D dam break: {n} particles ({fluid} fluid, {} wall + dummy), l0 = {} m, {steps} steps to t = {:.3} s, {:.1} PPE iterations per step",
        n - fluid,
        args.dp,
        solver.time(),
        iterations as f64 / steps.max(1) as f64
    );
    println!(
        "wall time {wall:.2} s, {:.3e} particle-steps/s on {} threads; front written to {}",
        n as f64 * steps as f64 / wall,
        rayon_threads(),
        path.display()
    );
    Ok(())
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(message) => {
            eprintln!("error: {message}");
            return ExitCode::FAILURE;
        }
    };
    let result = match args.method.as_str() {
        "sph" => run_sph(&args),
        "mps" => run_mps(&args),
        other => Err(format!("--method: `{other}` (expected sph or mps)").into()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
