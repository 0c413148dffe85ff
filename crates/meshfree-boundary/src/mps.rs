use meshfree_core::{BoundaryModel, MpsBoundary, ParticleKind};

/// The walls of the reference paper (Section 2.3): one layer of wall particles, whose pressure
/// is solved with the fluid, and two layers of dummy particles that complete the particle
/// number density of the walls and enter the Laplacian with a hydrostatic pressure. Walls and
/// dummies do not move; the wall is no-slip (they take part in the viscous term with zero
/// velocity).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WallAndDummy;

impl<const D: usize> BoundaryModel<f64, D> for WallAndDummy {
    fn name(&self) -> &str {
        "MPS wall + 2 dummy layers"
    }

    /// One wall layer, then dummies until the effective radius of the first wall layer is full.
    fn layer_kinds(&self, support: f64, spacing: f64) -> Vec<ParticleKind> {
        let layers = ((support / spacing) - 1e-6).ceil().max(2.0) as usize;
        let mut kinds = vec![ParticleKind::Dummy; layers.max(3)];
        kinds[0] = ParticleKind::Wall;
        kinds
    }
}

impl<const D: usize> MpsBoundary<f64, D> for WallAndDummy {
    fn solves_pressure(&self, kind: ParticleKind) -> bool {
        matches!(kind, ParticleKind::Fluid | ParticleKind::Wall)
    }

    /// Dummies do, as in PolyMPS, the MPS code of the reference paper's first author.
    fn extrapolates_hydrostatic(&self, kind: ParticleKind) -> bool {
        kind == ParticleKind::Dummy
    }
}
