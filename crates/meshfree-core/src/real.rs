use std::fmt::{Debug, Display};

mod sealed {
    /// Only the workspace implements [`Real`](super::Real).
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// The floating-point scalar of a simulation: `f32` (fast, what the GPU computes in) or `f64`.
///
/// It extends nalgebra's [`RealField`](nalgebra::RealField) with the few conversions that
/// physics code needs to write constants once for both precisions. It is sealed: implemented
/// for `f32` and `f64` only (the kernels' constants, the GPU's buffers and every tolerance in
/// the tests are stated for those two), so code generic over `T: Real` can rely on them.
///
/// ```
/// use meshfree_core::Real;
///
/// fn half_width<T: Real>(dp: T) -> T {
///     T::of(0.5) * dp
/// }
/// assert_eq!(half_width(0.02_f32).to_f64(), 0.5 * f64::from(0.02_f32));
/// assert_eq!(half_width(0.02_f64), 0.01);
/// ```
pub trait Real:
    sealed::Sealed
    + nalgebra::RealField
    + Copy
    + Default
    + Debug
    + Display
    + bytemuck::Pod
    + Send
    + Sync
    + PartialOrd
    + 'static
{
    /// Machine epsilon of the type.
    const EPSILON: Self;
    /// Converts an `f64` constant (rounding to nearest for `f32`).
    fn of(value: f64) -> Self;
    /// Widens to `f64` (exact for both implementations).
    fn to_f64(self) -> f64;
    /// `true` unless the value is NaN or infinite.
    fn finite(self) -> bool;
}

impl Real for f32 {
    const EPSILON: Self = f32::EPSILON;
    #[inline(always)]
    fn of(value: f64) -> Self {
        value as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn finite(self) -> bool {
        self.is_finite()
    }
}

impl Real for f64 {
    const EPSILON: Self = f64::EPSILON;
    #[inline(always)]
    fn of(value: f64) -> Self {
        value
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline(always)]
    fn finite(self) -> bool {
        self.is_finite()
    }
}

/// A position, velocity or force in `D` dimensions (column vector, stored inline).
pub type Vector<T, const D: usize> = nalgebra::SVector<T, D>;

/// `true` when every component of `v` is finite.
#[inline]
pub(crate) fn all_finite<T: Real, const D: usize>(v: &Vector<T, D>) -> bool {
    v.iter().all(|c| c.finite())
}
