use crate::real::{Real, Vector};

/// A radial SPH smoothing kernel `W(r, h)` in `D` dimensions, normalised so that its integral
/// over space is 1 (Eq. (5) of the reference paper is the Wendland C2 instance).
///
/// Implementations must vanish, with their derivative, at and beyond
/// [`support_radius`](Self::support_radius).
///
/// # Example
/// A kernel is a small `Copy` value; the SPH operators only call these methods:
/// ```
/// use meshfree_core::{SphKernel, Real, Vector};
///
/// /// Sum of W over the neighbours at the given distances: a number-density estimate.
/// fn kernel_sum<T: Real, K: SphKernel<T, 2>>(kernel: &K, distances: &[T]) -> T {
///     distances.iter().map(|&r| kernel.value(r)).fold(T::zero(), |a, b| a + b)
/// }
///
/// #[derive(Clone, Copy, Debug)]
/// struct Cone { h: f64 } // W = α (1 - q/2) on q < 2, α = 3 / (4π h²)
/// impl SphKernel<f64, 2> for Cone {
///     fn smoothing_length(&self) -> f64 { self.h }
///     fn support_radius(&self) -> f64 { 2.0 * self.h }
///     fn normalisation(&self) -> f64 { 3.0 / (4.0 * std::f64::consts::PI * self.h * self.h) }
///     fn value(&self, r: f64) -> f64 {
///         self.normalisation() * (1.0 - r / (2.0 * self.h)).max(0.0)
///     }
///     fn derivative(&self, r: f64) -> f64 {
///         if r < 2.0 * self.h { -self.normalisation() / (2.0 * self.h) } else { 0.0 }
///     }
///     fn gradient_factor(&self, r: f64) -> f64 { if r > 0.0 { self.derivative(r) / r } else { 0.0 } }
/// }
/// let cone = Cone { h: 1.0 };
/// assert!(kernel_sum(&cone, &[0.0, 1.0, 2.5]) > 0.0);
/// let far = Vector::<f64, 2>::from([3.0, 0.0]);
/// assert_eq!(cone.gradient(&far, 3.0), Vector::<f64, 2>::zeros());
/// ```
pub trait SphKernel<T: Real, const D: usize>: Copy + Send + Sync + std::fmt::Debug {
    /// Smoothing length `h`.
    fn smoothing_length(&self) -> T;
    /// Radius beyond which `W` is zero (`2h` for the Wendland C2 kernel of Eq. (5)).
    fn support_radius(&self) -> T;
    /// The dimension-dependent factor `α_D` in front of the kernel's polynomial.
    fn normalisation(&self) -> T;
    /// `W(r)`, for `r ≥ 0`.
    fn value(&self, r: T) -> T;
    /// `dW/dr` at `r ≥ 0`.
    fn derivative(&self, r: T) -> T;
    /// `(dW/dr) / r`, finite as `r → 0`: the gradient is `r_ij · gradient_factor(|r_ij|)`.
    fn gradient_factor(&self, r: T) -> T;
    /// `∇_i W(|r_ij|)` with `r_ij = x_i − x_j` and `r = |r_ij|`.
    #[inline]
    fn gradient(&self, r_ij: &Vector<T, D>, r: T) -> Vector<T, D> {
        r_ij * self.gradient_factor(r)
    }
}

/// An [`SphKernel`] behind a reference, as a solver lends its kernel to probes
/// ([`ProbeContext::kernel`](crate::ProbeContext::kernel)): `SphKernel` is `Copy`, so it cannot
/// be a trait object itself; every kernel is a `KernelFunction` (a blanket implementation), and
/// [`KernelRef`] turns `&dyn KernelFunction` back into an `SphKernel`.
pub trait KernelFunction<T: Real, const D: usize>: Send + Sync + std::fmt::Debug {
    /// [`SphKernel::smoothing_length`].
    fn smoothing_length(&self) -> T;
    /// [`SphKernel::support_radius`].
    fn support_radius(&self) -> T;
    /// [`SphKernel::normalisation`].
    fn normalisation(&self) -> T;
    /// [`SphKernel::value`].
    fn value(&self, r: T) -> T;
    /// [`SphKernel::derivative`].
    fn derivative(&self, r: T) -> T;
    /// [`SphKernel::gradient_factor`].
    fn gradient_factor(&self, r: T) -> T;
}

