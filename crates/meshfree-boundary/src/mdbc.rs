use crate::dbc::solid_layers;
use crate::geometry::WallGeometry;
use crate::interpolation::{Moments, Order, DETERMINANT_LIMIT};
use meshfree_core::{
    BoundaryError, BoundaryModel, ParticleKind, ParticleSet, Real, SolidDensity, SphBoundary,
    SphKernel, SphSolidPass, Vector, WallTension,
};
use rayon::prelude::*;

/// The velocity that mDBC gives its boundary particles, as the fluid sees it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Slip {
    /// The wall's own velocity (DualSPHysics' default "DBC velocity" mode).
    #[default]
    WallVelocity,
    /// `2 v_wall − v_ghost`: the velocity that makes the interpolated velocity at the wall the
    /// wall's (no slip, English et al. 2022).
    NoSlip,
    /// The ghost velocity with its normal component mirrored about the wall's: no penetration,
    /// no tangential drag.
    FreeSlip,
}

/// Where mDBC's walls may pull the fluid towards themselves (a negative `p_a + p_b` in the
/// momentum equation; see [`WallTension`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Tension {
    /// Everywhere: English et al.'s pair law unchanged.
    Everywhere,
    /// Nowhere: the pair's pressure sum is clamped at zero.
    Nowhere,
    /// Only at boundary particles whose ghost node is resolved, i.e. where the first-order
    /// correction is regular (|det| above the limit), and whose ghost's water does not run
    /// into the wall (its Shepard velocity relative to the wall has no component towards it
    /// along the normal): the wall holds a continuous body of water under tension, as the
    /// atmosphere holds it against a real wall, but not a drop or a jet of a few particles,
    /// whose ghost falls back to Shepard, nor water that slams into it. A negative pressure
    /// sum there is the fluid particle's own (at a splash's edge, the kernel's truncation):
    /// with it the wall drew a splash particle at 3 m/s and −7.5 kPa through the Kleefsman
    /// box's face at dp 0.04. Water at rest or sliding along the wall is held as before.
    #[default]
    WhereResolved,
}

/// Modified dynamic boundary conditions (mDBC; English et al. 2022, "Modified dynamic boundary
/// conditions (mDBC) for general-purpose smoothed particle hydrodynamics (SPH)", Comp. Part.
/// Mech. 9), the boundary of DualSPHysics 5.
///
/// Each boundary particle `i` has a ghost node `x_g = x_i + o_i`, its mirror across the wall
/// surface (the solid's surface, half a spacing beyond the outermost boundary layer; at
/// concave edges and corners the mirror through the edge). Before every interaction the
/// density at the ghost node is interpolated from the fluid with the first-order correction
/// of [`interpolation`](crate::interpolation) (Eqs. 9–12 of English et al.) and extrapolated
/// linearly back to the particle, `ρ_i = ρ_g + ∇ρ_g·(x_i − x_g)`; where the correction matrix
/// is singular (|det| < 1e-3) the Shepard value is used, and without fluid neighbours `ρ0`.
/// The pressure then follows from the equation of state, so a wall under still water holds the
/// hydrostatic pressure of its own depth, and fluid rests half a spacing from the surface
/// instead of behind the gap that DBC opens.
///
/// Where a wall may pull the fluid ([`Tension`]): by default only where the ghost node is
/// resolved (a regular correction matrix) and its water does not run into the wall. A solid
/// that may not pull clamps the pair's pressure sum `p_a + p_b` at zero, and its share of the
/// fluid particle's continuity sum may compress the particle but not stretch it below ρ0 (the
/// solver's rule for [`WallTension::PerSolid`] and [`WallTension::Nowhere`] solids): with
/// English et al.'s pair law everywhere, a splash particle under tension was pulled through
/// the Kleefsman tank's wall at dp 0.05 and 0.04, and a lone particle sliding off a wall was
/// stretched to 0.7 ρ0.
///
/// Boundary densities are not integrated ([`SolidDensity::Imposed`]). Ghost offsets are taken
/// at t = 0 and move with the particle, which is exact for the translations of
/// [`LinearMotion`](meshfree_core::motion::LinearMotion) (rotating solids would need the
/// offset rotated).
///
/// Precision: the correction is accumulated and solved in `f64`; the result is stored in `T`.
#[derive(Clone, Debug)]
pub struct ModifiedDynamicBoundary<T: Real, const D: usize> {
    slip: Slip,
    determinant_limit: f64,
    /// Keep densities at or above ρ0.
    density_floor: bool,
    /// Where fluid–boundary pairs may pull (a negative `p_a + p_b`).
    tension: Tension,
    /// Correct before every interaction, not only the step's first.
    every_stage: bool,
    /// Ghost offset by particle id; `None` for a solid particle without a wetted surface.
    by_id: Vec<Option<Vector<T, D>>>,
    /// Ghost offsets in the solver's solid order (zero: no ghost node).
    offsets: Vec<Vector<T, D>>,
    /// The offsets' directions, the wall's normals into the fluid (zero: no ghost node).
    normals: Vec<Vector<T, D>>,
    /// Each solid's corrected density, interaction velocity and resolution, written in
    /// parallel by the pass and then copied to the pass's slices (kept between passes).
    corrected: Vec<Corrected<T, D>>,
}

