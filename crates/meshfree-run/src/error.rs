//! What can go wrong in a run loop: a file that cannot be written, a setting out of range, the
//! solver's own failure.

use meshfree_core::SolverError;

/// A file the run loop could not write or read back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OutputError {
    /// The file.
    pub path: String,
    /// What the system (or the check that refused it) said.
    pub message: String,
}

impl OutputError {
    /// The failure `e` at `path`.
    pub fn at(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        Self {
            path: path.display().to_string(),
            message: e.to_string(),
        }
    }
}

impl std::fmt::Display for OutputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path, self.message)
    }
}

impl std::error::Error for OutputError {}

/// Why a [`RunLoop`](crate::RunLoop) stopped before its end time.
#[derive(Debug)]
pub enum RunError {
    /// A setting of the loop is out of range (the field and what was wrong with its value).
    Setting {
        /// The setting.
        field: &'static str,
        /// Its value and what was expected.
        message: String,
    },
    /// A probe row or a snapshot could not be written (what was written before stays
    /// readable: rows end on a whole row, the PVD lists the snapshots that are there).
    Output(OutputError),
    /// The solver failed (its own error, with the step, time and particle where it has them).
    Solver(SolverError),
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Setting { field, message } => write!(f, "`{field}`: {message}"),
            Self::Output(e) => write!(f, "{e}"),
            Self::Solver(e) => write!(f, "solver: {e}"),
        }
    }
}

impl std::error::Error for RunError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Setting { .. } => None,
            Self::Output(e) => Some(e),
            Self::Solver(e) => Some(e),
        }
    }
}

impl From<OutputError> for RunError {
    fn from(e: OutputError) -> Self {
        Self::Output(e)
    }
}

impl From<SolverError> for RunError {
    fn from(e: SolverError) -> Self {
        Self::Solver(e)
    }
}
