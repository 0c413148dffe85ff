use meshfree_core::{NeighbourError, ParameterError};
use std::fmt;

/// Why an SPH solver could not be built or could not take a step.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum SphError {
    /// A parameter is out of range; the message names it and its value.
    Parameter(ParameterError),
    /// The particle set has no fluid particle.
    NoFluid,
    /// A particle's initial state is unusable (zero mass or density, non-finite value…).
    InvalidParticle {
        /// Particle id.
        particle: u32,
        /// What is wrong, naming the field.
        reason: String,
    },
    /// A value became NaN or infinite.
    NonFinite {
        /// Step during which it happened.
        step: u64,
        /// Simulated time at the start of that step (s).
        time: f64,
        /// Id of the first particle affected.
        particle: u32,
        /// Which quantity (position, velocity, density, acceleration…).
        quantity: &'static str,
    },
    /// Particles left the domain and the escape policy is to stop.
    Escaped {
        /// Step during which they left.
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
    /// The variable time step fell below its floor.
    TimeStepCollapsed {
        /// Step about to be taken.
        step: u64,
        /// Simulated time (s).
        time: f64,
        /// The time step the criteria gave (s).
        dt: f64,
        /// The floor `dt_min` (s).
        dt_min: f64,
    },
    /// The density guard tripped: a fluid particle's density is further from ρ0 than
    /// `density_error_limit` allows.
    DensityRunaway {
        /// Step during which it happened.
        step: u64,
        /// Simulated time at the start of that step (s).
        time: f64,
        /// Id of the particle with the largest error.
        particle: u32,
        /// Its relative density error `ρ/ρ0 − 1`.
        error: f64,
        /// The limit.
        limit: f64,
    },
    /// The wall guard tripped: a fluid particle crossed the first layer of a wall.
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
    /// Every fluid particle left the domain and was removed.
    AllFluidEscaped {
        /// Step during which the last one left.
        step: u64,
    },
    /// The neighbour search failed for a reason other than escaped particles.
    Neighbour(NeighbourError),
    /// Another rank of a decomposed run ([`SphHalo`](crate::SphHalo)) failed in the same step;
    /// every rank stops with its error's text.
    RankFailed {
        /// The rank that failed (the lowest, if several did).
        rank: usize,
        /// Its error, as it printed it (names the global particle id, the step and the time).
        message: String,
    },
}

impl fmt::Display for SphError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Parameter(e) => e.fmt(f),
            Self::RankFailed { rank, message } => write!(f, "rank {rank} failed: {message}"),
            Self::NoFluid => write!(f, "the particle set has no fluid particle"),
            Self::InvalidParticle { particle, reason } => {
                write!(f, "particle {particle}: {reason}")
            }
            Self::NonFinite {
                step,
                time,
                particle,
                quantity,
            } => write!(
                f,
                "non-finite {quantity} of particle {particle} at step {step} (t = {time:.6} s); \
                 a smaller CFL number or more viscosity usually cures this"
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
                 is particle {particle} at {position:?}; enlarge the domain or set the escape \
                 policy to remove them"
            ),
            Self::TimeStepCollapsed {
                step,
                time,
                dt,
                dt_min,
            } => write!(
                f,
                "time step collapsed to {dt:e} s (< dt_min = {dt_min:e} s) at step {step} \
                 (t = {time:.6} s): particles are approaching each other too fast"
            ),
            Self::DensityRunaway {
                step,
                time,
                particle,
                error,
                limit,
            } => write!(
                f,
                "density error {:.1} % of particle {particle} at step {step} (t = {time:.6} s) \
                 exceeds density_error_limit = {:.1} %: raise coef_sound (the flow is too fast for \
                 the speed of sound) or lower the CFL number",
                100.0 * error,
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
                 at {position:?}: lower the CFL number or raise coef_sound (the boundary's \
                 repulsion grows with the speed of sound)"
            ),
            Self::AllFluidEscaped { step } => {
                write!(f, "every fluid particle left the domain by step {step}")
            }
            Self::Neighbour(e) => write!(f, "neighbour search: {e}"),
        }
    }
}

impl std::error::Error for SphError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Parameter(e) => Some(e),
            Self::Neighbour(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ParameterError> for SphError {
    fn from(e: ParameterError) -> Self {
        Self::Parameter(e)
    }
}
