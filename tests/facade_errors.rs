//! Issue 35, item 4: one error type at the facade. Every crate's error converts into
//! `meshfree::Error` with `?`, and it and the boxed solvers' `SolverError` convert on into
//! `Box<dyn Error>` and anything with anyhow's bound (`Error + Send + Sync + 'static`).

use meshfree::core::{BoundaryError, ParticleSet, SolverError, StateRecord, Vector};
use meshfree::mps::{MpsParameters, MpsSolver};
use meshfree::neighbours::CellList;
use meshfree::scene::Scene;
use meshfree::sph::{SphParameters, SphSolver};
use meshfree::Error;

/// anyhow's `From` bound, checked without taking the crate: a type that meets it converts.
fn meets_anyhow_bound<E: std::error::Error + Send + Sync + 'static>(_: &E) {}

fn each_crate_error() -> Vec<(&'static str, Error)> {
    fn via_question_mark<E>(r: Result<(), E>) -> Error
    where
        Error: From<E>,
    {
        let f = || -> Result<(), Error> {
            r?;
            Ok(())
        };
        f().unwrap_err()
    }
    let empty = || ParticleSet::<f64, 2>::new();
    let (lo, hi) = (Vector::zeros(), Vector::repeat(1.0));
    vec![
        (
            "parameter",
            via_question_mark(meshfree::kernels::WendlandC2::<f64, 2>::new(-1.0).map(drop)),
        ),
        (
            "neighbour",
            via_question_mark(CellList::<f64, 2>::new(hi, lo, 0.1).map(drop)),
        ),
        (
            "state",
            via_question_mark(StateRecord::new().f64("time").map(drop)),
        ),
        (
            "boundary",
            via_question_mark::<BoundaryError>(Err(BoundaryError {
                particle: 7,
                reason: "no ghost node".into(),
            })),
        ),
        (
            "sph",
            via_question_mark(
                SphSolver::new(empty(), SphParameters::new(0.05, 0.5, lo, hi)).map(drop),
            ),
        ),
        (
            "mps",
            via_question_mark(
                MpsSolver::new(empty(), MpsParameters::<2>::new(0.05, 0.5, lo, hi)).map(drop),
            ),
        ),
        (
            "scene",
            via_question_mark(Scene::from_toml("dp = \"coarse\"").map(drop)),
        ),
        (
            "solver",
            via_question_mark::<SolverError>(Err(SolverError::new(std::fmt::Error))),
        ),
    ]
}

#[test]
fn every_crate_error_converts_into_the_facade_error_with_its_message() {
    for (crate_name, error) in each_crate_error() {
        let variant = match &error {
            Error::Parameter(_) => "parameter",
            Error::Neighbour(_) => "neighbour",
            Error::State(_) => "state",
            Error::Boundary(_) => "boundary",
            Error::Sph(_) => "sph",
            Error::Mps(_) => "mps",
            Error::Scene(_) => "scene",
            Error::Solver(_) => "solver",
            other => panic!("{crate_name}: unexpected variant {other:?}"),
        };
        assert_eq!(variant, crate_name, "{error}");
        // The facade adds nothing to the crate's message.
        assert_eq!(error.to_string(), error.inner().to_string());
        assert!(!error.to_string().is_empty(), "{crate_name}");
        meets_anyhow_bound(&error);
        let boxed: Box<dyn std::error::Error> = error.into();
        assert!(boxed.downcast_ref::<Error>().is_some());
    }
}

#[test]
fn a_boxed_solvers_error_question_marks_into_box_dyn_error_and_keeps_the_solvers_own() {
    // Before issue 35 `SolverError` was `Box<dyn Error + Send + Sync>`, which does not
    // implement `Error`: this function did not compile (E0277).
    fn caller() -> Result<(), Box<dyn std::error::Error>> {
        let (lo, hi) = (Vector::zeros(), Vector::repeat(1.0));
        let sph = SphSolver::new(
            ParticleSet::<f64, 2>::new(),
            SphParameters::new(0.05, 0.5, lo, hi),
        );
        let failed: Result<(), SolverError> = sph.map(drop).map_err(SolverError::new);
        failed?;
        Ok(())
    }
    let error = caller().unwrap_err();
    let solver_error = error.downcast_ref::<SolverError>().expect("a SolverError");
    meets_anyhow_bound(solver_error);
    assert!(matches!(
        solver_error.downcast_ref::<meshfree::sph::SphError>(),
        Some(meshfree::sph::SphError::NoFluid)
    ));
    let facade: Error = error
        .downcast::<SolverError>()
        .map(|e| (*e).into())
        .unwrap();
    assert!(matches!(facade, Error::Solver(_)));
}