/// What the correction gives one solid particle.
#[derive(Clone, Copy, Debug)]
struct Corrected<T: Real, const D: usize> {
    density: T,
    velocity: Vector<T, D>,
    /// The wall may pull here under [`Tension::WhereResolved`]: the ghost node's correction
    /// matrix was regular (first order) and its fluid does not run into the wall.
    pulls: bool,
}

impl<T: Real, const D: usize> ModifiedDynamicBoundary<T, D> {
    /// mDBC with the ghost offset `o = x_g − x` of each particle, indexed by particle id
    /// (`None` for fluid particles and for solids that face no fluid).
    pub fn new(ghost_offsets_by_id: Vec<Option<Vector<T, D>>>, slip: Slip) -> Self {
        Self {
            slip,
            determinant_limit: DETERMINANT_LIMIT,
            density_floor: true,
            tension: Tension::default(),
            every_stage: true,
            by_id: ghost_offsets_by_id,
            offsets: Vec::new(),
            normals: Vec::new(),
            corrected: Vec::new(),
        }
    }

    /// mDBC for the solid particles of `particles` (kind [`ParticleKind::Boundary`]), their
    /// ghost nodes mirrored across the nearest wetted surface of `geometry`.
    pub fn from_geometry(
        particles: &ParticleSet<T, D>,
        geometry: &WallGeometry<D>,
        spacing: T,
        slip: Slip,
    ) -> Self {
        let n = particles
            .ids()
            .iter()
            .map(|&id| id as usize + 1)
            .max()
            .unwrap_or(0);
        let mut by_id = vec![None; n];
        for i in 0..particles.len() {
            if particles.kinds()[i] == ParticleKind::Boundary {
                let x = particles.positions()[i].map(|c| c.to_f64());
                by_id[particles.ids()[i] as usize] = geometry
                    .ghost_offset(&x, spacing.to_f64())
                    .map(|o| o.map(T::of));
            }
        }
        Self::new(by_id, slip)
    }

    /// The slip condition.
    pub fn slip(&self) -> Slip {
        self.slip
    }

    /// The determinant below which the correction falls back to Shepard.
    pub fn determinant_limit(&self) -> f64 {
        self.determinant_limit
    }

    /// Whether boundary densities are kept at or above ρ0.
    pub fn density_floor(&self) -> bool {
        self.density_floor
    }

    /// Whether the densities are corrected before every interaction.
    pub fn every_stage(&self) -> bool {
        self.every_stage
    }

    /// Sets the determinant below which the correction falls back to Shepard (1e-3 by default,
    /// as DualSPHysics; `f64::INFINITY` always uses Shepard, a zeroth-order mDBC).
    pub fn with_determinant_limit(mut self, limit: f64) -> Self {
        self.determinant_limit = limit;
        self
    }

    /// Whether boundary densities are kept at or above ρ0 (default `true`, DBC's rule: a wall
    /// never pulls fluid). English et al. (2022) do not bound them; without the bound, a wall
    /// under a thin fast surge extrapolates below ρ0 and pulls the surge's particles through
    /// its first layer (`tests/sph_mdbc.rs`: the lifted gate, a penetration at 0.28 s).
    pub fn with_density_floor(mut self, floor: bool) -> Self {
        self.density_floor = floor;
        self
    }

    /// Ghost offsets `x_g − x_i` in the solver's solid order (zero: no ghost node).
    pub fn ghost_offsets(&self) -> &[Vector<T, D>] {
        &self.offsets
    }

    /// The ghost offset of each particle by id (`None`: no ghost node), as built.
    pub fn ghost_offsets_by_id(&self) -> &[Option<Vector<T, D>>] {
        &self.by_id
    }

