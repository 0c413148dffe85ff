//! Weakly-compressible SPH on the CPU for **meshfree**: the DualSPHysics formulation of
//! Section 2.2 of the reference paper.
//!
//! | equation | what | where |
//! | --- | --- | --- |
//! | (3), (4) | momentum with Monaghan's artificial viscosity | [`SphSolver`], [`Viscosity::Artificial`] |
//! | (5) | Wendland C2 kernel (any [`SphKernel`](meshfree_core::SphKernel) plugs in) | `meshfree-kernels` |
//! | (6) | continuity with δ-SPH density diffusion | [`DensityDiffusion`] |
//! | (7) | Tait equation of state | [`SphParameters::pressure`] |
//! | — | low-dissipation Riemann term between fluid pairs (Zhang, Hu & Adams 2017), and at walls along their normals, optional | [`PressureDissipation`] |
//! | — | no tension at the free surface (found by the divergence of position, Lee et al. 2008), optional | [`FreeSurfacePressure`] |
//! | — | dynamic boundary conditions (Crespo et al. 2007) | [`DynamicBoundary`] (`meshfree-boundary`) |
//! | — | modified DBC with ghost nodes (English et al. 2022) | [`ModifiedDynamicBoundary`] (`meshfree-boundary`) |
//! | — | symplectic and Verlet integration, variable time step | [`Integrator`] |
//!
//! # Example: a column at rest
//! ```
//! use meshfree_core::{ParticleKind, ParticleSet, Vector};
//! use meshfree_sph::{SphParameters, SphSolver};
//!
//! let (dp, depth) = (0.05, 0.3);
//! let (lo, hi) = (Vector::from([0.0, 0.0]), Vector::from([0.3, depth]));
//! let mut particles = ParticleSet::<f64, 2>::new();
//! particles.fill_box(ParticleKind::Fluid, lo, hi, dp, 1000.0).unwrap();
//! particles.fill_tank_walls(&[ParticleKind::Boundary; 3], lo, hi, dp, true, 1000.0).unwrap();
//!
//! let margin = Vector::repeat(0.5);
//! let params = SphParameters::new(dp, depth, lo - margin, hi + margin);
//! for i in 0..particles.len() {
//!     let depth_i = depth - particles.positions()[i].y;
//!     particles.densities_mut()[i] = params.hydrostatic_density(depth_i);
//! }
//! let mut solver = SphSolver::new(particles, params).unwrap();
//! for _ in 0..10 {
//!     solver.step().unwrap();
//! }
//! assert!(solver.kinetic_energy() < 1e-3);
//! ```
#![warn(missing_docs)]

mod check;
mod error;
pub mod operators;
mod params;
mod solver;

pub use check::check_particles;
pub use error::SphError;
pub use meshfree_boundary::{DynamicBoundary, ModifiedDynamicBoundary, Slip, SphWall, Tension};
pub use meshfree_core::guard::GuardAction;
pub use meshfree_core::{SolidDensity, SphBoundary, SphSolidPass, WallTension};
pub use params::{
    DensityDiffusion, EscapePolicy, FreeSurfacePressure, Integrator, PairEvaluation, Power,
    PressureDissipation, SphParameters, SphSetup, Viscosity,
};
pub use solver::{force_on_solids, GhostFields, SphCpuBackend, SphHalo, SphSolver};
