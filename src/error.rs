//! One error type for programs that use several of the crates: [`Error`].

use std::fmt;

/// Any error of the workspace's crates, as one type: every crate's error converts into it with
/// `?`, and it converts on into `Box<dyn std::error::Error>` or `anyhow::Error` (it is
/// `Error + Send + Sync + 'static`). The crate's own error stays inside, unchanged (match the
/// variant, or walk [`source`](std::error::Error::source)); the message is the crate's.
///
/// Variants exist with the features that bring their crate, so the type is additive like the
/// features themselves.
///
/// # Example
/// ```
/// use meshfree::core::{ParticleSet, ParameterError};
///
/// fn build() -> Result<(), meshfree::Error> {
///     let bad = meshfree::kernels::WendlandC2::<f64, 2>::new(-1.0); // a ParameterError
///     let _kernel = bad?;
///     Ok(())
/// }
/// let error = build().unwrap_err();
/// assert!(matches!(error, meshfree::Error::Parameter(ParameterError::Invalid { .. })));
/// assert!(error.to_string().contains("-1"), "{error}"); // the value is named
/// let _boxed: Box<dyn std::error::Error> = error.into();
/// # let _ = ParticleSet::<f64, 2>::new();
/// ```
#[derive(Debug)]
#[non_exhaustive]
pub enum Error {
    /// A parameter out of its range ([`core::ParameterError`](crate::core::ParameterError)).
    Parameter(meshfree_core::ParameterError),
    /// A neighbour search that cannot hold the particles
    /// ([`core::NeighbourError`](crate::core::NeighbourError)).
    Neighbour(meshfree_core::NeighbourError),
    /// A checkpoint that cannot be written or read
    /// ([`core::StateError`](crate::core::StateError)).
    State(meshfree_core::StateError),
    /// A boundary model that cannot handle a solid particle
    /// ([`core::BoundaryError`](crate::core::BoundaryError)).
    Boundary(meshfree_core::BoundaryError),
    /// A boxed solver's failure ([`core::SolverError`](crate::core::SolverError)), from a
    /// [`DynSolver`](crate::core::DynSolver).
    Solver(meshfree_core::SolverError),
    /// The SPH solver ([`sph::SphError`](crate::sph::SphError)).
    #[cfg(feature = "sph")]
    Sph(meshfree_sph::SphError),
    /// The MPS solver ([`mps::MpsError`](crate::mps::MpsError)).
    #[cfg(feature = "mps")]
    Mps(meshfree_mps::MpsError),
    /// The GPU backend ([`gpu::GpuError`](crate::gpu::GpuError)).
    #[cfg(feature = "gpu")]
    Gpu(meshfree_gpu::GpuError),
    /// A run decomposed over MPI ([`mpi::MpiError`](crate::mpi::MpiError)).
    #[cfg(feature = "mpi")]
    Mpi(meshfree_mpi::MpiError),
    /// A scene: its file, its particles, its run or its outputs
    /// ([`scene::SceneError`](crate::scene::SceneError)).
    #[cfg(feature = "scene")]
    Scene(meshfree_scene::SceneError),
    /// The light run loop: a setting, a file it writes, the solver it drives
    /// ([`run::RunError`](crate::run::RunError); a writer's
    /// [`run::OutputError`](crate::run::OutputError) arrives as its `Output`).
    #[cfg(feature = "run")]
    Run(meshfree_run::RunError),
}

impl Error {
    /// The crate's own error inside.
    pub fn inner(&self) -> &(dyn std::error::Error + Send + Sync + 'static) {
        match self {
            Self::Parameter(e) => e,
            Self::Neighbour(e) => e,
            Self::State(e) => e,
            Self::Boundary(e) => e,
            Self::Solver(e) => e,
            #[cfg(feature = "sph")]
            Self::Sph(e) => e,
            #[cfg(feature = "mps")]
            Self::Mps(e) => e,
            #[cfg(feature = "gpu")]
            Self::Gpu(e) => e,
            #[cfg(feature = "mpi")]
            Self::Mpi(e) => e,
            #[cfg(feature = "scene")]
            Self::Scene(e) => e,
            #[cfg(feature = "run")]
            Self::Run(e) => e,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // The crate's message as it is: it already names the field, step or particle.
        fmt::Display::fmt(self.inner(), f)
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.inner().source()
    }
}

macro_rules! from_crate_error {
    ($($(#[$attr:meta])* $variant:ident($error:ty);)*) => {
        $(
            $(#[$attr])*
            impl From<$error> for Error {
                fn from(error: $error) -> Self {
                    Self::$variant(error)
                }
            }
        )*
    };
}

from_crate_error! {
    Parameter(meshfree_core::ParameterError);
    Neighbour(meshfree_core::NeighbourError);
    State(meshfree_core::StateError);
    Boundary(meshfree_core::BoundaryError);
    Solver(meshfree_core::SolverError);
    #[cfg(feature = "sph")]
    Sph(meshfree_sph::SphError);
    #[cfg(feature = "mps")]
    Mps(meshfree_mps::MpsError);
    #[cfg(feature = "gpu")]
    Gpu(meshfree_gpu::GpuError);
    #[cfg(feature = "mpi")]
    Mpi(meshfree_mpi::MpiError);
    #[cfg(feature = "scene")]
    Scene(meshfree_scene::SceneError);
    #[cfg(feature = "run")]
    Run(meshfree_run::RunError);
}

#[cfg(feature = "run")]
impl From<meshfree_run::OutputError> for Error {
    fn from(error: meshfree_run::OutputError) -> Self {
        Self::Run(error.into())
    }
}
