//! The explicit part of a step: the time step, viscosity and gravity (Eq. (11)), and the
//! collision model between particles and against the walls.

use super::*;

impl<const D: usize, W: MpsWeight<f64>, B: MpsBoundary<f64, D>, S: NeighbourSearch<f64, D>>
    MpsSolver<f64, D, W, B, S>
{
    pub(super) fn time_step(&self) -> f64 {
        match self.params.time_step {
            TimeStep::Fixed(dt) => dt,
            TimeStep::Cfl { cfl, max_dt } => {
                let p = &self.particles;
                let ghost = &self.fields.ghost;
                let fastest = (0..p.len())
                    .into_par_iter()
                    .filter(|&i| p.kinds()[i].is_fluid() && ghost.get(i) != Some(&true))
                    .map(|i| p.velocities()[i].norm())
                    .reduce(|| 0.0, f64::max);
                let fastest = self.global_maximum(fastest);
                if fastest > 0.0 {
                    (cfl * self.params.l0 / fastest).min(max_dt)
                } else {
                    max_dt
                }
            }
        }
    }

    /// Adds `velocity_change` to the fluid velocities and moves the particles: by the whole new
    /// velocity with `advect` (the prediction `r* = r + Δt u*`), by the change alone otherwise
    /// (the collision model and Eq. (16), `r^{n+1} = r* + Δt (u^{n+1} − u*)`). Returns the
    /// farthest a particle moved.
    pub(super) fn apply_velocity_change(&mut self, dt: f64, advect: bool) -> f64 {
        let p = self.particles.split_mut();
        p.position
            .par_iter_mut()
            .zip(p.velocity.par_iter_mut())
            .zip(self.fields.velocity_change.par_iter())
            .zip(p.kind.par_iter())
            .with_min_len(1024)
            .map(|(((x, v), dv), kind)| {
                if !kind.is_fluid() {
                    return 0.0;
                }
                *v += dv;
                let displacement = if advect { *v * dt } else { dv * dt };
                *x += displacement;
                displacement.norm()
            })
            .reduce(|| 0.0, f64::max)
    }

    /// Step 1: `Δu = Δt (ν ∇²u + g)` with the Laplacian of Eq. (11) over every neighbour.
    pub(super) fn viscous_and_gravity(&mut self, dt: f64) {
        let p = &self.particles;
        let (positions, velocities, kinds) = (p.positions(), p.velocities(), p.kinds());
        let (nu, gravity, search, ops) = (
            self.params.nu,
            self.params.gravity,
            &self.search,
            &self.operators,
        );
        let laplacian = 2.0 * D as f64 / (ops.lambda0() * ops.n0());
        let ghost = &self.fields.ghost;
        self.fields
            .velocity_change
            .par_iter_mut()
            .enumerate()
            .with_min_len(256)
            .for_each(|(i, dv)| {
                // A ghost's prediction is its owner's (the halo brings it).
                if !kinds[i].is_fluid() || ghost.get(i) == Some(&true) {
                    *dv = Vector::zeros();
                    return;
                }
                let mut sum = Vector::zeros();
                if nu > 0.0 {
                    let vi = velocities[i];
                    search.for_each_neighbour(positions, i, |nb| {
                        let vj = if kinds[nb.index].is_fluid() {
                            velocities[nb.index]
                        } else {
                            Vector::zeros()
                        };
                        sum += (vj - vi) * ops.weight().value(nb.distance);
                    });
                }
                *dv = (sum * (nu * laplacian) + gravity) * dt;
            });
    }

    /// Step 2: for particles closer than the collision distance and approaching, the approaching
    /// part of the relative velocity is exchanged with restitution `e` (equal masses share it;
    /// a fixed solid takes none). The fluid has moved by up to `moved` since the neighbour
    /// search was built (the prediction), so the search looks that much beyond the collision
    /// distance.
    pub(super) fn collisions(&mut self, collision: Collision, moved: f64) {
        let distance = collision.distance * self.params.l0;
        let reach = distance + moved;
        let e = collision.restitution;
        let p = &self.particles;
        let (positions, velocities, kinds, masses) =
            (p.positions(), p.velocities(), p.kinds(), p.masses());
        let search = &self.search;
        let surface = self.wall_surface.as_deref();
        let surface_reach = distance - 0.5 * self.params.l0;
        let ghost = &self.fields.ghost;
        self.fields
            .velocity_change
            .par_iter_mut()
            .enumerate()
            .with_min_len(256)
            .for_each(|(i, dv)| {
                *dv = Vector::zeros();
                if !kinds[i].is_fluid() || ghost.get(i) == Some(&true) {
                    return;
                }
                if let Some(surface) = surface {
                    surface.visit_surfaces(&positions[i], surface_reach, &mut |_, normal| {
                        let approach = -(velocities[i] + *dv).dot(&normal);
                        if approach > 0.0 {
                            *dv += normal * ((1.0 + e) * approach);
                        }
                    });
                }
                search.for_each_neighbour_within(positions, i, reach, |nb| {
                    if nb.distance >= distance || nb.distance == 0.0 {
                        return;
                    }
                    let j = nb.index;
                    let normal = -nb.offset / nb.distance; // from i towards j
                    let vj = if kinds[j].is_fluid() {
                        velocities[j]
                    } else {
                        Vector::zeros()
                    };
                    let approach = (velocities[i] - vj).dot(&normal);
                    if approach > 0.0 {
                        let share = if kinds[j].is_fluid() {
                            masses[j] / (masses[i] + masses[j])
                        } else {
                            1.0
                        };
                        *dv -= normal * ((1.0 + e) * share * approach);
                    }
                });
            });
    }
}
