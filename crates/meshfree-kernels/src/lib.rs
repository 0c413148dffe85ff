//! SPH smoothing kernels and MPS weight functions of **meshfree**, for 2D and 3D.
//!
//! SPH kernels implement [`SphKernel`](meshfree_core::SphKernel) for `D = 2` and `D = 3`
//! (the normalisation `α_D` is chosen per dimension at construction):
//!
//! | kernel | support | notes |
//! | --- | --- | --- |
//! | [`WendlandC2`] | `2h` | Eq. (5) of the reference paper; DualSPHysics' default ("quintic Wendland") |
//! | [`WendlandC4`] | `2h` | smoother, wider effective support at the same `h` |
//! | [`CubicSpline`] | `2h` | Monaghan & Lattanzio (1985), the classic B-spline |
//! | [`QuinticSpline`] | `3h` | Morris (1996) quintic B-spline |
//!
//! MPS weight functions implement [`MpsWeight`](meshfree_core::MpsWeight):
//! [`StandardWeight`] (Eq. (8)), [`SmoothStandardWeight`] and [`PolynomialWeight`].
//! [`lattice_constants`] gives the initial particle number density `n0` and `λ0` (Eqs. (9) and
//! (12)) of a square or cubic lattice.
//!
//! All kernels evaluate in the precision they are instantiated with (`f32` or `f64`).
//! `new(h)` takes `D` from where the kernel is used (a solver's particles); where nothing fixes
//! it, `new_2d(h)` and `new_3d(h)` name it:
//!
//! ```
//! use meshfree_core::SphKernel;
//! use meshfree_kernels::WendlandC2;
//!
//! let kernel = WendlandC2::new_3d(0.015_f64).unwrap(); // `WendlandC2::new` would need `::<f64, 3>`
//! assert_eq!(kernel.support_radius(), 0.03);
//! ```
//!
//! ```
//! use meshfree_kernels::{WendlandC2, lattice_constants, StandardWeight};
//! use meshfree_core::SphKernel;
//!
//! let dp = 0.01_f64;
//! let kernel = WendlandC2::<f64, 3>::new(1.5 * dp).unwrap(); // 2h = 3 dp (Table 1)
//! assert_eq!(kernel.support_radius(), 3.0 * dp);
//!
//! let weight = StandardWeight::new(2.1 * dp).unwrap(); // r_e = 2.1 l0 (Table 1)
//! let lattice = lattice_constants::<f64, _, 3>(&weight, dp).unwrap();
//! assert!(lattice.n0 > 0.0 && lattice.lambda0 > 0.0);
//! ```
#![warn(missing_docs)]

mod lattice;
mod mps;
mod sph;

pub use lattice::{lattice_constants, LatticeConstants};
pub use mps::{PolynomialWeight, SmoothStandardWeight, StandardWeight, MIN_DISTANCE_FRACTION};
pub use sph::{CubicSpline, QuinticSpline, WendlandC2, WendlandC4};
