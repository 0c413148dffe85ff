//! Set-ups shared by the GPU test files.

use meshfree_core::{ParticleKind, ParticleSet, Vector};
use meshfree_gpu::{GpuContext, GpuError};
use meshfree_sph::SphParameters;

type V3 = Vector<f32, 3>;

/// A fluid block `[0, fluid_hi]` in an open tank `[0, tank_hi]` with three DBC layers; SPH
/// defaults of the reference paper, hydrostatic densities under the block.
pub fn tank_scene(
    dp: f32,
    fluid_hi: V3,
    tank_hi: V3,
) -> (ParticleSet<f32, 3>, SphParameters<f32, 3>) {
    let lo = V3::zeros();
    let depth = fluid_hi.z;
    let mut particles = ParticleSet::new();
    particles
        .fill_box(ParticleKind::Fluid, lo, fluid_hi, dp, 1000.0)
        .unwrap();
    particles
        .fill_tank_walls(&[ParticleKind::Boundary; 3], lo, tank_hi, dp, true, 1000.0)
        .unwrap();
    let margin = V3::repeat(4.0 * dp);
    let mut domain_hi = tank_hi + margin;
    domain_hi.z += depth;
    let params = SphParameters::new(dp, depth, lo - margin, domain_hi);
    for i in 0..particles.len() {
        let x = particles.positions()[i];
        let under = x.x <= fluid_hi.x + 0.5 * dp && x.y <= fluid_hi.y + 0.5 * dp;
        let d = if under { depth - x.z } else { 0.0 };
        particles.densities_mut()[i] = params.hydrostatic_density(d);
    }
    (particles, params)
}

/// The first adapter, or `None` (said loudly) when none exists at all.
pub fn context() -> Option<GpuContext> {
    match GpuContext::new() {
        Ok(c) => {
            println!("adapter: {}", c.description());
            Some(c)
        }
        Err(GpuError::NoAdapter { tried, reason }) => {
            eprintln!(
                "\n*** SKIPPED: no GPU adapter at all (backends tried: {tried}; {reason}). \
                 Install mesa-vulkan-drivers to run the GPU tests. ***\n"
            );
            None
        }
        Err(e) => panic!("GPU context failed: {e}"),
    }
}
