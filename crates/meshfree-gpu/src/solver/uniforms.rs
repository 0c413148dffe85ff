//! The shader's uniform block: its layout, the constants it holds (from the CPU's
//! `PairConstants`) and the adapter limits it must fit.

use super::*;

/// The uniform block of the shader (`Params` in `sph.wgsl`; the layouts match field by field).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(super) struct Params {
    pub(super) n: u32,
    pub(super) dims: [u32; 3],
    pub(super) cells: u32,
    pub(super) scan_len: u32,
    pub(super) scan_blocks: u32,
    pub(super) flags: u32,
    pub(super) domain_lo: [f32; 3],
    pub(super) diffusion_mode: u32,
    pub(super) domain_hi: [f32; 3],
    pub(super) support: f32,
    pub(super) gravity: [f32; 3],
    pub(super) h: f32,
    pub(super) up: [f32; 3],
    pub(super) eta2: f32,
    pub(super) series: [f32; 4],
    pub(super) guard_origin: [f32; 3],
    pub(super) guard_inv_dp: f32,
    pub(super) guard_dims: [u32; 3],
    pub(super) tait_int: u32,
    pub(super) rho0: f32,
    pub(super) gamma: f32,
    pub(super) sound_exponent: f32,
    pub(super) sound_int: u32,
    pub(super) c0: f32,
    pub(super) tait_b: f32,
    pub(super) viscosity: f32,
    pub(super) diffusion_coefficient: f32,
    pub(super) hydrostatic_gz: f32,
    pub(super) cfl: f32,
    pub(super) dt_min: f32,
    pub(super) rho_min: f32,
    pub(super) density_limit: f32,
    pub(super) kernel_alpha: f32,
    pub(super) inv_h: f32,
    pub(super) inv_gamma: f32,
    pub(super) reach: u32,
    pub(super) inv_cell: f32,
    pub(super) riemann_eta: f32,
    pub(super) free_surface_threshold: f32,
    /// Imposed linear motions: `[2k]` velocity and start, `[2k + 1][0]` stop.
    pub(super) bodies: [[f32; 4]; 2 * MAX_BODIES],
}

const _: () = assert!(std::mem::size_of::<Params>() == 224 + 32 * MAX_BODIES);

