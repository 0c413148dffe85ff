use std::fmt;

/// A parameter that is out of its valid range. The message names the parameter and its value.
///
/// ```
/// use meshfree_core::ParameterError;
/// let err = ParameterError::positive("h", -0.1);
/// assert_eq!(err.to_string(), "invalid parameter `h` = -0.1: expected a finite value > 0");
/// ```
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum ParameterError {
    /// The value is NaN, infinite, or outside the stated range.
    Invalid {
        /// Name of the parameter, as the user spells it.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What a valid value looks like (e.g. "a finite value > 0").
        expected: &'static str,
    },
    /// The type was instantiated for a dimension it does not support.
    UnsupportedDimension {
        /// What was instantiated (e.g. "Wendland C2 kernel").
        what: &'static str,
        /// The dimension `D` given.
        dimension: usize,
    },
}

impl ParameterError {
    /// Error for a parameter that must be finite and strictly positive.
    pub fn positive(name: &'static str, value: f64) -> Self {
        Self::Invalid {
            name,
            value,
            expected: "a finite value > 0",
        }
    }

    /// Error for a parameter outside its range, with what a valid value looks like.
    pub fn invalid(name: &'static str, value: f64, expected: &'static str) -> Self {
        Self::Invalid {
            name,
            value,
            expected,
        }
    }

    /// Checks that `value` is finite and `>= 0`.
    pub fn check_non_negative(name: &'static str, value: f64) -> Result<(), Self> {
        if value.is_finite() && value >= 0.0 {
            Ok(())
        } else {
            Err(Self::invalid(name, value, "a finite value >= 0"))
        }
    }

    /// Checks simulation-domain bounds: finite, with `max > min` on every axis (the error
    /// names `domain_max`).
    pub fn check_domain<T: crate::Real, const D: usize>(
        min: &crate::Vector<T, D>,
        max: &crate::Vector<T, D>,
    ) -> Result<(), Self> {
        for k in 0..D {
            let (lo, hi) = (min[k].to_f64(), max[k].to_f64());
            if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                return Err(Self::invalid(
                    "domain_max",
                    hi,
                    "finite domain bounds with max > min on every axis",
                ));
            }
        }
        Ok(())
    }

    /// Checks that `value` is finite and `> 0`.
    pub fn check_positive(name: &'static str, value: f64) -> Result<(), Self> {
        if value.is_finite() && value > 0.0 {
            Ok(())
        } else {
            Err(Self::positive(name, value))
        }
    }

    /// Checks that the dimension is 2 or 3, the ones the reference paper normalises.
    pub fn check_dimension(what: &'static str, dimension: usize) -> Result<(), Self> {
        if dimension == 2 || dimension == 3 {
            Ok(())
        } else {
            Err(Self::UnsupportedDimension { what, dimension })
        }
    }
}

impl fmt::Display for ParameterError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Invalid {
                name,
                value,
                expected,
            } => write!(
                f,
                "invalid parameter `{name}` = {value}: expected {expected}"
            ),
            Self::UnsupportedDimension { what, dimension } => write!(
                f,
                "{what} is defined for 2 and 3 dimensions, not for dimension {dimension}"
            ),
        }
    }
}

impl std::error::Error for ParameterError {}

/// Why a neighbour search could not be built.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum NeighbourError {
    /// A construction parameter (radius, cell size, bounds) is invalid.
    Parameter(ParameterError),
    /// A position has a NaN or infinite component.
    NonFinitePosition {
        /// Index of the first such particle (in the order the positions were given).
        index: usize,
    },
    /// Particles lie outside the grid bounds. None was dropped; the search was not updated.
    OutsideGrid {
        /// How many particles are outside.
        count: usize,
        /// Index of the first one (in the order the positions were given).
        first_index: usize,
        /// Its position, widened to `f64`.
        position: Vec<f64>,
    },
    /// The grid would need more cells than can be indexed or allocated.
    GridTooLarge {
        /// Number of cells the bounds and cell size ask for.
        cells: f64,
    },
    /// More particles than the 32-bit indices of the search can address.
    TooManyParticles {
        /// Number of particles given.
        count: usize,
    },
}

impl fmt::Display for NeighbourError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Parameter(e) => e.fmt(f),
            Self::NonFinitePosition { index } => {
                write!(f, "particle {index} has a non-finite position")
            }
            Self::OutsideGrid {
                count,
                first_index,
                position,
            } => write!(
                f,
                "{count} particle(s) outside the neighbour-search grid; the first is particle \
                 {first_index} at {position:?}"
            ),
            Self::GridTooLarge { cells } => write!(
                f,
                "the neighbour-search grid would need {cells:e} cells; enlarge the cell size or \
                 shrink the bounds"
            ),
            Self::TooManyParticles { count } => write!(
                f,
                "{count} particles exceed the 2^32 - 1 that the neighbour search can index"
            ),
        }
    }
}

impl std::error::Error for NeighbourError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Parameter(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ParameterError> for NeighbourError {
    fn from(e: ParameterError) -> Self {
        Self::Parameter(e)
    }
}
