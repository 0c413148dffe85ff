use meshfree_core::ParameterError;
use meshfree_mps::MpsError;
use meshfree_sph::SphError;

/// What can go wrong with a scene: reading it, checking it, building its particles, running it
/// or writing its outputs. Messages name the field (as a TOML path) and the problem.
#[derive(Debug)]
#[non_exhaustive]
pub enum SceneError {
    /// The TOML text does not parse into a scene (unknown key, missing field, wrong type); the
    /// message is the parser's, with line and column.
    Toml {
        /// What the parser said.
        message: String,
    },
    /// A field has a value the scene cannot use.
    Field {
        /// The field, as a TOML path (e.g. `fluid_block[0].shape`).
        field: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A file could not be read or written.
    Io {
        /// The file.
        path: String,
        /// What the system said.
        message: String,
    },
    /// A parameter the method rejected.
    Parameter(ParameterError),
    /// The SPH solver failed (the message has the step, time and particle).
    Sph(SphError),
    /// The MPS solver failed (the message has the step, time and particle).
    Mps(MpsError),
    /// A user's solver ([`crate::Engine::from_solver`]) failed.
    Solver(meshfree_core::SolverError),
    /// The compute backend is not available for this scene (no GPU adapter, a build without
    /// the `gpu` feature, a method or setting the backend does not implement).
    Backend(String),
    /// The scene would exceed a limit (particles, memory, probe rows, snapshots): refused
    /// before anything is allocated.
    Resources {
        /// The field to change (a TOML path).
        field: String,
        /// What exceeds what.
        problem: String,
        /// The whole estimate, for people.
        estimate: String,
    },
    /// Another run is writing the output folder.
    Locked {
        /// The folder.
        dir: String,
        /// The other run's process id.
        pid: u32,
    },
    /// A checkpoint could not be read or does not fit the scene.
    State(meshfree_core::StateError),
    /// A checkpoint that is not this folder's run as it was written: damaged (its checksum
    /// differs), of another run (its identity differs from the folder's outputs), or with a
    /// scene that does not read.
    Checkpoint {
        /// The checkpoint file.
        path: String,
        /// What differs.
        problem: String,
    },
    /// The run was asked to stop (SIGINT, SIGTERM): it finished its step, flushed every output
    /// and wrote `summary.json` with `"status": "interrupted"`.
    Interrupted {
        /// Simulated time reached, s.
        time: f64,
        /// Steps taken.
        steps: u64,
        /// The output folder.
        dir: String,
        /// Whether a checkpoint is there to resume from.
        resumable: bool,
    },
    /// A kernel whose support reaches past the solid layers the particles were laid with, so
    /// a fluid particle at a wall would miss part of its kernel (a solver built by hand from
    /// [`Scene::initial_particles`](crate::Scene::initial_particles) with a wider kernel than
    /// the scene's; [`Scene::initial_particles_with`](crate::Scene::initial_particles_with)
    /// lays the layers a kernel needs).
    KernelBeyondWalls {
        /// The kernel's support radius, m.
        support: f64,
        /// The solid layers the scene laid.
        layers: usize,
        /// `layers × dp`, m.
        thickness: f64,
    },
    /// Another rank of a run decomposed over MPI failed (an output it could not write, a
    /// checkpoint part it could not read); every other rank stops at the same point with this
    /// error, the failing one with its own.
    RankFailed {
        /// The lowest rank that failed.
        rank: usize,
        /// Its error, as it reads there.
        message: String,
    },
    /// A failure after the run had started writing: the outputs so far and `summary.json` are
    /// in `dir`.
    Run {
        /// What failed.
        error: Box<SceneError>,
        /// The output folder.
        dir: String,
    },
}

impl SceneError {
    /// A [`SceneError::Field`].
    pub fn field(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Field {
            field: field.into(),
            problem: problem.into(),
        }
    }

    pub(crate) fn io(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        Self::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        }
    }
}

/// A file a writer of `meshfree-run` could not write: [`SceneError::Io`] (the same path and
/// message).
impl From<meshfree_run::OutputError> for SceneError {
    fn from(e: meshfree_run::OutputError) -> Self {
        Self::Io {
            path: e.path,
            message: e.message,
        }
    }
}

impl std::fmt::Display for SceneError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Toml { message } => write!(f, "scene file: {message}"),
            Self::Field { field, problem } => write!(f, "scene field `{field}`: {problem}"),
            Self::Io { path, message } => write!(f, "{path}: {message}"),
            Self::Parameter(e) => write!(f, "{e}"),
            Self::Sph(e) => write!(f, "SPH run: {e}"),
            Self::Mps(e) => write!(f, "MPS run: {e}"),
            Self::Solver(e) => write!(f, "solver: {e}"),
            Self::Backend(message) => write!(f, "backend: {message}"),
            Self::Resources {
                field,
                problem,
                estimate,
            } => write!(
                f,
                "scene field `{field}`: {problem} (refused before allocating; estimate: {estimate})"
            ),
            Self::Locked { dir, pid } => write!(
                f,
                "{dir} is being written by another run (pid {pid}); choose another `--out`, or \
                 remove {dir}/.lock if that process is not a meshfree run"
            ),
            Self::State(e) => write!(f, "checkpoint: {e}"),
            Self::Checkpoint { path, problem } => write!(f, "checkpoint {path}: {problem}"),
            Self::Interrupted {
                time,
                steps,
                dir,
                resumable,
            } => {
                write!(
                    f,
                    "interrupted at t = {time:.6} s after {steps} steps; outputs and summary.json are in {dir}"
                )?;
                if *resumable {
                    write!(f, "; go on with `meshfree resume {dir}`")?;
                }
                Ok(())
            }
            Self::KernelBeyondWalls {
                support,
                layers,
                thickness,
            } => write!(
                f,
                "the kernel's support radius, {support} m, reaches past the {layers} wall layers \
                 the scene laid ({layers} × dp = {thickness} m): build the particles for this \
                 kernel (`Scene::initial_particles_with`) or use a kernel of support \
                 ≤ {thickness} m"
            ),
            Self::RankFailed { rank, message } => write!(f, "rank {rank} failed: {message}"),
            Self::Run { error, dir } => write!(
                f,
                "{error} (files written before the failure are in {dir}; summary.json says how far it got)"
            ),
        }
    }
}

impl std::error::Error for SceneError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Parameter(e) => Some(e),
            Self::Sph(e) => Some(e),
            Self::Mps(e) => Some(e),
            Self::Solver(e) => Some(e),
            Self::State(e) => Some(e),
            Self::Run { error, .. } => Some(error.as_ref()),
            _ => None,
        }
    }
}

impl From<ParameterError> for SceneError {
    fn from(e: ParameterError) -> Self {
        Self::Parameter(e)
    }
}

impl From<SphError> for SceneError {
    fn from(e: SphError) -> Self {
        Self::Sph(e)
    }
}

impl From<MpsError> for SceneError {
    fn from(e: MpsError) -> Self {
        Self::Mps(e)
    }
}

impl From<meshfree_core::StateError> for SceneError {
    fn from(e: meshfree_core::StateError) -> Self {
        Self::State(e)
    }
}
