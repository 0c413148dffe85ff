//! Measurements on a particle state, for any method: wave gauges, pressure sensors and forces
//! on solid faces, as the experiments of the reference paper measure them.
//!
//! Every function reads positions, a neighbour query and per-particle closures, so the same
//! code serves SPH (kernel sums of Eq. (16)) and MPS (the pressure of the nearest wall
//! particle, pressure × area over a face); what differs between methods is what the caller
//! passes. Nothing here allocates: probes are evaluated at their sampling interval inside the
//! step loop.
//!
//! # Example: the water height of a still layer
//! ```
//! use meshfree_core::{NeighbourSearch, Vector};
//! use meshfree_kernels::WendlandC2;
//! use meshfree_neighbours::CellList;
//! use meshfree_probes::{kernel_fraction, WaveGauge};
//!
//! // A layer 0.2 m deep on a 0.01 m lattice, 0.4 m wide.
//! let dp = 0.01;
//! let mut positions = Vec::new();
//! for i in 0..40 {
//!     for k in 0..20 {
//!         positions.push(Vector::from([(i as f64 + 0.5) * dp, (k as f64 + 0.5) * dp]));
//!     }
//! }
//! let kernel = WendlandC2::<f64, 2>::new(1.5 * dp).unwrap();
//! let mut search = CellList::new(Vector::from([0.0, 0.0]), Vector::from([0.4, 0.5]), 3.0 * dp).unwrap();
//! let order = search.update(&positions).unwrap().clone();
//! order.apply(&mut positions, &mut Vec::new());
//!
//! let gauge = WaveGauge::new(Vector::from([0.2, 0.0]), 0.5, dp / 4.0).unwrap();
//! let height = gauge.height(|x| kernel_fraction(&kernel, &search, &positions, |_| dp * dp, x));
//! assert!((height - 0.2).abs() < dp / 2.0, "height {height}");
//! ```
#![warn(missing_docs)]

use meshfree_core::{ParameterError, PointQuery, Real, SphKernel, Vector};

/// Filling fraction at `point`: `Σ_b V_b W(|x − x_b|)` over the particles the query returns,
/// with `V_b = volume(b)` (0 for particles that do not count, e.g. solids). It is 1 inside a
/// fluid filled to beyond the kernel support and ½ on a flat free surface: the kernel-sum
/// threshold of DualSPHysics' gauges, made dimensionless. For MPS, pass a smooth kernel of
/// support `r_e` and `V_b = l0^D`: the number density at the point, normalised by its value in
/// a filled neighbourhood.
pub fn kernel_fraction<T: Real, const D: usize, K, Q>(
    kernel: &K,
    query: &Q,
    positions: &[Vector<T, D>],
    volume: impl Fn(usize) -> T,
    point: &Vector<T, D>,
) -> T
where
    K: SphKernel<T, D>,
    Q: PointQuery<T, D> + ?Sized,
{
    let support = kernel.support_radius();
    let mut sum = T::zero();
    query.visit_near_point(positions, point, &mut |nb| {
        if nb.distance < support {
            sum += volume(nb.index) * kernel.value(nb.distance);
        }
    });
    sum
}

/// Shepard-filtered pressure at `point`, Eq. (16) of the reference paper:
/// `P = Σ_b P_b W_ab / Σ_b W_ab` over the particles with `pressure(b) = Some(P_b)` (the fluid
/// particles: DualSPHysics' default pressure output). `None` when no such particle lies within
/// the kernel support (a dry sensor).
pub fn shepard_pressure<T: Real, const D: usize, K, Q>(
    kernel: &K,
    query: &Q,
    positions: &[Vector<T, D>],
    pressure: impl Fn(usize) -> Option<T>,
    point: &Vector<T, D>,
) -> Option<T>
where
    K: SphKernel<T, D>,
    Q: PointQuery<T, D> + ?Sized,
{
    let [weighted, weights] = shepard_sums(kernel, query, positions, pressure, point);
    (weights > T::zero()).then(|| weighted / weights)
}