impl<T: Real, const D: usize, K: SphKernel<T, D>> KernelFunction<T, D> for K {
    fn smoothing_length(&self) -> T {
        SphKernel::smoothing_length(self)
    }
    fn support_radius(&self) -> T {
        SphKernel::support_radius(self)
    }
    fn normalisation(&self) -> T {
        SphKernel::normalisation(self)
    }
    fn value(&self, r: T) -> T {
        SphKernel::value(self, r)
    }
    fn derivative(&self, r: T) -> T {
        SphKernel::derivative(self, r)
    }
    fn gradient_factor(&self, r: T) -> T {
        SphKernel::gradient_factor(self, r)
    }
}

/// A borrowed kernel of any type, as an [`SphKernel`] (see [`KernelFunction`]).
///
/// # Example
/// ```
/// use meshfree_core::{KernelRef, SphKernel};
///
/// #[derive(Clone, Copy, Debug)]
/// struct Flat; // W = 1/π on r < 1 (2D)
/// impl SphKernel<f64, 2> for Flat {
///     fn smoothing_length(&self) -> f64 { 0.5 }
///     fn support_radius(&self) -> f64 { 1.0 }
///     fn normalisation(&self) -> f64 { 1.0 / std::f64::consts::PI }
///     fn value(&self, r: f64) -> f64 { if r < 1.0 { self.normalisation() } else { 0.0 } }
///     fn derivative(&self, _r: f64) -> f64 { 0.0 }
///     fn gradient_factor(&self, _r: f64) -> f64 { 0.0 }
/// }
/// // `KernelFunction` is not imported: its methods share `SphKernel`'s names.
/// let lent: &dyn meshfree_core::KernelFunction<f64, 2> = &Flat;
/// let kernel = KernelRef(lent);
/// assert_eq!(kernel.value(0.5), Flat.value(0.5));
/// ```
#[derive(Clone, Copy)]
pub struct KernelRef<'a, T: Real, const D: usize>(pub &'a dyn KernelFunction<T, D>);

impl<T: Real, const D: usize> std::fmt::Debug for KernelRef<'_, T, D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl<T: Real, const D: usize> SphKernel<T, D> for KernelRef<'_, T, D> {
    fn smoothing_length(&self) -> T {
        self.0.smoothing_length()
    }
    fn support_radius(&self) -> T {
        self.0.support_radius()
    }
    fn normalisation(&self) -> T {
        self.0.normalisation()
    }
    fn value(&self, r: T) -> T {
        self.0.value(r)
    }
    fn derivative(&self, r: T) -> T {
        self.0.derivative(r)
    }
    fn gradient_factor(&self, r: T) -> T {
        self.0.gradient_factor(r)
    }
}

/// An MPS weight function `w(r)` with effective radius `r_e` (Eq. (8) of the reference paper
/// is the standard instance). Weights are zero for `r ≥ r_e`.
///
/// # Example
/// ```
/// use meshfree_core::MpsWeight;
///
/// #[derive(Clone, Copy, Debug)]
/// struct Quadratic { re: f64 } // w = (1 - r/r_e)²
/// impl MpsWeight<f64> for Quadratic {
///     fn effective_radius(&self) -> f64 { self.re }
///     fn value(&self, r: f64) -> f64 { if r < self.re { (1.0 - r / self.re).powi(2) } else { 0.0 } }
/// }
/// // Particle number density of Eq. (9) for two neighbours:
/// let w = Quadratic { re: 2.1 };
/// let n: f64 = [1.0, 2.0].iter().map(|&r| w.value(r)).sum();
/// assert!(n > 0.0);
/// ```
pub trait MpsWeight<T: Real>: Copy + Send + Sync + std::fmt::Debug {
    /// Effective radius `r_e`.
    fn effective_radius(&self) -> T;
    /// `w(r)` for `r ≥ 0`; finite for every finite `r` (a weight that is singular at 0 must
    /// document how it bounds itself).
    fn value(&self, r: T) -> T;
    /// `dw/dr` for `0 < r < r_e` (the rate of change of the number density, used by the
    /// higher-order source term of the pressure equation). The default is a central
    /// difference of [`value`](Self::value) over `1e-6 r_e` (one-sided at the cut-off); the
    /// library's weights give it exactly.
    fn derivative(&self, r: T) -> T {
        let re = self.effective_radius();
        let step = re * T::of(1e-6);
        let (lo, hi) = ((r - step).max(T::zero()), (r + step).min(re));
        if hi > lo {
            (self.value(hi) - self.value(lo)) / (hi - lo)
        } else {
            T::zero()
        }
    }
}
