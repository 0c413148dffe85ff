use crate::{DynamicBoundary, ModifiedDynamicBoundary};
use meshfree_core::{
    BoundaryError, BoundaryModel, ParticleKind, Real, SolidDensity, SphBoundary, SphKernel,
    SphSolidPass, Vector,
};

/// One of the SPH boundary models of this crate, chosen at run time (a scene's `boundary`
/// key). Each call goes to the chosen model.
#[derive(Clone, Debug)]
pub enum SphWall<T: Real, const D: usize> {
    /// Dynamic boundary conditions.
    Dynamic(DynamicBoundary),
    /// Modified dynamic boundary conditions.
    Modified(ModifiedDynamicBoundary<T, D>),
}

impl<T: Real, const D: usize> BoundaryModel<T, D> for SphWall<T, D> {
    fn name(&self) -> &str {
        match self {
            Self::Dynamic(b) => BoundaryModel::<T, D>::name(b),
            Self::Modified(b) => b.name(),
        }
    }

    fn layer_kinds(&self, support: T, spacing: T) -> Vec<ParticleKind> {
        match self {
            Self::Dynamic(b) => BoundaryModel::<T, D>::layer_kinds(b, support, spacing),
            Self::Modified(b) => b.layer_kinds(support, spacing),
        }
    }
}

impl<T: Real, const D: usize> SphBoundary<T, D> for SphWall<T, D> {
    fn solid_density(&self, rho0: T) -> SolidDensity<T> {
        match self {
            Self::Dynamic(b) => SphBoundary::<T, D>::solid_density(b, rho0),
            Self::Modified(b) => b.solid_density(rho0),
        }
    }

    fn wall_tension(&self) -> meshfree_core::WallTension {
        match self {
            Self::Dynamic(b) => SphBoundary::<T, D>::wall_tension(b),
            Self::Modified(b) => b.wall_tension(),
        }
    }

    fn imposes_velocity(&self) -> bool {
        match self {
            Self::Dynamic(b) => SphBoundary::<T, D>::imposes_velocity(b),
            Self::Modified(b) => b.imposes_velocity(),
        }
    }

    fn solids_reordered(&mut self, solid_ids: &[u32]) -> Result<(), BoundaryError> {
        match self {
            Self::Dynamic(b) => SphBoundary::<T, D>::solids_reordered(b, solid_ids),
            Self::Modified(b) => b.solids_reordered(solid_ids),
        }
    }

    fn solid_normals(&self) -> &[Vector<T, D>] {
        match self {
            Self::Dynamic(b) => SphBoundary::<T, D>::solid_normals(b),
            Self::Modified(b) => b.solid_normals(),
        }
    }

    fn before_interaction<K: SphKernel<T, D>>(&mut self, kernel: &K, pass: SphSolidPass<'_, T, D>) {
        match self {
            Self::Dynamic(b) => SphBoundary::<T, D>::before_interaction(b, kernel, pass),
            Self::Modified(b) => b.before_interaction(kernel, pass),
        }
    }
}
