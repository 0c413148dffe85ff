//! SPH smoothing kernels. Each stores `h`, `1/h` and `α_D` so that an evaluation is a handful
//! of multiplications.

mod cubic_spline;
mod quintic_spline;
mod wendland;

pub use cubic_spline::CubicSpline;
pub use quintic_spline::QuinticSpline;
pub use wendland::{WendlandC2, WendlandC4};

use meshfree_core::{ParameterError, Real};
use std::f64::consts::PI;

/// `h`, `1/h` and the normalisation `α_D = c_D / (π h^D)` of a kernel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Scale<T> {
    pub h: T,
    pub inv_h: T,
    pub alpha: T,
    /// Support radius; evaluations test `r` against it (not `q` against its multiple of `h`)
    /// so that `W(support) = 0` exactly despite the rounding of `1/h`.
    pub support: T,
}

impl<T: Real> Scale<T> {
    /// `c2` and `c3` are the constants of `α_D = c_D / (π h^D)` in 2D and 3D.
    pub fn new<const D: usize>(
        what: &'static str,
        h: T,
        support_in_h: f64,
        c2: f64,
        c3: f64,
    ) -> Result<Self, ParameterError> {
        ParameterError::check_dimension(what, D)?;
        let h64 = h.to_f64();
        ParameterError::check_positive("h", h64)?;
        let alpha = if D == 2 {
            c2 / (PI * h64 * h64)
        } else {
            c3 / (PI * h64 * h64 * h64)
        };
        Ok(Self {
            h,
            inv_h: T::of(1.0 / h64),
            alpha: T::of(alpha),
            support: T::of(support_in_h) * h,
        })
    }
}

/// Implements [`SphKernel`](meshfree_core::SphKernel) from the kernel's `shape(q) -> (W/α,
/// (dW/dr)/(r α / h²))`, so each kernel only writes its polynomial once.
macro_rules! impl_sph_kernel {
    ($kernel:ident) => {
        impl<T: meshfree_core::Real> $kernel<T, 2> {
            #[doc = concat!("The 2D `", stringify!($kernel), "` of smoothing length `h`: `new(h)` with the")]
            /// dimension in the name, for code where nothing else fixes `D`
            /// (`let k = WendlandC2::new(h)?; k.support_radius()` cannot infer it).
            pub fn new_2d(h: T) -> Result<Self, meshfree_core::ParameterError> {
                Self::new(h)
            }
        }

        impl<T: meshfree_core::Real> $kernel<T, 3> {
            #[doc = concat!("The 3D `", stringify!($kernel), "` of smoothing length `h`: `new(h)` with the")]
            /// dimension in the name, for code where nothing else fixes `D`.
            pub fn new_3d(h: T) -> Result<Self, meshfree_core::ParameterError> {
                Self::new(h)
            }
        }

        impl<T: meshfree_core::Real, const D: usize> meshfree_core::SphKernel<T, D>
            for $kernel<T, D>
        {
            #[inline]
            fn smoothing_length(&self) -> T {
                self.scale.h
            }
            #[inline]
            fn support_radius(&self) -> T {
                self.scale.support
            }
            #[inline]
            fn normalisation(&self) -> T {
                self.scale.alpha
            }
            #[inline]
            fn value(&self, r: T) -> T {
                if r >= self.scale.support {
                    return T::zero();
                }
                self.scale.alpha * Self::shape(r * self.scale.inv_h)
            }
            #[inline]
            fn derivative(&self, r: T) -> T {
                if r >= self.scale.support {
                    return T::zero();
                }
                let q = r * self.scale.inv_h;
                self.scale.alpha * self.scale.inv_h * self.scale.inv_h * r * Self::factor_shape(q)
            }
            #[inline]
            fn gradient_factor(&self, r: T) -> T {
                if r >= self.scale.support {
                    return T::zero();
                }
                let q = r * self.scale.inv_h;
                self.scale.alpha * self.scale.inv_h * self.scale.inv_h * Self::factor_shape(q)
            }
        }
    };
}
pub(crate) use impl_sph_kernel;
