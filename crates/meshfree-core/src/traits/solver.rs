use crate::particles::ParticleSet;
use crate::real::Real;
use crate::state::Checkpoint;
use crate::traits::probe::ProbeContext;

/// What one time step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport<T: Real> {
    /// Number of steps taken so far, this one included.
    pub step: u64,
    /// Simulated time after the step (s).
    pub time: T,
    /// Size of the step just taken (s).
    pub dt: T,
}

/// A particle method advancing in time: what drivers (examples, the CLI, probes, outputs) talk
/// to, whatever the method (SPH, MPS) or the backend (CPU, GPU).
///
/// The step vocabulary is two verbs: [`step`](Self::step) takes one time step,
/// [`advance_to`](Self::advance_to) takes as many as reach a time (the GPU backend records them
/// into batches). Several solvers of different types are held together as
/// `Box<dyn DynSolver<T, D>>` ([`boxed`]).
///
/// # Example
/// A driver written against the trait runs any solver:
/// ```
/// use meshfree_core::{ParticleSet, ProbeContext, Real, Solver, StepReport};
///
/// /// Free fall of every particle under gravity, explicit Euler.
/// struct FreeFall { state: ParticleSet<f64, 2>, time: f64, steps: u64 }
/// impl Solver<f64, 2> for FreeFall {
///     type Error = std::convert::Infallible;
///     fn name(&self) -> &str { "free fall" }
///     fn time(&self) -> f64 { self.time }
///     fn steps(&self) -> u64 { self.steps }
///     fn step(&mut self) -> Result<StepReport<f64>, Self::Error> {
///         let dt = 1e-3;
///         for v in self.state.velocities_mut() { v.y -= 9.81 * dt; }
///         self.time += dt;
///         self.steps += 1;
///         Ok(StepReport { step: self.steps, time: self.time, dt })
///     }
///     fn read_state(&mut self, out: &mut ParticleSet<f64, 2>) -> Result<(), Self::Error> {
///         out.clone_from(&self.state);
///         Ok(())
///     }
///     fn probe_context(&mut self) -> Result<ProbeContext<'_, f64, 2>, Self::Error> {
///         Ok(ProbeContext::exhaustive(self.time, &self.state, 0.1))
///     }
/// }
/// let mut solver = FreeFall { state: ParticleSet::new(), time: 0.0, steps: 0 };
/// // FreeFall does not honour `set_end_time`, so its eleventh step ends past 0.0105 s.
/// assert_eq!(solver.advance_to(0.0105).unwrap(), 11);
/// assert_eq!(solver.steps(), 11);
/// ```
pub trait Solver<T: Real, const D: usize> {
    /// Why a step failed (non-finite state, escaped particles, a collapsed time step…).
    type Error: std::error::Error + Send + Sync + 'static;
    /// Short name of the method and backend (e.g. "SPH (CPU)").
    fn name(&self) -> &str;
    /// Current simulated time (s).
    fn time(&self) -> T;
    /// Steps taken so far.
    fn steps(&self) -> u64;
    /// Advances one time step.
    fn step(&mut self) -> Result<StepReport<T>, Self::Error>;
    /// Steps until [`time`](Self::time) reaches `target`, never past it, and returns the steps
    /// taken (none when it already has): the step that would pass `target` is shortened to land
    /// on it. The default makes `target` the [`end_time`](Self::end_time) for the call
    /// ([`set_end_time`](Self::set_end_time)) and then puts back the one there was; a solver
    /// that does not honour `set_end_time` (the default ignores it) may end past `target`, by
    /// less than a step. To step without shortening any step, use
    /// [`advance_past`](Self::advance_past).
    fn advance_to(&mut self, target: T) -> Result<u64, Self::Error> {
        let end = self.end_time();
        self.set_end_time(Some(target));
        let advanced = self.advance_past(target);
        self.set_end_time(end);
        advanced
    }
    /// Steps until [`time`](Self::time) reaches `target` (none when it already has) and returns
    /// the steps taken; the last one may pass `target` (it lands on the
    /// [`end_time`](Self::end_time), if one is set). The default steps one at a time; a backend
    /// that can record many steps without reading back (the GPU) overrides it.
    fn advance_past(&mut self, target: T) -> Result<u64, Self::Error> {
        let start = self.steps();
        while self.time() < target {
            self.step()?;
        }
        Ok(self.steps() - start)
    }
    /// Copies the current particle state into `out` (a GPU backend downloads it here, so call
    /// it only when probes or outputs need it).
    fn read_state(&mut self, out: &mut ParticleSet<T, D>) -> Result<(), Self::Error>;
    /// The current state as probes read it: the particles and a point query over all of them
    /// (a GPU backend downloads its state here).
    fn probe_context(&mut self) -> Result<ProbeContext<'_, T, D>, Self::Error>;
    /// Makes no step pass `end` (s): the step that would is shortened to land on it. The
    /// default ignores it (the last step may then pass `end`). A solver that honours it also
    /// reports it in [`end_time`](Self::end_time) (a wrapper forwards both).
    fn set_end_time(&mut self, end: Option<T>) {
        let _ = end;
    }
    /// The time no step passes ([`set_end_time`](Self::set_end_time)); `None` by default.
    fn end_time(&self) -> Option<T> {
        None
    }
    /// Fluid particles removed after leaving the domain.
    fn escaped(&self) -> usize {
        0
    }
    /// Warnings of guards that tripped without stopping the run.
    fn warnings(&self) -> &[String] {
        &[]
    }
    /// The solver's checkpoint, when it can save and restore its state.
    fn checkpoint(&mut self) -> Option<&mut dyn Checkpoint> {
        None
    }
}

