use meshfree_core::{NeighbourError, ParameterError};
use std::fmt;

/// Why an MPS solver could not be built or could not take a step.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum MpsError {
    /// A parameter is out of range; the message names it and its value.
    Parameter(ParameterError),
    /// The particle set has no fluid particle.
    NoFluid,
    /// A particle's initial state is unusable.
    InvalidParticle {
        /// Particle id.
        particle: u32,
        /// What is wrong, naming the field.
        reason: String,
    },
    /// The pressure Poisson equation did not reach its tolerance.
    PressureSolveFailed {
        /// Step during which it failed.
        step: u64,
        /// Simulated time at the start of that step (s).
        time: f64,
        /// Iterations done.
        iterations: usize,
        /// Relative residual reached.
        residual: f64,
        /// The tolerance asked for.
        tolerance: f64,
    },
    /// The CFL time step fell below `dt_min`: particles are moving implausibly fast.
    TimeStepCollapsed {
        /// Step about to be taken.
        step: u64,
        /// Simulated time (s).
        time: f64,
        /// The time step the CFL rule gave (s).
        dt: f64,
        /// The floor (s).
        dt_min: f64,
    },
    /// The number-density guard tripped: an interior fluid particle is compressed beyond
    /// `number_density_limit`.
    NumberDensityRunaway {
        /// Step during which it happened.
        step: u64,
        /// Simulated time at the start of that step (s).
        time: f64,
        /// Id of the most compressed particle.
        particle: u32,
        /// Its `n*/n0 − 1`.
        compression: f64,
        /// The limit.
        limit: f64,
    },
    /// The wall guard tripped: a fluid particle crossed the wall layer.
    WallPenetration {
        /// Step during which it happened.
        step: u64,
        /// Simulated time at the start of that step (s).
        time: f64,
        /// Id of the first such particle.
        particle: u32,
        /// Its position.
        position: Vec<f64>,
    },
    /// A value became NaN or infinite.
    NonFinite {
        /// Step during which it happened.
        step: u64,
        /// Simulated time at the start of that step (s).
        time: f64,
        /// Id of the first particle affected.
        particle: u32,
        /// Which quantity.
        quantity: &'static str,
    },
    /// A fluid particle left the domain.
    Escaped {
        /// Step during which it left.
        step: u64,
        /// Simulated time at the start of that step (s).
        time: f64,
        /// How many particles are outside.
        count: usize,
        /// Id of the first one.
        particle: u32,
        /// Its position.
        position: Vec<f64>,
    },
    /// The neighbour search failed for another reason.
    Neighbour(NeighbourError),
    /// Another rank of a decomposed run ([`MpsHalo`](crate::MpsHalo)) failed in the same step;
    /// every rank stops with its error's text.
    RankFailed {
        /// The rank that failed (the lowest, if several did).
        rank: usize,
        /// Its error, as it printed it (names the global particle id, the step and the time).
        message: String,
    },
}

impl fmt::Display for MpsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Parameter(e) => e.fmt(f),
            Self::RankFailed { rank, message } => write!(f, "rank {rank} failed: {message}"),
            Self::NoFluid => write!(f, "the particle set has no fluid particle"),
            Self::InvalidParticle { particle, reason } => {
                write!(f, "particle {particle}: {reason}")
            }
            Self::PressureSolveFailed {
                step,
                time,
                iterations,
                residual,
                tolerance,
            } => write!(
                f,
                "the pressure Poisson equation did not converge at step {step} (t = {time:.6} s): \
                 relative residual {residual:e} after {iterations} iterations (tolerance \
                 {tolerance:e}); a smaller time step or a larger max_iterations usually helps"
            ),
            Self::TimeStepCollapsed {
                step,
                time,
                dt,
                dt_min,
            } => write!(
                f,
                "time step collapsed to {dt:e} s (< dt_min = {dt_min:e} s) at step {step} \
                 (t = {time:.6} s): particles move implausibly fast; a smaller CFL number or a \
                 smaller relaxation coefficient γ usually helps"
            ),
            Self::NumberDensityRunaway {
                step,
                time,
                particle,
                compression,
                limit,
            } => write!(
                f,
                "number density of particle {particle} is {:.0} % above n0 at step {step} \
                 (t = {time:.6} s), beyond number_density_limit = {:.0} %: a smaller time step \
                 (CFL) or the collision model usually helps",
                100.0 * compression,
                100.0 * limit
            ),
            Self::WallPenetration {
                step,
                time,
                particle,
                position,
            } => write!(
                f,
                "fluid particle {particle} went through a wall at step {step} (t = {time:.6} s), \
                 at {position:?}: a smaller time step (CFL) usually helps"
            ),
            Self::NonFinite {
                step,
                time,
                particle,
                quantity,
            } => write!(
                f,
                "non-finite {quantity} of particle {particle} at step {step} (t = {time:.6} s); \
                 a smaller time step usually cures this"
            ),
            Self::Escaped {
                step,
                time,
                count,
                particle,
                position,
            } => write!(
                f,
                "{count} particle(s) left the domain at step {step} (t = {time:.6} s), the first \
                 is particle {particle} at {position:?}"
            ),
            Self::Neighbour(e) => write!(f, "neighbour search: {e}"),
        }
    }
}

impl std::error::Error for MpsError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Parameter(e) => Some(e),
            Self::Neighbour(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ParameterError> for MpsError {
    fn from(e: ParameterError) -> Self {
        Self::Parameter(e)
    }
}
