//! The two particle blocks (solids first, then the fluid), each sorted by cell with its own
//! cell list: imposed motions of solids, grid rebuilds, particles leaving the domain.

use super::*;

/// Writes `order = [0, offset) followed by offset + local` into `out`, reusing its buffer.
pub(super) fn lift_permutation(local: &Permutation, offset: usize, out: &mut Permutation) {
    let order = out.order_mut_unchecked();
    order.clear();
    order.extend(0..offset as u32);
    order.extend(local.order().iter().map(|&o| o + offset as u32));
}

impl<T: Real, const D: usize, K: SphKernel<T, D>, B: SphBoundary<T, D>, S: PairSchedule<T, D>>
    SphSolver<T, D, K, B, S>
{
    /// Makes the solid particles with the given ids follow `motion` (a gate, a piston…): from
    /// then on their position is `x(0) + motion.displacement(t)` and their velocity
    /// `motion.velocity(t)`, at every stage of the integrator. Returns how many particles move.
    ///
    /// Errors if an id is unknown, not a solid particle, or already moving. Solids that move
    /// make the solid grid be rebuilt with the fluid one; a scene without motions pays nothing.
    pub fn set_motion(
        &mut self,
        ids: &[u32],
        motion: impl Motion<T, D> + 'static,
    ) -> Result<usize, SphError> {
        let body = self.motions.len() as u32;
        let displacement = motion.displacement(self.time);
        assign_motion(
            &self.particles,
            ids,
            body,
            displacement,
            &mut self.fields.body,
            &mut self.fields.origin,
        )
        .map_err(|(particle, reason)| SphError::InvalidParticle {
            particle,
            reason: reason.to_string(),
        })?;
        self.motions.push(Box::new(motion));
        self.apply_motion(self.time);
        self.fresh = true;
        self.build_wall_guard();
        Ok(ids.len())
    }

    /// Puts every moving solid where its motion says it is at time `t`.
    pub(super) fn apply_motion(&mut self, t: T) {
        if self.motions.is_empty() {
            return;
        }
        self.motion_frames.clear();
        self.motion_frames.extend(
            self.motions
                .iter()
                .map(|m| (m.displacement(t), m.velocity(t))),
        );
        let frames = &self.motion_frames;
        let solid = self.solid_count;
        let p = self.particles.split_mut();
        p.position[..solid]
            .par_iter_mut()
            .zip(p.velocity[..solid].par_iter_mut())
            .zip(self.fields.body[..solid].par_iter())
            .zip(self.fields.origin[..solid].par_iter())
            .for_each(|(((x, v), &body), origin)| {
                if body != NO_BODY {
                    let (displacement, velocity) = frames[body as usize];
                    *x = origin + displacement;
                    *v = velocity;
                }
            });
    }

    /// Re-sorts the solid block after its particles moved (moving solids only).
    pub(super) fn refresh_solids(&mut self) -> Result<(), SphError> {
        let solid = self.solid_count;
        match self
            .solid_search
            .update(&self.particles.positions()[..solid])
        {
            Ok(local) => {
                lift_permutation(local, 0, &mut self.full_permutation);
                let n = self.particles.len() as u32;
                self.full_permutation
                    .order_mut_unchecked()
                    .extend(solid as u32..n);
                self.particles.reorder(&self.full_permutation);
                self.fields.reorder(&self.full_permutation);
                self.boundary
                    .solids_reordered(&self.particles.ids()[..solid])
                    .map_err(boundary_failure)
            }
            Err(e) => Err(self.search_failure(e, 0)),
        }
    }

    /// The run error for a failed update of a search over the block of particles starting at
    /// `offset`: escaped particles, a non-finite position, or another search failure.
    pub(super) fn search_failure(&self, error: NeighbourError, offset: usize) -> SphError {
        let (step, time) = (self.steps + 1, self.time.to_f64());
        match error {
            NeighbourError::OutsideGrid {
                count,
                first_index,
                position,
            } => SphError::Escaped {
                step,
                time,
                count,
                particle: self.particles.ids()[offset + first_index],
                position,
            },
            NeighbourError::NonFinitePosition { index } => SphError::NonFinite {
                step,
                time,
                particle: self.particles.ids()[offset + index],
                quantity: "position",
            },
            e => SphError::Neighbour(e),
        }
    }

    /// Rebuilds the neighbour search and the memory order if the interval or the skin asks for
    /// it; removes or reports escaped particles.
    pub(super) fn refresh_neighbours(&mut self) -> Result<(), SphError> {
        let due = self.fresh
            || self.passes_since_rebuild + 1 >= self.params.rebuild_interval
            || T::of(2.0) * self.drift_since_rebuild >= self.params.neighbour_skin;
        if !due {
            self.passes_since_rebuild += 1;
            return Ok(());
        }
        if !self.motions.is_empty() {
            self.refresh_solids()?;
        }
        loop {
            let solid = self.solid_count;
            match self
                .fluid_search
                .update(&self.particles.positions()[solid..])
            {
                Ok(local) => {
                    lift_permutation(local, solid, &mut self.full_permutation);
                    self.particles.reorder(&self.full_permutation);
                    self.fields.reorder(&self.full_permutation);
                    break;
                }
                Err(NeighbourError::OutsideGrid { .. })
                    if self.params.escape == EscapePolicy::Remove =>
                {
                    self.remove_outside_domain();
                    if self.particles.count_of(ParticleKind::Fluid) == 0 {
                        return Err(SphError::AllFluidEscaped {
                            step: self.steps + 1,
                        });
                    }
                }
                Err(e) => return Err(self.search_failure(e, solid)),
            }
        }
        self.fresh = false;
        self.passes_since_rebuild = 0;
        self.drift_since_rebuild = T::zero();
        Ok(())
    }

    /// Moves the particles outside the domain to the end, stably, and drops them (only fluid
    /// particles move, so the solids stay first). A rare event, so it may allocate.
    pub(super) fn remove_outside_domain(&mut self) {
        let (lo, hi) = (self.params.domain_min, self.params.domain_max);
        let inside = |x: &Vector<T, D>| (0..D).all(|k| x[k] >= lo[k] && x[k] <= hi[k]);
        let positions = self.particles.positions();
        let (mut kept, removed): (Vec<u32>, Vec<u32>) =
            (0..positions.len() as u32).partition(|&i| inside(&positions[i as usize]));
        let n_kept = kept.len();
        self.escaped += removed.len();
        kept.extend(removed);
        let perm = Permutation::from_order(kept).expect("a partition of 0..n is a permutation");
        self.particles.reorder(&perm);
        self.fields.reorder(&perm);
        self.particles.truncate(n_kept);
        self.fields.truncate(n_kept);
    }
}
