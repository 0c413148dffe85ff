//! First-order corrected SPH interpolation at an arbitrary point (Liu & Liu 2006), the operator
//! of mDBC's ghost nodes (English et al. 2022, Eqs. 9–12) and of the wall-pressure probes.
//!
//! A field `φ` is taken as linear around the point `x_g`,
//! `φ_b ≈ φ_g + ∇φ·(x_b − x_g)`; multiplying by `V_b W_gb` and by `V_b ∇W_gb` and summing over
//! the neighbours gives the `(D+1)×(D+1)` system
//!
//! ```text
//! [ Σ V W      Σ V r_k W     ] [  φ_g ]   [ Σ V φ W  ]
//! [ Σ V ∇_j W  Σ V r_k ∇_j W ] [ −∇φ  ] = [ Σ V φ ∇W ]      r = x_g − x_b
//! ```
//!
//! solved exactly for a linear field whenever the matrix is regular. Where it is not (few or
//! one-sided neighbours, |det| below a limit: 1e-3, DualSPHysics' choice) the Shepard value
//! `Σ V φ W / Σ V W` is used instead, and without neighbours nothing is returned.
//!
//! Sums are accumulated and solved in `f64` whatever `T` is (a 4×4 solve in `f32` loses the
//! gradient near a free surface).

use meshfree_core::{Real, SphKernel, Vector};

/// How an interpolated value was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    /// First-order corrected (value and gradient).
    First,
    /// Shepard-normalised value, no gradient (the correction matrix was singular).
    Zeroth,
}

/// A value and gradient at a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interpolated<T: Real, const D: usize> {
    /// `φ` at the point.
    pub value: T,
    /// `∇φ` at the point (zero for [`Order::Zeroth`]).
    pub gradient: Vector<T, D>,
    /// How it was obtained.
    pub order: Order,
}

impl<T: Real, const D: usize> Interpolated<T, D> {
    /// The linear extrapolation `φ + ∇φ·(x − x_g)` to a point displaced by `displacement`
    /// from the interpolation point.
    pub fn at(&self, displacement: &Vector<T, D>) -> T {
        self.value + self.gradient.dot(displacement)
    }
}

/// The number of sums a set of [`Moments`] carries as an array: the matrix's 16 and the
/// right-hand side's 4 (those beyond `D + 1` stay 0).
pub const MOMENTS_LEN: usize = 20;

/// The sums of the correction system, accumulated one neighbour at a time.
#[derive(Clone, Copy, Debug)]
pub struct Moments<const D: usize> {
    matrix: [[f64; 4]; 4],
    rhs: [f64; 4],
}

impl<const D: usize> Default for Moments<D> {
    fn default() -> Self {
        Self {
            matrix: [[0.0; 4]; 4],
            rhs: [0.0; 4],
        }
    }
}

impl<const D: usize> Moments<D> {
    /// Empty sums.
    pub fn new() -> Self {
        assert!(D <= 3, "corrected interpolation is written for D <= 3");
        Self::default()
    }

    /// Adds neighbour `b` of volume `volume` carrying `value`, at `offset = x_g − x_b` with
    /// kernel value `w` and gradient factor `(dW/dr)/r` (so `∇_g W = offset · grad_factor`).
    #[inline(always)]
    pub fn add<T: Real>(
        &mut self,
        volume: T,
        value: T,
        offset: &Vector<T, D>,
        w: T,
        grad_factor: T,
    ) {
        let (v, phi, w, f) = (
            volume.to_f64(),
            value.to_f64(),
            w.to_f64(),
            grad_factor.to_f64(),
        );
        let mut basis = [0.0; 4];
        basis[0] = v * w;
        for j in 0..D {
            basis[1 + j] = v * f * offset[j].to_f64();
        }
        for (row, &b) in basis.iter().enumerate().take(D + 1) {
            self.matrix[row][0] += b;
            for k in 0..D {
                self.matrix[row][1 + k] += b * offset[k].to_f64();
            }
            self.rhs[row] += b * phi;
        }
    }

    /// The sums as a flat array (the matrix row by row, then the right-hand side): what one
    /// rank of a decomposed run sends for a point whose neighbours other ranks hold too.
    pub fn to_array(&self) -> [f64; MOMENTS_LEN] {
        let mut out = [0.0; MOMENTS_LEN];
        for (row, values) in self.matrix.iter().enumerate() {
            out[4 * row..4 * row + 4].copy_from_slice(values);
        }
        out[16..].copy_from_slice(&self.rhs);
        out
    }

