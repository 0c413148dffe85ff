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
//! the run after its current step with every output written; further signals within
//! [`GRACE_S`] of the first are ignored (GNU `timeout` signals the process and then its whole
//! group at once), a signal after that ends the process at once. Exit status: 0 done, 1 an
//! error (or outputs that could not be written), 130 interrupted.
//!
//! Under `mpirun -np N` (a build with the `mpi` feature), `run` and `resume` decompose the
//! scene over the N ranks (`meshfree_scene::decomposed`): rank 0 prints and writes the run's
//! files, every rank its snapshot pieces and checkpoint parts. A build without the feature
//! refuses to start as one of several ranks.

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

/// Seconds after the first SIGINT or SIGTERM during which further ones do not cut the stop
/// short: the stop checkpoint, the summary and the flush take well under a second at the
/// project's sizes (a 2e5-particle checkpoint is 20 MB).
const GRACE_S: u64 = 10;

/// The command line as text: an argument that is not UTF-8 is refused by its position, not a
/// panic (a path that is not UTF-8 cannot be written into `summary.json` or a scene).
fn arguments() -> Result<Vec<String>, String> {
    std::env::args_os()
        .skip(1)
        .enumerate()
        .map(|(k, a)| {
            a.into_string().map_err(|a| {
                format!(
                    "argument {} ({}) is not UTF-8: give paths and values in UTF-8",
                    k + 1,
                    a.to_string_lossy()
                )
            })
        })
        .collect()
}

fn parse() -> Result<Command, String> {
    let mut args = arguments()?.into_iter();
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
    // The flags apply before the file is checked: the scene is validated as it will run.
    let mut scene = Scene::parse_file(&target).map_err(|e| e.to_string())?;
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

/// A flag that the first SIGINT or SIGTERM sets (the run stops after its current step with
/// every output written); another within [`GRACE_S`] is ignored, one after it ends the
/// process at once (exit 130). The signals are taken by a thread of their own, so nothing
/// runs inside a signal handler.
fn stop_flag() -> Arc<AtomicBool> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    use std::sync::atomic::Ordering;
    let flag = Arc::new(AtomicBool::new(false));
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) else {
        // Registration fails only for signals that cannot be caught; these two can.
        return flag;
    };
    let set = Arc::clone(&flag);
    std::thread::spawn(move || {
        let mut first: Option<std::time::Instant> = None;
        for _ in signals.forever() {
            match first {
                None => {
                    first = Some(std::time::Instant::now());
                    set.store(true, Ordering::SeqCst);
                }
                Some(at) if at.elapsed().as_secs() < GRACE_S => {}
                Some(_) => {
                    eprintln!("second signal after the grace period: ending at once");
                    std::process::exit(130);
                }
            }
        }
    });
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

/// The MPI job of a decomposed run, when started under a launcher (`None` for one process).
#[cfg(feature = "mpi")]
type World = Option<meshfree::scene::decomposed::LaunchedJob>;
#[cfg(not(feature = "mpi"))]
type World = Option<std::convert::Infallible>;

/// Joins the MPI job this process was started in, if any (only a build with `mpi` can).
#[cfg(feature = "mpi")]
fn join_mpi_job() -> Result<World, String> {
    meshfree::scene::decomposed::LaunchedJob::join().map_err(|e| e.to_string())
}

#[cfg(not(feature = "mpi"))]
fn join_mpi_job() -> Result<World, String> {
    match meshfree::scene::launched_ranks() {
        // Each rank would run the whole scene into the same output folder.
        Some((size, variable)) => Err(format!(
            "started as one of {size} MPI ranks ({variable} = {size}), but this build of \
             `meshfree` cannot decompose a scene and every rank would run all of it into the \
             same output folder: rebuild with `--features scene,mpi` (docs/scale-out.md), or \
             run it without mpirun"
        )),
        None => Ok(None),
    }
}

/// Whether this process prints (rank 0 of a decomposed run, or the only process).
#[cfg(feature = "mpi")]
fn prints(world: &World) -> bool {
    world.as_ref().is_none_or(|job| job.is_root())
}

#[cfg(not(feature = "mpi"))]
fn prints(_: &World) -> bool {
    true
}

#[cfg(feature = "mpi")]
fn run_scene(world: &World, scene: &Scene, options: &RunOptions) -> Result<RunSummary, SceneError> {
    match world {
        Some(job) => job.run(scene, options),
        None => run(scene, options),
    }
}

#[cfg(not(feature = "mpi"))]
fn run_scene(_: &World, scene: &Scene, options: &RunOptions) -> Result<RunSummary, SceneError> {
    run(scene, options)
}

#[cfg(feature = "mpi")]
fn resume_run(
    world: &World,
    dir: &std::path::Path,
    t_end: Option<f64>,
    options: &RunOptions,
) -> Result<RunSummary, SceneError> {
    match world {
        Some(job) => job.resume(dir, t_end, options),
        None => resume(dir, t_end, options),
    }
}

#[cfg(not(feature = "mpi"))]
fn resume_run(
    _: &World,
    dir: &std::path::Path,
    t_end: Option<f64>,
    options: &RunOptions,
) -> Result<RunSummary, SceneError> {
    resume(dir, t_end, options)
}

fn main() -> ExitCode {
    let world = match join_mpi_job() {
        Ok(world) => world,
        Err(message) => {
            eprintln!("error: {message}");
            return ExitCode::FAILURE;
        }
    };
    // MPI is finalised when `world` goes, after every rank has returned.
    run_command(&world)
}

fn run_command(world: &World) -> ExitCode {
    let root = prints(world);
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
            if root {
                eprintln!("estimate: {}", scene.estimate().describe());
            }
            options.progress &= root;
            options.stop = Some(stop_flag());
            (run_scene(world, &scene, &options), scene.output_dir())
        }
        Command::Resume(dir, t_end, mut options) => {
            options.progress &= root;
            options.stop = Some(stop_flag());
            (resume_run(world, &dir, t_end, &options), dir)
        }
    };
    // Every rank ends with the same outcome; rank 0 says it (the others' errors name it).
    match result {
        Ok(_) if !root => ExitCode::SUCCESS,
        Ok(summary) => report(&summary, &dir),
        Err(e @ SceneError::Interrupted { .. }) => {
            if root {
                eprintln!("{e}");
            }
            ExitCode::from(130)
        }
        Err(e) => {
            // Rank 0's message carries the failing rank's (`rank R failed: …`).
            if root {
                eprintln!("error: {e}");
            }
            ExitCode::FAILURE
        }
    }
}
