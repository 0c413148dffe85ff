//! One interaction pass: the equation of state, the boundary model's pass, and the pair sums
//! (each fluid pair once over the slab schedule, or from both sides; fluid–solid pairs
//! gathered per particle) with the time-step criteria they reduce.

use super::*;

impl<T: Real, const D: usize, K: SphKernel<T, D>, B: SphBoundary<T, D>, S: PairSchedule<T, D>>
    SphSolver<T, D, K, B, S>
{
    /// Equation of state, Eq. (7), and the sound speed `c = c0 (ρ/ρ0)^((γ−1)/2)` of every
    /// particle.
    pub(super) fn update_pressure(&mut self) {
        let c = self.constants;
        let fields = self.particles.split_mut();
        let idle = &self.fields.idle;
        fields
            .pressure
            .par_iter_mut()
            .zip(self.fields.sides.par_iter_mut())
            .zip(fields.density.par_iter())
            .zip(fields.velocity.par_iter())
            .zip(fields.mass.par_iter())
            .enumerate()
            .with_min_len(1024)
            .for_each(|(i, ((((p, side), &rho), &velocity), &mass))| {
                if !Fields::<T, D>::is_ghost(idle, i) {
                    *side = PairSide::new(&c, velocity, rho, mass, true);
                    *p = side.pressure;
                }
            });
        let imposed = &self.fields.interaction_velocity;
        if !imposed.is_empty() {
            self.fields.sides[..imposed.len()]
                .par_iter_mut()
                .zip(imposed.par_iter())
                .with_min_len(1024)
                .for_each(|(side, &v)| side.velocity = v);
        }
        let tension = &self.fields.solid_tension;
        if !tension.is_empty() {
            self.fields.sides[..tension.len()]
                .par_iter_mut()
                .zip(tension.par_iter())
                .with_min_len(1024)
                .for_each(|(side, &pulls)| side.pulls = pulls);
        }
        if let FreeSurfacePressure::NonNegative {
            divergence_threshold,
        } = self.params.free_surface_pressure
        {
            self.floor_free_surface_pressure(divergence_threshold);
        }
    }

    /// [`FreeSurfacePressure::NonNegative`]: fluid particles whose divergence of position
    /// `∇·r_a = −Σ_b V_b r_ab·∇_aW_ab` (fluid and solid neighbours, `V_b = m_b/ρ_b`) is below
    /// `threshold` take `max(p, 0)`, in what their neighbours read and in the stored pressure
    /// (the integrators then keep their density at or above ρ0). Sums in `T`.
    fn floor_free_surface_pressure(&mut self, threshold: T) {
        let c = self.constants;
        let kernel = self.kernel;
        let solid = self.solid_count;
        let (fluid_search, solid_search) = (&self.fluid_search, &self.solid_search);
        let pos = self.particles.positions();
        let (solid_pos, fluid_pos) = pos.split_at(solid);
        let sides = &self.fields.sides;
        // Every term below is ≥ 0 where the kernel falls off, and adding a non-negative term
        // never lowers a rounded sum: a particle whose fluid neighbours already reach the
        // threshold is in the bulk whatever its solids add, so they are not searched (most of
        // the fluid; the flag is the same bit).
        let falls_off = self.kernel_falls_off;
        let flags = &mut self.fields.free_surface;
        flags.resize(fluid_pos.len(), false);
        flags
            .par_iter_mut()
            .enumerate()
            .with_min_len(256)
            .for_each(|(i, flag)| {
                let mut divergence = T::zero();
                let add = |divergence: &mut T, b: &PairSide<T, D>, r: T| {
                    if r < c.support {
                        *divergence -=
                            b.mass * b.inverse_density * r * r * kernel.gradient_factor(r);
                    }
                };
                fluid_search.for_each_neighbour(fluid_pos, i, |nb| {
                    add(&mut divergence, &sides[solid + nb.index], nb.distance)
                });
                if divergence < threshold || !falls_off {
                    solid_search.for_each_near_point(solid_pos, &fluid_pos[i], |nb| {
                        add(&mut divergence, &sides[nb.index], nb.distance)
                    });
                }
                *flag = divergence < threshold;
            });
        if let Some(halo) = self.halo.as_mut() {
            halo.refresh_surface_flags(&mut self.fields.free_surface);
        }
        let flags = &self.fields.free_surface;
        let pressure = &mut self.particles.split_mut().pressure[solid..];
        self.fields.sides[solid..]
            .par_iter_mut()
            .zip(pressure.par_iter_mut())
            .zip(flags.par_iter())
            .with_min_len(1024)
            .for_each(|((side, p), &at_surface)| {
                if at_surface && side.pressure < T::zero() {
                    side.pressure = T::zero();
                    *p = T::zero();
                }
            });
    }

    /// The boundary model's pass (before the equation of state, so the solids' pressures come
    /// from the densities it sets).
    pub(super) fn boundary_pass(&mut self) {
        let solid = self.solid_count;
        if solid == 0 {
            return;
        }
        let p = self.particles.split_mut();
        let interaction_velocities = &mut self.fields.interaction_velocity[..];
        if !interaction_velocities.is_empty() {
            interaction_velocities.copy_from_slice(&p.velocity[..solid]);
        }
        let solid_tension: &mut [bool] = if self.boundary.wall_tension() == WallTension::PerSolid {
            self.fields.solid_tension.fill(true);
            &mut self.fields.solid_tension
        } else {
            &mut []
        };
        let (solid_densities, fluid_densities) = p.density.split_at_mut(solid);
        let pass = SphSolidPass {
            time: self.stage_time,
            stage: self.stage_index,
            rho0: self.constants.rho0,
            physics: self.params.physics(),
            solid_ids: &p.id[..solid],
            solid_positions: &p.position[..solid],
            wall_velocities: &p.velocity[..solid],
            fluid_positions: &p.position[solid..],
            fluid_velocities: &p.velocity[solid..],
            fluid_densities,
            fluid_masses: &p.mass[solid..],
            fluid_search: &self.fluid_search,
            idle_solids: self.fields.idle.get(..solid).unwrap_or(&[]),
            solid_densities,
            interaction_velocities,
            solid_tension,
        };
        self.boundary.before_interaction(&self.kernel, pass);
    }

    /// The boundary model's own accelerations of the fluid ([`SphBoundary::push_fluid`]),
    /// after the interaction; the force criterion of the time step then reads the sum.
    pub(super) fn wall_force_pass(&mut self, limits: &mut PassLimits<T>) {
        let solid = self.solid_count;
        let p = self.particles.split_mut();
        let fluid_accelerations = &mut self.fields.acceleration[solid..];
        let pass = SphWallForcePass {
            time: self.stage_time,
            stage: self.stage_index,
            physics: self.params.physics(),
            solid_ids: &p.id[..solid],
            solid_positions: &p.position[..solid],
            wall_velocities: &p.velocity[..solid],
            solid_masses: &p.mass[..solid],
            solid_search: &self.solid_search,
            fluid_positions: &p.position[solid..],
            fluid_velocities: &p.velocity[solid..],
            fluid_densities: &p.density[solid..],
            fluid_masses: &p.mass[solid..],
            fluid_accelerations,
        };
        self.boundary.push_fluid(&self.kernel, pass);
        let ghost = &self.fields.ghost;
        limits.acceleration2 = self.fields.acceleration[solid..]
            .par_iter()
            .enumerate()
            .with_min_len(4096)
            .filter(|(i, _)| !Fields::<T, D>::is_ghost(ghost, solid + i))
            .map(|(_, a)| a.norm_squared())
            .reduce(T::zero, |a, b| a.max(b));
    }

    /// Whether solids integrate the continuity equation, and their density floor.
    pub(super) fn solid_density_rule(&self) -> (bool, T) {
        match self.boundary.solid_density(self.constants.rho0) {
            SolidDensity::Continuity { min } => (true, min),
            SolidDensity::Imposed => (false, T::zero()),
        }
    }

    /// One interaction pass: accelerations (Eq. (3) + gravity) of fluid particles and density
    /// rates (Eq. (6)) of fluid and, under DBC, solid particles. A fluid particle scans the
    /// fluid and the solid cells around it, a solid one only the fluid cells (solid–solid pairs
    /// do not interact). Returns what the time-step criteria need.
    pub(super) fn interact(&mut self) -> PassLimits<T> {
        if self.params.pair_evaluation == PairEvaluation::Once {
            self.fluid_pairs_once();
        } else {
            self.fields.partials.clear();
        }
        let partials = &self.fields.partials;
        let c = self.constants;
        let kernel = self.kernel;
        let solid_integrates = matches!(
            self.boundary.solid_density(c.rho0),
            SolidDensity::Continuity { .. }
        );
        let solid = self.solid_count;
        let (fluid_search, solid_search) = (&self.fluid_search, &self.solid_search);
        let p = &self.particles;
        let pos = p.positions();
        let (solid_pos, fluid_pos) = pos.split_at(solid);
        let sides = &self.fields.sides;
        // The wall's share of the Riemann dissipation, along its normals (checked at build:
        // one per solid).
        let wall_normals = wall_normals_read(&c, &self.boundary);
        let wall_velocities = &p.velocities()[..solid];
        let ghost = &self.fields.ghost;

        self.fields
            .acceleration
            .par_iter_mut()
            .zip(self.fields.density_rate.par_iter_mut())
            .enumerate()
            .with_min_len(256)
            .map(|(a, (acc_out, drho_out))| {
                let this = sides[a];
                let xa = pos[a];
                if Fields::<T, D>::is_ghost(ghost, a) {
                    // A ghost's own rates are never read: its owner sends its next state. Its
                    // share of the once-per-pair sums of its neighbours is in their partials.
                    *acc_out = Vector::zeros();
                    *drho_out = T::zero();
                    return PassLimits::zero();
                }
                if a >= solid {
                    let fluid_fluid = partials.get(a - solid).copied().unwrap_or_default();
                    let mut sums = FluidSums {
                        acceleration: fluid_fluid.acceleration,
                        density_rate: fluid_fluid.density_rate,
                        push_only_rate: T::zero(),
                        diffusion: fluid_fluid.diffusion,
                        near_solid: false,
                        viscous_rate: fluid_fluid.viscous_rate,
                    };
                    if partials.is_empty() {
                        fluid_search.for_each_neighbour(fluid_pos, a - solid, |nb| {
                            if nb.distance < c.support {
                                let b = sides[solid + nb.index];
                                fluid_pair(
                                    &c,
                                    &kernel,
                                    &this,
                                    &b,
                                    &nb.offset,
                                    nb.distance,
                                    Neighbour::Fluid,
                                    &mut sums,
                                );
                            }
                        });
                    }
                    solid_search.for_each_near_point(solid_pos, &xa, |nb| {
                        if nb.distance < c.support {
                            let b = sides[nb.index];
                            let wall_jump = wall_normals.get(nb.index).map_or(T::zero(), |n| {
                                c.wall_jump(&this.velocity, &wall_velocities[nb.index], n)
                            });
                            fluid_pair(
                                &c,
                                &kernel,
                                &this,
                                &b,
                                &nb.offset,
                                nb.distance,
                                Neighbour::Solid { wall_jump },
                                &mut sums,
                            );
                        }
                    });
                    let mut drho = sums.density_rate;
                    if sums.push_only_rate > T::zero() || this.density > c.rho0 {
                        // A wall that may not pull may not stretch the particle either: its
                        // share of the continuity sum only compresses, or relaxes towards ρ0
                        // (a drop sliding off a wall keeps its density).
                        drho += sums.push_only_rate;
                    }
                    if let Some(d) = c.diffusion {
                        if !(sums.near_solid && d.off_near_boundary) {
                            drho += d.coefficient * sums.diffusion;
                        }
                    }
                    let acc = sums.acceleration + c.gravity;
                    *acc_out = acc;
                    *drho_out = drho;
                    PassLimits {
                        acceleration2: acc.norm_squared(),
                        viscous_rate: sums.viscous_rate,
                        sound_speed: this.sound_speed,
                    }
                } else {
                    let (mut drho, mut viscous_rate) = (T::zero(), T::zero());
                    if solid_integrates {
                        fluid_search.for_each_near_point(fluid_pos, &xa, |nb| {
                            let r = nb.distance;
                            if r < c.support {
                                let b = &sides[solid + nb.index];
                                let grad = nb.offset * kernel.gradient_factor(r);
                                let vab = this.velocity - b.velocity;
                                viscous_rate =
                                    viscous_rate.max(vab.dot(&nb.offset) / (r * r + c.eta2));
                                drho += b.mass * vab.dot(&grad);
                            }
                        });
                    }
                    *acc_out = Vector::zeros();
                    *drho_out = drho;
                    PassLimits {
                        acceleration2: T::zero(),
                        viscous_rate,
                        sound_speed: this.sound_speed,
                    }
                }
            })
            .reduce(PassLimits::zero, PassLimits::merge)
    }

    /// The fluid–fluid sums of every fluid particle, each pair evaluated once
    /// ([`PairEvaluation::Once`]): the even slabs of the fluid cell list in parallel, then the
    /// odd ones.
    pub(super) fn fluid_pairs_once(&mut self) {
        let c = self.constants;
        let kernel = self.kernel;
        let solid = self.solid_count;
        let fluid_search = &self.fluid_search;
        let fluid_pos = &self.particles.positions()[solid..];
        let sides = &self.fields.sides[solid..];
        let partials = &mut self.fields.partials;
        partials.resize(fluid_pos.len(), FluidPartial::default());
        partials
            .par_iter_mut()
            .with_min_len(4096)
            .for_each(|p| *p = FluidPartial::default());
        let writes = SlabWrites(partials.as_mut_ptr());
        let slabs = fluid_search.slab_count();
        for colour in 0..2 {
            (colour..slabs)
                .into_par_iter()
                .step_by(2)
                .with_max_len(1)
                .for_each(|slab| {
                    // On the stack, once per slab: the step loop allocates nothing.
                    let mut lanes = FluidLanes::new(&c);
                    fluid_search.for_each_slab_range(slab, |range| {
                        for i in range {
                            let a = &sides[i];
                            let mut own = FluidPartial::default();
                            fluid_search.for_each_forward_batch(fluid_pos, i, |batch| {
                                lanes.gather(&fluid_pos[i], fluid_pos, sides, batch);
                                lanes.evaluate(&c, &kernel, a);
                                lanes.add_to(c.support, &mut own, |k| {
                                    // SAFETY: `batch[k]` is a forward neighbour of a
                                    // particle of this slab, which no other task of
                                    // this colour writes (see `SlabWrites`); no other
                                    // reference to it is alive.
                                    unsafe { &mut *writes.at(batch[k] as usize) }
                                });
                            });
                            // SAFETY: `i` is in this slab (as above).
                            unsafe { (*writes.at(i)).add(&own) };
                        }
                    });
                });
        }
    }
}
