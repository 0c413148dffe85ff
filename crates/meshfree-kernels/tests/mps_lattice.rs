//! n0 (Eq. 9) and λ0 (Eq. 12) of the lattice routine against a direct count: the lattice
//! vectors within r_e grouped into shells of equal length, with multiplicities counted by hand.

use meshfree_core::{MpsWeight, ParameterError};
use meshfree_kernels::{lattice_constants, PolynomialWeight, SmoothStandardWeight, StandardWeight};

/// (|k|², number of integer vectors k with that squared length).
type Shells = &'static [(u32, usize)];

const SQUARE_2_1: Shells = &[(1, 4), (2, 4), (4, 4)];
const SQUARE_3_1: Shells = &[(1, 4), (2, 4), (4, 4), (5, 8), (8, 4), (9, 4)];
const CUBIC_2_1: Shells = &[(1, 6), (2, 12), (3, 8), (4, 6)];
// 5: (2,1,0) in 6 orders × 4 signs; 6: (2,1,1) 3 × 8; 8: (2,2,0) 3 × 4; 9: (3,0,0) 6 + (2,2,1) 24.
const CUBIC_3_1: Shells = &[
    (1, 6),
    (2, 12),
    (3, 8),
    (4, 6),
    (5, 24),
    (6, 24),
    (8, 12),
    (9, 30),
];

fn direct<W: MpsWeight<f64>>(weight: &W, l0: f64, shells: Shells) -> (f64, f64, usize) {
    let (mut n0, mut wr2, mut count) = (0.0, 0.0, 0);
    for &(k2, multiplicity) in shells {
        let r = l0 * (k2 as f64).sqrt();
        n0 += multiplicity as f64 * weight.value(r);
        wr2 += multiplicity as f64 * weight.value(r) * r * r;
        count += multiplicity;
    }
    (n0, wr2 / n0, count)
}

fn check<W: MpsWeight<f64>, const D: usize>(weight: W, l0: f64, shells: Shells) {
    let c = lattice_constants::<f64, W, D>(&weight, l0).unwrap();
    let (n0, lambda0, count) = direct(&weight, l0, shells);
    // Same sums in a different order: agreement to rounding (1e-12 relative).
    assert!((c.n0 - n0).abs() <= 1e-12 * n0, "{D}D n0 {} vs {n0}", c.n0);
    assert!(
        (c.lambda0 - lambda0).abs() <= 1e-12 * lambda0,
        "{D}D λ0 {} vs {lambda0}",
        c.lambda0
    );
    assert_eq!(c.neighbours, count);
}

#[test]
fn lattice_constants_match_a_direct_count() {
    let l0 = 0.0075;
    for (re, shells2, shells3) in [(2.1, SQUARE_2_1, CUBIC_2_1), (3.1, SQUARE_3_1, CUBIC_3_1)] {
        check::<_, 2>(StandardWeight::new(re * l0).unwrap(), l0, shells2);
        check::<_, 3>(StandardWeight::new(re * l0).unwrap(), l0, shells3);
        check::<_, 2>(SmoothStandardWeight::new(re * l0).unwrap(), l0, shells2);
        check::<_, 3>(PolynomialWeight::new(re * l0).unwrap(), l0, shells3);
    }
}

#[test]
fn standard_weight_n0_in_closed_form() {
    // 2D, r_e = 2.1 l0: 4 (2.1 − 1) + 4 (2.1/√2 − 1) + 4 (2.1/2 − 1).
    let expected = 4.0 * 1.1 + 4.0 * (2.1 / 2f64.sqrt() - 1.0) + 4.0 * 0.05;
    let c = lattice_constants::<f64, _, 2>(&StandardWeight::new(2.1).unwrap(), 1.0).unwrap();
    assert!((c.n0 - expected).abs() < 1e-12, "{} vs {expected}", c.n0);
    // f32 gives the same to single precision.
    let c32 = lattice_constants::<f32, _, 2>(&StandardWeight::new(2.1f32).unwrap(), 1.0).unwrap();
    assert!((c32.n0 as f64 - expected).abs() < 1e-5);
}

#[test]
fn invalid_lattice_parameters_are_rejected() {
    let w = StandardWeight::new(1.0).unwrap();
    let err = lattice_constants::<f64, _, 2>(&w, 1.0).unwrap_err();
    assert!(
        matches!(err, ParameterError::Invalid { name: "r_e", .. }),
        "{err}"
    );
    let err = lattice_constants::<f64, _, 3>(&w, -0.1).unwrap_err();
    assert!(err.to_string().contains("`l0` = -0.1"), "{err}");
    assert!(lattice_constants::<f64, _, 4>(&w, 0.1).is_err());
}