/// The two sums of [`shepard_pressure`], `[Σ_b P_b W_ab, Σ_b W_ab]`: over disjoint sets of
/// particles (one rank's each) they add up to the sums over the union.
pub fn shepard_sums<T: Real, const D: usize, K, Q>(
    kernel: &K,
    query: &Q,
    positions: &[Vector<T, D>],
    pressure: impl Fn(usize) -> Option<T>,
    point: &Vector<T, D>,
) -> [T; 2]
where
    K: SphKernel<T, D>,
    Q: PointQuery<T, D> + ?Sized,
{
    let support = kernel.support_radius();
    let (mut weighted, mut weights) = (T::zero(), T::zero());
    query.visit_near_point(positions, point, &mut |nb| {
        if nb.distance < support {
            if let Some(p) = pressure(nb.index) {
                let w = kernel.value(nb.distance);
                weighted += p * w;
                weights += w;
            }
        }
    });
    [weighted, weights]
}

/// Pressure on a wall at `point` (on the solid's surface; `normal`: unit normal into the
/// fluid): the fluid pressure interpolated to first order at the node
/// `x_g = point + distance · normal` (the corrected interpolation of mDBC's ghost nodes,
/// [`meshfree_boundary::interpolation`]) and extrapolated linearly back to the wall,
/// `P = P_g − distance · ∇P_g·n`. Exact for a linear (hydrostatic) field wherever the
/// correction matrix is regular; Shepard at the node otherwise. `volume_pressure(b)` gives
/// `Some((V_b, P_b))` for the particles that count (the fluid). `None` when none lies within
/// the kernel support of the node (a dry sensor).
#[allow(clippy::too_many_arguments)]
pub fn surface_pressure<T: Real, const D: usize, K, Q>(
    kernel: &K,
    query: &Q,
    positions: &[Vector<T, D>],
    volume_pressure: impl Fn(usize) -> Option<(T, T)>,
    point: &Vector<T, D>,
    normal: &Vector<T, D>,
    distance: T,
) -> Option<T>
where
    K: SphKernel<T, D>,
    Q: PointQuery<T, D> + ?Sized,
{
    let sums = surface_moments(
        kernel,
        query,
        positions,
        volume_pressure,
        point,
        normal,
        distance,
    );
    surface_pressure_from(&sums, normal, distance)
}

/// The sums of [`surface_pressure`] at its node, before the solve: over disjoint sets of
/// particles (one rank's each) they add up ([`Moments::add_array`]) to those over the union,
/// which [`surface_pressure_from`] reads.
///
/// [`Moments::add_array`]: meshfree_boundary::interpolation::Moments::add_array
#[allow(clippy::too_many_arguments)]
pub fn surface_moments<T: Real, const D: usize, K, Q>(
    kernel: &K,
    query: &Q,
    positions: &[Vector<T, D>],
    volume_pressure: impl Fn(usize) -> Option<(T, T)>,
    point: &Vector<T, D>,
    normal: &Vector<T, D>,
    distance: T,
) -> meshfree_boundary::interpolation::Moments<D>
where
    K: SphKernel<T, D>,
    Q: PointQuery<T, D> + ?Sized,
{
    let node = point + normal * distance;
    meshfree_boundary::interpolation::moments(
        kernel,
        &node,
        |x, add| {
            query.visit_near_point(positions, x, &mut |nb| {
                add(nb.index, &nb.offset, nb.distance)
            })
        },
        volume_pressure,
    )
}

/// The wall pressure of [`surface_pressure`] from its node's sums (`sums` of
/// [`surface_moments`], the same `normal` and `distance`).
pub fn surface_pressure_from<T: Real, const D: usize>(
    sums: &meshfree_boundary::interpolation::Moments<D>,
    normal: &Vector<T, D>,
    distance: T,
) -> Option<T> {
    use meshfree_boundary::interpolation::DETERMINANT_LIMIT;
    sums.solve(DETERMINANT_LIMIT, 0.0)
        .map(|at_node| at_node.at(&(-(normal * distance))))
}

