//! Per-particle fields of the solver beyond the particle set, kept in the particles' order.

use super::*;

/// Per-particle fields of the solver besides [`ParticleSet`].
#[derive(Clone, Debug, Default)]
pub(super) struct Fields<const D: usize> {
    pub(super) number_density: Vec<f64>,
    pub(super) surface: Vec<bool>,
    /// Velocity change of the viscous / collision / pressure passes, applied after each pass.
    pub(super) velocity_change: Vec<Vector<f64, D>>,
    pub(super) scratch_scalar: Vec<f64>,
    pub(super) scratch_vector: Vec<Vector<f64, D>>,
    pub(super) scratch_flag: Vec<bool>,
    /// Moving solids only (empty otherwise): index of the particle's motion, or `NO_BODY`, and
    /// its position at t = 0.
    pub(super) body: Vec<u32>,
    pub(super) origin: Vec<Vector<f64, D>>,
    pub(super) scratch_body: Vec<u32>,
    /// Each particle's neighbourhood minimum pressure `P̂` ([`PressureGradient::Symmetric`]
    /// only; empty otherwise). Recomputed before every use, never reordered.
    pub(super) minimum_pressure: Vec<f64>,
    /// The Dirichlet value of each surface particle ([`SurfacePressure::HalfSpacingHydrostatic`]
    /// only; empty otherwise). Recomputed before every solve, never reordered.
    pub(super) surface_pressure: Vec<f64>,
    /// Whether each particle is a ghost (a copy of another rank's, [`MpsHalo`]); empty in a
    /// run of one process.
    pub(super) ghost: Vec<bool>,
}

impl<const D: usize> Reorder for Fields<D> {
    fn reorder(&mut self, perm: &Permutation) {
        perm.apply(&mut self.number_density, &mut self.scratch_scalar);
        perm.apply(&mut self.surface, &mut self.scratch_flag);
        perm.apply(&mut self.velocity_change, &mut self.scratch_vector);
        if !self.ghost.is_empty() {
            perm.apply(&mut self.ghost, &mut self.scratch_flag);
        }
        if !self.body.is_empty() {
            perm.apply(&mut self.body, &mut self.scratch_body);
            perm.apply(&mut self.origin, &mut self.scratch_vector);
        }
    }
}
