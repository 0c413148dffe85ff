//! Domain decomposition over MPI for **meshfree**: one slab of the domain a process (rank),
//! exchanges through the `mpi` crate (rsmpi) on the system's MPI (OpenMPI on Debian:
//! `libopenmpi-dev`, `openmpi-bin`; rsmpi's build needs `clang`/`libclang-dev`).
//!
//! | what | where |
//! | --- | --- |
//! | slabs along cell planes of the longest axis, balanced by fluid count, rebalanced past a threshold | [`SlabDecomposition`], [`DecompositionSettings`] |
//! | SPH (DBC, symplectic, both pair schedules): migration and ghosts before each step, the time step from the global maxima of its criteria, ghosts refreshed before the corrector's pass, failures agreed | [`DistributedSph`] |
//! | each rank's part of a checkpoint, resumed with the same rank count | [`DistributedSph::save_state`], [`DistributedSph::resume`] |
//! | what crossed, and the time spent in MPI | [`ExchangeStats`] |
//!
//! Not yet decomposed: MPS and its pressure Poisson equation, mDBC, the Verlet integrator,
//! the scene layer (`meshfree run` under `mpirun`, its outputs and `meshfree resume`). See
//! `docs/scale-out.md` in the repository.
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
mod pack;
mod sph;

pub use decomposition::SlabDecomposition;
pub use error::MpiError;
pub use exchange::ExchangeStats;
pub use sph::{DecompositionSettings, DistributedSph};