    /// Adds the sums of [`to_array`](Self::to_array) from another set of neighbours: the
    /// moments over the union of the two (the sums are linear in the neighbours).
    pub fn add_array(&mut self, sums: &[f64; MOMENTS_LEN]) {
        for (row, values) in self.matrix.iter_mut().enumerate() {
            for (entry, &v) in values.iter_mut().zip(&sums[4 * row..4 * row + 4]) {
                *entry += v;
            }
        }
        for (entry, &v) in self.rhs.iter_mut().zip(&sums[16..]) {
            *entry += v;
        }
    }

    /// `Σ V W`, the kernel sum (the Shepard denominator).
    pub fn kernel_sum(&self) -> f64 {
        self.matrix[0][0]
    }

    /// The value and gradient at the point: first order when `|det| ≥ determinant_limit`,
    /// Shepard otherwise, `None` when the kernel sum is not above `min_kernel_sum` (no, or
    /// too few, neighbours).
    pub fn solve<T: Real>(
        &self,
        determinant_limit: f64,
        min_kernel_sum: f64,
    ) -> Option<Interpolated<T, D>> {
        let sum = self.kernel_sum();
        if !(sum > 0.0 && sum >= min_kernel_sum) {
            return None;
        }
        let n = D + 1;
        let (mut a, mut b) = (self.matrix, self.rhs);
        let mut determinant = 1.0;
        for col in 0..n {
            let pivot = (col..n)
                .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
                .unwrap_or(col);
            if pivot != col {
                a.swap(pivot, col);
                b.swap(pivot, col);
                determinant = -determinant;
            }
            let p = a[col][col];
            determinant *= p;
            if p == 0.0 {
                break;
            }
            let pivot_row = a[col];
            for row in col + 1..n {
                let factor = a[row][col] / p;
                for (entry, &above) in a[row][col..n].iter_mut().zip(&pivot_row[col..n]) {
                    *entry -= factor * above;
                }
                b[row] -= factor * b[col];
            }
        }
        if determinant.abs() >= determinant_limit && determinant.is_finite() {
            let mut x = [0.0; 4];
            for row in (0..n).rev() {
                let known: f64 = (row + 1..n).map(|k| a[row][k] * x[k]).sum();
                x[row] = (b[row] - known) / a[row][row];
            }
            // The unknowns are [φ_g, −∇φ].
            Some(Interpolated {
                value: T::of(x[0]),
                gradient: Vector::from_fn(|j, _| T::of(-x[1 + j])),
                order: Order::First,
            })
        } else {
            Some(Interpolated {
                value: T::of(self.rhs[0] / sum),
                gradient: Vector::zeros(),
                order: Order::Zeroth,
            })
        }
    }
}

/// The determinant limit of DualSPHysics' mDBC: below it the correction falls back to Shepard.
pub const DETERMINANT_LIMIT: f64 = 1e-3;

/// Corrected interpolation at `point` from the particles that `visit_near` hands out:
/// `visit_near(point, add)` must call `add(index, offset = point − x_b, distance)` for every
/// particle within the kernel support; `sample(index)` gives its volume and value, or `None`
/// for a particle that does not count (a solid, say).
pub fn interpolate<T, const D: usize, K>(
    kernel: &K,
    point: &Vector<T, D>,
    visit_near: impl FnOnce(&Vector<T, D>, &mut dyn FnMut(usize, &Vector<T, D>, T)),
    sample: impl Fn(usize) -> Option<(T, T)>,
    determinant_limit: f64,
) -> Option<Interpolated<T, D>>
where
    T: Real,
    K: SphKernel<T, D>,
{
    moments(kernel, point, visit_near, sample).solve(determinant_limit, 0.0)
}

/// The sums of [`interpolate`] at `point`, before the solve: sums over disjoint sets of
/// neighbours (one rank's particles each) add up ([`Moments::add_array`]) to those over their
/// union, which [`Moments::solve`] then solves as `interpolate` does.
pub fn moments<T, const D: usize, K>(
    kernel: &K,
    point: &Vector<T, D>,
    visit_near: impl FnOnce(&Vector<T, D>, &mut dyn FnMut(usize, &Vector<T, D>, T)),
    sample: impl Fn(usize) -> Option<(T, T)>,
) -> Moments<D>
where
    T: Real,
    K: SphKernel<T, D>,
{
    let support = kernel.support_radius();
    let mut moments = Moments::<D>::new();
    visit_near(point, &mut |index, offset, r| {
        if r >= support {
            return;
        }
        if let Some((volume, value)) = sample(index) {
            moments.add(
                volume,
                value,
                offset,
                kernel.value(r),
                kernel.gradient_factor(r),
            );
        }
    });
    moments
}

