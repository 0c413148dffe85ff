//! **meshfree**: Lagrangian particle methods for free-surface flows — weakly-compressible SPH
//! (the DualSPHysics formulation) and MPS (Moving Particle Semi-implicit) — as reusable crates.
//!
//! This facade re-exports the workspace crates behind additive features, so one dependency is
//! enough:
//!
//! | feature (default) | module | crate |
//! | --- | --- | --- |
//! | always | [`core`] | `meshfree-core`: particles, scalars, errors, traits |
//! | `kernels` (yes) | [`kernels`] | `meshfree-kernels`: SPH kernels, MPS weights |
//! | `neighbours` (yes) | [`neighbours`] | `meshfree-neighbours`: cell lists |
//! | `sph` (yes) | [`sph`] | `meshfree-sph`: weakly-compressible SPH on the CPU |
//! | `mps` (yes) | [`mps`] | `meshfree-mps`: MPS with its pressure Poisson equation |
//! | `probes` (yes) | [`probes`] | `meshfree-probes`: gauges, pressure sensors, forces |
//! | `run` (yes) | [`run`] | `meshfree-run`: the run loop of any solver (f64 or f32) with `probes.csv` and VTU/PVD snapshots, without the scene layer |
//! | `scene` (no) | [`scene`] | `meshfree-scene`: scenes (3D and 2D), TOML, outputs, the `meshfree` command |
//! | `gpu` (no) | `gpu` | `meshfree-gpu`: the wgpu backend of SPH |
//! | `mpi` (no) | `mpi` | `meshfree-mpi`: SPH and MPS decomposed over MPI (needs OpenMPI and libclang); `meshfree::mpi::rsmpi` is the `mpi` crate it uses |
//!
//! Every crate's error converts into the facade's one [`Error`] with `?` (and it into
//! `Box<dyn std::error::Error>` or `anyhow::Error`), so a program that uses several crates
//! needs no error type of its own.
//!
//! The physics reference is "A comparison between SPH and MPS methods for dam-breaking event"
//! (Amaro Jr, Cheng, Buruchenko); doc comments cite its equations by number.
//!
//! ```
//! use meshfree::prelude::*;
//!
//! let kernel = meshfree::kernels::WendlandC2::<f32, 2>::new(0.015).unwrap();
//! assert!(kernel.value(0.0) > 0.0);
//! ```
#![warn(missing_docs)]

pub mod cases;
mod error;
pub use error::Error;
#[cfg(feature = "neighbours")]
pub mod measure;
#[cfg(feature = "boundary")]
pub use meshfree_boundary as boundary;
pub use meshfree_core as core;
#[cfg(feature = "gpu")]
pub use meshfree_gpu as gpu;
#[cfg(feature = "kernels")]
pub use meshfree_kernels as kernels;
#[cfg(feature = "mps")]
pub use meshfree_mps as mps;
/// SPH and MPS decomposed over MPI (`meshfree-mpi`), and `rsmpi`, the `mpi` crate it is built on.
#[cfg(feature = "mpi")]
pub mod mpi {
    /// The `mpi` crate (rsmpi), for initialising MPI and naming communicators.
    pub use ::mpi as rsmpi;
    pub use meshfree_mpi::*;
}
#[cfg(feature = "neighbours")]
pub use meshfree_neighbours as neighbours;
#[cfg(feature = "probes")]
pub use meshfree_probes as probes;
#[cfg(feature = "run")]
pub use meshfree_run as run;
#[cfg(feature = "scene")]
pub use meshfree_scene as scene;
#[cfg(feature = "sph")]
pub use meshfree_sph as sph;

/// The traits and types most programs need.
pub mod prelude {
    pub use crate::Error;
    pub use meshfree_core::{
        boxed, Backend, BoundaryModel, Checkpoint, DynSolver, Hooked, Motion, MpsBoundary,
        MpsWeight, Neighbour, NeighbourSearch, PairSchedule, ParticleKind, ParticleSet,
        Permutation, PointQuery, Probe, ProbeContext, Real, Reorder, SearchHooks, SearchQuery,
        SolidDensity, Solver, SolverError, SphBoundary, SphKernel, SphSolidPass, SphWallForcePass,
        StepReport, Vector, WallTension,
    };
    #[cfg(feature = "run")]
    pub use meshfree_run::RunLoop;
}

/// The README's Rust example, compiled and run as a doctest.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;
