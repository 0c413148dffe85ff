//! Core types and traits of **meshfree**.
//!
//! Every other crate of the workspace builds on this one:
//!
//! - [`Real`]: the scalar type (`f32` or `f64`) and [`Vector`], a fixed-size vector of
//!   dimension `D` (2 or 3). All physics code is generic over both, so 2D and 3D go through
//!   the same code.
//! - [`ParticleSet`]: particle storage as a structure of arrays, with [`ParticleKind`]
//!   (fluid, SPH boundary, MPS wall, MPS dummy) and a [`Permutation`] to keep every field in
//!   cell order.
//! - The seams that compose the library (module [`traits`]): [`NeighbourSearch`],
//!   [`SphKernel`], [`MpsWeight`], [`Solver`], [`Backend`], [`BoundaryModel`] and [`Probe`].
//!   A downstream crate implements one of them to swap that part without touching the rest
//!   (see `docs/architecture.md`).
//! - Typed errors ([`ParameterError`], [`NeighbourError`]) whose messages name the field and the
//!   value at fault.
//!
//! # Example
//! ```
//! use meshfree_core::{ParticleKind, ParticleSet, Vector};
//!
//! let mut particles = ParticleSet::<f64, 2>::new();
//! particles.push(ParticleKind::Fluid, Vector::from([0.5, 0.5]), 1000.0 * 0.02 * 0.02);
//! assert_eq!(particles.len(), 1);
//! assert_eq!(particles.count_of(ParticleKind::Fluid), 1);
//! ```
#![warn(missing_docs)]

mod error;
pub mod guard;
pub mod lattice;
pub mod measure;
pub mod motion;
mod particles;
mod permutation;
mod real;
pub mod state;
pub mod traits;

pub use error::{NeighbourError, ParameterError};
pub use particles::{ParticleFieldsMut, ParticleKind, ParticleSet, ParticleState};
pub use permutation::{Permutation, Reorder};
pub use real::{Real, Vector};
pub use state::{Checkpoint, StateError, StateRecord};
pub use traits::{
    boxed, Backend, BoundaryError, BoundaryModel, DynSolver, Hooked, KernelFunction, KernelRef,
    Motion, MpsBoundary, MpsWeight, Neighbour, NeighbourSearch, PairSchedule, PointQuery, Probe,
    ProbeContext, SearchHooks, SearchQuery, SolidDensity, Solver, SolverError, SphBoundary,
    SphKernel, SphPhysics, SphSolidPass, SphWallForcePass, StepReport, WallSurface, WallTension,
    FORWARD_BATCH,
};