/// Pressure of the particle nearest to `point` among those with `pressure(b) = Some(P_b)`
/// within the query's radius: the MPS sensor of the reference paper (the wall particle closest
/// to the sensor). `None` when there is none.
pub fn nearest_pressure<T: Real, const D: usize, Q>(
    query: &Q,
    positions: &[Vector<T, D>],
    pressure: impl Fn(usize) -> Option<T>,
    point: &Vector<T, D>,
) -> Option<T>
where
    Q: PointQuery<T, D> + ?Sized,
{
    nearest(query, positions, pressure, point).map(|(_, _, p)| p)
}

/// The particle of [`nearest_pressure`] as `(distance, index, P_b)`: of two sets of particles
/// (one rank's each), the nearer of their two nearest is the union's.
pub fn nearest<T: Real, const D: usize, Q>(
    query: &Q,
    positions: &[Vector<T, D>],
    pressure: impl Fn(usize) -> Option<T>,
    point: &Vector<T, D>,
) -> Option<(T, usize, T)>
where
    Q: PointQuery<T, D> + ?Sized,
{
    let mut best: Option<(T, usize, T)> = None;
    query.visit_near_point(positions, point, &mut |nb| {
        if let Some(p) = pressure(nb.index) {
            if best.is_none_or(|(r, _, _)| nb.distance < r) {
                best = Some((nb.distance, nb.index, p));
            }
        }
    });
    best
}

/// The surge front over a probe context's particles (fluid and solids):
/// `meshfree_core`'s definition, re-exported with the other probes.
pub use meshfree_core::measure::surge_front;

/// Force of a pressure on a face discretised by particles: `Σ P_b A_b n` over the particles
/// with `pressure_area(b) = Some((P_b, A_b))`, `n` the unit normal pointing into the solid.
/// The MPS force of the reference paper (Section 3.2): wall-particle pressure × the area each
/// wall particle stands for (`l0^(D−1)`).
pub fn pressure_force<T: Real, const D: usize>(
    count: usize,
    pressure_area: impl Fn(usize) -> Option<(T, T)>,
    into_solid: &Vector<T, D>,
) -> Vector<T, D> {
    let total = (0..count)
        .filter_map(&pressure_area)
        .fold(T::zero(), |sum, (p, area)| sum + p * area);
    into_solid * total
}

/// A vertical sampling line from `base` up to `top` (along the last axis) at `spacing`, read as
/// the height of water above `base`: the highest point where the filling fraction reaches
/// `threshold` (½ by default), interpolated linearly between samples, as DualSPHysics'
/// MeasureTool reads its gauges. 0 when the line is dry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WaveGauge<T: Real, const D: usize> {
    base: Vector<T, D>,
    top: T,
    spacing: T,
    threshold: T,
}

impl<T: Real, const D: usize> WaveGauge<T, D> {
    /// A gauge from `base` to the height `top` (a coordinate of the last axis), sampled every
    /// `spacing`; errors unless `top > base` and `spacing > 0`.
    pub fn new(base: Vector<T, D>, top: T, spacing: T) -> Result<Self, ParameterError> {
        ParameterError::check_positive("gauge spacing", spacing.to_f64())?;
        if !(top.finite() && top > base[D - 1] && base.iter().all(|c| c.finite())) {
            return Err(ParameterError::Invalid {
                name: "gauge top",
                value: top.to_f64(),
                expected: "a finite height above the gauge base",
            });
        }
        Ok(Self {
            base,
            top,
            spacing,
            threshold: T::of(0.5),
        })
    }

    /// The same gauge with another filling-fraction threshold in (0, 1).
    pub fn with_threshold(mut self, threshold: T) -> Result<Self, ParameterError> {
        if !(threshold > T::zero() && threshold < T::one()) {
            return Err(ParameterError::Invalid {
                name: "gauge threshold",
                value: threshold.to_f64(),
                expected: "a filling fraction in (0, 1)",
            });
        }
        self.threshold = threshold;
        Ok(self)
    }

