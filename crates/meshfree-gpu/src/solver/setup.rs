//! What a solver is set up with before its first step: imposed motions and mDBC.

use super::*;

impl GpuSphSolver {
    /// Makes the solid particles with the given ids follow `motion` (a gate, a piston): from
    /// then on their position is `x(0) + motion.displacement(t)` and their velocity
    /// `motion.velocity(t)`, evaluated on the GPU at every stage, as
    /// [`meshfree_sph::SphSolver::set_motion`] does. Up to 8 bodies; set them before the first
    /// step. Returns how many particles move.
    pub fn set_motion(
        &mut self,
        ids: &[u32],
        motion: LinearMotion<f32, 3>,
    ) -> Result<usize, GpuError> {
        if self.steps > 0 {
            return Err(GpuError::Unsupported {
                feature: "set_motion after the first step",
                instead: "set every motion before the first step",
            });
        }
        if self.motions.len() >= MAX_BODIES {
            return Err(GpuError::TooLarge {
                what: "moving solids (bodies of set_motion)",
                needed: self.motions.len() as u64 + 1,
                limit: MAX_BODIES as u64,
            });
        }
        // The GPU may have permuted the state (neighbour_ids sorts it): bring the host copy up.
        self.sync_host()?;
        let t = self.time as f32;
        let body = self.motions.len() as u32;
        meshfree_core::motion::assign_motion(
            &self.host,
            ids,
            body,
            motion.displacement(t),
            &mut self.body_of,
            &mut self.origin,
        )
        .map_err(|(particle, reason)| SphError::InvalidParticle {
            particle,
            reason: reason.to_string(),
        })?;
        self.motions.push(motion);
        let p = self.host.split_mut();
        for i in 0..self.body_of.len() {
            if self.body_of[i] == body {
                p.position[i] = self.origin[i] + motion.displacement(t);
                p.velocity[i] = motion.velocity(t);
            }
        }
        let (mut uniform, wall_words) =
            uniform_block(&self.params, self.kernel, &self.host, &self.body_of)?;
        for (k, m) in self.motions.iter().enumerate() {
            uniform.bodies[2 * k] = [m.velocity.x, m.velocity.y, m.velocity.z, m.start];
            uniform.bodies[2 * k + 1] = [m.stop, 0.0, 0.0, 0.0];
        }
        uniform.flags |= self.mdbc_flags;
        self.uniform = uniform;
        let device = &self.context.device;
        self.buffers.wall_bits = wall_buffer(device, &wall_words);
        self.bind_group = bind_group(device, &self.layout, &self.buffers);
        self.upload_state();
        Ok(ids.len())
    }

    /// Runs modified dynamic boundaries (mDBC, English et al. 2022) instead of DBC, with the
    /// ghost offset `x_g − x` of each solid particle by id (`None`: no ghost node, the particle
    /// holds ρ0), as [`meshfree_sph::ModifiedDynamicBoundary`] computes on the CPU with the
    /// wall's velocity, densities kept ≥ ρ0, a correction before every interaction and the
    /// wall `tension` given: a `mdbc` kernel sets the boundary densities before every
    /// interaction, and they are no longer integrated. Set it before the first step. Errors
    /// name a solid particle without an entry.
    pub fn use_mdbc(
        &mut self,
        ghost_offsets_by_id: &[Option<Vector<f32, 3>>],
        tension: Tension,
    ) -> Result<(), GpuError> {
        if self.steps > 0 {
            return Err(GpuError::Unsupported {
                feature: "use_mdbc after the first step",
                instead: "choose the boundary model before the first step",
            });
        }
        self.sync_host()?;
        for i in 0..self.host.len() {
            let id = self.host.ids()[i];
            if !self.host.kinds()[i].is_fluid() && ghost_offsets_by_id.len() <= id as usize {
                return Err(SphError::InvalidParticle {
                    particle: id,
                    reason: "mDBC has no ghost node for this solid particle".into(),
                }
                .into());
            }
        }
        self.ghost_by_id = ghost_offsets_by_id.to_vec();
        self.mdbc_flags = MDBC
            | match tension {
                Tension::Everywhere => 0,
                Tension::WhereResolved => MDBC_TENSION_RESOLVED,
                Tension::Nowhere => MDBC_TENSION_NOWHERE,
            };
        self.uniform.flags |= self.mdbc_flags;
        self.pulls_by_id = match tension {
            Tension::Everywhere => Vec::new(),
            _ => vec![true; self.ghost_by_id.len()],
        };
        let device = &self.context.device;
        self.buffers.ghost = ghost_buffer(device, &self.ghost_entries());
        self.bind_group = bind_group(device, &self.layout, &self.buffers);
        self.upload_state();
        Ok(())
    }

    /// Whether each solid particle, by id, may pull the fluid (a negative `p_a + p_b`) at the
    /// last download ([`read_state`](meshfree_core::Solver::read_state)); empty when every solid
    /// may (DBC, or mDBC with [`Tension::Everywhere`]).
    pub fn pulls_by_id(&self) -> &[bool] {
        &self.pulls_by_id
    }

    /// Whether the solver runs mDBC ([`use_mdbc`](Self::use_mdbc)).
    pub fn runs_mdbc(&self) -> bool {
        self.uniform.flags & MDBC != 0
    }
}
