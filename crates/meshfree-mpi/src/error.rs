//! Errors of a decomposed run.

use meshfree_core::ParameterError;
use meshfree_sph::SphError;
use std::fmt;

/// Why a decomposed run could not be built or could not take a step. Every rank returns the
/// same error at the same point (a rank's solver failure reaches the others as
/// [`SphError::RankFailed`]).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum MpiError {
    /// A setting is out of range; names it and its value.
    Parameter(ParameterError),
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
            Self::Parameter(e) => e.fmt(f),
            Self::Disagree { what } => write!(f, "the ranks disagree: {what}"),
            Self::Sph(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for MpiError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Sph(e) => e.source(),
            Self::Parameter(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ParameterError> for MpiError {
    fn from(e: ParameterError) -> Self {
        Self::Parameter(e)
    }
}

impl From<SphError> for MpiError {
    fn from(e: SphError) -> Self {
        Self::Sph(e)
    }
}
