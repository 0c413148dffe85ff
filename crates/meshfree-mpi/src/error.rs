//! Errors of a decomposed run.

use meshfree_sph::SphError;
use std::fmt;

/// Why a decomposed run could not be built or could not take a step. Every rank returns the
/// same error at the same point (a rank's solver failure reaches the others as
/// [`SphError::RankFailed`]).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum MpiError {
    /// A setting is out of range; names it and its value.
    Invalid {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// The ranks were not given the same input (each builds its part from the whole set).
    Disagree {
        /// What differs between ranks.
        what: String,
    },
    /// The SPH solver of this rank failed, or another rank's did ([`SphError::RankFailed`]).
    Sph(SphError),
}

impl fmt::Display for MpiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Invalid {
                name,
                value,
                expected,
            } => write!(f, "{name} = {value}: expected {expected}"),
            Self::Disagree { what } => write!(f, "the ranks disagree: {what}"),
            Self::Sph(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for MpiError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Sph(e) => e.source(),
            _ => None,
        }
    }
}

impl From<SphError> for MpiError {
    fn from(e: SphError) -> Self {
        Self::Sph(e)
    }
}