/// Why a boxed solver ([`DynSolver`]) failed: the solver's own error, boxed.
///
/// It is an error type of its own (not a bare `Box<dyn Error + Send + Sync>`, which does not
/// implement [`Error`](std::error::Error)), so `?` turns it into `Box<dyn Error>`,
/// `anyhow::Error` or the facade's `meshfree::Error`; [`downcast`](Self::downcast) and
/// [`downcast_ref`](Self::downcast_ref) get the solver's own error back.
///
/// # Example
/// ```
/// use meshfree_core::SolverError;
///
/// fn caller() -> Result<(), Box<dyn std::error::Error>> {
///     let failed: Result<(), SolverError> = Err(SolverError::new(std::fmt::Error));
///     failed?; // E0277 when SolverError was `Box<dyn Error + Send + Sync>`
///     Ok(())
/// }
/// let e = caller().unwrap_err();
/// assert!(e.downcast_ref::<SolverError>().unwrap().downcast_ref::<std::fmt::Error>().is_some());
/// ```
#[derive(Debug)]
pub struct SolverError(Box<dyn std::error::Error + Send + Sync + 'static>);

impl SolverError {
    /// Boxes a solver's error.
    pub fn new(error: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self(Box::new(error))
    }

    /// The solver's own error, if it is an `E`.
    pub fn downcast_ref<E: std::error::Error + 'static>(&self) -> Option<&E> {
        self.0.downcast_ref()
    }

    /// The solver's own error as an `E`, or this error back.
    pub fn downcast<E: std::error::Error + 'static>(self) -> Result<E, Self> {
        self.0.downcast().map(|e| *e).map_err(Self)
    }

    /// The boxed error.
    pub fn into_inner(self) -> Box<dyn std::error::Error + Send + Sync + 'static> {
        self.0
    }
}

impl std::fmt::Display for SolverError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The solver's message as it is: this type only carries it.
        std::fmt::Display::fmt(&self.0, f)
    }
}

impl std::error::Error for SolverError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.0.source()
    }
}

