//! Domain decomposition over MPI for **meshfree**: one slab of the domain a process (rank),
//! exchanges through the `mpi` crate (rsmpi) on the system's MPI (OpenMPI on Debian:
//! `libopenmpi-dev`, `openmpi-bin`; rsmpi's build needs `clang`/`libclang-dev`).
//!
//! | what | where |
//! | --- | --- |
//! | slabs along cell planes of the longest axis, balanced by fluid count, rebalanced past a threshold | [`SlabDecomposition`], [`DecompositionSettings`] |
//! | SPH (DBC or mDBC walls, symplectic, both pair schedules): migration and ghosts before each step, the time step from the global maxima of its criteria, ghosts refreshed before the corrector's pass, failures agreed | [`DistributedSph`] |
//! | MPS (the paper's defaults, CG): migration and ghosts (fluid and solids) before each step, the time step from the fastest particle of all ranks, ghosts refreshed after the prediction and the collisions, the free-surface flags and the pressures from their owners, failures agreed | [`DistributedMps`] |
//! | the pressure Poisson equation as one system over all ranks: rows of own unknowns, a halo exchange per matrix–vector product, global dot products, each rank's multigrid / IC(0) / Jacobi as a block preconditioner | [`meshfree_mps::ppe::PressureSolver::solve_decomposed`] |
//! | each rank's part of a checkpoint, resumed with the same rank count | [`DistributedSph::save_state`], [`DistributedSph::resume`], [`DistributedMps::save_state`], [`DistributedMps::resume`] |
//! | what crossed, and the time spent in MPI | [`ExchangeStats`] |
//!
//! Scenes run decomposed through `meshfree_scene::run_decomposed` (`mpirun -np N meshfree run
//! scene.toml`: probes read on each rank over its own particles and combined, or on rank 0 from
//! the gathered particles for SPH's force probe and a user's; a VTU piece a rank, checkpoint
//! parts), built on [`DistributedSph::owned_particles`], [`DistributedSph::gather`] and the
//! parts above.
//!
//! Not yet decomposed: MPS with per-particle λ (BiCGSTAB); the Verlet integrator; a multigrid
//! under the pressure solve's one coarsest level (gathered on every rank) past a few hundred
//! ranks; GPU ranks. See `docs/scale-out.md` in the repository.
//!
//! ```no_run
//! use meshfree_core::{ParticleKind, ParticleSet, Vector};
//! use meshfree_mpi::{DecompositionSettings, DistributedSph};
//! use meshfree_sph::{SphParameters, SphSolver};
//!
//! let (universe, _) = mpi::initialize_with_threading(mpi::Threading::Serialized).unwrap();
//! let (dp, depth) = (0.02, 0.3);
//! let (lo, hi) = (Vector::from([0.0, 0.0]), Vector::from([0.6, depth]));
//! let mut particles = ParticleSet::<f64, 2>::new();
//! particles.fill_box(ParticleKind::Fluid, lo, hi, dp, 1000.0).unwrap();
//! particles.fill_tank_walls(&[ParticleKind::Boundary; 3], lo, hi, dp, true, 1000.0).unwrap();
//! let margin = Vector::repeat(0.5);
//! let params = SphParameters::new(dp, depth, lo - margin, hi + margin);
//! for i in 0..particles.len() {
//!     let depth_i = depth - particles.positions()[i].y;
//!     particles.densities_mut()[i] = params.hydrostatic_density(depth_i);
//! }
//! // Every rank builds the same whole set; each keeps its slab.
//! let solver = SphSolver::new(particles, params).unwrap();
//! let mut run = DistributedSph::new(universe.world(), solver, DecompositionSettings::default())
//!     .unwrap();
//! run.advance_to(0.1).unwrap();
//! if let Some(all) = run.gather(0) {
//!     println!("{} particles at t = {}", all.len(), run.time());
//! }
//! ```
#![warn(missing_docs)]

mod decomposition;
mod error;
mod exchange;
mod mps;
mod pack;
mod sph;

pub use decomposition::{DecompositionSettings, SlabDecomposition};
pub use error::MpiError;
pub use exchange::ExchangeStats;
pub use mps::DistributedMps;
pub use sph::{DistributedSph, HaloBoundary};
