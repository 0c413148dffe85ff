//! The seams that compose meshfree. Each trait is small and documented with an example; the
//! crates of the workspace implement them, and so can downstream code.
//!
//! | trait | implemented by | swap it to change |
//! | --- | --- | --- |
//! | [`NeighbourSearch`] | `meshfree-neighbours` (cell lists, brute force) | how pairs are found |
//! | [`SearchHooks`] (on a search: [`Hooked`]) | downstream code | what happens around each query (count, time, check) |
//! | [`SphKernel`] | `meshfree-kernels` (Wendland, cubic and quintic splines) | the SPH smoothing kernel |
//! | [`MpsWeight`] | `meshfree-kernels` (Eq. 8 and smooth alternatives) | the MPS weight function |
//! | [`BoundaryModel`], [`SphBoundary`], [`MpsBoundary`] | `meshfree-boundary` (DBC, mDBC, MPS wall + dummy) | how solids are represented |
//! | [`Solver`] (boxed: [`DynSolver`]) | the solver crates | the method's time step |
//! | [`Backend`] | CPU solvers, the GPU backend | where a method runs |
//! | [`Probe`] | the probes crate | what is measured |

mod boundary;
mod kernel;
mod neighbour;
mod probe;
mod solver;
mod wrapped;

pub use boundary::{
    BoundaryError, BoundaryModel, Motion, MpsBoundary, SolidDensity, SphBoundary, SphPhysics,
    SphSolidPass, SphWallForcePass, WallSurface, WallTension,
};
pub use kernel::{KernelFunction, KernelRef, MpsWeight, SphKernel};
pub use neighbour::{Neighbour, NeighbourSearch, PairSchedule, PointQuery, FORWARD_BATCH};
pub use probe::{Probe, ProbeContext};
pub use solver::{boxed, Backend, DynSolver, Solver, SolverError, StepReport};
pub use wrapped::{Hooked, SearchHooks, SearchQuery};