    /// Number of sampling points.
    pub fn samples(&self) -> usize {
        ((self.top - self.base[D - 1]) / self.spacing)
            .to_f64()
            .floor() as usize
            + 1
    }

    /// The sampling point `k` (0 at the base).
    pub fn point(&self, k: usize) -> Vector<T, D> {
        let mut x = self.base;
        x[D - 1] += self.spacing * T::of(k as f64);
        x
    }

    /// Water height above the base, from the filling fraction `fraction(x)` (e.g.
    /// [`kernel_fraction`]), scanning down from the top.
    pub fn height(&self, fraction: impl Fn(&Vector<T, D>) -> T) -> T {
        self.height_from_samples(|k| fraction(&self.point(k)))
    }

    /// Water height above the base from the filling fraction at each sampling point `k`
    /// (`fraction(k)` at [`point(k)`](Self::point)), as [`height`](Self::height) reads it: for
    /// fractions summed elsewhere (over the ranks of a decomposed run, say).
    pub fn height_from_samples(&self, fraction: impl Fn(usize) -> T) -> T {
        let mut above = T::zero();
        for k in (0..self.samples()).rev() {
            let f = fraction(k);
            if f >= self.threshold {
                let z = self.spacing * T::of(k as f64);
                if k + 1 == self.samples() || f <= above {
                    return z;
                }
                return z + self.spacing * (f - self.threshold) / (f - above);
            }
            above = f;
        }
        T::zero()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use meshfree_core::NeighbourSearch;
    use meshfree_kernels::WendlandC2;
    use meshfree_neighbours::CellList;

    /// A 2D lattice block `[0, 0.4] × [0, depth]` at spacing dp, cell-sorted, and its search.
    fn layer(dp: f64, depth: f64) -> (Vec<Vector<f64, 2>>, CellList<f64, 2>) {
        let mut positions = Vec::new();
        for i in 0..(0.4 / dp).round() as usize {
            for k in 0..(depth / dp).round() as usize {
                positions.push(Vector::from([(i as f64 + 0.5) * dp, (k as f64 + 0.5) * dp]));
            }
        }
        let mut search =
            CellList::new(Vector::zeros(), Vector::from([0.4, 1.0]), 3.0 * dp).unwrap();
        let order = search.update(&positions).unwrap().clone();
        order.apply(&mut positions, &mut Vec::new());
        (positions, search)
    }

    #[test]
    fn gauge_interpolates_between_samples() {
        // A fraction falling linearly from 1 at z = 0.2 to 0 at z = 0.3 crosses ½ at 0.25,
        // which lies between samples 0.24 and 0.26: interpolation must land on it (to 1e-12).
        let gauge = WaveGauge::new(Vector::from([0.0, 0.0]), 0.5, 0.02).unwrap();
        let fraction = |x: &Vector<f64, 2>| ((0.3 - x.y) / 0.1).clamp(0.0, 1.0);
        assert!((gauge.height(fraction) - 0.25).abs() < 1e-12);
        assert_eq!(gauge.height(|_| 0.0), 0.0, "a dry line reads 0");
        assert_eq!(gauge.height(|_| 1.0), 0.5, "a full line reads its top");
        assert!(WaveGauge::new(Vector::from([0.0, 0.6]), 0.5, 0.01).is_err());
        assert!(gauge.with_threshold(1.5).is_err());
    }

    #[test]
    fn kernel_fraction_is_one_inside_and_a_half_on_the_surface() {
        // Kernel sums on a lattice are exact to about 1e-3 at 2h = 3 dp (the kernels' own unit
        // integral test); the surface value of a half-space is ½ to the same order (2 %).
        let dp = 0.01;
        let (positions, search) = layer(dp, 0.2);
        let kernel = WendlandC2::<f64, 2>::new(1.5 * dp).unwrap();
        let at = |z: f64| {
            kernel_fraction(
                &kernel,
                &search,
                &positions,
                |_| dp * dp,
                &Vector::from([0.2, z]),
            )
        };
        assert!((at(0.1) - 1.0).abs() < 5e-3, "inside: {}", at(0.1));
        assert!((at(0.2) - 0.5).abs() < 0.02, "surface: {}", at(0.2));
        assert_eq!(at(0.3), 0.0);
    }

    #[test]
    fn shepard_pressure_reproduces_a_linear_field_where_the_kernel_is_full() {
        // Eq. (16) is exact for constants and, where the neighbourhood is symmetric, for linear
        // fields: the lattice point (0.2, 0.1) is surrounded symmetrically.
        let dp = 0.01;
        let (positions, search) = layer(dp, 0.2);
        let kernel = WendlandC2::<f64, 2>::new(1.5 * dp).unwrap();
        let point = Vector::from([0.2, 0.1]);
        let p = shepard_pressure(
            &kernel,
            &search,
            &positions,
            |b| Some(1000.0 * 9.81 * (0.2 - positions[b].y)),
            &point,
        )
        .unwrap();
        assert!((p - 981.0).abs() < 1e-9, "{p}");
        let constant = shepard_pressure(
            &kernel,
            &search,
            &positions,
            |_| Some(7.0),
            &Vector::from([0.2, 0.195]),
        )
        .unwrap();
        assert!((constant - 7.0).abs() < 1e-12);
        assert!(shepard_pressure(
            &kernel,
            &search,
            &positions,
            |_| Some(1.0),
            &Vector::from([0.2, 0.5])
        )
        .is_none());
    }

    #[test]
    fn surge_front_ignores_spray_and_solids_and_agrees_with_the_fluid_only_front() {
        // The layer spans x in [0.005, 0.395]; a lone drop at x = 0.39 + 0.2 has no neighbour
        // (3 dp away from nothing), and "solids" (all particles with x > 0.3, declared not
        // fluid) do not count as fluid: the front is then the last fluid column, 0.295.
        let dp = 0.01;
        let (mut positions, _) = layer(dp, 0.1);
        positions.push(Vector::from([0.39, 0.8]));
        let mut search =
            CellList::new(Vector::zeros(), Vector::from([0.4, 1.0]), 3.0 * dp).unwrap();
        let order = search.update(&positions).unwrap().clone();
        order.apply(&mut positions, &mut Vec::new());
        let all = |_: usize| true;
        let front = surge_front(&search, &positions, all, 0, true).unwrap();
        let fluid_only = meshfree_core::measure::front_position(&positions, &search, 0).unwrap();
        assert_eq!(front, fluid_only, "the same definition as front_position");
        assert!((front - 0.395).abs() < 1e-12, "the drop is spray: {front}");
        let back = surge_front(&search, &positions, all, 0, false).unwrap();
        assert!((back - 0.005).abs() < 1e-12, "the front towards -x: {back}");
        let fluid = |b: usize| positions[b].x < 0.3;
        let wet = surge_front(&search, &positions, fluid, 0, true).unwrap();
        assert!((wet - 0.295).abs() < 1e-12, "solids are not water: {wet}");
        assert_eq!(surge_front(&search, &positions, |_| false, 0, true), None);
    }

    #[test]
    fn nearest_pressure_picks_the_closest_accepted_particle() {
        let dp = 0.01;
        let (positions, search) = layer(dp, 0.2);
        let point = Vector::from([0.101, 0.052]);
        // Accept only particles with y > 0.06: the nearest of those is at (0.105, 0.065).
        let p = nearest_pressure(
            &search,
            &positions,
            |b| (positions[b].y > 0.06).then(|| positions[b].x + 10.0 * positions[b].y),
            &point,
        )
        .unwrap();
        assert!((p - (0.105 + 0.65)).abs() < 1e-12, "{p}");
    }

    #[test]
    fn pressure_force_sums_pressure_times_area_along_the_normal() {
        let force = pressure_force(
            4,
            |b| (b != 2).then_some((b as f64, 0.5)),
            &Vector::from([-1.0, 0.0]),
        );
        assert_eq!(force, Vector::from([-(0.0 + 1.0 + 3.0) * 0.5, 0.0]));
    }
}
