//! SPH kernels against what must hold for any kernel: unit integral (lattice sum of W·dV),
//! derivatives equal to finite differences, compact support, and typed errors.

use meshfree_core::{ParameterError, Real, SphKernel, Vector};
use meshfree_kernels::{CubicSpline, QuinticSpline, WendlandC2, WendlandC4};

/// Σ W(|x_k − shift|) dV over a lattice of spacing `h / 8`: a quadrature of ∫W dV.
fn lattice_integral<K: SphKernel<f64, D>, const D: usize>(kernel: &K, shift: f64) -> f64 {
    let dx = kernel.smoothing_length() / 8.0;
    let reach = (kernel.support_radius() / dx).ceil() as i64 + 1;
    let side = (2 * reach + 1) as usize;
    let mut sum = 0.0;
    for flat in 0..side.pow(D as u32) {
        let (mut rest, mut r2) = (flat, 0.0);
        for axis in 0..D {
            let k = (rest % side) as i64 - reach;
            rest /= side;
            let x = k as f64 * dx - shift * (axis + 1) as f64;
            r2 += x * x;
        }
        sum += kernel.value(r2.sqrt());
    }
    sum * dx.powi(D as i32)
}

fn check_kernel<K: SphKernel<f64, D>, const D: usize>(name: &str, kernel: K) {
    let h = kernel.smoothing_length();
    let support = kernel.support_radius();

    // Normalisation: the integral of W is 1. Tolerance 1e-3 (the issue's): the lattice
    // quadrature of a smooth compact kernel at h/dx = 8 is accurate to far better than that, so
    // a wrong α_D (the usual mistake, off by ≥ 0.2 %) fails.
    for shift in [0.0, 0.37 * h / 8.0] {
        let integral = lattice_integral(&kernel, shift);
        assert!(
            (integral - 1.0).abs() < 1e-3,
            "{name} {D}D: ∫W dV = {integral}"
        );
    }

    // dW/dr against central differences over (0, support): relative to max|dW/dr|, 1e-6
    // covers the O(step²) truncation and the rounding of W/step at step = 1e-5 h.
    let step = 1e-5 * h;
    let samples = 400;
    let scale = (1..samples)
        .map(|k| kernel.derivative(support * k as f64 / samples as f64).abs())
        .fold(0.0, f64::max);
    for k in 1..samples {
        let r = support * (k as f64 + 0.5) / samples as f64;
        if (r - support).abs() < 2.0 * step || (r - h).abs() < 2.0 * step {
            continue; // the cubic spline's pieces join at q = 1 (C2: FD still fine, but skip)
        }
        let fd = (kernel.value(r + step) - kernel.value(r - step)) / (2.0 * step);
        let analytic = kernel.derivative(r);
        assert!(
            (fd - analytic).abs() < 1e-6 * scale,
            "{name} {D}D at r = {r}: dW/dr = {analytic}, finite difference {fd}"
        );
        assert!(
            (kernel.gradient_factor(r) * r - analytic).abs() < 1e-12 * scale,
            "{name}: gradient factor inconsistent at r = {r}"
        );
    }

    // The gradient vector against finite differences of W(|x|) along each axis.
    let x = Vector::<f64, D>::from_fn(|i, _| (0.31 + 0.17 * i as f64) * h);
    let grad = kernel.gradient(&x, x.norm());
    for axis in 0..D {
        let mut e = Vector::<f64, D>::zeros();
        e[axis] = step;
        let fd = (kernel.value((x + e).norm()) - kernel.value((x - e).norm())) / (2.0 * step);
        assert!(
            (fd - grad[axis]).abs() < 1e-6 * scale,
            "{name}: ∂W/∂x{axis}"
        );
    }

    // Finite, and the right limit, at the origin.
    let near = kernel.gradient_factor(1e-9 * h);
    let at_zero = kernel.gradient_factor(0.0);
    assert!(at_zero.is_finite() && (near - at_zero).abs() <= 1e-6 * at_zero.abs());
    assert!(kernel.value(0.0) > 0.0 && at_zero < 0.0);

    // Compact support: W, dW/dr and the gradient vanish at and beyond it, and W is continuous.
    for r in [
        support,
        support * (1.0 + 1e-12),
        support * 1.5,
        support * 10.0,
    ] {
        assert_eq!(kernel.value(r), 0.0, "{name}: W({r}) ≠ 0");
        assert_eq!(kernel.derivative(r), 0.0, "{name}: dW/dr({r}) ≠ 0");
        assert_eq!(kernel.gradient_factor(r), 0.0);
    }
    assert!(kernel.value(support * (1.0 - 1e-6)) < 1e-12 * kernel.value(0.0) * 1e3);

    // Monotone decreasing on (0, support).
    let values: Vec<f64> = (0..=samples)
        .map(|k| kernel.value(support * k as f64 / samples as f64))
        .collect();
    assert!(
        values.windows(2).all(|w| w[1] <= w[0]),
        "{name} is not monotone"
    );
}