impl From<Box<dyn std::error::Error + Send + Sync + 'static>> for SolverError {
    fn from(error: Box<dyn std::error::Error + Send + Sync + 'static>) -> Self {
        Self(error)
    }
}

/// [`Solver`] made object-safe: the same methods with a boxed error, so that one
/// `Vec<Box<dyn DynSolver<T, D>>>` holds SPH, MPS and a user's solver. Made by [`boxed`].
///
/// # Example
/// ```
/// use meshfree_core::{boxed, DynSolver, ParticleSet, ProbeContext, Solver, StepReport};
///
/// struct Clock { time: f64, steps: u64, dt: f64, state: ParticleSet<f64, 1> }
/// impl Solver<f64, 1> for Clock {
///     type Error = std::fmt::Error;
///     fn name(&self) -> &str { "clock" }
///     fn time(&self) -> f64 { self.time }
///     fn steps(&self) -> u64 { self.steps }
///     fn step(&mut self) -> Result<StepReport<f64>, Self::Error> {
///         self.time += self.dt;
///         self.steps += 1;
///         Ok(StepReport { step: self.steps, time: self.time, dt: self.dt })
///     }
///     fn read_state(&mut self, out: &mut ParticleSet<f64, 1>) -> Result<(), Self::Error> {
///         out.clone_from(&self.state);
///         Ok(())
///     }
///     fn probe_context(&mut self) -> Result<ProbeContext<'_, f64, 1>, Self::Error> {
///         Ok(ProbeContext::exhaustive(self.time, &self.state, 1.0))
///     }
/// }
/// let clock = |dt| Clock { time: 0.0, steps: 0, dt, state: ParticleSet::new() };
/// let mut solvers: Vec<Box<dyn DynSolver<f64, 1>>> = vec![boxed(clock(0.25)), boxed(clock(0.5))];
/// let steps: Vec<u64> = solvers.iter_mut().map(|s| s.advance_to(1.0).unwrap()).collect();
/// assert_eq!(steps, [4, 2]);
/// ```
pub trait DynSolver<T: Real, const D: usize>: Send {
    /// [`Solver::name`].
    fn name(&self) -> &str;
    /// [`Solver::time`].
    fn time(&self) -> T;
    /// [`Solver::steps`].
    fn steps(&self) -> u64;
    /// [`Solver::step`].
    fn step(&mut self) -> Result<StepReport<T>, SolverError>;
    /// [`Solver::advance_to`].
    fn advance_to(&mut self, target: T) -> Result<u64, SolverError>;
    /// [`Solver::advance_past`].
    fn advance_past(&mut self, target: T) -> Result<u64, SolverError>;
    /// [`Solver::read_state`].
    fn read_state(&mut self, out: &mut ParticleSet<T, D>) -> Result<(), SolverError>;
    /// [`Solver::probe_context`].
    fn probe_context(&mut self) -> Result<ProbeContext<'_, T, D>, SolverError>;
    /// [`Solver::set_end_time`].
    fn set_end_time(&mut self, end: Option<T>);
    /// [`Solver::end_time`].
    fn end_time(&self) -> Option<T>;
    /// [`Solver::escaped`].
    fn escaped(&self) -> usize;
    /// [`Solver::warnings`].
    fn warnings(&self) -> &[String];
    /// [`Solver::checkpoint`].
    fn checkpoint(&mut self) -> Option<&mut dyn Checkpoint>;
}

/// A solver as a [`DynSolver`] (see [`boxed`]).
struct Erased<S>(S);