    /// Where fluid–boundary pairs may pull the fluid towards the wall (default
    /// [`Tension::WhereResolved`]). Measured on the Kleefsman case at dp = 0.05
    /// (docs/validation-history.md): with [`Tension::Nowhere`] the surge lifts off the floor and P1's
    /// impulse falls from −30 % to −66 %; with [`Tension::Everywhere`] one splash particle
    /// crosses the side wall at a corner at t = 1.16 s, pulled in by its own negative pressure.
    pub fn with_wall_tension(mut self, tension: Tension) -> Self {
        self.tension = tension;
        self
    }

    /// Where fluid–boundary pairs may pull the fluid.
    pub fn tension(&self) -> Tension {
        self.tension
    }

    /// Whether the densities are corrected before every interaction (default `true`) or only
    /// before the step's first, keeping them through the symplectic corrector (`false`, the
    /// default of DualSPHysics, half the cost). Slip conditions other than the wall velocity
    /// always correct at every stage (their velocities are reset before each).
    pub fn with_every_stage(mut self, every_stage: bool) -> Self {
        self.every_stage = every_stage;
        self
    }

    /// Density and interaction velocity of solid `i` from its ghost node.
    #[inline]
    fn correct<K: SphKernel<T, D>>(
        &self,
        kernel: &K,
        pass: &SphSolidPass<'_, T, D>,
        i: usize,
    ) -> Corrected<T, D> {
        let wall_velocity = pass.wall_velocities[i];
        let offset = self.offsets[i];
        if offset == Vector::<T, D>::zeros() {
            return Corrected {
                density: pass.rho0,
                velocity: wall_velocity,
                pulls: false,
            };
        }
        let ghost = pass.solid_positions[i] + offset;
        let support = kernel.support_radius();
        // The ghost's velocity: for the slip conditions, and for where a wall may pull.
        let wants_velocity =
            self.slip != Slip::WallVelocity || self.tension == Tension::WhereResolved;
        let mut moments = Moments::<D>::new();
        let mut velocity_sum = Vector::<T, D>::zeros();
        let (x, v, rho, m) = (
            pass.fluid_positions,
            pass.fluid_velocities,
            pass.fluid_densities,
            pass.fluid_masses,
        );
        pass.fluid_search.visit_near_point(x, &ghost, &mut |nb| {
            if nb.distance < support {
                let b = nb.index;
                let volume = m[b] / rho[b];
                let w = kernel.value(nb.distance);
                moments.add(
                    volume,
                    rho[b],
                    &nb.offset,
                    w,
                    kernel.gradient_factor(nb.distance),
                );
                if wants_velocity {
                    velocity_sum += v[b] * (volume * w);
                }
            }
        });
        let (density, resolved) = match moments.solve::<T>(self.determinant_limit, 0.0) {
            Some(at_ghost) => {
                let resolved = at_ghost.order == Order::First;
                let extrapolated = at_ghost.at(&(-offset));
                if extrapolated.finite() && extrapolated > T::zero() {
                    (extrapolated, resolved)
                } else {
                    (at_ghost.value, resolved)
                }
            }
            None => (pass.rho0, false),
        };
        let sum = T::of(moments.kernel_sum());
        // The Shepard velocity at the ghost node, where it was summed and there is fluid.
        let ghost_velocity = (wants_velocity && sum > T::zero()).then(|| velocity_sum / sum);
        // A resolved wall holds the water at its ghost node unless that water runs into it
        // (its velocity relative to the wall points against the offset, which points into the
        // fluid).
        let pulls = resolved
            && ghost_velocity.is_none_or(|u| (u - wall_velocity).dot(&offset) >= T::zero());
        let velocity = match (self.slip, ghost_velocity) {
            (Slip::NoSlip, Some(u)) => wall_velocity * T::of(2.0) - u,
            (Slip::FreeSlip, Some(u)) => {
                let n = offset / offset.norm();
                u - n * (T::of(2.0) * (u - wall_velocity).dot(&n))
            }
            _ => wall_velocity,
        };
        Corrected {
            density: if self.density_floor {
                density.max(pass.rho0)
            } else {
                density
            },
            velocity,
            pulls,
        }
    }
}

impl<T: Real, const D: usize> BoundaryModel<T, D> for ModifiedDynamicBoundary<T, D> {
    fn name(&self) -> &str {
        "modified dynamic boundary conditions (mDBC)"
    }

    fn layer_kinds(&self, support: T, spacing: T) -> Vec<ParticleKind> {
        solid_layers(support, spacing)
    }
}