#[cfg(test)]
mod tests {
    use super::*;
    use meshfree_kernels::WendlandC2;

    /// A 3D lattice filling the half-space z < 0 around the origin, jittered by a fixed pattern.
    fn half_lattice(dp: f64) -> Vec<Vector<f64, 3>> {
        let mut out = Vec::new();
        for i in -6..6 {
            for j in -6..6 {
                for k in -6..0 {
                    let jitter = 0.1 * dp * (((i * 7 + j * 13 + k * 29) % 5) as f64 - 2.0) / 2.0;
                    out.push(Vector::from([
                        (i as f64 + 0.5) * dp + jitter,
                        (j as f64 + 0.5) * dp - jitter,
                        (k as f64 + 0.5) * dp + 0.5 * jitter,
                    ]));
                }
            }
        }
        out
    }

    #[test]
    fn a_linear_field_is_reproduced_exactly_beside_a_free_surface() {
        // The ghost point sits half a spacing above the last layer (one-sided neighbours), as
        // at a wall: first order must still be exact for a linear field; Shepard is not.
        let dp = 0.01;
        let kernel = WendlandC2::<f64, 3>::new(1.5 * dp).unwrap();
        let points = half_lattice(dp);
        let field = |x: &Vector<f64, 3>| 1000.0 + 50.0 * x.x - 300.0 * x.y + 9810.0 * x.z;
        let point = Vector::from([0.001, -0.002, 0.003]);
        let near = |p: &Vector<f64, 3>, add: &mut dyn FnMut(usize, &Vector<f64, 3>, f64)| {
            for (b, x) in points.iter().enumerate() {
                let offset = p - x;
                add(b, &offset, offset.norm());
            }
        };
        let volume = dp * dp * dp;
        let got = interpolate(
            &kernel,
            &point,
            near,
            |b| Some((volume, field(&points[b]))),
            DETERMINANT_LIMIT,
        )
        .unwrap();
        assert_eq!(got.order, Order::First);
        // Rounding of sums of ~100 terms of size 1e3: 1e-9 relative.
        assert!((got.value - field(&point)).abs() < 1e-9 * 1000.0, "{got:?}");
        let expected = Vector::from([50.0, -300.0, 9810.0]);
        assert!((got.gradient - expected).norm() < 1e-7 * 9810.0, "{got:?}");
        // The extrapolation to a point below is exact too.
        let below = Vector::from([0.0, 0.0, -0.01]);
        assert!((got.at(&below) - field(&(point + below))).abs() < 1e-8 * 1000.0);

        let shepard = {
            let mut m = Moments::<3>::new();
            near(&point, &mut |b, off, r| {
                if r < kernel.support_radius() {
                    m.add(
                        volume,
                        field(&points[b]),
                        off,
                        kernel.value(r),
                        kernel.gradient_factor(r),
                    )
                }
            });
            m.solve::<f64>(f64::INFINITY, 0.0).unwrap()
        };
        assert_eq!(shepard.order, Order::Zeroth);
        assert!(
            (shepard.value - field(&point)).abs() > 1.0,
            "Shepard should be biased: {shepard:?}"
        );
    }

    #[test]
    fn no_neighbours_gives_nothing_and_one_neighbour_falls_back_to_shepard() {
        let kernel = WendlandC2::<f64, 2>::new(0.015).unwrap();
        let none = interpolate(
            &kernel,
            &Vector::zeros(),
            |_, _| {},
            |_| Some((1.0, 1.0)),
            DETERMINANT_LIMIT,
        );
        assert!(none.is_none());
        let one = Vector::from([0.01, 0.0]);
        let got = interpolate(
            &kernel,
            &Vector::zeros(),
            |p, add| add(0, &(p - one), one.norm()),
            |_| Some((1e-4, 7.0)),
            DETERMINANT_LIMIT,
        )
        .unwrap();
        assert_eq!(got.order, Order::Zeroth);
        assert!((got.value - 7.0).abs() < 1e-12);
    }
}
