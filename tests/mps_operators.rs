//! MPS operators and the pressure solve against what must hold: exact gradients of linear
//! fields, the Laplacian of a quadratic field, the direct solution of the pressure system, NPCD
//! on a resting block, and typed errors.

use crate::common;
use faer::prelude::*;
use meshfree::core::ParameterError;
use meshfree::core::{MpsWeight, NeighbourSearch, ParticleKind, ParticleSet, Vector};
use meshfree::kernels::StandardWeight;
use meshfree::mps::ppe::{Method, PressureSolver, SolveSettings};
use meshfree::mps::{MpsError, MpsOperators, MpsParameters, MpsSolver, Preconditioner, TimeStep};
use meshfree::neighbours::CellList;

/// A lattice of `side^D` points of spacing l0, optionally jittered by up to `jitter · l0`, with
/// the search built and the points in its order; returns positions, search and the index of
/// the point nearest the centre.
fn lattice<const D: usize>(
    side: usize,
    l0: f64,
    jitter: f64,
) -> (Vec<Vector<f64, D>>, CellList<f64, D>, usize) {
    let mut state = 12345u64;
    let mut random = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut positions: Vec<Vector<f64, D>> = (0..side.pow(D as u32))
        .map(|flat| {
            let mut rest = flat;
            Vector::from_fn(|_, _| {
                let k = rest % side;
                rest /= side;
                k as f64 * l0
            })
        })
        .collect();
    for x in positions.iter_mut() {
        *x += Vector::from_fn(|_, _| 2.0 * jitter * l0 * random());
    }
    let lo = Vector::repeat(-l0);
    let hi = Vector::repeat(side as f64 * l0);
    let mut search = CellList::new(lo, hi, 2.1 * l0).unwrap();
    let perm = search.update(&positions).unwrap().clone();
    perm.apply(&mut positions, &mut Vec::new());
    let centre = Vector::repeat((side - 1) as f64 * l0 / 2.0);
    let middle = (0..positions.len())
        .min_by(|&a, &b| {
            (positions[a] - centre)
                .norm()
                .total_cmp(&(positions[b] - centre).norm())
        })
        .unwrap();
    (positions, search, middle)
}

fn gradients<const D: usize>() {
    let l0 = 0.01;
    let ops = MpsOperators::<_, D>::new(StandardWeight::new(2.1 * l0).unwrap(), l0).unwrap();
    let slope = Vector::<f64, D>::from_fn(|k, _| 1.0 + 2.0 * k as f64);
    for jitter in [0.0, 0.1] {
        let (x, search, i) = lattice::<D>(9, l0, jitter);
        let field: Vec<f64> = x.iter().map(|p| slope.dot(p) + 3.0).collect();
        // Corrected gradient, Eq. (14) with φ̂ = φ_i: exact for linear fields on any cloud; 1e-10
        // relative allows the rounding of the 3×3 inverse.
        let g = ops
            .corrected_gradient(&search, &x, &field, i, field[i], |_| true)
            .unwrap();
        assert!(
            (g - slope).norm() < 1e-10 * slope.norm(),
            "{D}D jitter {jitter}: {g:?}"
        );
        if jitter == 0.0 {
            // Eq. (10) is exact on the regular lattice (its second moment is isotropic).
            let g = ops.gradient(&search, &x, &field, i, field[i], |_| true);
            assert!(
                (g - slope).norm() < 1e-10 * slope.norm(),
                "{D}D Eq. (10): {g:?}"
            );
            // Laplacian of |x|² is 2d: within 2 % (the tolerance; exact on the lattice).
            let quadratic: Vec<f64> = x.iter().map(|p| p.norm_squared()).collect();
            let lap = ops.laplacian(&search, &x, &quadratic, i, ops.lambda0(), |_| true);
            assert!(
                (lap - 2.0 * D as f64).abs() < 0.02 * 2.0 * D as f64,
                "{D}D ∇²|x|² = {lap}"
            );
            // λ_i of Eq. (12) equals λ0 inside the lattice, and n_i equals n0.
            let lambda = ops.lambda(&search, &x, i, |_| true);
            assert!((lambda - ops.lambda0()).abs() < 1e-12 * lambda);
            let n = ops.number_density(&search, &x, i, |_| true);
            assert!((n - ops.n0()).abs() < 1e-12 * n);
        } else {
            // On the jittered cloud, Eq. (10) is off: the correction matters.
            let g = ops.gradient(&search, &x, &field, i, field[i], |_| true);
            assert!((g - slope).norm() > 1e-4 * slope.norm());
        }
    }
}

#[test]
fn operators_2d() {
    gradients::<2>();
}

