//! The run loop: step the engine, sample probes and snapshots at their intervals, report
//! progress, and write the summary and plots at the end (or the summary at a failure).

use crate::engine::{ComputeBackend, Engine};
use crate::error::SceneError;
use crate::output::{ProbeCsv, Snapshots};
use crate::plot::{line_plot, read_csv_columns, Series};
use crate::probes::ProbeSet;
use crate::spec::Scene;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

/// How a run reports itself.
#[derive(Clone, Copy, Debug)]
pub struct RunOptions {
    /// Show a progress bar (simulated time, Δt, ETA, particles) on standard error; it stays
    /// hidden anyway when standard error is not a terminal.
    pub progress: bool,
    /// Where the solver runs (`cpu` by default; `gpu` for SPH with the `gpu` feature).
    pub backend: ComputeBackend,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            progress: true,
            backend: ComputeBackend::Cpu,
        }
    }
}

/// What a run did, written to `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    /// `"completed"`, or `"failed: <error>"`.
    pub status: String,
    /// Scene name.
    pub scene: String,
    /// `"sph"` or `"mps"`.
    pub method: String,
    /// Particle spacing, m.
    pub dp: f64,
    /// Particles at the start.
    pub particles: usize,
    /// Fluid particles at the start.
    pub fluid_particles: usize,
    /// Solid particles.
    pub solid_particles: usize,
    /// Fluid particles removed after leaving the domain.
    pub escaped: usize,
    /// Steps taken.
    pub steps: u64,
    /// Simulated time reached, s.
    pub simulated_time_s: f64,
    /// Mean time step, s.
    pub mean_dt_s: f64,
    /// Wall-clock time of the step loop (probes and outputs included), s.
    pub wall_time_s: f64,
    /// Σ (particles of each step) / wall time.
    pub particle_steps_per_s: f64,
    /// Wall seconds per simulated second.
    pub wall_s_per_simulated_s: f64,
    /// rayon threads (of the CPU solver, or of the host side of the GPU backend).
    pub threads: usize,
    /// The backend and its device, e.g. "cpu" or "gpu: NVIDIA H100 (DiscreteGpu, Vulkan)".
    pub backend: String,
    /// Guards that tripped under `guards = "warn"` (the first 100).
    pub warnings: Vec<String>,
    /// The method's parameters as the solver runs them.
    pub parameters: String,
    /// The scene, as given.
    pub scene_definition: Scene,
    /// Files written, relative to the output folder.
    pub files: Vec<String>,
}

