//! The Moving Particle Semi-implicit method (MPS) for **meshfree**: Section 2.3 of the
//! reference paper.
//!
//! | equation | what | where |
//! | --- | --- | --- |
//! | (8) | weight function (any [`MpsWeight`](meshfree_core::MpsWeight) plugs in) | `meshfree-kernels` |
//! | (9)–(12) | number density, gradient, Laplacian, λ | [`MpsOperators`] |
//! | (13) | pressure Poisson equation with α_c and γ | [`ppe`], [`MpsSolver`] |
//! | (14) | first-order corrected pressure gradient with P̂ | [`MpsOperators::corrected_gradient`] |
//! | (15), (16) | velocity and position correction | [`MpsSolver`] |
//! | — | NPCD free-surface detection (Tsukamoto et al. 2016) | [`FreeSurface`] |
//! | — | wall + dummy particles | [`WallAndDummy`] |
//!
//! MPS computes in `f64`: the pressure Poisson equation's conditioning needs it.
#![warn(missing_docs)]

mod amg;
mod error;
mod operators;
mod params;
pub mod ppe;
mod solver;

pub use error::MpsError;
pub use meshfree_boundary::WallAndDummy;
pub use meshfree_core::guard::GuardAction;
pub use meshfree_core::MpsBoundary;
pub use operators::MpsOperators;
pub use params::{
    Collision, FreeSurface, LaplacianLambda, MpsParameters, MpsSetup, Preconditioner,
    PressureGradient, SourceTerm, SurfacePressure, TimeStep,
};
pub use solver::{MpsCpuBackend, MpsHalo, MpsSolver, MpsStepInfo};