impl<T: Real, const D: usize> SphBoundary<T, D> for ModifiedDynamicBoundary<T, D> {
    fn solid_density(&self, _rho0: T) -> SolidDensity<T> {
        SolidDensity::Imposed
    }

    fn imposes_velocity(&self) -> bool {
        self.slip != Slip::WallVelocity
    }

    fn wall_tension(&self) -> WallTension {
        match self.tension {
            Tension::Everywhere => WallTension::Everywhere,
            Tension::Nowhere => WallTension::Nowhere,
            Tension::WhereResolved => WallTension::PerSolid,
        }
    }

    /// The directions of the ghost offsets: normal to the wall at a face, along the mirror's
    /// diagonal at a concave edge or corner (zero without a ghost node).
    fn solid_normals(&self) -> &[Vector<T, D>] {
        &self.normals
    }

    fn solids_reordered(&mut self, solid_ids: &[u32]) -> Result<(), BoundaryError> {
        self.offsets.clear();
        for &id in solid_ids {
            match self.by_id.get(id as usize) {
                Some(offset) => self.offsets.push(offset.unwrap_or_else(Vector::zeros)),
                None => {
                    return Err(BoundaryError {
                        particle: id,
                        reason: "mDBC has no ghost node for this solid particle: build it \
                                 from the particle set the solver runs"
                            .into(),
                    })
                }
            }
        }
        self.normals.clear();
        self.normals.extend(self.offsets.iter().map(|o| {
            let length = o.norm();
            if length > T::zero() {
                o / length
            } else {
                *o
            }
        }));
        Ok(())
    }