/// Runs `scene` to its `t_end`, writing into [`Scene::output_dir`]: `probes.csv` (if the scene
/// has probes), VTU snapshots and `snapshots.pvd` (if it asks for them), `summary.json`, and a
/// PNG per `[[output.compare]]` entry. Returns the summary; on a solver failure, writes the
/// summary with the failure and returns the error (files written so far stay valid).
pub fn run(scene: &Scene, options: &RunOptions) -> Result<RunSummary, SceneError> {
    scene.validate()?;
    let dir = scene.output_dir();
    std::fs::create_dir_all(&dir).map_err(|e| SceneError::io(&dir, e))?;
    let (mut engine, generated) = Engine::build_on(scene, options.backend)?;
    let probes = ProbeSet::new(scene, &generated, &engine)?;
    let total = generated.particles.len();
    let fluid = generated
        .particles
        .count_of(meshfree_core::ParticleKind::Fluid);
    // The solver holds its own copy; the generation's is only needed to set up the probes.
    drop(generated);
    let mut files = Vec::new();

    let mut csv = if probes.columns().is_empty() {
        None
    } else {
        files.push("probes.csv".to_string());
        Some(ProbeCsv::create(&dir.join("probes.csv"), probes.columns())?)
    };
    let mut snapshots = scene.output.snapshot_interval.map(|_| Snapshots::new(&dir));
    // Series kept in memory only for the probes a plot compares.
    let compared: Vec<usize> = scene
        .output
        .compare
        .iter()
        .map(|c| {
            scene
                .probes
                .iter()
                .position(|p| p.name() == c.probe)
                .expect("validated")
        })
        .collect();
    let mut kept: Vec<Vec<(f64, f64)>> = vec![Vec::new(); compared.len()];
    let mut values = vec![0.0; probes.columns().len()];

    let bar = progress_bar(scene, options);
    let interval = scene.output.probe_interval;
    let (mut next_sample, mut next_snapshot) = (0.0, 0.0);
    let mut particle_steps = 0.0;
    let started = Instant::now();
    let mut sample = |engine: &Engine,
                      csv: &mut Option<ProbeCsv>,
                      snapshots: &mut Option<Snapshots>,
                      next_sample: &mut f64,
                      next_snapshot: &mut f64|
     -> Result<(), SceneError> {
        let t = engine.time();
        if let Some(csv) = csv.as_mut() {
            if t >= *next_sample - 1e-12 {
                probes.sample(engine, &mut values);
                csv.row(t, &values)?;
                for (series, &p) in kept.iter_mut().zip(&compared) {
                    series.push((t, values[p]));
                }
                while *next_sample <= t + 1e-12 {
                    *next_sample += interval;
                }
            }
        }
        if let (Some(s), Some(every)) = (snapshots.as_mut(), scene.output.snapshot_interval) {
            if t >= *next_snapshot - 1e-12 {
                s.write(t, engine.particles())?;
                while *next_snapshot <= t + 1e-12 {
                    *next_snapshot += every;
                }
            }
        }
        Ok(())
    };

    let mut failure = None;
    let mut last_progress = 0;
    loop {
        let t = engine.time();
        let sample_due = csv.is_some() && t >= next_sample - 1e-12;
        let snapshot_due = snapshots.is_some() && t >= next_snapshot - 1e-12;
        if sample_due || snapshot_due {
            if let Err(e) = engine.sync() {
                failure = Some(e);
                break;
            }
        }
        if let Err(e) = sample(
            &engine,
            &mut csv,
            &mut snapshots,
            &mut next_sample,
            &mut next_snapshot,
        ) {
            failure = Some(e);
            break;
        }
        if engine.time() >= scene.t_end {
            break;
        }
        let n = engine.particle_count();
        // The next time anything is read: a probe row, a snapshot, or the end.
        let mut target = scene.t_end;
        if csv.is_some() {
            target = target.min(next_sample);
        }
        if snapshots.is_some() {
            target = target.min(next_snapshot);
        }
        match engine.advance_toward(target) {
            Ok(steps) => particle_steps += (n as u64 * steps) as f64,
            Err(e) => {
                failure = Some(e);
                break;
            }
        }
        // Every 20 steps (a GPU batch may take many at once).
        if engine.steps() >= last_progress + 20 {
            last_progress = engine.steps();
            if let Some(bar) = &bar {
                bar.set_position((engine.time() * 1000.0) as u64);
                bar.set_message(format!(
                    "dt {:.2e} s, {} particles",
                    engine.last_dt(),
                    engine.particle_count()
                ));
            }
        }
    }
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let wall = started.elapsed().as_secs_f64();
    if let Some(csv) = csv.as_mut() {
        csv.flush()?;
    }
    if snapshots.is_some() {
        files.push("snapshots.pvd".to_string());
    }
    let steps = engine.steps();
    let time = engine.time();
    let mut summary = RunSummary {
        status: match &failure {
            None => "completed".into(),
            Some(e) => format!("failed: {e}"),
        },
        scene: scene.name.clone(),
        method: scene.method.name().into(),
        dp: scene.dp,
        particles: total,
        fluid_particles: fluid,
        solid_particles: total - fluid,
        escaped: engine.escaped(),
        steps,
        simulated_time_s: time,
        mean_dt_s: if steps > 0 { time / steps as f64 } else { 0.0 },
        wall_time_s: wall,
        particle_steps_per_s: particle_steps / wall.max(1e-9),
        wall_s_per_simulated_s: if time > 0.0 { wall / time } else { f64::NAN },
        threads: rayon::current_num_threads(),
        backend: engine.backend_description(),
        warnings: engine.warnings().to_vec(),
        parameters: engine.parameters_description(),
        scene_definition: scene.clone(),
        files,
    };
    if failure.is_none() {
        for (c, series) in scene.output.compare.iter().zip(&kept) {
            let name = format!("{}.png", c.probe);
            let data = read_csv_columns(&PathBuf::from(&c.file), "time_s", &c.column);
            let column = &scene.probes[scene
                .probes
                .iter()
                .position(|p| p.name() == c.probe)
                .expect("validated")]
            .column();
            let mut lines = Vec::with_capacity(2);
            let data = match data {
                // Measured data beyond the simulated time would only squeeze the plot.
                Ok(d) => d
                    .into_iter()
                    .filter(|&(t, _)| t <= time)
                    .collect::<Vec<_>>(),
                Err(e) => {
                    eprintln!("warning: no plot of {}: {e}", c.probe);
                    continue;
                }
            };
            lines.push(Series {
                label: "experiment",
                points: &data,
            });
            lines.push(Series {
                label: "meshfree",
                points: series,
            });
            let title = format!(
                "{} — {} ({}, dp = {} m)",
                scene.name,
                c.probe,
                scene.method.name(),
                scene.dp
            );
            line_plot(&dir.join(&name), &title, "time (s)", column, &lines, false)?;
            summary.files.push(name);
        }
    }
    summary.files.push("summary.json".into());
    let path = dir.join("summary.json");
    let json = serde_json::to_string_pretty(&summary).map_err(|e| SceneError::io(&path, e))?;
    std::fs::write(&path, json).map_err(|e| SceneError::io(&path, e))?;
    match failure {
        None => Ok(summary),
        Some(e) => Err(e),
    }
}

fn progress_bar(scene: &Scene, options: &RunOptions) -> Option<indicatif::ProgressBar> {
    if !options.progress {
        return None;
    }
    let bar = indicatif::ProgressBar::with_draw_target(
        Some((scene.t_end * 1000.0).ceil() as u64),
        indicatif::ProgressDrawTarget::stderr(),
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} ms simulated, {msg}, ETA {eta}",
        )
        .expect("a valid template"),
    );
    Some(bar)
}
