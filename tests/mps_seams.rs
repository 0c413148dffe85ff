//! The MPS seams reach the whole step: a weight function and a wall model written outside the
//! library (here, hand copies of Eq. (8) and of the paper's wall + dummy model) drive the
//! solver to the same state, bit for bit, as the library's own. Any place where the solver
//! bypassed the trait (a hard-coded weight, a hard-coded kind test) would show as a difference.

use crate::common;
use meshfree::core::{BoundaryModel, MpsBoundary, MpsWeight, ParticleKind};
use meshfree::mps::MpsSolver;

/// Eq. (8), `w = r_e/r − 1` below `r_e`, with the library's floor on `r` (1e-4 r_e).
#[derive(Clone, Copy, Debug)]
struct HandWeight {
    re: f64,
}

impl MpsWeight<f64> for HandWeight {
    fn effective_radius(&self) -> f64 {
        self.re
    }
    fn value(&self, r: f64) -> f64 {
        if r >= self.re {
            0.0
        } else {
            self.re / r.max(1e-4 * self.re) - 1.0
        }
    }
    fn derivative(&self, r: f64) -> f64 {
        if r >= self.re {
            0.0
        } else {
            let r = r.max(1e-4 * self.re);
            -self.re / (r * r)
        }
    }
}

/// Walls solve the PPE, dummies take the hydrostatic extrapolation.
#[derive(Clone, Copy, Debug)]
struct HandWalls;

impl<const D: usize> BoundaryModel<f64, D> for HandWalls {
    fn name(&self) -> &str {
        "hand-written wall + dummy"
    }
    fn layer_kinds(&self, _support: f64, _spacing: f64) -> Vec<ParticleKind> {
        vec![ParticleKind::Wall, ParticleKind::Dummy, ParticleKind::Dummy]
    }
}

impl<const D: usize> MpsBoundary<f64, D> for HandWalls {
    fn solves_pressure(&self, kind: ParticleKind) -> bool {
        kind != ParticleKind::Dummy
    }
    fn extrapolates_hydrostatic(&self, kind: ParticleKind) -> bool {
        kind == ParticleKind::Dummy
    }
}

#[test]
fn a_users_weight_and_wall_model_give_the_librarys_steps_bit_for_bit() {
    let (particles, params) = common::mps_tank::<2>(0.02, 0.3, 0.2);
    let re = params.effective_radius();
    let mut library = MpsSolver::new(particles.clone(), params.clone()).unwrap();
    let mut users =
        MpsSolver::with_weight_and_boundary(particles, params, HandWeight { re }, HandWalls)
            .unwrap();
    for _ in 0..30 {
        library.step().unwrap();
        users.step().unwrap();
    }
    let (a, b) = (library.particles(), users.particles());
    assert_eq!(a.ids(), b.ids());
    assert_eq!(a.positions(), b.positions());
    assert_eq!(a.pressures(), b.pressures());
    assert_eq!(library.time(), users.time());
    // The run did something: the pressures are hydrostatic-sized, not zero.
    let deepest = a.pressures().iter().fold(0.0f64, |m, &p| m.max(p));
    assert!(deepest > 1000.0, "largest pressure {deepest} Pa");
}

/// The neighbour search reaches the solver: the O(N²) `BruteForce` search (no cell order: the
/// particles stay in their input order) drives the step to the cell list's answer. Sums run
/// in another order, so the states agree to rounding carried through the pressure solve (its
/// relative tolerance is 1e-8 of the right-hand side's norm), not bit for bit: 1e-9 m over 30
/// steps, against particle displacements of ~1e-3 m.
#[test]
fn a_second_neighbour_search_drives_the_solver_to_the_cell_lists_answer() {
    let (particles, params) = common::mps_tank::<2>(0.02, 0.3, 0.2);
    let re = params.effective_radius();
    let mut cells = MpsSolver::new(particles.clone(), params.clone()).unwrap();
    let weight = meshfree::kernels::StandardWeight::new(re).unwrap();
    let search = meshfree::neighbours::BruteForce::new(re).unwrap();
    let mut brute = MpsSolver::with_search(
        particles.clone(),
        params,
        weight,
        meshfree::mps::WallAndDummy,
        search,
    )
    .unwrap();
    for _ in 0..30 {
        cells.step().unwrap();
        brute.step().unwrap();
    }
    let by_id = |p: &meshfree::core::ParticleSet<f64, 2>| {
        let mut index = vec![0; p.len()];
        for i in 0..p.len() {
            index[p.ids()[i] as usize] = i;
        }
        index
    };
    let (a, b) = (cells.particles(), brute.particles());
    let (ia, ib) = (by_id(a), by_id(b));
    let mut worst = 0.0f64;
    let mut moved = 0.0f64;
    for id in 0..a.len() {
        let (xa, xb) = (a.positions()[ia[id]], b.positions()[ib[id]]);
        worst = worst.max((xa - xb).norm());
        moved = moved.max((xa - particles.positions()[id]).norm());
    }
    println!(
        "brute force against cell list after 30 steps: {worst:.2e} m (moved up to {moved:.2e} m)"
    );
    assert!(moved > 1e-5, "nothing moved");
    assert!(worst < 1e-9, "positions differ by {worst} m");
}