/// The shader's constants, computed in f32 exactly as the CPU solver computes its own, and the
/// wall-guard bits.
pub(super) fn uniform_block(
    params: &SphParameters<f32, 3>,
    kernel: KernelShape,
    particles: &ParticleSet<f32, 3>,
    body_of: &[u32],
) -> Result<(Params, Vec<u32>), GpuError> {
    let n = particles.len() as u32;
    let h = params.smoothing_length();
    let support = kernel.support;
    let reach = params.cells_per_support;
    let cell = support * CELL_WIDENING / reach as f32;
    let (lo, hi) = (params.domain_min, params.domain_max);
    let mut dims = [0u32; 3];
    let mut cells = 1u64;
    for k in 0..3 {
        let interior = (((hi[k] - lo[k]) / cell).ceil() as u64).max(1);
        let with_ghosts = interior + 2 * reach as u64;
        dims[k] = with_ghosts.min(u32::MAX as u64) as u32;
        cells = cells.saturating_mul(with_ghosts);
    }
    let scan_len = cells + 2;
    let scan_blocks = scan_len.div_ceil(SCAN_CHUNK as u64);
    if scan_blocks > MAX_SCAN_BLOCKS as u64 {
        return Err(GpuError::TooLarge {
            what: "cells of the neighbour grid over the domain (domain_min..domain_max)",
            needed: cells,
            limit: (MAX_SCAN_BLOCKS as u64) * SCAN_CHUNK as u64 - 2,
        });
    }
    // The constants the CPU's pair law uses, from the same place.
    let c = PairConstants::with_support(params, support);
    let mut flags = 0;
    let viscosity = match params.viscosity {
        Viscosity::Artificial { alpha } => alpha,
        Viscosity::Laminar { nu } => {
            flags |= LAMINAR;
            nu
        }
    };
    let diffusion_mode = match params.density_diffusion {
        DensityDiffusion::None => 0,
        DensityDiffusion::MolteniColagrossi { .. } => 1,
        DensityDiffusion::Fourtakas { .. } => 2,
        DensityDiffusion::FourtakasFull { .. } => 3,
    };
    if params.escape == EscapePolicy::Remove {
        flags |= REMOVE_ESCAPED;
    }
    if c.riemann_walls {
        flags |= RIEMANN_WALLS;
    }
    let density_limit = match params.density_error_limit {
        Some(limit) => {
            flags |= DENSITY_GUARD;
            limit
        }
        None => 0.0,
    };
    if params.guard_action == GuardAction::Warn {
        flags |= GUARD_WARN;
    }
    // The binomial series of (1 + x)^(1/γ) − 1 where it is exact to rounding (as on the CPU).
    let series = match c.hydrostatic_series {
        Some(series) => {
            flags |= HYDROSTATIC_SERIES;
            series
        }
        None => [0.0; 4],
    };
    let mut guard_origin = [0.0f32; 3];
    let mut guard_inv_dp = 0.0;
    let mut guard_dims = [0u32; 3];
    let mut wall_words = vec![0u32];
    if params.wall_guard {
        let solids: Vec<Vector<f32, 3>> = (0..particles.len())
            // Moving solids are left out, as on the CPU: their cells move.
            .filter(|&i| {
                !particles.kinds()[i].is_fluid() && body_of.get(i).is_none_or(|&b| b == NO_BODY)
            })
            .map(|i| particles.positions()[i])
            .collect();
        if let Some(guard) = WallGuard::new(&solids, params.dp) {
            let (origin, inverse_dp, gdims, bits) = guard.raw_parts();
            flags |= WALL_GUARD;
            guard_origin = [origin.x, origin.y, origin.z];
            guard_inv_dp = inverse_dp;
            guard_dims = [gdims[0] as u32, gdims[1] as u32, gdims[2] as u32];
            wall_words = bits
                .iter()
                .flat_map(|&w| [w as u32, (w >> 32) as u32])
                .collect();
        }
    }
    let up = c.up;
    Ok((
        Params {
            n,
            dims,
            cells: cells as u32,
            scan_len: scan_len as u32,
            scan_blocks: scan_blocks as u32,
            flags,
            domain_lo: [lo.x, lo.y, lo.z],
            diffusion_mode,
            domain_hi: [hi.x, hi.y, hi.z],
            support,
            gravity: [params.gravity.x, params.gravity.y, params.gravity.z],
            h,
            up: [up.x, up.y, up.z],
            eta2: c.eta2,
            series,
            guard_origin,
            guard_inv_dp,
            guard_dims,
            tait_int: c.tait_power.integer().unwrap_or(0),
            rho0: c.rho0,
            gamma: c.gamma,
            sound_exponent: c.sound_power.exponent(),
            sound_int: c.sound_power.integer().unwrap_or(0),
            c0: c.c0,
            tait_b: c.tait_b,
            viscosity,
            diffusion_coefficient: c.diffusion.map_or(0.0, |d| d.coefficient),
            hydrostatic_gz: c.hydrostatic_gz,
            cfl: params.cfl,
            dt_min: params.dt_min,
            // DBC's floor (`SolidDensity::Continuity { min: ρ0 }`); mDBC's pass keeps its own.
            rho_min: match SphBoundary::<f32, 3>::solid_density(&DynamicBoundary, params.rho0) {
                SolidDensity::Continuity { min } => min,
                SolidDensity::Imposed => params.rho0,
            },
            density_limit,
            kernel_alpha: kernel.alpha,
            inv_h: (1.0 / h as f64) as f32,
            inv_gamma: 1.0 / params.gamma,
            reach,
            inv_cell: 1.0 / cell,
            riemann_eta: match params.pressure_dissipation {
                meshfree_sph::PressureDissipation::Riemann { eta, .. } => eta,
                meshfree_sph::PressureDissipation::None => 0.0,
            },
            free_surface_threshold: match params.free_surface_pressure {
                meshfree_sph::FreeSurfacePressure::NonNegative {
                    divergence_threshold,
                } => divergence_threshold,
                meshfree_sph::FreeSurfacePressure::Unbounded => 0.0,
            },
            bodies: [[0.0; 4]; 2 * MAX_BODIES],
        },
        wall_words,
    ))
}

pub(super) fn check_limits(
    context: &GpuContext,
    u: &Params,
    wall_words: usize,
) -> Result<(), GpuError> {
    let l = &context.limits;
    let too_large = |what, needed: u64, limit: u64| {
        if needed > limit {
            Err(GpuError::TooLarge {
                what,
                needed,
                limit,
            })
        } else {
            Ok(())
        }
    };
    too_large(
        "storage buffers per shader stage",
        STORAGE_BUFFERS as u64 + 1,
        l.max_storage_buffers_per_shader_stage as u64,
    )?;
    too_large("bind groups", 2, l.max_bind_groups as u64)?;
    too_large(
        "invocations per workgroup",
        WORKGROUP as u64,
        l.max_compute_invocations_per_workgroup as u64,
    )?;
    too_large(
        "workgroup size",
        WORKGROUP as u64,
        l.max_compute_workgroup_size_x as u64,
    )?;
    too_large(
        "workgroups per dispatch (particles / 256)",
        u.n.div_ceil(WORKGROUP).max(u.scan_blocks) as u64,
        l.max_compute_workgroups_per_dimension as u64,
    )?;
    let largest = (80 * u.n as u64)
        .max(4 * u.scan_len as u64)
        .max(4 * wall_words as u64);
    too_large(
        "storage buffer binding size (bytes; 80 per particle)",
        largest,
        l.max_storage_buffer_binding_size,
    )?;
    too_large(
        "buffer size (bytes; 80 per particle)",
        largest,
        l.max_buffer_size,
    )?;
    Ok(())
}
