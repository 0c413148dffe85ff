//! The MPS seams reach the whole step: a weight function and a wall model written outside the
//! library (here, hand copies of Eq. (8) and of the paper's wall + dummy model) drive the
//! solver to the same state, bit for bit, as the library's own. Any place where the solver
//! bypassed the trait (a hard-coded weight, a hard-coded kind test) would show as a difference.

mod common;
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

impl<const D: usize> MpsBoundary<D> for HandWalls {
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
