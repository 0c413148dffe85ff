//! The GPU backend of meshfree: weakly-compressible SPH in WGSL compute shaders on any adapter
//! that [wgpu](https://wgpu.rs) reaches (Vulkan, Metal, DX12; Mesa's lavapipe on machines
//! without a GPU), in f32.
//!
//! [`GpuSphSolver`] runs the physics of [`meshfree_sph::SphSolver`] (Eqs. (3)–(7) of the
//! reference paper, dynamic boundaries, symplectic integration, variable Δt) with the whole
//! step on the GPU: cell-list build (atomic histogram, prefix scan, scatter), interaction,
//! integration and the reduction of the time-step criteria. [`GpuBackend`] implements
//! [`meshfree_core::Backend`] for the same [`meshfree_sph::SphParameters`] as the CPU backend,
//! so a driver switches with one value.
//!
//! ```no_run
//! use meshfree_core::{Backend, ParticleKind, ParticleSet, Solver, Vector};
//! use meshfree_gpu::GpuBackend;
//! use meshfree_sph::SphParameters;
//!
//! let (lo, hi) = (Vector::zeros(), Vector::from([0.4f32, 0.4, 0.4]));
//! let mut particles = ParticleSet::new();
//! particles.fill_box(ParticleKind::Fluid, lo, Vector::from([0.2, 0.4, 0.2]), 0.02, 1000.0)?;
//! particles.fill_tank_walls(&[ParticleKind::Boundary; 3], lo, hi, 0.02, true, 1000.0)?;
//! let params = SphParameters::new(0.02, 0.2, lo - Vector::repeat(0.1), hi + Vector::repeat(0.1));
//! for i in 0..particles.len() {
//!     let depth = 0.2 - particles.positions()[i].z;
//!     particles.densities_mut()[i] = params.hydrostatic_density(depth);
//! }
//! // Fails with a clear message (and a hint to use the CPU backend) where no adapter exists.
//! let mut solver = GpuBackend::new().build(particles, params)?;
//! solver.advance_to(0.1)?;
//! let mut state = ParticleSet::new();
//! solver.read_state(&mut state)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

mod context;
mod error;
mod kernel;
mod solver;
mod status;

pub use context::GpuContext;
pub use error::GpuError;
pub use kernel::GpuKernel;
pub use solver::{GpuBackend, GpuSphSolver};
/// The wgpu this backend is built on (for [`GpuContext::with_backends`]).
pub use wgpu;
