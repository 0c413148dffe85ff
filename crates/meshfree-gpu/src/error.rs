use meshfree_core::ParameterError;
use meshfree_sph::SphError;

/// Why the GPU backend could not be set up or a step failed.
#[derive(Debug)]
#[non_exhaustive]
pub enum GpuError {
    /// No adapter was found on any backend that this build of wgpu can use.
    NoAdapter {
        /// The backends that were tried, e.g. "Vulkan, GL".
        tried: String,
        /// What wgpu said.
        reason: String,
    },
    /// The adapter refused to create a device.
    Device(String),
    /// The scene needs more of a resource than the adapter offers.
    TooLarge {
        /// The resource, e.g. "storage buffer binding size (bytes)".
        what: &'static str,
        /// What the scene needs.
        needed: u64,
        /// What the adapter offers.
        limit: u64,
    },
    /// A setting the GPU backend does not implement.
    Unsupported {
        /// The setting, as the parameter or method is named.
        feature: &'static str,
        /// What to do instead.
        instead: &'static str,
    },
    /// A boundary model the GPU backend does not run (it runs DBC and mDBC).
    UnsupportedBoundary {
        /// The model's name ([`BoundaryModel::name`](meshfree_core::BoundaryModel::name)).
        name: String,
    },
    /// A GPU operation failed (mapping a buffer, waiting for the queue).
    Runtime(String),
    /// The particles or parameters are invalid, or the run failed (non-finite state, escaped
    /// particles, a collapsed time step, a tripped guard): the same errors as the CPU solver.
    Sph(SphError),
    /// A saved state that cannot be restored into this solver.
    State(meshfree_core::StateError),
}

impl std::fmt::Display for GpuError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::State(e) => write!(f, "GPU checkpoint: {e}"),
            Self::NoAdapter { tried, reason } => write!(
                f,
                "no GPU adapter found (backends tried: {tried}; wgpu: {reason}). On Linux without \
                 a GPU, install Mesa's software Vulkan (`apt-get install mesa-vulkan-drivers`), \
                 or run on the CPU with `--backend cpu`"
            ),
            Self::Device(e) => write!(
                f,
                "the GPU adapter refused to create a device: {e}; run with `--backend cpu`"
            ),
            Self::TooLarge {
                what,
                needed,
                limit,
            } => write!(
                f,
                "the scene is too big for this GPU: it needs {needed} for the {what}, the \
                 adapter allows {limit}; use a coarser dp, a smaller domain, or `--backend cpu`"
            ),
            Self::Unsupported { feature, instead } => {
                write!(f, "the GPU backend does not support {feature}; {instead}")
            }
            Self::UnsupportedBoundary { name } => write!(
                f,
                "the GPU backend does not run the boundary model `{name}` (it runs dynamic \
                 boundaries and mDBC); use the CPU backend"
            ),
            Self::Runtime(e) => write!(f, "GPU operation failed: {e}"),
            Self::Sph(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for GpuError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Sph(e) => Some(e),
            _ => None,
        }
    }
}

impl From<SphError> for GpuError {
    fn from(e: SphError) -> Self {
        Self::Sph(e)
    }
}

impl From<ParameterError> for GpuError {
    fn from(e: ParameterError) -> Self {
        Self::Sph(SphError::Parameter(e))
    }
}

impl From<meshfree_core::StateError> for GpuError {
    fn from(e: meshfree_core::StateError) -> Self {
        Self::State(e)
    }
}
