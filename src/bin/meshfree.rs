//! The `meshfree` command: runs a TOML scene, or resumes one from its checkpoint.
//!
//! ```text
//! meshfree run SCENE.toml [--method sph|mps] [--dp D] [--t-end T] [--out DIR]
//!     [--guards stop|warn] [--backend cpu|gpu] [--boundary dbc|mdbc]
//!     [--checkpoint-interval S] [--quiet]
//! meshfree resume DIR [--t-end T] [--quiet]
//! ```
//!
//! Writes `DIR/probes.csv`, `DIR/summary.json`, VTU snapshots, checkpoints and PNG plots as the
//! scene asks (see `meshfree_scene::run`), and prints what the run did. SIGINT or SIGTERM stop
//! the run after its current step with every output written (a second SIGINT ends it at
//! once). Exit status: 0 done, 1 an error (or outputs that could not be written), 130
//! interrupted.

use meshfree::scene::{resume, run, Method, RunOptions, RunSummary, Scene, SceneError};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// Prints a line; a closed standard output (`meshfree run … | head -1`) is not an error.
fn say(line: String) {
    let _ = writeln!(std::io::stdout(), "{line}");
}

const USAGE: &str = "usage:
  meshfree run SCENE.toml [--method sph|mps] [--dp D] [--t-end T] [--out DIR]
      [--guards stop|warn] [--backend cpu|gpu] [--boundary dbc|mdbc]
      [--checkpoint-interval S] [--quiet]
  meshfree resume DIR [--t-end T] [--quiet]
  meshfree --help";

/// What the command line asks for.
enum Command {
    Help,
    Run(Box<Scene>, RunOptions),
    Resume(PathBuf, Option<f64>, RunOptions),
}

fn is_help(arg: &str) -> bool {
    matches!(arg, "-h" | "--help" | "help")
}

fn number(flag: &str, value: &str) -> Result<f64, String> {
    value
        .parse::<f64>()
        .map_err(|_| format!("{flag}: `{value}` is not a number"))
}

fn parse() -> Result<Command, String> {
    let mut args = std::env::args().skip(1);
    let command = args.next();
    match command.as_deref() {
        Some(c) if is_help(c) => return Ok(Command::Help),
        Some("run" | "resume") => {}
        None => return Err(format!("no command given\n{USAGE}")),
        Some(other) => return Err(format!("unknown command `{other}`\n{USAGE}")),
    }
    let target = match args.next() {
        Some(a) if is_help(&a) => return Ok(Command::Help),
        Some(a) if a.starts_with("--") => {
            return Err(format!(
                "expected a {} before `{a}`\n{USAGE}",
                if command.as_deref() == Some("run") {
                    "scene file"
                } else {
                    "run folder"
                }
            ))
        }
        Some(a) => a,
        None => return Err(format!("missing scene file or run folder\n{USAGE}")),
    };
    let mut options = RunOptions::default();
    let mut flags = Vec::new();
    while let Some(flag) = args.next() {
        if is_help(&flag) {
            return Ok(Command::Help);
        }
        if flag == "--quiet" {
            options.progress = false;
            continue;
        }
        let value = args
            .next()
            .ok_or_else(|| format!("missing value after {flag}"))?;
        flags.push((flag, value));
    }
    if command.as_deref() == Some("resume") {
        let mut t_end = None;
        for (flag, value) in flags {
            match flag.as_str() {
                "--t-end" => t_end = Some(number(&flag, &value)?),
                _ => return Err(format!("unknown argument {flag} for resume\n{USAGE}")),
            }
        }
        return Ok(Command::Resume(PathBuf::from(target), t_end, options));
    }
    let mut scene = Scene::from_file(&target).map_err(|e| e.to_string())?;
    for (flag, value) in flags {
        match flag.as_str() {
            "--method" => scene.method = value.parse::<Method>().map_err(|e| e.to_string())?,
            "--dp" => scene.dp = number(&flag, &value)?,
            "--t-end" => scene.t_end = number(&flag, &value)?,
            "--checkpoint-interval" => {
                scene.output.checkpoint_interval = Some(number(&flag, &value)?)
            }
            "--out" => {
                if value.trim().is_empty() {
                    return Err("--out: an empty folder name (give a folder to write into)".into());
                }
                scene.output.dir = Some(value.clone())
            }
            "--boundary" => scene.sph.boundary = Some(value.clone()),
            "--backend" => {
                options.backend = value.parse().map_err(|e: SceneError| e.to_string())?
            }
            "--guards" => scene.guards = value.parse().map_err(|e: SceneError| e.to_string())?,
            _ => return Err(format!("unknown argument {flag}\n{USAGE}")),
        }
    }
    scene.validate().map_err(|e| e.to_string())?;
    Ok(Command::Run(Box::new(scene), options))
}

/// A flag that SIGINT and SIGTERM set; a second SIGINT or SIGTERM while it is set ends the
/// process at once.
fn stop_flag() -> Arc<AtomicBool> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let flag = Arc::new(AtomicBool::new(false));
    for signal in [SIGINT, SIGTERM] {
        // Registration fails only for signals that cannot be caught; these two can.
        let _ = signal_hook::flag::register_conditional_default(signal, Arc::clone(&flag));
        let _ = signal_hook::flag::register(signal, Arc::clone(&flag));
    }
    flag
}

fn report(s: &RunSummary, dir: &std::path::Path) -> ExitCode {
    say(format!(
        "{} ({}, dp = {} m): {} particles ({} fluid), {} steps to t = {:.3} s in {:.1} s wall: {:.3e} particle-steps/s on {} ({} threads), {:.0} wall s per simulated s",
        s.scene, s.method, s.dp, s.particles, s.fluid_particles, s.steps,
        s.simulated_time_s, s.wall_time_s, s.particle_steps_per_s, s.backend, s.threads,
        s.wall_s_per_simulated_s
    ));
    if let Some(first) = s.warnings.first() {
        say(format!(
            "{} guard warning(s), the first: {first}",
            s.warnings.len()
        ));
    }
    say(format!("wrote {} in {}", s.files.join(", "), dir.display()));
    if s.write_errors.is_empty() {
        ExitCode::SUCCESS
    } else {
        for e in &s.write_errors {
            eprintln!("error: could not write {e}");
        }
        eprintln!(
            "the simulation completed, but {} output(s) could not be written (summary.json lists them)",
            s.write_errors.len()
        );
        ExitCode::FAILURE
    }
}

fn main() -> ExitCode {
    let command = match parse() {
        Ok(c) => c,
        Err(message) => {
            eprintln!("error: {message}");
            return ExitCode::FAILURE;
        }
    };
    let (result, dir) = match command {
        Command::Help => {
            say(USAGE.to_string());
            return ExitCode::SUCCESS;
        }
        Command::Run(scene, mut options) => {
            // The run refuses what exceeds the limits (with this estimate in the message).
            eprintln!("estimate: {}", scene.estimate().describe());
            options.stop = Some(stop_flag());
            (run(&scene, &options), scene.output_dir())
        }
        Command::Resume(dir, t_end, mut options) => {
            options.stop = Some(stop_flag());
            (resume(&dir, t_end, &options), dir)
        }
    };
    match result {
        Ok(summary) => report(&summary, &dir),
        Err(e @ SceneError::Interrupted { .. }) => {
            eprintln!("{e}");
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