#[test]
fn operators_3d() {
    gradients::<3>();
}

/// The iterative pressure solve matches faer's sparse Cholesky (and LU) within 1e-8 relative on
/// the system of a real step, with both preconditioners and both Krylov methods.
/// Dn/Dt (the higher-order source's rate) against the change of Eq. (9) when the particles
/// move along a smooth velocity field for a short time: a central difference of n(t) over
/// ±δt, whose error is O(δt²) (1e-9 relative here) — 1e-6 fails a wrong sign, power or
/// neighbour set.
fn number_density_rate<const D: usize>() {
    let l0 = 0.01;
    let ops = MpsOperators::<_, D>::new(StandardWeight::new(2.1 * l0).unwrap(), l0).unwrap();
    let (positions, search, middle) = lattice::<D>(7, l0, 0.15);
    let velocity = |x: &Vector<f64, D>| {
        Vector::<f64, D>::from_fn(|k, _| (3.0 * x[(k + 1) % D] + 0.7 * x[k]).sin())
    };
    let velocities: Vec<_> = positions.iter().map(velocity).collect();
    let rate = ops.number_density_rate(&search, &positions, &velocities, middle, |_| true);
    let dt = 1e-5;
    let n_at = |t: f64| {
        let moved: Vec<_> = positions
            .iter()
            .zip(&velocities)
            .map(|(x, u)| x + u * t)
            .collect();
        (0..moved.len())
            .filter(|&j| j != middle)
            .map(|j| ops.weight().value((moved[j] - moved[middle]).norm()))
            .sum::<f64>()
    };
    let difference = (n_at(dt) - n_at(-dt)) / (2.0 * dt);
    assert!(
        (rate - difference).abs() <= 1e-6 * difference.abs(),
        "{D}D: Dn/Dt = {rate}, difference of n = {difference}"
    );
    assert!(
        difference.abs() > 1.0,
        "a field that does not compress tests nothing"
    );
}

/// CMPS's pair terms are equal and opposite: over a jittered cloud with arbitrary pressures,
/// `Σ_i ∇P_i` vanishes to rounding (1e-12 of `Σ |∇P_i|`), where Eq. (10)'s does not.
fn symmetric_gradient_conserves_momentum<const D: usize>() {
    let l0 = 0.01;
    let ops = MpsOperators::<_, D>::new(StandardWeight::new(2.1 * l0).unwrap(), l0).unwrap();
    let (positions, search, _) = lattice::<D>(6, l0, 0.2);
    let pressures: Vec<f64> = positions
        .iter()
        .map(|x| 1000.0 * (x.sum() * 97.0).sin().abs())
        .collect();
    let minimum: Vec<f64> = (0..positions.len())
        .map(|i| {
            let mut m = pressures[i];
            search.for_each_neighbour(&positions, i, |nb| m = m.min(pressures[nb.index]));
            m
        })
        .collect();
    let (mut total, mut size) = (Vector::<f64, D>::zeros(), 0.0);
    let (mut plain_total, mut plain_size) = (Vector::<f64, D>::zeros(), 0.0);
    for i in 0..positions.len() {
        let g = ops.symmetric_gradient(&search, &positions, &pressures, &minimum, i, |_| true);
        total += g;
        size += g.norm();
        let g = ops.gradient(&search, &positions, &pressures, i, minimum[i], |_| true);
        plain_total += g;
        plain_size += g.norm();
    }
    assert!(
        total.norm() <= 1e-12 * size,
        "{D}D: Σ ∇P = {total:?} of {size}"
    );
    assert!(
        plain_total.norm() > 1e-3 * plain_size,
        "{D}D: Eq. (10) conserved momentum too ({plain_total:?}), so the test shows nothing"
    );
}

#[test]
fn pressure_equation_options_2d_and_3d() {
    number_density_rate::<2>();
    number_density_rate::<3>();
    symmetric_gradient_conserves_momentum::<2>();
    symmetric_gradient_conserves_momentum::<3>();
}

