//! The solver through the core traits: the CPU backend and `Solver`.

use super::*;
use crate::params::SphSetup;

/// The CPU backend of SPH: builds an [`SphSolver`] with the Wendland kernel and dynamic
/// boundaries from a particle set and [`SphParameters`] (the GPU backend implements the same
/// [`Backend`](meshfree_core::Backend) for the same setup).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SphCpuBackend;

impl<T: Real, const D: usize> meshfree_core::Backend<T, D, SphParameters<T, D>> for SphCpuBackend {
    type Solver = SphSolver<T, D>;
    type Error = SphError;

    fn name(&self) -> &str {
        "cpu"
    }

    fn build(
        &self,
        particles: ParticleSet<T, D>,
        setup: SphParameters<T, D>,
    ) -> Result<SphSolver<T, D>, SphError> {
        SphSolver::new(particles, setup)
    }
}

/// The whole setup: any kernel and boundary model.
impl<T: Real, const D: usize, K: SphKernel<T, D> + 'static, B: SphBoundary<T, D> + 'static>
    meshfree_core::Backend<T, D, SphSetup<T, D, K, B>> for SphCpuBackend
{
    type Solver = SphSolver<T, D, K, B>;
    type Error = SphError;

    fn name(&self) -> &str {
        "cpu"
    }

    fn build(
        &self,
        particles: ParticleSet<T, D>,
        setup: SphSetup<T, D, K, B>,
    ) -> Result<SphSolver<T, D, K, B>, SphError> {
        SphSolver::with_kernel_and_boundary(particles, setup.params, setup.kernel, setup.boundary)
    }
}

/// The probe context is over all particles: the solid block through the solids' search, the
/// fluid through the fluid's; it carries the solver itself (for the SPH force probe).
impl<
        T: Real,
        const D: usize,
        K: SphKernel<T, D> + 'static,
        B: SphBoundary<T, D> + 'static,
        S: PairSchedule<T, D> + 'static,
    > Solver<T, D> for SphSolver<T, D, K, B, S>
{
    type Error = SphError;

    fn name(&self) -> &str {
        "SPH (CPU)"
    }

    fn time(&self) -> T {
        self.time
    }

    fn steps(&self) -> u64 {
        self.steps
    }

    fn step(&mut self) -> Result<StepReport<T>, SphError> {
        SphSolver::step(self)
    }

    fn read_state(&mut self, out: &mut ParticleSet<T, D>) -> Result<(), SphError> {
        out.clone_from(&self.particles);
        Ok(())
    }

    fn probe_context(&mut self) -> Result<ProbeContext<'_, T, D>, SphError> {
        let this: &Self = self;
        Ok(this.query().with_solver(this))
    }

    fn set_end_time(&mut self, end: Option<T>) {
        SphSolver::set_end_time(self, end)
    }

    fn end_time(&self) -> Option<T> {
        self.end_time
    }

    fn escaped(&self) -> usize {
        self.escaped
    }

    fn warnings(&self) -> &[String] {
        &self.warnings
    }

    fn checkpoint(&mut self) -> Option<&mut dyn Checkpoint> {
        Some(self)
    }
}