impl<T: Real, const D: usize, S: Solver<T, D> + Send> DynSolver<T, D> for Erased<S> {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn time(&self) -> T {
        self.0.time()
    }
    fn steps(&self) -> u64 {
        self.0.steps()
    }
    fn step(&mut self) -> Result<StepReport<T>, SolverError> {
        self.0.step().map_err(SolverError::new)
    }
    fn advance_to(&mut self, target: T) -> Result<u64, SolverError> {
        self.0.advance_to(target).map_err(SolverError::new)
    }
    fn advance_past(&mut self, target: T) -> Result<u64, SolverError> {
        self.0.advance_past(target).map_err(SolverError::new)
    }
    fn read_state(&mut self, out: &mut ParticleSet<T, D>) -> Result<(), SolverError> {
        self.0.read_state(out).map_err(SolverError::new)
    }
    fn probe_context(&mut self) -> Result<ProbeContext<'_, T, D>, SolverError> {
        self.0.probe_context().map_err(SolverError::new)
    }
    fn set_end_time(&mut self, end: Option<T>) {
        self.0.set_end_time(end)
    }
    fn end_time(&self) -> Option<T> {
        self.0.end_time()
    }
    fn escaped(&self) -> usize {
        self.0.escaped()
    }
    fn warnings(&self) -> &[String] {
        self.0.warnings()
    }
    fn checkpoint(&mut self) -> Option<&mut dyn Checkpoint> {
        self.0.checkpoint()
    }
}

/// Boxes `solver` as a [`DynSolver`] (its errors boxed as [`SolverError`]).
pub fn boxed<T: Real, const D: usize, S: Solver<T, D> + Send + 'static>(
    solver: S,
) -> Box<dyn DynSolver<T, D>> {
    Box::new(Erased(solver))
}

/// Where a method runs: builds a [`Solver`] from an initial particle set and the method's
/// setup (parameters, kernel, boundary model). The CPU solvers and the GPU backend implement
/// it for the same `Setup`, so a driver can switch backend with one value.
///
/// # Example
/// ```
/// use meshfree_core::{Backend, ParticleSet, ProbeContext, Solver, StepReport};
///
/// struct Frozen(ParticleSet<f32, 3>);
/// impl Solver<f32, 3> for Frozen {
///     type Error = std::convert::Infallible;
///     fn name(&self) -> &str { "frozen" }
///     fn time(&self) -> f32 { 0.0 }
///     fn steps(&self) -> u64 { 0 }
///     fn step(&mut self) -> Result<StepReport<f32>, Self::Error> {
///         Ok(StepReport { step: 1, time: 0.0, dt: 0.0 })
///     }
///     fn read_state(&mut self, out: &mut ParticleSet<f32, 3>) -> Result<(), Self::Error> {
///         out.clone_from(&self.0);
///         Ok(())
///     }
///     fn probe_context(&mut self) -> Result<ProbeContext<'_, f32, 3>, Self::Error> {
///         Ok(ProbeContext::exhaustive(0.0, &self.0, 1.0))
///     }
/// }
/// struct Cpu;
/// impl Backend<f32, 3, ()> for Cpu {
///     type Solver = Frozen;
///     type Error = std::convert::Infallible;
///     fn name(&self) -> &str { "cpu" }
///     fn build(&self, particles: ParticleSet<f32, 3>, _: ()) -> Result<Frozen, Self::Error> {
///         Ok(Frozen(particles))
///     }
/// }
/// let mut solver = Cpu.build(ParticleSet::new(), ()).unwrap();
/// assert_eq!(solver.step().unwrap().dt, 0.0);
/// ```
pub trait Backend<T: Real, const D: usize, Setup> {
    /// The solver this backend builds.
    type Solver: Solver<T, D>;
    /// Why it could not be built (no adapter, a scene too big for the device, bad parameters…).
    type Error: std::error::Error + Send + Sync + 'static;
    /// Name, as the `--backend` argument spells it.
    fn name(&self) -> &str;
    /// Builds a solver for `particles` with `setup`, which moves into the solver (a boundary
    /// model that keeps state needs no `Clone`; clone a setup to build two solvers from it).
    fn build(
        &self,
        particles: ParticleSet<T, D>,
        setup: Setup,
    ) -> Result<Self::Solver, Self::Error>;
}
