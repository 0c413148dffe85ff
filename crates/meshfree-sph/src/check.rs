//! What any SPH backend needs of the particles it is given.

use crate::error::SphError;
use meshfree_core::{ParticleKind, ParticleSet, Real};

/// Checks what an SPH solver needs of its particles (any backend): some fluid, only fluid and
/// boundary kinds, finite positive masses and densities, finite positions and velocities. The
/// error names the first particle that fails and why.
pub fn check_particles<T: Real, const D: usize>(
    particles: &ParticleSet<T, D>,
) -> Result<(), SphError> {
    if particles.count_of(ParticleKind::Fluid) == 0 {
        return Err(SphError::NoFluid);
    }
    check_particle_values(particles)
}

/// [`check_particles`] without the need for fluid: the kinds and values only (a rank of a
/// decomposed run may hold no fluid).
pub(crate) fn check_particle_values<T: Real, const D: usize>(
    particles: &ParticleSet<T, D>,
) -> Result<(), SphError> {
    for i in 0..particles.len() {
        let id = particles.ids()[i];
        let bad = |reason: String| {
            Err(SphError::InvalidParticle {
                particle: id,
                reason,
            })
        };
        let kind = particles.kinds()[i];
        if !(kind.is_fluid() || kind == ParticleKind::Boundary) {
            return bad(format!(
                "kind `{}` is not an SPH particle kind (fluid or boundary)",
                kind.name()
            ));
        }
        let m = particles.masses()[i];
        if !(m.finite() && m > T::zero()) {
            return bad(format!("mass = {m}: expected a finite value > 0"));
        }
        let rho = particles.densities()[i];
        if !(rho.finite() && rho > T::zero()) {
            return bad(format!(
                "density = {rho}: expected a finite value > 0 (set it, e.g. to the hydrostatic density)"
            ));
        }
        let x = &particles.positions()[i];
        if !x.iter().all(|c| c.finite()) || !particles.velocities()[i].iter().all(|c| c.finite()) {
            return bad("non-finite position or velocity".into());
        }
    }
    Ok(())
}
