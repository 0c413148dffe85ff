//! The GPU's kernel seam: an SPH kernel the GPU backend can run provides its WGSL.

use meshfree_core::SphKernel;
use meshfree_kernels::{WendlandC2, WendlandC4};

/// An SPH kernel that the GPU backend runs: [`SphKernel`] in f32 and 3D, plus the WGSL of its
/// value and gradient.
///
/// [`wgsl`](Self::wgsl) defines two functions, which the shader calls for every pair within
/// the support:
/// - `fn kernel_value(r: f32) -> f32`, `W(r)`;
/// - `fn gradient_factor(r: f32) -> f32`, `(dW/dr) / r`, finite at `r = 0`.
///
/// Both may read `params.inv_h` (`1/h`) and `params.kernel_alpha` (the kernel's
/// [`normalisation`](SphKernel::normalisation)), and must return 0 for `r/h` at or beyond
/// the support (`support_radius() · inv_h`). The GPU evaluates them in f32; write the same
/// sequence of operations as the CPU kernel for agreement to rounding.
///
/// # Example
/// A user's kernel for the GPU: the cone `W = α (1 − q/2)` on `q < 2`, `α = 3 / (2π h³)`
/// (its CPU side as [`SphKernel`], its GPU side as WGSL with the same operations):
/// ```
/// use meshfree_core::SphKernel;
/// use meshfree_gpu::GpuKernel;
///
/// #[derive(Clone, Copy, Debug)]
/// struct Cone { h: f32 }
/// impl SphKernel<f32, 3> for Cone {
///     fn smoothing_length(&self) -> f32 { self.h }
///     fn support_radius(&self) -> f32 { 2.0 * self.h }
///     fn normalisation(&self) -> f32 { 3.0 / (2.0 * std::f32::consts::PI * self.h.powi(3)) }
///     fn value(&self, r: f32) -> f32 {
///         let q = r / self.h;
///         if q >= 2.0 { 0.0 } else { self.normalisation() * (1.0 - 0.5 * q) }
///     }
///     fn derivative(&self, r: f32) -> f32 {
///         if r / self.h >= 2.0 { 0.0 } else { -0.5 * self.normalisation() / self.h }
///     }
///     fn gradient_factor(&self, r: f32) -> f32 {
///         if r > 0.0 { self.derivative(r) / r } else { 0.0 }
///     }
/// }
/// impl GpuKernel for Cone {
///     fn wgsl(&self) -> String {
///         "
/// fn kernel_value(r: f32) -> f32 {
///     let q = r * params.inv_h;
///     if (q >= 2.0) { return 0.0; }
///     return params.kernel_alpha * (1.0 - 0.5 * q);
/// }
/// fn gradient_factor(r: f32) -> f32 {
///     let q = r * params.inv_h;
///     if (q >= 2.0 || r <= 0.0) { return 0.0; }
///     return -0.5 * params.kernel_alpha * params.inv_h / r;
/// }
/// ".into()
///     }
/// }
/// let cone = Cone { h: 0.015 };
/// assert!(cone.wgsl().contains("fn gradient_factor(r: f32) -> f32"));
/// // The library's kernels give theirs the same way.
/// let c2 = meshfree_kernels::WendlandC2::<f32, 3>::new(0.015).unwrap();
/// assert!(c2.wgsl().contains("fn kernel_value(r: f32) -> f32"));
/// ```
pub trait GpuKernel: SphKernel<f32, 3> + 'static {
    /// The WGSL of `kernel_value` and `gradient_factor`.
    fn wgsl(&self) -> String;
}

/// Wendland C2, Eq. (5): `W = α (1 − q/2)⁴ (2q + 1)`, support `2h`.
impl GpuKernel for WendlandC2<f32, 3> {
    fn wgsl(&self) -> String {
        "
// Wendland C2, Eq. (5): W(r).
fn kernel_value(r: f32) -> f32 {
    let q = r * params.inv_h;
    if (q >= 2.0) {
        return 0.0;
    }
    let t = 1.0 - 0.5 * q;
    return params.kernel_alpha * t * t * t * t * (2.0 * q + 1.0);
}

// Wendland C2: (dW/dr) / r = α/h² · (−5 (1 − q/2)³).
fn gradient_factor(r: f32) -> f32 {
    let q = r * params.inv_h;
    if (q >= 2.0) {
        return 0.0;
    }
    let t = 1.0 - 0.5 * q;
    return params.kernel_alpha * params.inv_h * params.inv_h * (-5.0 * t * t * t);
}
"
        .into()
    }
}

/// Wendland C4: with `s = q/2`, `W = α (1 − s)⁶ (35 s²/3 + 6 s + 1)`, support `2h`.
impl GpuKernel for WendlandC4<f32, 3> {
    fn wgsl(&self) -> String {
        "
// Wendland C4: W(r).
fn kernel_value(r: f32) -> f32 {
    let q = r * params.inv_h;
    if (q >= 2.0) {
        return 0.0;
    }
    let s = 0.5 * q;
    let t = 1.0 - s;
    let t3 = t * t * t;
    return params.kernel_alpha * (t3 * t3 * ((35.0 / 3.0) * s * s + 6.0 * s + 1.0));
}

// Wendland C4: (dW/dr) / r = α/h² · (−14/3 (1 − s)⁵ (5s + 1)).
fn gradient_factor(r: f32) -> f32 {
    let q = r * params.inv_h;
    if (q >= 2.0) {
        return 0.0;
    }
    let s = 0.5 * q;
    let t = 1.0 - s;
    let t2 = t * t;
    return params.kernel_alpha * params.inv_h * params.inv_h
        * ((-14.0 / 3.0) * t2 * t2 * t * (5.0 * s + 1.0));
}
"
        .into()
    }
}
