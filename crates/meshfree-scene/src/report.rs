//! What a run reports: `summary.json`, the comparison plots and the progress bar.

use crate::error::SceneError;
use crate::estimate::ResourceEstimate;
use crate::output::write_atomic;
use crate::plot::{line_plot, read_csv_columns, Series};
use crate::spec::Scene;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// What a run did, written to `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    /// `"running"` (a summary written during the run), `"completed"`, `"interrupted"`, or
    /// `"failed: <error>"`.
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
    /// Wall-clock time of the step loop (probes and outputs included; summed over a run and
    /// its resumptions), s.
    pub wall_time_s: f64,
    /// Σ (particles of each step) / wall time.
    pub particle_steps_per_s: f64,
    /// Wall seconds per simulated second.
    pub wall_s_per_simulated_s: f64,
    /// rayon threads (of the CPU solver, or of the host side of the GPU backend).
    pub threads: usize,
    /// MPI ranks (1 for one process); `threads` is each rank's.
    pub ranks: usize,
    /// The backend and its device, e.g. "cpu" or "gpu: NVIDIA H100 (DiscreteGpu, Vulkan)".
    pub backend: String,
    /// What the scene was estimated to need before it started.
    pub estimate: ResourceEstimate,
    /// Simulated times the run was resumed from (`meshfree resume`), in order.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub resumed_from_s: Vec<f64>,
    /// Simulated time of the last checkpoint written, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_checkpoint_s: Option<f64>,
    /// What the scene may mean but probably does not ([`Scene::warnings`], and water the
    /// lattice realised away from where the scene put it, [`crate::SceneParticles::warnings`]).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub scene_warnings: Vec<String>,
    /// Each fluid block as generated, against the scene's.
    pub generated_water: Vec<crate::generate::GeneratedWater>,
    /// Guards that tripped under `guards = "warn"` (the first 100).
    pub warnings: Vec<String>,
    /// Outputs that could not be written, each with the system's reason.
    pub write_errors: Vec<String>,
    /// The method's parameters as the solver runs them.
    pub parameters: String,
    /// The scene, as given.
    pub scene_definition: Scene,
    /// Files written, relative to the output folder.
    pub files: Vec<String>,
}

/// The PNG of each `[[output.compare]]` entry: the experiment's series (up to `time`) against
/// the run's. Returns the files written and the errors of those that could not be.
pub(crate) fn comparison_plots(
    scene: &Scene,
    dir: &Path,
    kept: &[Vec<(f64, f64)>],
    compared: &[usize],
    time: f64,
) -> (Vec<String>, Vec<String>) {
    let (mut files, mut errors) = (Vec::new(), Vec::new());
    for ((c, series), &p) in scene.output.compare.iter().zip(kept).zip(compared) {
        let name = format!("{}.png", c.probe);
        let data = read_csv_columns(&PathBuf::from(&c.file), "time_s", &c.column);
        let column = &scene.probes[p].column();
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
        let lines = [
            Series {
                label: "experiment",
                points: &data,
            },
            Series {
                label: "meshfree",
                points: series,
            },
        ];
        let title = format!(
            "{} — {} ({}, dp = {} m)",
            scene.name,
            c.probe,
            scene.method.name(),
            scene.dp
        );
        match line_plot(&dir.join(&name), &title, "time (s)", column, &lines, false) {
            Ok(()) => files.push(name),
            Err(e) => errors.push(e.to_string()),
        }
    }
    (files, errors)
}

pub(crate) fn write_summary(dir: &Path, summary: &RunSummary) -> Result<(), SceneError> {
    let path = dir.join("summary.json");
    let json = serde_json::to_string_pretty(summary).map_err(|e| SceneError::io(&path, e))?;
    Ok(write_atomic(&path, json.as_bytes())?)
}

/// The progress bar of a run (`show`: the run's options ask for one).
pub(crate) fn progress_bar(scene: &Scene, show: bool) -> Option<indicatif::ProgressBar> {
    if !show {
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