    fn before_interaction<K: SphKernel<T, D>>(&mut self, kernel: &K, pass: SphSolidPass<'_, T, D>) {
        if pass.stage > 0 && !self.every_stage && self.slip == Slip::WallVelocity {
            return;
        }
        // The outputs are split off so the closure can read the rest of the pass.
        let SphSolidPass {
            solid_densities,
            interaction_velocities,
            solid_tension,
            time,
            stage,
            rho0,
            physics,
            solid_ids,
            solid_positions,
            wall_velocities,
            fluid_positions,
            fluid_velocities,
            fluid_densities,
            fluid_masses,
            fluid_search,
            idle_solids,
        } = pass;
        let view = SphSolidPass {
            time,
            stage,
            rho0,
            physics,
            solid_ids,
            solid_positions,
            wall_velocities,
            fluid_positions,
            fluid_velocities,
            fluid_densities,
            fluid_masses,
            fluid_search,
            idle_solids,
            solid_densities: &mut [],
            interaction_velocities: &mut [],
            solid_tension: &mut [],
        };
        let view = &view;
        let mut corrected = std::mem::take(&mut self.corrected);
        corrected.resize(
            solid_densities.len(),
            Corrected {
                density: rho0,
                velocity: Vector::zeros(),
                pulls: false,
            },
        );
        let this = &*self;
        corrected
            .par_iter_mut()
            .enumerate()
            .with_min_len(256)
            .for_each(|(i, out)| {
                // An idle solid keeps what it had: nothing reads it in this pass.
                if idle_solids.get(i) != Some(&true) {
                    *out = this.correct(kernel, view, i);
                }
            });
        solid_densities
            .par_iter_mut()
            .zip(corrected.par_iter())
            .with_min_len(1024)
            .for_each(|(rho, c)| *rho = c.density);
        if !interaction_velocities.is_empty() {
            interaction_velocities
                .par_iter_mut()
                .zip(corrected.par_iter())
                .with_min_len(1024)
                .for_each(|(v, c)| *v = c.velocity);
        }
        if !solid_tension.is_empty() {
            solid_tension
                .par_iter_mut()
                .zip(corrected.par_iter())
                .with_min_len(1024)
                .for_each(|(pulls, c)| *pulls = c.pulls);
        }
        self.corrected = corrected;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::TankBox;
    use meshfree_core::NeighbourSearch;
    use meshfree_kernels::WendlandC2;
    use meshfree_neighbours::CellList;

    #[test]
    fn ghost_extrapolation_is_exact_for_a_linear_density_field() {
        // A 2D tank with three boundary layers; fluid densities follow a linear field. Every
        // boundary particle whose ghost node has a regular correction matrix must get the
        // field's value at its own position (extrapolated through the wall), to rounding.
        let dp = 0.02;
        let (lo, hi) = (Vector::from([0.0, 0.0]), Vector::from([0.4, 0.3]));
        let mut particles = ParticleSet::<f64, 2>::new();
        particles
            .fill_box(
                ParticleKind::Fluid,
                lo,
                Vector::from([0.4, 0.2]),
                dp,
                1000.0,
            )
            .unwrap();
        particles
            .fill_tank_walls(&[ParticleKind::Boundary; 3], lo, hi, dp, true, 1000.0)
            .unwrap();
        let field = |x: &Vector<f64, 2>| 1000.0 + 20.0 * x.x - 400.0 * x.y;
        let geometry = WallGeometry {
            tank: Some(TankBox {
                min: lo,
                max: hi,
                open_top: true,
            }),
            solids: vec![],
            moving_solids: vec![],
        };
        let mut mdbc =
            ModifiedDynamicBoundary::from_geometry(&particles, &geometry, dp, Slip::NoSlip)
                .with_density_floor(false);
        let kernel = WendlandC2::<f64, 2>::new(1.5 * dp).unwrap();

        let (mut fluid_x, mut solid_x, mut solid_ids) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..particles.len() {
            if particles.kinds()[i].is_fluid() {
                fluid_x.push(particles.positions()[i]);
            } else {
                solid_x.push(particles.positions()[i]);
                solid_ids.push(particles.ids()[i]);
            }
        }
        let mut search =
            CellList::new(lo - Vector::repeat(0.2), hi + Vector::repeat(0.2), 3.0 * dp).unwrap();
        let order = search.update(&fluid_x).unwrap().clone();
        order.apply(&mut fluid_x, &mut Vec::new());
        let rho: Vec<f64> = fluid_x.iter().map(field).collect();
        let mass = vec![1000.0 * dp * dp; fluid_x.len()];
        let velocity = vec![Vector::from([0.3, 0.0]); fluid_x.len()];
        mdbc.solids_reordered(&solid_ids).unwrap();
        let mut solid_rho = vec![0.0; solid_x.len()];
        let mut solid_v = vec![Vector::zeros(); solid_x.len()];
        let wall_v = vec![Vector::zeros(); solid_x.len()];
        mdbc.before_interaction(
            &kernel,
            SphSolidPass {
                time: 0.0,
                stage: 0,
                rho0: 1000.0,
                physics: meshfree_core::SphPhysics {
                    dp,
                    smoothing_length: 1.5 * dp,
                    rho0: 1000.0,
                    sound_speed: 20.0,
                    gamma: 7.0,
                    tait_stiffness: 20.0 * 20.0 * 1000.0 / 7.0,
                    gravity: Vector::from([0.0, -9.81]),
                    artificial_viscosity: 0.01,
                    kinematic_viscosity: 0.0,
                },
                solid_ids: &solid_ids,
                solid_positions: &solid_x,
                wall_velocities: &wall_v,
                fluid_positions: &fluid_x,
                fluid_velocities: &velocity,
                fluid_densities: &rho,
                fluid_masses: &mass,
                fluid_search: &search,
                idle_solids: &[],
                solid_densities: &mut solid_rho,
                interaction_velocities: &mut solid_v,
                solid_tension: &mut [],
            },
        );
        let mut exact = 0;
        for (i, x) in solid_x.iter().enumerate() {
            // Ghosts that reach the water (below z = 0.2 with a full support of fluid).
            let ghost = x + mdbc.ghost_offsets()[i];
            if ghost.y < 0.2 - 3.0 * dp && ghost.x > 0.0 && ghost.x < 0.4 {
                // Sums of ~30 terms of 1e3: 1e-9 relative.
                assert!(
                    (solid_rho[i] - field(x)).abs() < 1e-6,
                    "{x:?}: {} vs {}",
                    solid_rho[i],
                    field(x)
                );
                // No slip: the fluid's 0.3 m/s mirrored to −0.3 m/s.
                assert!((solid_v[i] - Vector::from([-0.3, 0.0])).norm() < 1e-9);
                exact += 1;
            }
        }
        assert!(exact > 60, "only {exact} boundary particles checked");
    }

    #[test]
    fn a_solid_without_a_ghost_node_is_refused_by_id() {
        let mut mdbc = ModifiedDynamicBoundary::<f64, 2>::new(
            vec![None, Some(Vector::zeros())],
            Slip::WallVelocity,
        );
        assert!(mdbc.solids_reordered(&[1, 0]).is_ok());
        let err = mdbc.solids_reordered(&[5]).unwrap_err();
        assert_eq!(err.particle, 5);
        assert!(err.to_string().contains("no ghost node"));
    }
}
