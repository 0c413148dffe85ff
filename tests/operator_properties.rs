//! Property tests on random particle clouds (proptest): SPH internal forces are antisymmetric
//! (without walls the momentum changes only by gravity), the MPS gradient of a constant is
//! zero, and no operator returns a non-finite value for finite inputs with a neighbour, even
//! for nearly coincident particles.

use meshfree::core::{NeighbourSearch, ParticleKind, ParticleSet, SphKernel, Vector};
use meshfree::kernels::{CubicSpline, QuinticSpline, StandardWeight, WendlandC2, WendlandC4};
use meshfree::mps::MpsOperators;
use meshfree::neighbours::CellList;
use meshfree::sph::{SphParameters, SphSolver};
use proptest::prelude::*;

const DP: f64 = 0.02;

/// 20–80 particles in a 0.2 m square, at least 0.1 dp apart (SPH: a random cloud, not a
/// lattice), with optional one nearly coincident pair.
fn cloud() -> impl Strategy<Value = Vec<[f64; 2]>> {
    prop::collection::vec((0.05f64..0.25, 0.05f64..0.25), 20..80).prop_map(|points| {
        let mut kept: Vec<[f64; 2]> = Vec::new();
        for (x, y) in points {
            if kept.iter().all(|p| (p[0] - x).hypot(p[1] - y) > 0.1 * DP) {
                kept.push([x, y]);
            }
        }
        kept
    })
}

fn sorted(points: &[[f64; 2]]) -> (Vec<Vector<f64, 2>>, CellList<f64, 2>) {
    let mut positions: Vec<Vector<f64, 2>> = points.iter().map(|p| Vector::from(*p)).collect();
    let mut search = CellList::new(Vector::zeros(), Vector::repeat(0.3), 2.1 * DP).unwrap();
    let order = search.update(&positions).unwrap().clone();
    order.apply(&mut positions, &mut Vec::new());
    (positions, search)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// One symplectic step of a wall-less random cloud with random velocities: Σ m Δv equals
    /// M g Δt, because every pair force of Eq. (3) with Π_ab of Eq. (4) is antisymmetric.
    /// Tolerance: 1e-9 of Σ m |Δv| (rounding in f64 over thousands of pair terms).
    #[test]
    fn sph_pair_forces_are_antisymmetric(points in cloud(), seed in 0u64..1000) {
        let mut particles = ParticleSet::<f64, 2>::new();
        for (k, p) in points.iter().enumerate() {
            let id = particles.push(ParticleKind::Fluid, Vector::from(*p), 1000.0 * DP * DP);
            let phase = (seed as f64 + k as f64) * 0.7;
            particles.velocities_mut()[id as usize] = Vector::from([phase.sin(), phase.cos()]) * 0.3;
            particles.densities_mut()[id as usize] = 1000.0 * (1.0 + 0.01 * (phase * 1.3).sin());
        }
        let mut params = SphParameters::new(DP, 0.2, Vector::repeat(-1.0), Vector::repeat(1.5));
        params.density_error_limit = None;
        let momentum = |p: &ParticleSet<f64, 2>| (0..p.len()).map(|i| p.velocities()[i] * p.masses()[i]).fold(Vector::zeros(), |a, b| a + b);
        let scale = |p: &ParticleSet<f64, 2>| (0..p.len()).map(|i| p.velocities()[i].norm() * p.masses()[i]).sum::<f64>();
        let mut solver = SphSolver::new(particles, params).unwrap();
        let before = momentum(solver.particles());
        let report = solver.step().unwrap();
        let total_mass: f64 = solver.particles().masses().iter().sum();
        let after = momentum(solver.particles());
        let expected = before + Vector::from([0.0, -9.81]) * (total_mass * report.dt);
        let tolerance = 1e-9 * scale(solver.particles()).max(1e-12);
        prop_assert!((after - expected).norm() <= tolerance, "momentum off by {:e}", (after - expected).norm());
    }

    /// Eq. (10) and Eq. (14) of a constant field with the constant as reference: zero, for
    /// every particle of a random cloud.
    #[test]
    fn mps_gradient_of_a_constant_is_zero(points in cloud(), value in -1e5f64..1e5) {
        let (positions, search) = sorted(&points);
        let ops = MpsOperators::<_, 2>::new(StandardWeight::new(2.1 * DP).unwrap(), DP).unwrap();
        let field = vec![value; positions.len()];
        for i in 0..positions.len() {
            let g = ops.gradient(&search, &positions, &field, i, value, |_| true);
            prop_assert_eq!(g, Vector::<f64, 2>::zeros());
            if let Some(g) = ops.corrected_gradient(&search, &positions, &field, i, value, |_| true) {
                prop_assert_eq!(g, Vector::<f64, 2>::zeros());
            }
        }
    }

    /// Number density, λ, gradients and Laplacian of a finite field are finite for every
    /// particle with a neighbour, even with a pair 1e-9 m apart.
    #[test]
    fn mps_operators_stay_finite(points in cloud(), offset in 1e-9f64..1e-6) {
        let mut points = points;
        let first = points[0];
        points.push([first[0] + offset, first[1]]);
        let (positions, search) = sorted(&points);
        let ops = MpsOperators::<_, 2>::new(StandardWeight::new(2.1 * DP).unwrap(), DP).unwrap();
        let field: Vec<f64> = positions.iter().map(|x| 1e3 * x.x - 5e2 * x.y * x.y).collect();
        for i in 0..positions.len() {
            let mut neighbours = 0;
            search.for_each_neighbour(&positions, i, |_| neighbours += 1);
            if neighbours == 0 {
                continue;
            }
            let n = ops.number_density(&search, &positions, i, |_| true);
            let lambda = ops.lambda(&search, &positions, i, |_| true);
            let g = ops.gradient(&search, &positions, &field, i, field[i], |_| true);
            let l = ops.laplacian(&search, &positions, &field, i, lambda, |_| true);
            prop_assert!(n.is_finite() && lambda.is_finite() && l.is_finite() && g.iter().all(|c| c.is_finite()),
                "particle {i}: n {n}, λ {lambda}, ∇ {g:?}, ∇² {l}");
            if let Some(g) = ops.corrected_gradient(&search, &positions, &field, i, field[i], |_| true) {
                prop_assert!(g.iter().all(|c| c.is_finite()), "corrected gradient {g:?}");
            }
        }
    }

    /// Every SPH kernel's value, derivative and gradient are finite on [0, support], r = 0
    /// included.
    #[test]
    fn sph_kernels_stay_finite(q in 0.0f64..=1.0, h in 1e-4f64..1.0) {
        fn check<K: SphKernel<f64, 2>>(k: K, q: f64) -> bool {
            let r = q * k.support_radius();
            let grad = k.gradient(&Vector::from([r, 0.0]), r);
            k.value(r).is_finite() && k.derivative(r).is_finite() && k.gradient_factor(r).is_finite() && grad.iter().all(|c| c.is_finite())
        }
        prop_assert!(check(WendlandC2::<f64, 2>::new(h).unwrap(), q));
        prop_assert!(check(WendlandC4::<f64, 2>::new(h).unwrap(), q));
        prop_assert!(check(CubicSpline::<f64, 2>::new(h).unwrap(), q));
        prop_assert!(check(QuinticSpline::<f64, 2>::new(h).unwrap(), q));
    }
}
