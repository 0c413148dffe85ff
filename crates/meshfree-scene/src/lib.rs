//! Scenes for **meshfree**: what a user runs. A scene declares the domain, water, solids (a
//! tank, obstacles, a gate with an imposed motion), fluid properties, the method and its
//! settings, probes and outputs; it is built in Rust ([`Scene::builder`]) or read from TOML
//! ([`Scene::from_file`]) with the same validation, and [`run`] turns it into `probes.csv`,
//! VTU snapshots, a JSON summary and PNG plots against measured data.
//!
//! - Geometry goes through parry3d shapes ([`Shape`]: cuboids, balls, vertical cylinders);
//!   particles sit on one lattice of spacing `dp` anchored at the tank's inner corner, and
//!   each method gets the solid layers its boundary model asks for
//!   ([`meshfree_core::BoundaryModel::layer_kinds`]).
//! - Only what the scene declares is computed: no probe, no sampling; no snapshot interval, no
//!   VTU; no moving solid, no motion bookkeeping in the solver.
//! - Probes ([`ProbeSpec`]): wave gauges, pressure sensors (Eq. (16) for SPH, the nearest wall
//!   particle for MPS), forces on faces (Section 3.2 of the reference paper) and the surge
//!   front, computed by `meshfree-probes`.
//!
//! Scenes are 3D (x along the tank, z up) or 2D (`dimensions = 2`: the x–z plane, every point
//! written with `y = 0`, as DualSPHysics' 2D cases; `scenes/dambreak_2d.toml`). The same
//! types carry the dimensions as a const parameter that defaults to 3 ([`Engine`],
//! [`SceneParticles`], [`ProbeSet`]); [`run`] picks it from the scene, and the `_in::<D>`
//! methods of [`Scene`] (e.g. [`Scene::initial_particles_in`]) build the parts of either.
//! Every length is in metres and the solvers run in f64.
//!
//! ```no_run
//! use meshfree_scene::{run, RunOptions, Scene};
//!
//! let scene = Scene::from_file("scenes/kleefsman.toml").unwrap();
//! let summary = run(&scene, &RunOptions::default()).unwrap();
//! println!("{} steps, {:.3e} particle-steps/s", summary.steps, summary.particle_steps_per_s);
//! ```
#![warn(missing_docs)]

pub mod cases;
#[cfg(feature = "mpi")]
pub mod decomposed;
mod dims;
mod engine;
mod error;
pub mod estimate;
mod generate;
#[cfg(feature = "gpu")]
mod gpu_engine;
mod lock;
mod output;
pub mod plot;
mod probes;
mod report;
mod run;
mod run_state;
mod settings;
mod spec;
mod validate;

#[cfg(feature = "mpi")]
pub use decomposed::{resume_decomposed, run_decomposed};
pub use engine::{ComputeBackend, Engine, SceneSphSolver};
pub use error::SceneError;
pub use estimate::{Limits, ResourceEstimate};
pub use generate::{GeneratedWater, Owner, SceneParticles};
#[cfg(feature = "gpu")]
pub use gpu_engine::GpuEngine;
pub use output::{write_atomic, ProbeCsv, Snapshots};
pub use probes::ProbeSet;
pub use report::RunSummary;
pub use run::{
    launched_ranks, resume, run, run_as_launched, run_engine, RunOptions, CHECKPOINT_FILE,
};
pub use spec::{
    Comparison, Domain, Face, FluidBlock, FluidProperties, Guards, LinearMotionSpec, Method,
    MpsSettings, OutputSettings, Placement, Point, ProbeSpec, Scene, SceneBuilder, Shape, Solid,
    SphSettings, Tank, DEFAULT_SPH_BOUNDARY,
};
