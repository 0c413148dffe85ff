//! Errors of a decomposed run.

use meshfree_core::{ParameterError, StateError};
use meshfree_mps::MpsError;
use meshfree_sph::SphError;
use std::fmt;

/// Why a decomposed run could not be built or could not take a step. Every rank returns the
/// same error at the same point (a rank's solver failure reaches the others as
/// [`SphError::RankFailed`] or [`MpsError::RankFailed`]).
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
    /// A checkpoint written by another number of ranks (the part of each rank is its slab's).
    RankCount {
        /// Ranks that wrote the checkpoint.
        saved: usize,
        /// Ranks running now.
        running: usize,
    },
    /// A checkpoint that does not fit (another rank's part, another scene, a damaged file).
    State(StateError),
    /// The SPH solver of this rank failed, or another rank's did ([`SphError::RankFailed`]).
    Sph(SphError),
    /// The MPS solver of this rank failed, or another rank's did ([`MpsError::RankFailed`]).
    Mps(MpsError),
}

impl fmt::Display for MpiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Parameter(e) => e.fmt(f),
            Self::Disagree { what } => write!(f, "the ranks disagree: {what}"),
            Self::RankCount { saved, running } => write!(
                f,
                "the checkpoint was written by {saved} ranks, {running} are running: resume it \
                 with mpirun -np {saved}"
            ),
            Self::State(e) => e.fmt(f),
            Self::Sph(e) => e.fmt(f),
            Self::Mps(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for MpiError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Sph(e) => e.source(),
            Self::Mps(e) => e.source(),
            Self::Parameter(e) => Some(e),
            Self::State(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ParameterError> for MpiError {
    fn from(e: ParameterError) -> Self {
        Self::Parameter(e)
    }
}

impl From<StateError> for MpiError {
    fn from(e: StateError) -> Self {
        Self::State(e)
    }
}

impl From<SphError> for MpiError {
    fn from(e: SphError) -> Self {
        Self::Sph(e)
    }
}

impl From<MpsError> for MpiError {
    fn from(e: MpsError) -> Self {
        Self::Mps(e)
    }
}
