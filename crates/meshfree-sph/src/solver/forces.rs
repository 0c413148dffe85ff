//! Forces of the fluid on solids, with the pair law of the interaction pass.

use super::*;

/// Force of the fluid on the solid particles for which `is_member(id)` holds, for a state held
/// outside a solver (one downloaded from the GPU backend, say): the same sum as
/// [`SphSolver::force_on_solids`]. `particles` holds the solids first (`solid_count` of them),
/// then the fluid; `query` finds neighbours among all of `particles` (a
/// [`ProbeContext`](meshfree_core::ProbeContext) is such a query);
/// `solid_tension[b]` says whether solid `b` may pull (see [`SphBoundary::wall_tension`];
/// empty: every solid may, [`SphSolver::solid_tension`] gives the solver's);
/// `wall_normals[b]` is its wall's normal for the Riemann dissipation at walls (empty: none,
/// [`SphSolver::wall_normals`] gives the solver's).
#[allow(clippy::too_many_arguments)]
pub fn force_on_solids<T: Real, const D: usize, K: SphKernel<T, D>, Q>(
    params: &SphParameters<T, D>,
    kernel: &K,
    solid_tension: &[bool],
    wall_normals: &[Vector<T, D>],
    particles: &ParticleSet<T, D>,
    solid_count: usize,
    query: &Q,
    is_member: &(dyn Fn(u32) -> bool + Sync),
) -> Vector<T, D>
where
    Q: PointQuery<T, D> + ?Sized,
{
    let c = PairConstants::new(params, kernel);
    let kernel = *kernel;
    let (p, solid) = (particles, solid_count);
    let positions = p.positions();
    let side = |i: usize| {
        let pulls = solid_tension.get(i).copied().unwrap_or(true);
        PairSide::new(
            &c,
            p.velocities()[i],
            p.densities()[i],
            p.masses()[i],
            pulls,
        )
    };
    (0..solid)
        .into_par_iter()
        .filter(|&b| is_member(p.ids()[b]))
        .map(|b| {
            let solid_side = side(b);
            let mut force = Vector::<T, D>::zeros();
            query.visit_near_point(positions, &positions[b], &mut |nb| {
                if nb.index >= solid && nb.distance < c.support && nb.distance > T::zero() {
                    let a = nb.index;
                    let fluid_side = side(a);
                    let mut sums = FluidSums::default();
                    // The pair law seen from the fluid particle; Newton's third law
                    // gives the solid the opposite force.
                    let wall_jump = wall_normals.get(b).map_or(T::zero(), |n| {
                        c.wall_jump(&fluid_side.velocity, &p.velocities()[b], n)
                    });
                    fluid_pair(
                        &c,
                        &kernel,
                        &fluid_side,
                        &solid_side,
                        &(-nb.offset),
                        nb.distance,
                        Neighbour::Solid { wall_jump },
                        &mut sums,
                    );
                    force -= sums.acceleration * fluid_side.mass;
                }
            });
            force
        })
        .reduce(Vector::zeros, |x, y| x + y)
}

impl<T: Real, const D: usize, K: SphKernel<T, D>, B: SphBoundary<T, D>, S: PairSchedule<T, D>>
    SphSolver<T, D, K, B, S>
{
    /// Force of the fluid on the solid particles for which `is_member(id)` holds (N, or N/m in
    /// 2D): `Σ_b m_b a_b` with `a_b` the acceleration that the momentum equation, Eq. (3) with
    /// the solver's viscosity, gives boundary particle `b` from its fluid neighbours. This is
    /// DualSPHysics' force on a fixed or moving solid (Section 3.2 of the reference paper); the
    /// solver never moves solids by it. Pressures and sound speeds are taken from the current
    /// densities, so the force belongs to the state at [`time`](Self::time).
    pub fn force_on_solids(&self, is_member: &(dyn Fn(u32) -> bool + Sync)) -> Vector<T, D> {
        force_on_solids(
            &self.params,
            &self.kernel,
            &self.fields.solid_tension,
            self.wall_normals(),
            &self.particles,
            self.solid_count,
            &self.query(),
            is_member,
        )
    }
}
