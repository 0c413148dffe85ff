//! The solver through the core traits: the CPU backend and `Solver`.

use super::*;
use crate::params::MpsSetup;

/// The CPU backend of MPS: builds an [`MpsSolver`] with the weight of Eq. (8) and wall + dummy
/// particles from a particle set and [`MpsParameters`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MpsCpuBackend;

impl<const D: usize> meshfree_core::Backend<f64, D, MpsParameters<D>> for MpsCpuBackend {
    type Solver = MpsSolver<f64, D>;
    type Error = MpsError;

    fn name(&self) -> &str {
        "cpu"
    }

    fn build(
        &self,
        particles: ParticleSet<f64, D>,
        setup: MpsParameters<D>,
    ) -> Result<MpsSolver<f64, D>, MpsError> {
        MpsSolver::new(particles, setup)
    }
}

/// The whole setup: any weight function and wall model.
impl<const D: usize, W: MpsWeight<f64> + 'static, B: MpsBoundary<f64, D> + 'static>
    meshfree_core::Backend<f64, D, MpsSetup<D, W, B>> for MpsCpuBackend
{
    type Solver = MpsSolver<f64, D, W, B>;
    type Error = MpsError;

    fn name(&self) -> &str {
        "cpu"
    }

    fn build(
        &self,
        particles: ParticleSet<f64, D>,
        setup: MpsSetup<D, W, B>,
    ) -> Result<MpsSolver<f64, D, W, B>, MpsError> {
        MpsSolver::with_weight_and_boundary(particles, setup.params, setup.weight, setup.boundary)
    }
}

/// The probe context is over all particles, through the solver's neighbour search (radius at
/// least `r_e`); it carries the solver itself.
impl<
        const D: usize,
        W: MpsWeight<f64> + 'static,
        B: MpsBoundary<f64, D> + 'static,
        S: NeighbourSearch<f64, D> + 'static,
    > Solver<f64, D> for MpsSolver<f64, D, W, B, S>
{
    type Error = MpsError;

    fn name(&self) -> &str {
        "MPS (CPU)"
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn steps(&self) -> u64 {
        self.steps
    }

    fn step(&mut self) -> Result<StepReport<f64>, MpsError> {
        MpsSolver::step(self)
    }

    fn read_state(&mut self, out: &mut ParticleSet<f64, D>) -> Result<(), MpsError> {
        out.clone_from(&self.particles);
        Ok(())
    }

    fn probe_context(&mut self) -> Result<ProbeContext<'_, f64, D>, MpsError> {
        let this: &Self = self;
        Ok(ProbeContext::new(this.time, &this.particles, this.search.inner()).with_solver(this))
    }

    fn set_end_time(&mut self, end: Option<f64>) {
        MpsSolver::set_end_time(self, end)
    }

    fn end_time(&self) -> Option<f64> {
        self.end_time
    }

    /// [`MpsSolver::advance_to`]: the last two steps share what is left evenly.
    fn advance_to(&mut self, target: f64) -> Result<u64, MpsError> {
        MpsSolver::advance_to(self, target)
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