#[test]
fn pressure_solve_matches_direct_factorisations() {
    let (particles, params) = common::mps_tank::<2>(0.05, 0.5, 0.4);
    let mut solver = MpsSolver::new(particles, params).unwrap();
    for _ in 0..5 {
        solver.step().unwrap();
    }
    let (a, b) = solver.last_pressure_system();
    let n = a.dim();
    assert!(n > 50 && b.iter().any(|v| *v != 0.0));
    let sparse = a.to_faer();
    let rhs = Mat::from_fn(n, 1, |i, _| b[i]);
    let cholesky = sparse
        .as_ref()
        .sp_cholesky(faer::Side::Lower)
        .unwrap()
        .solve(&rhs);
    let lu = sparse.as_ref().sp_lu().unwrap().solve(&rhs);
    let norm = (0..n).map(|i| cholesky[(i, 0)].powi(2)).sum::<f64>().sqrt();
    let ic = |blocks| Preconditioner::IncompleteCholesky { blocks };
    for (method, ic) in [
        (Method::ConjugateGradient, Preconditioner::Jacobi),
        (Method::ConjugateGradient, ic(1)),
        (Method::ConjugateGradient, ic(4)),
        (
            Method::ConjugateGradient,
            Preconditioner::Multigrid { sweeps: 1 },
        ),
        (Method::BiCgStab, Preconditioner::Jacobi),
        (Method::BiCgStab, ic(1)),
    ] {
        let mut x = vec![0.0; n];
        let settings = SolveSettings {
            method,
            preconditioner: ic,
            tolerance: 1e-12,
            max_iterations: 10_000,
        };
        let report = PressureSolver::default().solve(a, b, &mut x, settings);
        assert!(report.converged, "{method:?} IC={ic:?}: {report:?}");
        let error = (0..n)
            .map(|i| (x[i] - cholesky[(i, 0)]).powi(2))
            .sum::<f64>()
            .sqrt()
            / norm;
        let error_lu = (0..n)
            .map(|i| (x[i] - lu[(i, 0)]).powi(2))
            .sum::<f64>()
            .sqrt()
            / norm;
        assert!(
            error < 1e-8 && error_lu < 1e-8,
            "{method:?} IC={ic:?}: {error:e} {error_lu:e}"
        );
    }
    // IC(0) needs fewer iterations than Jacobi on the same system.
    let iterations = |ic| {
        let mut x = vec![0.0; n];
        let settings = SolveSettings {
            method: Method::ConjugateGradient,
            preconditioner: ic,
            tolerance: 1e-10,
            max_iterations: 10_000,
        };
        PressureSolver::default()
            .solve(a, b, &mut x, settings)
            .iterations
    };
    let (jacobi, ichol) = (iterations(Preconditioner::Jacobi), iterations(ic(1)));
    assert!(
        ichol < jacobi,
        "IC(0) {ichol} vs Jacobi {jacobi} iterations"
    );
}

/// The multigrid preconditioner on the pressure systems of a 2D tank of water at rest (1 m
/// wide, 0.4 m deep) at three resolutions (about 1e3, 4e3 and 1.6e4 unknowns): CG reaches the direct solution, and
/// its iterations stay flat while Jacobi's and IC(0)'s grow like `1/l0`.
///
/// Tolerances: the solution within 1e-8 of faer's sparse Cholesky (relative, for a 1e-12
/// residual); the multigrid iterations at the finest resolution at most 1.3 times those at the
/// coarsest (the goal; smoothed aggregation typically stays within a few iterations)
/// and fewer than a third of Jacobi's there, while Jacobi's grow by at least 1.5 (a fixed
/// count would mean the test did not refine anything).
#[test]
fn multigrid_iterations_stay_flat_with_resolution() {
    let mut counts = Vec::new();
    for l0 in [0.02, 0.01, 0.005] {
        let (particles, mut params) = common::mps_tank::<2>(l0, 1.0, 0.4);
        params.preconditioner = Preconditioner::Multigrid { sweeps: 1 };
        let mut solver = MpsSolver::new(particles, params).unwrap();
        for _ in 0..3 {
            solver.step().unwrap();
        }
        let (a, b) = solver.last_pressure_system();
        let n = a.dim();
        let run = |preconditioner, tolerance| {
            let mut x = vec![0.0; n];
            let settings = SolveSettings {
                method: Method::ConjugateGradient,
                preconditioner,
                tolerance,
                max_iterations: 20_000,
            };
            let report = PressureSolver::default().solve(a, b, &mut x, settings);
            assert!(
                report.converged && !report.fell_back_to_jacobi,
                "{report:?}"
            );
            (report.iterations, x)
        };
        let (_, x) = run(Preconditioner::Multigrid { sweeps: 1 }, 1e-12);
        let rhs = Mat::from_fn(n, 1, |i, _| b[i]);
        let direct = a
            .to_faer()
            .as_ref()
            .sp_cholesky(faer::Side::Lower)
            .unwrap()
            .solve(&rhs);
        let norm = (0..n).map(|i| direct[(i, 0)].powi(2)).sum::<f64>().sqrt();
        let error = (0..n)
            .map(|i| (x[i] - direct[(i, 0)]).powi(2))
            .sum::<f64>()
            .sqrt()
            / norm;
        assert!(error < 1e-8, "l0 = {l0}: error {error:e}");
        let tolerance = 1e-8;
        let multigrid = run(Preconditioner::Multigrid { sweeps: 1 }, tolerance).0;
        let jacobi = run(Preconditioner::Jacobi, tolerance).0;
        let ic0 = run(Preconditioner::IncompleteCholesky { blocks: 1 }, tolerance).0;
        counts.push((l0, n, multigrid, ic0, jacobi));
    }
    eprintln!("(l0, unknowns, multigrid, IC(0), Jacobi) iterations: {counts:?}");
    let (first, last) = (counts[0], counts[2]);
    assert!(
        last.2 as f64 <= 1.3 * first.2 as f64,
        "multigrid iterations grew: {counts:?}"
    );
    assert!(3 * last.2 < last.4, "multigrid vs Jacobi: {counts:?}");
    assert!(
        last.4 as f64 >= 1.5 * first.4 as f64,
        "Jacobi did not grow: {counts:?}"
    );
}

