use meshfree_core::{BoundaryModel, ParticleKind, Real, SolidDensity, SphBoundary};

/// Dynamic boundary conditions (Crespo et al. 2007), as in DualSPHysics: boundary particles
/// obey the continuity equation and the equation of state with their fluid neighbours, but do
/// not move. A fluid particle that approaches raises their density, and their pressure pushes
/// it back. Their density is kept at or above `ρ0`, as DualSPHysics does, so that a boundary
/// never attracts fluid. Its pass does nothing: the solver integrates the solids' density
/// ([`SolidDensity::Continuity`]).
///
/// It asks for `ceil(2h / dp)` layers, enough to fill the kernel support of a fluid particle
/// touching the wall.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DynamicBoundary;

impl<T: Real, const D: usize> BoundaryModel<T, D> for DynamicBoundary {
    fn name(&self) -> &str {
        "dynamic boundary conditions (DBC)"
    }

    fn layer_kinds(&self, support: T, spacing: T) -> Vec<ParticleKind> {
        solid_layers(support, spacing)
    }
}

/// `ceil(support / spacing)` boundary layers (at least one); the tolerance keeps 3 dp / dp
/// from rounding up to 4 layers.
pub(crate) fn solid_layers<T: Real>(support: T, spacing: T) -> Vec<ParticleKind> {
    let layers = ((support / spacing).to_f64() - 1e-6).ceil().max(1.0) as usize;
    vec![ParticleKind::Boundary; layers]
}

impl<T: Real, const D: usize> SphBoundary<T, D> for DynamicBoundary {
    fn solid_density(&self, rho0: T) -> SolidDensity<T> {
        SolidDensity::Continuity { min: rho0 }
    }
}
