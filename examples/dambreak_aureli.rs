//! Case 2 of the reference paper (Aureli et al. 2015, Adv. Water Resour. 76, 29–42): a dam-break wave on a dry
//! bed, released by a gate lifted at 1.25 m/s, hitting a block. Writes `DIR/probes.csv`
//! (`time_s,Fx_N`: the force on the block's upstream face) and `DIR/summary.json`.
//!
//! The flume's plan dimensions are not known (only the reservoir depth, the gate speed and
//! the reservoir area are): they are the documented reconstruction of
//! `meshfree_scene::cases::AureliFlume::default()`.
//!
//! ```text
//! cargo run --release --features scene --example dambreak_aureli -- [--method sph|mps] [--dp 0.02]
//!     [--t-end 3] [--out out/aureli] [--alpha 0.01] [--guards stop|warn]
//!     [--backend cpu|gpu] [--boundary dbc|mdbc]
//! ```

use meshfree::scene::{cases::AureliFlume, run_as_launched, Method, RunOptions};
use std::process::ExitCode;

fn main() -> ExitCode {
    let mut method = Method::Sph;
    let mut guards = meshfree::scene::Guards::Stop;
    let (mut dp, mut t_end, mut out, mut alpha) = (0.02, 3.0, None, None);
    let mut boundary = None;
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
                "unknown argument {flag} (expected --method, --dp, --t-end, --out, --guards, --backend, --boundary, --alpha)"
            )),
        };
        if let Err(message) = parsed {
            eprintln!("error: {message}");
            return ExitCode::FAILURE;
        }
    }
    let scene = AureliFlume::default()
        .scene(method, dp, t_end)
        .and_then(|mut scene| {
            scene.output.dir = out;
            scene.guards = guards;
            scene.guards = guards;
            scene.sph.alpha = alpha;
            scene.sph.boundary = boundary;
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
                "Aureli dam break ({}, dp = {} m): {} particles ({} fluid), {} steps to t = {:.3} s in {:.1} s wall, {:.3e} particle-steps/s on {} ({} threads); outputs in {}",
                s.method, s.dp, s.particles, s.fluid_particles, s.steps, s.simulated_time_s,
                s.wall_time_s, s.particle_steps_per_s, s.backend, s.threads, scene.output_dir().display()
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