/// NPCD on a resting block in a tank: exactly the top layer of the fluid is surface.
fn npcd<const D: usize>(l0: f64) {
    let (particles, params) = common::mps_tank::<D>(l0, 8.0 * l0, 6.0 * l0);
    let solver = MpsSolver::new(particles, params).unwrap();
    let p = solver.particles();
    let top = 6.0 * l0 - 0.5 * l0;
    for i in (0..p.len()).filter(|&i| p.kinds()[i].is_fluid()) {
        let z = p.positions()[i][D - 1];
        let on_top = (z - top).abs() < 1e-9;
        assert_eq!(
            solver.surface_flags()[i],
            on_top,
            "{D}D fluid particle at {:?}",
            p.positions()[i]
        );
    }
}

#[test]
fn npcd_flags_exactly_the_top_layer() {
    npcd::<2>(0.02);
    npcd::<3>(0.02);
}

#[test]
fn invalid_parameters_give_typed_errors() {
    let (particles, base) = common::mps_tank::<2>(0.05, 0.3, 0.3);
    let expect = |f: &dyn Fn(&mut MpsParameters<2>), name: &str| {
        let mut p = base.clone();
        f(&mut p);
        match MpsSolver::new(particles.clone(), p) {
            Err(MpsError::Parameter(ParameterError::Invalid { name: got, .. })) => {
                assert_eq!(got, name)
            }
            other => panic!("expected an error naming `{name}`, got {:?}", other.err()),
        }
    };
    expect(&|p| p.re_over_l0 = 1.0, "re_over_l0");
    expect(&|p| p.re_over_l0 = 0.5, "re_over_l0");
    expect(&|p| p.compressibility = -1e-8, "compressibility");
    expect(&|p| p.relaxation = 0.0, "relaxation");
    expect(&|p| p.time_step = TimeStep::Fixed(0.0), "dt");
    expect(&|p| p.time_step = TimeStep::Fixed(-1e-3), "dt");
    expect(
        &|p| {
            p.time_step = TimeStep::Cfl {
                cfl: 1.5,
                max_dt: 1e-3,
            }
        },
        "cfl",
    );
    expect(&|p| p.l0 = 0.0, "l0");
    expect(&|p| p.nu = -1.0, "nu");
    expect(&|p| p.tolerance = 0.0, "tolerance");
    expect(&|p| p.max_iterations = 0, "max_iterations");
    expect(
        &|p| p.preconditioner = Preconditioner::Multigrid { sweeps: 0 },
        "sweeps",
    );
    expect(
        &|p| p.preconditioner = Preconditioner::IncompleteCholesky { blocks: 0 },
        "blocks",
    );
    expect(
        &|p| p.lambda = meshfree::mps::LaplacianLambda::PerParticle,
        "preconditioner",
    );
    let mut p = base.clone();
    p.relaxation = -0.5;
    let err = MpsSolver::new(particles.clone(), p).err().unwrap();
    assert!(err.to_string().contains("`relaxation` = -0.5"), "{err}");
    // SPH boundary particles are refused.
    let mut wrong = particles.clone();
    wrong.push(ParticleKind::Boundary, Vector::from([0.1, 0.1]), 1.0);
    assert!(matches!(
        MpsSolver::new(wrong, base.clone()),
        Err(MpsError::InvalidParticle { .. })
    ));
}

