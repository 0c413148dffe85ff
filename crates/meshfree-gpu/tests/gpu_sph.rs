//! The GPU backend against the CPU solver, on the first adapter wgpu finds (Mesa's lavapipe in
//! CI). Every test skips, and says so loudly, only when no adapter exists at all.

use meshfree_core::{NeighbourSearch, ParticleKind, ParticleSet, Reorder, Solver, SphKernel, Vector};
use meshfree_gpu::{GpuContext, GpuError, GpuSphSolver};
use meshfree_kernels::WendlandC2;
use meshfree_neighbours::CellList;
use meshfree_probes::{shepard_pressure, WaveGauge};
use meshfree_sph::{EscapePolicy, SphError, SphParameters, SphSolver};
use std::collections::HashMap;

type V3 = Vector<f32, 3>;

fn context() -> Option<GpuContext> {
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

/// A fluid block `[0, fluid_hi]` in an open tank `[0, tank_hi]` with three DBC layers; SPH
/// defaults of the reference paper, hydrostatic densities under the block.
fn tank_scene(dp: f32, fluid_hi: V3, tank_hi: V3) -> (ParticleSet<f32, 3>, SphParameters<f32, 3>) {
    let lo = V3::zeros();
    let depth = fluid_hi.z;
    let mut particles = ParticleSet::new();
    particles.fill_box(ParticleKind::Fluid, lo, fluid_hi, dp, 1000.0).unwrap();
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

/// A small 3D dam break: a 0.2 × 0.2 × 0.3 m column at one end of a 0.6 × 0.2 m tank.
fn dam_break(dp: f32) -> (ParticleSet<f32, 3>, SphParameters<f32, 3>) {
    tank_scene(dp, V3::new(0.2, 0.2, 0.3), V3::new(0.6, 0.2, 0.4))
}

fn by_id(p: &ParticleSet<f32, 3>) -> HashMap<u32, usize> {
    (0..p.len()).map(|i| (p.ids()[i], i)).collect()
}

#[test]
fn neighbour_sets_match_the_cpu_cell_list() {
    let Some(ctx) = context() else { return };
    let (mut particles, params) = dam_break(0.02);
    // Jitter the fluid (±0.3 dp) so that no pair sits on the support radius by construction.
    let mut state = 12345u64;
    let mut jitter = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 33) as f32 / (1u64 << 31) as f32 - 0.5) * 0.6 * 0.02
    };
    for i in 0..particles.len() {
        if particles.kinds()[i].is_fluid() {
            let x = &mut particles.positions_mut()[i];
            *x += V3::new(jitter(), jitter(), jitter());
        }
    }
    let support = WendlandC2::<f32, 3>::new(params.smoothing_length()).unwrap().support_radius();
    let mut gpu = GpuSphSolver::with_context(ctx, particles.clone(), params.clone()).unwrap();
    let lists = gpu.neighbour_ids(256).unwrap();

    let mut search = CellList::new(params.domain_min, params.domain_max, support).unwrap();
    let mut sorted = particles.clone();
    let perm = search.update(sorted.positions()).unwrap().clone();
    sorted.reorder(&perm);
    let original = by_id(&particles);
    let ids = sorted.ids();
    let (mut pairs, mut ambiguous) = (0usize, 0usize);
    let clear_of_radius = |r: f32| (r - support).abs() >= 1e-5 * support;
    for a in 0..sorted.len() {
        let xa = sorted.positions()[a];
        let mut expected = Vec::new();
        search.for_each_near_point(sorted.positions(), &xa, |nb| {
            // Pairs within f32 rounding of the radius may fall either way on either device.
            if !clear_of_radius(nb.distance) {
                ambiguous += 1;
            } else if nb.index != a && nb.distance < support {
                expected.push(ids[nb.index]);
            }
        });
        expected.sort_unstable();
        let got: Vec<u32> = lists[original[&ids[a]]]
            .iter()
            .copied()
            .filter(|&id| clear_of_radius((particles.positions()[original[&id]] - xa).norm()))
            .collect();
        assert_eq!(got, expected, "particle {}: GPU vs CPU neighbours", ids[a]);
        pairs += expected.len();
    }
    println!(
        "{} particles, {pairs} neighbour pairs identical ({ambiguous} within 1e-5 of the radius left out)",
        particles.len()
    );
    assert!(pairs > 50 * particles.len());
}