/// f32 instances agree with f64 ones to single precision.
fn check_f32<K32: SphKernel<f32, D>, K64: SphKernel<f64, D>, const D: usize>(a: K32, b: K64) {
    let support = b.support_radius();
    for k in 0..100 {
        let r = support * k as f64 / 100.0;
        let (w32, w64) = (a.value(r as f32).to_f64(), b.value(r));
        assert!(
            (w32 - w64).abs() <= 1e-6 * b.value(0.0),
            "W at {r}: {w32} vs {w64}"
        );
        let (g32, g64) = (a.gradient_factor(r as f32).to_f64(), b.gradient_factor(r));
        assert!(
            (g32 - g64).abs() <= 1e-5 * b.gradient_factor(0.0).abs(),
            "F at {r}"
        );
    }
}

#[test]
fn wendland_c2_is_eq_5() {
    // Eq. (5) at q = 1, h = 1: α (1/2)^4 · 3, with the paper's α_D.
    let pi = std::f64::consts::PI;
    let k2 = WendlandC2::<f64, 2>::new(1.0).unwrap();
    let k3 = WendlandC2::<f64, 3>::new(1.0).unwrap();
    assert!((k2.value(1.0) - 7.0 / (4.0 * pi) * 3.0 / 16.0).abs() < 1e-15);
    assert!((k3.value(1.0) - 21.0 / (16.0 * pi) * 3.0 / 16.0).abs() < 1e-15);
    let k = WendlandC2::<f64, 3>::new(0.02).unwrap();
    assert!((k.normalisation() - 21.0 / (16.0 * pi * 0.02f64.powi(3))).abs() < 1e-9);
}

#[test]
fn kernels_2d() {
    let h = 0.013;
    check_kernel("Wendland C2", WendlandC2::<f64, 2>::new(h).unwrap());
    check_kernel("Wendland C4", WendlandC4::<f64, 2>::new(h).unwrap());
    check_kernel("cubic spline", CubicSpline::<f64, 2>::new(h).unwrap());
    check_kernel("quintic spline", QuinticSpline::<f64, 2>::new(h).unwrap());
    check_f32(
        WendlandC2::<f32, 2>::new(h as f32).unwrap(),
        WendlandC2::<f64, 2>::new(h as f32 as f64).unwrap(),
    );
    check_f32(
        CubicSpline::<f32, 2>::new(h as f32).unwrap(),
        CubicSpline::<f64, 2>::new(h as f32 as f64).unwrap(),
    );
}

#[test]
fn kernels_3d() {
    let h = 1.5 * 0.0075;
    check_kernel("Wendland C2", WendlandC2::<f64, 3>::new(h).unwrap());
    check_kernel("Wendland C4", WendlandC4::<f64, 3>::new(h).unwrap());
    check_kernel("cubic spline", CubicSpline::<f64, 3>::new(h).unwrap());
    check_kernel("quintic spline", QuinticSpline::<f64, 3>::new(h).unwrap());
    check_f32(
        WendlandC4::<f32, 3>::new(h as f32).unwrap(),
        WendlandC4::<f64, 3>::new(h as f32 as f64).unwrap(),
    );
    check_f32(
        QuinticSpline::<f32, 3>::new(h as f32).unwrap(),
        QuinticSpline::<f64, 3>::new(h as f32 as f64).unwrap(),
    );
}

#[test]
fn bad_smoothing_length_or_dimension_is_a_typed_error() {
    for h in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let err = WendlandC2::<f64, 3>::new(h).unwrap_err();
        assert!(
            matches!(err, ParameterError::Invalid { name: "h", .. }),
            "{err}"
        );
        assert!(err.to_string().contains(&format!("`h` = {h}")), "{err}");
        assert!(CubicSpline::<f32, 2>::new(h as f32).is_err());
        assert!(QuinticSpline::<f64, 2>::new(h).is_err());
        assert!(WendlandC4::<f64, 2>::new(h).is_err());
    }
    let err = WendlandC2::<f64, 1>::new(1.0).unwrap_err();
    assert_eq!(
        err,
        ParameterError::UnsupportedDimension {
            what: "Wendland C2 kernel",
            dimension: 1
        }
    );
    assert!(err.to_string().contains("dimension 1"));
    assert!(CubicSpline::<f64, 4>::new(1.0).is_err());
}