#[test]
fn a_pressure_solve_that_does_not_converge_is_reported() {
    let (particles, mut params) = common::mps_tank::<2>(0.05, 0.3, 0.3);
    params.max_iterations = 1;
    params.tolerance = 1e-12;
    // Multigrid solves a system this small (under 400 unknowns) directly, in one iteration.
    params.preconditioner = Preconditioner::Jacobi;
    let mut solver = MpsSolver::new(particles, params).unwrap();
    match solver.step() {
        Err(MpsError::PressureSolveFailed {
            step: 1,
            iterations,
            residual,
            ..
        }) => {
            assert_eq!(iterations, 1);
            assert!(residual > 1e-12);
        }
        other => panic!("expected PressureSolveFailed, got {other:?}"),
    }
    let _ = NeighbourSearch::<f64, 2>::len(solver.neighbour_search());
}

/// A closed box full of fluid has no free-surface particle, so no Dirichlet condition: the
/// pressure system must stay solvable (α_c makes it definite; with α_c = 0 the solver adds the
/// smallest compressibility that does), and the pressure must come out hydrostatic-like (larger
/// at the bottom than at the top).
#[test]
fn a_closed_box_without_free_surface_is_solvable() {
    for compressibility in [1e-8, 0.0] {
        let l0 = 0.05;
        let (lo, hi) = (Vector::<f64, 2>::zeros(), Vector::from([0.4, 0.4]));
        let mut particles = ParticleSet::new();
        particles
            .fill_box(ParticleKind::Fluid, lo, hi, l0, 1000.0)
            .unwrap();
        let layers = [ParticleKind::Wall, ParticleKind::Dummy, ParticleKind::Dummy];
        particles
            .fill_tank_walls(&layers, lo, hi, l0, false, 1000.0)
            .unwrap();
        let mut params =
            MpsParameters::new(l0, 0.4, lo - Vector::repeat(0.3), hi + Vector::repeat(0.3));
        params.compressibility = compressibility;
        let mut solver = MpsSolver::new(particles, params).unwrap();
        for _ in 0..30 {
            solver.step().unwrap();
        }
        let info = solver.last_step_info();
        let p = solver.particles();
        let fluid_surface = (0..p.len())
            .filter(|&i| p.kinds()[i].is_fluid() && solver.surface_flags()[i])
            .count();
        assert_eq!(fluid_surface, 0, "α_c = {compressibility}");
        assert!(info.residual <= 1e-8, "α_c = {compressibility}: {info:?}");
        let mean = |low: bool| {
            let v: Vec<f64> = (0..p.len())
                .filter(|&i| {
                    p.kinds()[i].is_fluid()
                        && (p.positions()[i].y < 0.1) == low
                        && (p.positions()[i].y > 0.3) != low
                })
                .map(|i| p.pressures()[i])
                .collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        assert!(
            mean(true) > mean(false),
            "α_c = {compressibility}: bottom {} top {}",
            mean(true),
            mean(false)
        );
    }
}

/// The per-particle λ of Eq. (12) makes the matrix non-symmetric: the solver switches to
/// BiCGSTAB (with Jacobi) and a resting column stays at rest with hydrostatic-like pressure.
#[test]
fn per_particle_lambda_runs_with_bicgstab() {
    let (particles, mut params) = common::mps_tank::<2>(0.04, 0.4, 0.4);
    params.lambda = meshfree::mps::LaplacianLambda::PerParticle;
    params.preconditioner = meshfree::mps::Preconditioner::Jacobi;
    let mut solver = MpsSolver::new(particles, params).unwrap();
    while solver.time() < 0.3 {
        solver.step().unwrap();
        assert!(solver.last_step_info().residual <= 1e-8);
    }
    let p = solver.particles();
    let fastest = (0..p.len())
        .filter(|&i| p.kinds()[i].is_fluid())
        .map(|i| p.velocities()[i].norm())
        .fold(0.0, f64::max);
    // The same bound as SPH's resting-column tests would be too tight for MPS's pressure noise;
    // a quarter of sqrt(g H) still fails for a collapsing or exploding column.
    assert!(fastest < 0.25 * (9.81f64 * 0.4).sqrt(), "v = {fastest}");
    let bottom: Vec<f64> = (0..p.len())
        .filter(|&i| p.kinds()[i].is_fluid() && p.positions()[i].y < 0.04)
        .map(|i| p.pressures()[i])
        .collect();
    let mean = bottom.iter().sum::<f64>() / bottom.len() as f64;
    assert!(mean > 0.5 * 1000.0 * 9.81 * 0.38, "bottom pressure {mean}");
    // IC(0) with a per-particle λ is refused (the matrix is not symmetric).
    let (particles, mut params) = common::mps_tank::<2>(0.04, 0.4, 0.4);
    params.lambda = meshfree::mps::LaplacianLambda::PerParticle;
    assert!(MpsSolver::new(particles, params).is_err());
}
