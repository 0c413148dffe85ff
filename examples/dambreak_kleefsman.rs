//! Case 1 of the reference paper: the MARIN dam break with a box (Kleefsman et al. 2005,
//! J. Comput. Phys. 206, 363–393), with the gauges H1–H4 and the pressure sensors P1–P8. Writes
//! `DIR/probes.csv` (`time_s,H1_m,…,H4_m,P1_Pa,…,P8_Pa`), `DIR/summary.json` and PNG plots of
//! H2, H4, P1 and P3 against the experiment. The same scene is `scenes/kleefsman.toml`.
//!
//! ```text
//! cargo run --release --features scene --example dambreak_kleefsman -- [--method sph|mps] [--dp 0.05]
//!     [--t-end 6] [--out out/kleefsman] [--alpha 0.01] [--snapshots 0.05] [--guards stop|warn]
//!     [--backend cpu|gpu] [--boundary dbc|mdbc]
//! cargo build --release --features scene,mpi --example dambreak_kleefsman
//! mpirun -np 2 target/release/examples/dambreak_kleefsman --method mps   # decomposed
//! ```

use meshfree::scene::{cases, run_as_launched, Method, RunOptions};
use std::process::ExitCode;

fn main() -> ExitCode {
    let mut method = Method::Sph;
    let mut guards = meshfree::scene::Guards::Stop;
    let (mut dp, mut t_end, mut out) = (0.05, 6.0, None);
    let (mut alpha, mut snapshots, mut boundary) = (None, None, None);
    let mut options = RunOptions::default();
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let Some(value) = args.next() else {
            eprintln!("error: missing value after {flag}");
            return ExitCode::FAILURE;
        };
        let number = |v: &str| {
            v.parse::<f64>()
                .map_err(|_| format!("{flag}: `{v}` is not a number"))
        };
        let parsed = match flag.as_str() {
            "--method" => value.parse().map(|m| method = m).map_err(|e| e.to_string()),
            "--dp" => number(&value).map(|v| dp = v),
            "--t-end" => number(&value).map(|v| t_end = v),
            "--alpha" => number(&value).map(|v| alpha = Some(v)),
            "--snapshots" => number(&value).map(|v| snapshots = Some(v)),
            "--guards" => value.parse().map(|g| guards = g).map_err(|e: meshfree::scene::SceneError| e.to_string()),
            "--backend" => value
                .parse()
                .map(|b| options.backend = b)
                .map_err(|e: meshfree::scene::SceneError| e.to_string()),
            "--out" => {
                out = Some(value.clone());
                Ok(())
            }
            "--boundary" => {
                boundary = Some(value.clone());
                Ok(())
            }
            _ => Err(format!(
                "unknown argument {flag} (expected --method, --dp, --t-end, --out, --guards, --backend, --boundary, --alpha, --snapshots)"
            )),
        };
        if let Err(message) = parsed {
            eprintln!("error: {message}");
            return ExitCode::FAILURE;
        }
    }
    let scene = cases::kleefsman(method, dp, t_end).and_then(|mut scene| {
        scene.output.dir = out;
        scene.guards = guards;
        scene.sph.alpha = alpha;
        scene.sph.boundary = boundary;
        scene.output.snapshot_interval = snapshots;
        scene.validate().map(|_| scene)
    });
    let scene = match scene {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    // Under `mpirun -np N` (a build with `--features scene,mpi`) the scene is decomposed over the
    // ranks and rank 0 reports.
    let (result, reports) = run_as_launched(&scene, &options);
    match result {
        Ok(_) if !reports => ExitCode::SUCCESS,
        Ok(s) => {
            println!(
                "Kleefsman dam break ({}, dp = {} m): {} particles ({} fluid), {} steps to t = {:.3} s, {} escaped",
                s.method, s.dp, s.particles, s.fluid_particles, s.steps, s.simulated_time_s, s.escaped
            );
            println!(
                "wall time {:.1} s, {:.3e} particle-steps/s on {} ({} threads); outputs in {}",
                s.wall_time_s,
                s.particle_steps_per_s,
                s.backend,
                s.threads,
                scene.output_dir().display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            if reports {
                eprintln!("error: {e}");
            }
            ExitCode::FAILURE
        }
    }
}
