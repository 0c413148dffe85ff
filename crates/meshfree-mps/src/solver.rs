use crate::error::MpsError;
use crate::operators::MpsOperators;
use crate::params::{
    Collision, FreeSurface, LaplacianLambda, MpsParameters, PressureGradient, SourceTerm,
    SurfacePressure, TimeStep,
};
use crate::ppe::{CsrMatrix, Method, PressureSolver, SolveReport, SolveSettings};
use meshfree_boundary::WallAndDummy;
use meshfree_core::guard::{GuardScan, WallGuard};
use meshfree_core::motion::{assign_motion, NO_BODY};
use meshfree_core::state::{self, Checkpoint, StateError, StateRecord};
use meshfree_core::MpsBoundary;
use meshfree_core::{
    Motion, MpsWeight, NeighbourError, NeighbourSearch, ParticleKind, ParticleSet, Permutation,
    ProbeContext, Reorder, Solver, StepReport, Vector, WallSurface,
};
use meshfree_kernels::StandardWeight;
use meshfree_neighbours::CellList;
use rayon::prelude::*;

/// Marks a particle that is not an unknown of the pressure Poisson equation.
const NOT_UNKNOWN: u32 = u32::MAX;

/// What one MPS step did besides moving particles.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MpsStepInfo {
    /// Iterations of the pressure solve.
    pub iterations: usize,
    /// Its final relative residual.
    pub residual: f64,
    /// Particles flagged as free surface (Dirichlet P = 0).
    pub surface_particles: usize,
    /// Unknowns of the pressure Poisson equation.
    pub unknowns: usize,
    /// Whether IC(0) broke down this step and Jacobi preconditioned instead.
    pub fell_back_to_jacobi: bool,
}

/// Per-particle fields of the solver besides [`ParticleSet`].
#[derive(Clone, Debug, Default)]
struct Fields<const D: usize> {
    number_density: Vec<f64>,
    surface: Vec<bool>,
    /// Velocity change of the viscous / collision / pressure passes, applied after each pass.
    velocity_change: Vec<Vector<f64, D>>,
    scratch_scalar: Vec<f64>,
    scratch_vector: Vec<Vector<f64, D>>,
    scratch_flag: Vec<bool>,
    /// Moving solids only (empty otherwise): index of the particle's motion, or `NO_BODY`, and
    /// its position at t = 0.
    body: Vec<u32>,
    origin: Vec<Vector<f64, D>>,
    scratch_body: Vec<u32>,
    /// Each particle's neighbourhood minimum pressure `P̂` ([`PressureGradient::Symmetric`]
    /// only; empty otherwise). Recomputed before every use, never reordered.
    minimum_pressure: Vec<f64>,
    /// The Dirichlet value of each surface particle ([`SurfacePressure::HalfSpacingHydrostatic`]
    /// only; empty otherwise). Recomputed before every solve, never reordered.
    surface_pressure: Vec<f64>,
}

impl<const D: usize> Reorder for Fields<D> {
    fn reorder(&mut self, perm: &Permutation) {
        perm.apply(&mut self.number_density, &mut self.scratch_scalar);
        perm.apply(&mut self.surface, &mut self.scratch_flag);
        perm.apply(&mut self.velocity_change, &mut self.scratch_vector);
        if !self.body.is_empty() {
            perm.apply(&mut self.body, &mut self.scratch_body);
            perm.apply(&mut self.origin, &mut self.scratch_vector);
        }
    }
}

/// Calls `fill(r, columns, values, rhs)` for every row `r` of a CSR matrix (its entries
/// `row_start[r]..row_start[r + 1]` of `columns` and `values`, and `rhs[r]`), in parallel:
/// the arrays are split into disjoint blocks of rows, halved until a block has at most 256
/// rows, each block filled by one task.
fn for_each_row_mut<F>(
    row_start: &[usize],
    first_row: usize,
    columns: &mut [u32],
    values: &mut [f64],
    rhs: &mut [f64],
    fill: &F,
) where
    F: Fn(usize, &mut [u32], &mut [f64], &mut f64) + Sync,
{
    let rows = rhs.len();
    let base = row_start[first_row];
    if rows <= 256 {
        for (k, b) in rhs.iter_mut().enumerate() {
            let r = first_row + k;
            let (start, end) = (row_start[r] - base, row_start[r + 1] - base);
            fill(r, &mut columns[start..end], &mut values[start..end], b);
        }
        return;
    }
    let mid = rows / 2;
    let split = row_start[first_row + mid] - base;
    let (columns_a, columns_b) = columns.split_at_mut(split);
    let (values_a, values_b) = values.split_at_mut(split);
    let (rhs_a, rhs_b) = rhs.split_at_mut(mid);
    rayon::join(
        || for_each_row_mut(row_start, first_row, columns_a, values_a, rhs_a, fill),
        || for_each_row_mut(row_start, first_row + mid, columns_b, values_b, rhs_b, fill),
    );
}

/// The MPS method of Section 2.3 of the reference paper, on the CPU, in `f64`:
///
/// 1. explicit prediction `u* = u + Δt (ν ∇²u + g)`, `r* = r + Δt u*` (Eq. (11) for `∇²u`,
///    walls and dummies taking part with zero velocity: no slip);
/// 2. the collision model, if on;
/// 3. number density `n*` (Eq. (9)) and free-surface detection (NPCD or number density);
/// 4. the pressure Poisson equation, Eq. (13), for fluid and wall particles that are not on the
///    surface (surface: `P = 0`), assembled in CSR in parallel and solved with CG (λ0, symmetric)
///    or BiCGSTAB (per-particle λ), warm-started from the last pressure;
/// 5. the corrected pressure gradient, Eq. (14) with `P̂_i` the neighbourhood minimum (Eq. (10)
///    where its matrix is ill-conditioned), and the corrections of Eqs. (15) and (16).
///
/// All particles share one cell list (rebuilt at `r` and at `r*`), sorted by cell with every
/// field; the step loop reuses its buffers.
pub struct MpsSolver<const D: usize, W = StandardWeight<f64>, B = WallAndDummy>
where
    W: MpsWeight<f64>,
    B: MpsBoundary<D>,
{
    params: MpsParameters<D>,
    operators: MpsOperators<W, D>,
    boundary: B,
    particles: ParticleSet<f64, D>,
    fields: Fields<D>,
    search: CellList<f64, D>,
    unknown: Vec<u32>,
    /// Particle of each unknown, and each unknown's row size (assembly buffers).
    row_particle: Vec<usize>,
    row_size: Vec<usize>,
    matrix: CsrMatrix,
    rhs: Vec<f64>,
    solution: Vec<f64>,
    pressure_solver: PressureSolver,
    time: f64,
    steps: u64,
    dt: f64,
    info: MpsStepInfo,
    /// Imposed motions of solid bodies (none unless [`MpsSolver::set_motion`] was called).
    motions: Vec<Box<dyn Motion<f64, D>>>,
    /// Displacement and velocity of each motion at the current step (a reused buffer).
    motion_frames: Vec<(Vector<f64, D>, Vector<f64, D>)>,
    escaped: usize,
    /// Cells behind the wall layer of the fixed solids (`params.wall_guard`).
    wall_guard: Option<WallGuard<f64, D>>,
    /// Guards that tripped under `GuardAction::Warn` (the first 100).
    warnings: Vec<String>,
    /// The walls' geometric surface, for the wall collision (none unless
    /// [`MpsSolver::with_wall_surface`] was called).
    wall_surface: Option<Box<dyn WallSurface<D>>>,
    /// No step passes this time ([`MpsSolver::set_end_time`]).
    end_time: Option<f64>,
}

impl<const D: usize> MpsSolver<D> {
    /// A solver with the weight of Eq. (8) and the paper's wall + dummy particles.
    pub fn new(particles: ParticleSet<f64, D>, params: MpsParameters<D>) -> Result<Self, MpsError> {
        params.validate()?;
        let weight = StandardWeight::new(params.effective_radius())?;
        Self::with_weight_and_boundary(particles, params, weight, WallAndDummy)
    }
}

impl<const D: usize, W: MpsWeight<f64>, B: MpsBoundary<D>> MpsSolver<D, W, B> {
    /// A solver with any weight function and wall model. The weight's effective radius must be
    /// `params.effective_radius()`.
    pub fn with_weight_and_boundary(
        mut particles: ParticleSet<f64, D>,
        params: MpsParameters<D>,
        weight: W,
        boundary: B,
    ) -> Result<Self, MpsError> {
        params.validate()?;
        let re = params.effective_radius();
        if (weight.effective_radius() - re).abs() > 1e-9 * re {
            return Err(MpsError::Parameter(
                meshfree_core::ParameterError::Invalid {
                    name: "weight effective radius",
                    value: weight.effective_radius(),
                    expected: "the effective radius re_over_l0 · l0 of the parameters",
                },
            ));
        }
        if particles.count_of(ParticleKind::Fluid) == 0 {
            return Err(MpsError::NoFluid);
        }
        for i in 0..particles.len() {
            let kind = particles.kinds()[i];
            if kind == ParticleKind::Boundary {
                return Err(MpsError::InvalidParticle {
                    particle: particles.ids()[i],
                    reason: "kind `boundary` is SPH's; MPS solids are `wall` or `dummy`".into(),
                });
            }
            if !particles.positions()[i].iter().all(|c| c.is_finite())
                || !particles.velocities()[i].iter().all(|c| c.is_finite())
            {
                return Err(MpsError::InvalidParticle {
                    particle: particles.ids()[i],
                    reason: "non-finite position or velocity".into(),
                });
            }
        }
        let operators = MpsOperators::new(weight, params.l0)?;
        let search = CellList::with_subdivision(params.domain_min, params.domain_max, re, 2)
            .map_err(MpsError::Neighbour)?;
        let n = particles.len();
        let rho = params.rho;
        particles.densities_mut().iter_mut().for_each(|d| *d = rho);
        let mut solver = Self {
            fields: Fields {
                number_density: vec![0.0; n],
                surface: vec![false; n],
                velocity_change: vec![Vector::zeros(); n],
                ..Fields::default()
            },
            params,
            operators,
            boundary,
            particles,
            search,
            unknown: Vec::with_capacity(n),
            row_particle: Vec::with_capacity(n),
            row_size: Vec::with_capacity(n),
            matrix: CsrMatrix::default(),
            rhs: Vec::with_capacity(n),
            solution: Vec::with_capacity(n),
            pressure_solver: PressureSolver::default(),
            time: 0.0,
            steps: 0,
            dt: 0.0,
            info: MpsStepInfo::default(),
            motions: Vec::new(),
            motion_frames: Vec::new(),
            escaped: 0,
            wall_guard: None,
            warnings: Vec::new(),
            wall_surface: None,
            end_time: None,
        };
        solver.build_wall_guard();
        solver.refresh_neighbours()?;
        solver.detect_surface();
        Ok(solver)
    }

    /// Makes the collision model (step 2, [`MpsParameters::collision`]) act on the walls'
    /// geometric surface as well as on wall particles: a fluid particle nearer to a fixed wall
    /// surface than the collision distance less half a spacing (the distance at which it
    /// would collide with the wall's first particle layer, half a spacing behind the surface)
    /// and approaching it loses its approaching velocity with the collision's restitution.
    ///
    /// Why: wall particles on a simple cubic lattice leave a hole of clearance `l0/√2` at the
    /// centre of every square of four, and the pair collision, along the lines between
    /// particle centres, has no component along the hole's axis once a particle sits in it. At
    /// l0 = 0.05 m the Kleefsman box is three particles tall and wall on every side: a fluid
    /// particle pushed into such a hole at the impact crept through the box along it (t =
    /// 0.56–1.06 s) until it reached the dummy layers (docs/validation.md). The surface knows
    /// where the wall is whatever the lattice, so no hole lets a particle through.
    pub fn with_wall_surface(mut self, surface: impl WallSurface<D> + 'static) -> Self {
        self.wall_surface = Some(Box::new(surface));
        self
    }

    /// Makes no step pass `end` (s): the step that would is shortened to land on it exactly
    /// (a shortened step is exempt from `dt_min`). `None` (the default) lets steps run past
    /// any time.
    pub fn set_end_time(&mut self, end: Option<f64>) {
        self.end_time = end;
    }

    /// The particles, in the solver's current (cell-sorted) order.
    pub fn particles(&self) -> &ParticleSet<f64, D> {
        &self.particles
    }

    /// The parameters.
    pub fn parameters(&self) -> &MpsParameters<D> {
        &self.params
    }

    /// The operators (weight, n0, λ0).
    pub fn operators(&self) -> &MpsOperators<W, D> {
        &self.operators
    }

    /// The neighbour search over all particles (radius `r_e`), valid after any step.
    pub fn neighbour_search(&self) -> &CellList<f64, D> {
        &self.search
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The last time step (s).
    pub fn last_dt(&self) -> f64 {
        self.dt
    }

    /// What the last step's pressure solve and surface detection did.
    pub fn last_step_info(&self) -> MpsStepInfo {
        self.info
    }

    /// The pressure system of the last step, Eq. (13) negated (`A p = b` with `A` positive
    /// definite), over its unknowns: fluid and wall particles off the surface, in particle order.
    pub fn last_pressure_system(&self) -> (&CsrMatrix, &[f64]) {
        (&self.matrix, &self.rhs)
    }

    /// Number density of each particle at the last evaluation (`r*` of the last step).
    pub fn number_densities(&self) -> &[f64] {
        &self.fields.number_density
    }

    /// Free-surface flags of the last detection.
    pub fn surface_flags(&self) -> &[bool] {
        &self.fields.surface
    }

    /// Kinetic energy of the fluid, `Σ m v² / 2`.
    pub fn kinetic_energy(&self) -> f64 {
        let p = &self.particles;
        (0..p.len())
            .filter(|&i| p.kinds()[i].is_fluid())
            .map(|i| 0.5 * p.masses()[i] * p.velocities()[i].norm_squared())
            .sum()
    }

    /// Makes the solid (wall and dummy) particles with the given ids follow `motion` (a gate, a
    /// piston…): their position becomes `x(0) + motion.displacement(t)` and their velocity
    /// `motion.velocity(t)`, set at the start of every step for its end time, so the pressure
    /// equation sees the walls where they will be. Returns how many particles move.
    ///
    /// Errors if an id is unknown, not a solid particle, or already moving. A scene without
    /// motions pays nothing.
    pub fn set_motion(
        &mut self,
        ids: &[u32],
        motion: impl Motion<f64, D> + 'static,
    ) -> Result<usize, MpsError> {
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
        .map_err(|(particle, reason)| MpsError::InvalidParticle {
            particle,
            reason: reason.to_string(),
        })?;
        self.motions.push(Box::new(motion));
        self.apply_motion(self.time);
        self.build_wall_guard();
        Ok(ids.len())
    }

    /// The wall guard of the fixed solids (moving ones are left out: their cells move).
    fn build_wall_guard(&mut self) {
        self.wall_guard = None;
        if !self.params.wall_guard {
            return;
        }
        let p = &self.particles;
        let fixed: Vec<Vector<f64, D>> = (0..p.len())
            .filter(|&i| {
                p.kinds()[i].is_solid() && self.fields.body.get(i).is_none_or(|&b| b == NO_BODY)
            })
            .map(|i| p.positions()[i])
            .collect();
        self.wall_guard = WallGuard::new(&fixed, self.params.l0);
    }

    /// Warnings of guards that tripped under [`GuardAction::Warn`](meshfree_core::guard::GuardAction::Warn)
    /// (at most 100 are kept).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The number-density and wall guards over the fluid after a step.
    fn check_guards(&mut self) -> Result<(), MpsError> {
        let limit = self.params.number_density_limit;
        if limit.is_none() && self.wall_guard.is_none() {
            return Ok(());
        }
        let n0 = self.operators.n0();
        let p = &self.particles;
        let (density, surface) = (&self.fields.number_density, &self.fields.surface);
        let guard = self.wall_guard.as_ref();
        let GuardScan { worst, crossed } = (0..p.len())
            .into_par_iter()
            .with_min_len(4096)
            .filter(|&i| p.kinds()[i].is_fluid())
            .map(|i| {
                let compression = if surface[i] {
                    0.0
                } else {
                    density[i] / n0 - 1.0
                };
                GuardScan::of(
                    i,
                    compression,
                    guard.is_some_and(|g| g.penetrated(&p.positions()[i])),
                )
            })
            .reduce(GuardScan::none, GuardScan::merge);
        let (step, time) = (self.steps + 1, self.time);
        let tripped = if let Some(i) = crossed {
            Some(MpsError::WallPenetration {
                step,
                time,
                particle: p.ids()[i],
                position: p.positions()[i].iter().copied().collect(),
            })
        } else {
            match limit {
                Some(limit) if worst.0 > limit => Some(MpsError::NumberDensityRunaway {
                    step,
                    time,
                    particle: p.ids()[worst.1],
                    compression: worst.0,
                    limit,
                }),
                _ => None,
            }
        };
        self.params.guard_action.handle(tripped, &mut self.warnings)
    }

    /// Puts every moving solid where its motion says it is at time `t`.
    fn apply_motion(&mut self, t: f64) {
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
        let p = self.particles.split_mut();
        p.position
            .par_iter_mut()
            .zip(p.velocity.par_iter_mut())
            .zip(self.fields.body.par_iter())
            .zip(self.fields.origin.par_iter())
            .for_each(|(((x, v), &body), origin)| {
                if body != NO_BODY {
                    let (displacement, velocity) = frames[body as usize];
                    *x = origin + displacement;
                    *v = velocity;
                }
            });
    }

    /// Fluid particles removed because they left the domain (with
    /// [`MpsParameters::remove_escaped`]).
    pub fn escaped(&self) -> usize {
        self.escaped
    }

    /// Moves the particles outside the domain to the end, stably, and drops them. Solids never
    /// leave (they are fixed or follow a motion inside the domain). A rare event, so it may
    /// allocate.
    fn remove_outside_domain(&mut self) {
        let (lo, hi) = (self.params.domain_min, self.params.domain_max);
        let inside = |x: &Vector<f64, D>| (0..D).all(|k| x[k] >= lo[k] && x[k] <= hi[k]);
        let positions = self.particles.positions();
        let (mut kept, removed): (Vec<u32>, Vec<u32>) =
            (0..positions.len() as u32).partition(|&i| inside(&positions[i as usize]));
        let n = kept.len();
        self.escaped += removed.len();
        kept.extend(removed);
        let perm = Permutation::from_order(kept).expect("a partition of 0..n is a permutation");
        self.particles.reorder(&perm);
        self.fields.reorder(&perm);
        self.particles.truncate(n);
        let f = &mut self.fields;
        f.number_density.truncate(n);
        f.surface.truncate(n);
        f.velocity_change.truncate(n);
        f.body.truncate(n.min(f.body.len()));
        f.origin.truncate(n.min(f.origin.len()));
    }

    fn refresh_neighbours(&mut self) -> Result<(), MpsError> {
        loop {
            match self.search.update(self.particles.positions()) {
                Ok(perm) => {
                    self.particles.reorder(perm);
                    self.fields.reorder(perm);
                    return Ok(());
                }
                Err(NeighbourError::OutsideGrid { .. }) if self.params.remove_escaped => {
                    self.remove_outside_domain();
                    if self.particles.count_of(ParticleKind::Fluid) == 0 {
                        return Err(MpsError::NoFluid);
                    }
                }
                Err(NeighbourError::OutsideGrid {
                    count,
                    first_index,
                    position,
                }) => {
                    return Err(MpsError::Escaped {
                        step: self.steps + 1,
                        time: self.time,
                        count,
                        particle: self.particles.ids()[first_index],
                        position,
                    })
                }
                Err(NeighbourError::NonFinitePosition { index }) => {
                    return Err(MpsError::NonFinite {
                        step: self.steps + 1,
                        time: self.time,
                        particle: self.particles.ids()[index],
                        quantity: "position",
                    })
                }
                Err(e) => return Err(MpsError::Neighbour(e)),
            }
        }
    }

    fn time_step(&self) -> f64 {
        match self.params.time_step {
            TimeStep::Fixed(dt) => dt,
            TimeStep::Cfl { cfl, max_dt } => {
                let p = &self.particles;
                let fastest = (0..p.len())
                    .into_par_iter()
                    .filter(|&i| p.kinds()[i].is_fluid())
                    .map(|i| p.velocities()[i].norm())
                    .reduce(|| 0.0, f64::max);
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
    /// (the collision model and Eq. (16), `r^{n+1} = r* + Δt (u^{n+1} − u*)`).
    fn apply_velocity_change(&mut self, dt: f64, advect: bool) {
        let p = self.particles.split_mut();
        p.position
            .par_iter_mut()
            .zip(p.velocity.par_iter_mut())
            .zip(self.fields.velocity_change.par_iter())
            .zip(p.kind.par_iter())
            .with_min_len(1024)
            .for_each(|(((x, v), dv), kind)| {
                if kind.is_fluid() {
                    *v += dv;
                    *x += if advect { *v * dt } else { dv * dt };
                }
            });
    }

    /// Step 1: `Δu = Δt (ν ∇²u + g)` with the Laplacian of Eq. (11) over every neighbour.
    fn viscous_and_gravity(&mut self, dt: f64) {
        let p = &self.particles;
        let (positions, velocities, kinds) = (p.positions(), p.velocities(), p.kinds());
        let (nu, gravity, search, ops) = (
            self.params.nu,
            self.params.gravity,
            &self.search,
            &self.operators,
        );
        let laplacian = 2.0 * D as f64 / (ops.lambda0() * ops.n0());
        self.fields
            .velocity_change
            .par_iter_mut()
            .enumerate()
            .with_min_len(256)
            .for_each(|(i, dv)| {
                if !kinds[i].is_fluid() {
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
    /// a fixed solid takes none).
    fn collisions(&mut self, collision: Collision) {
        let distance = collision.distance * self.params.l0;
        let e = collision.restitution;
        let p = &self.particles;
        let (positions, velocities, kinds, masses) =
            (p.positions(), p.velocities(), p.kinds(), p.masses());
        let search = &self.search;
        let surface = self.wall_surface.as_deref();
        let surface_reach = distance - 0.5 * self.params.l0;
        self.fields
            .velocity_change
            .par_iter_mut()
            .enumerate()
            .with_min_len(256)
            .for_each(|(i, dv)| {
                *dv = Vector::zeros();
                if !kinds[i].is_fluid() {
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
                search.for_each_neighbour(positions, i, |nb| {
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

    /// Step 3: number density (Eq. (9)) of fluid and pressure-solving solids, and the
    /// free-surface flags.
    fn detect_surface(&mut self) {
        let p = &self.particles;
        let (positions, kinds) = (p.positions(), p.kinds());
        let (search, ops, boundary) = (&self.search, &self.operators, self.boundary);
        let (n0, l0) = (ops.n0(), self.params.l0);
        let rule = self.params.free_surface;
        self.fields
            .number_density
            .par_iter_mut()
            .zip(self.fields.surface.par_iter_mut())
            .enumerate()
            .with_min_len(256)
            .for_each(|(i, (n, surface))| {
                if !boundary.solves_pressure(kinds[i]) {
                    *n = 0.0;
                    *surface = false;
                    return;
                }
                *n = ops.number_density(search, positions, i, |_| true);
                *surface = match rule {
                    FreeSurface::NumberDensity { beta } => *n < beta * n0,
                    FreeSurface::Npcd {
                        beta,
                        centroid_threshold,
                        min_neighbours,
                    } => {
                        *n < beta * n0 && {
                            let (deviation, count) =
                                ops.centroid_deviation(search, positions, i, |_| true);
                            count < min_neighbours || deviation > centroid_threshold * l0
                        }
                    }
                };
            });
    }

    /// Step 4: assembles Eq. (13) (negated, so that the matrix is positive definite) for the
    /// unknowns and solves it.
    fn solve_pressure(&mut self, dt: f64) -> Result<SolveReport, MpsError> {
        let p = &self.particles;
        let (positions, kinds) = (p.positions(), p.kinds());
        let n = p.len();
        let boundary = self.boundary;
        let surface = &self.fields.surface;

        // Unknown numbering: fluid and wall particles off the surface.
        self.unknown.clear();
        let mut count = 0u32;
        for i in 0..n {
            if boundary.solves_pressure(kinds[i]) && !surface[i] {
                self.unknown.push(count);
                count += 1;
            } else {
                self.unknown.push(NOT_UNKNOWN);
            }
        }
        let m = count as usize;
        let unknown = &self.unknown;
        let (search, ops) = (&self.search, &self.operators);
        let rho_dt2 = self.params.rho / (dt * dt);
        let lambda_rule = self.params.lambda;
        let n0 = ops.n0();
        // With α_c = 0 a cluster of fluid that touches no surface particle would make the
        // matrix singular; the smallest compressibility that keeps it definite is used then.
        let base = 2.0 * D as f64 / (ops.lambda0() * n0);
        let shift = if self.params.compressibility > 0.0 {
            self.params.compressibility * rho_dt2
        } else {
            1e-10 * base * n0
        };

        if self.params.surface_pressure == SurfacePressure::HalfSpacingHydrostatic {
            let g = self.params.gravity.norm();
            let up = if g > 0.0 {
                -self.params.gravity / g
            } else {
                Vector::zeros()
            };
            let scale = self.params.rho * g * 0.5 * self.params.l0;
            let values = &mut self.fields.surface_pressure;
            values.resize(n, 0.0);
            values
                .par_iter_mut()
                .enumerate()
                .with_min_len(1024)
                .for_each(|(i, value)| {
                    *value = 0.0;
                    // The free surface is the fluid's: a dry wall particle stays at zero.
                    if !surface[i] || !kinds[i].is_fluid() {
                        return;
                    }
                    // The outward normal points away from the neighbourhood's centroid.
                    if let Some((inward, _)) = ops.centroid_offset(search, positions, i, |_| true) {
                        let norm = inward.norm();
                        if norm > 0.0 {
                            *value = scale * (-inward.dot(&up) / norm).max(0.0);
                        }
                    }
                });
        }
        let surface_values = &self.fields.surface_pressure;

        // Row sizes: the unknown neighbours plus the diagonal.
        self.row_particle.clear();
        self.row_particle
            .extend((0..n).filter(|&i| unknown[i] != NOT_UNKNOWN));
        let row_of = &self.row_particle;
        self.row_size.clear();
        self.row_size.resize(m, 0);
        self.row_size
            .par_iter_mut()
            .enumerate()
            .with_min_len(256)
            .for_each(|(r, size)| {
                let i = row_of[r];
                let mut count = 1;
                search.for_each_neighbour(positions, i, |nb| {
                    if unknown[nb.index] != NOT_UNKNOWN && ops.weight().value(nb.distance) > 0.0 {
                        count += 1;
                    }
                });
                *size = count;
            });
        let matrix = &mut self.matrix;
        matrix.row_start.clear();
        matrix.row_start.push(0);
        let mut total = 0;
        for &s in &self.row_size {
            total += s;
            matrix.row_start.push(total);
        }
        matrix.column.resize(total, 0);
        matrix.value.resize(total, 0.0);
        self.rhs.resize(m, 0.0);
        let row_start = &matrix.row_start;
        let number_density = &self.fields.number_density;
        let gamma = self.params.relaxation;
        let (rho, gravity) = (self.params.rho, self.params.gravity);
        let source = self.params.source;
        let velocities = self.particles.velocities();
        let fill = |r: usize, columns: &mut [u32], values: &mut [f64], b: &mut f64| {
            let i = row_of[r];
            let coefficient = match lambda_rule {
                LaplacianLambda::Initial => base,
                LaplacianLambda::PerParticle => {
                    let lambda =
                        ops.lambda(search, positions, i, |j| boundary.solves_pressure(kinds[j]));
                    2.0 * D as f64 / (lambda * n0)
                }
            };
            let mut k = 1;
            let mut diagonal = shift;
            let mut known = 0.0;
            search.for_each_neighbour(positions, i, |nb| {
                let j = nb.index;
                if !boundary.solves_pressure(kinds[j]) {
                    if boundary.extrapolates_hydrostatic(kinds[j]) {
                        // c w (P_j − P_i) with P_j − P_i = ρ g·(r_j − r_i), r_j − r_i = −offset.
                        let w = ops.weight().value(nb.distance);
                        known += coefficient * w * rho * gravity.dot(&(-nb.offset));
                    }
                    return;
                }
                let a = coefficient * ops.weight().value(nb.distance);
                if a <= 0.0 {
                    return;
                }
                diagonal += a;
                if unknown[j] != NOT_UNKNOWN {
                    columns[k] = unknown[j];
                    values[k] = -a;
                    k += 1;
                } else if let Some(&value) = surface_values.get(j) {
                    // A surface neighbour's known pressure moves to the right-hand side.
                    known += a * value;
                }
            });
            columns[0] = r as u32;
            values[0] = diagonal;
            // Sorted columns: IC(0) and the diagonal lookup rely on them.
            sort_row(columns, values);
            let compression = (number_density[i] - n0) / n0;
            let rate = || ops.number_density_rate(search, positions, velocities, i, |_| true);
            *b = known
                + match source {
                    SourceTerm::NumberDensity => gamma * rho_dt2 * compression,
                    SourceTerm::HigherOrder => rho / (n0 * dt) * rate(),
                    SourceTerm::ErrorCompensating => {
                        let rate = rate();
                        let rate_weight = (dt * rate / n0).abs();
                        rho / (n0 * dt) * rate * (1.0 + compression.abs())
                            + rate_weight * rho_dt2 * compression
                    }
                };
        };
        if m > 0 {
            for_each_row_mut(
                row_start,
                0,
                &mut matrix.column,
                &mut matrix.value,
                &mut self.rhs[..m],
                &fill,
            );
        }

        // Warm start from the last pressures.
        self.solution.clear();
        let pressures = self.particles.pressures();
        self.solution.extend(row_of.iter().map(|&i| pressures[i]));
        let method = match self.params.lambda {
            LaplacianLambda::Initial => Method::ConjugateGradient,
            LaplacianLambda::PerParticle => Method::BiCgStab,
        };
        let settings = SolveSettings {
            method,
            preconditioner: self.params.preconditioner,
            tolerance: self.params.tolerance,
            max_iterations: self.params.max_iterations,
        };
        let report =
            self.pressure_solver
                .solve(&self.matrix, &self.rhs, &mut self.solution, settings);
        if !report.converged || !report.residual.is_finite() {
            return Err(MpsError::PressureSolveFailed {
                step: self.steps + 1,
                time: self.time,
                iterations: report.iterations,
                residual: report.residual,
                tolerance: self.params.tolerance,
            });
        }
        let solution = &self.solution;
        let unknown = &self.unknown;
        let clamp = self.params.clamp_negative_pressure;
        let surface_values = &self.fields.surface_pressure;
        self.particles
            .pressures_mut()
            .par_iter_mut()
            .enumerate()
            .with_min_len(1024)
            .for_each(|(i, pressure)| {
                let solved = if unknown[i] != NOT_UNKNOWN {
                    solution[unknown[i] as usize]
                } else {
                    surface_values.get(i).copied().unwrap_or(0.0)
                };
                *pressure = if clamp { solved.max(0.0) } else { solved };
            });
        self.info.unknowns = m;
        Ok(report)
    }

    /// Step 5: `Δu = −(Δt/ρ) ∇P` with Eq. (14) (Eq. (10) where its matrix is ill-conditioned),
    /// `P̂_i` the minimum pressure over the neighbourhood.
    fn pressure_gradient(&mut self, dt: f64) {
        let p = &self.particles;
        let (positions, kinds, pressures) = (p.positions(), p.kinds(), p.pressures());
        let (search, ops, boundary) = (&self.search, &self.operators, self.boundary);
        let scale = dt / self.params.rho;
        let with_pressure = |j: usize| boundary.solves_pressure(kinds[j]);
        let rule = self.params.pressure_gradient;
        if rule == PressureGradient::Symmetric {
            // CMPS needs every neighbour's P̂ as well as the particle's own.
            let minimum = &mut self.fields.minimum_pressure;
            minimum.resize(p.len(), 0.0);
            minimum
                .par_iter_mut()
                .enumerate()
                .with_min_len(1024)
                .for_each(|(i, m)| {
                    *m = ops.neighbourhood_minimum(search, positions, pressures, i, with_pressure);
                });
        }
        let minima = &self.fields.minimum_pressure;
        self.fields
            .velocity_change
            .par_iter_mut()
            .enumerate()
            .with_min_len(256)
            .for_each(|(i, dv)| {
                if !kinds[i].is_fluid() {
                    *dv = Vector::zeros();
                    return;
                }
                let gradient = match rule {
                    PressureGradient::Symmetric => ops.symmetric_gradient(
                        search,
                        positions,
                        pressures,
                        minima,
                        i,
                        with_pressure,
                    ),
                    PressureGradient::Corrected => {
                        let minimum = ops.neighbourhood_minimum(
                            search,
                            positions,
                            pressures,
                            i,
                            with_pressure,
                        );
                        ops.corrected_gradient(
                            search,
                            positions,
                            pressures,
                            i,
                            minimum,
                            with_pressure,
                        )
                        .unwrap_or_else(|| {
                            ops.gradient(search, positions, pressures, i, minimum, with_pressure)
                        })
                    }
                };
                *dv = -gradient * scale;
            });
    }

    fn check_state(&self) -> Result<(), MpsError> {
        let p = &self.particles;
        let bad = (0..p.len()).into_par_iter().find_first(|&i| {
            !(p.positions()[i].iter().all(|c| c.is_finite())
                && p.velocities()[i].iter().all(|c| c.is_finite())
                && p.pressures()[i].is_finite())
        });
        match bad {
            None => Ok(()),
            Some(i) => Err(MpsError::NonFinite {
                step: self.steps + 1,
                time: self.time,
                particle: p.ids()[i],
                quantity: if !p.pressures()[i].is_finite() {
                    "pressure"
                } else {
                    "velocity or position"
                },
            }),
        }
    }

    /// Advances one time step.
    pub fn step(&mut self) -> Result<StepReport<f64>, MpsError> {
        let dt = self.time_step();
        let cfl_rule = matches!(self.params.time_step, TimeStep::Cfl { .. });
        if !(dt.is_finite() && (dt >= self.params.dt_min || !cfl_rule)) {
            return Err(MpsError::TimeStepCollapsed {
                step: self.steps + 1,
                time: self.time,
                dt,
                dt_min: self.params.dt_min,
            });
        }
        let (dt, landing) = match self.end_time {
            Some(end) if end > self.time && self.time + dt >= end => (end - self.time, Some(end)),
            _ => (dt, None),
        };
        self.apply_motion(self.time + dt);
        self.refresh_neighbours()?;
        self.viscous_and_gravity(dt);
        self.apply_velocity_change(dt, true);
        if let Some(collision) = self.params.collision {
            self.collisions(collision);
            self.apply_velocity_change(dt, false);
        }
        self.refresh_neighbours()?;
        self.detect_surface();
        let report = self.solve_pressure(dt)?;
        self.pressure_gradient(dt);
        self.apply_velocity_change(dt, false);
        self.check_state()?;
        self.check_guards()?;
        self.info = MpsStepInfo {
            iterations: report.iterations,
            residual: report.residual,
            surface_particles: self.fields.surface.iter().filter(|&&s| s).count(),
            unknowns: self.info.unknowns,
            fell_back_to_jacobi: report.fell_back_to_jacobi,
        };
        self.steps += 1;
        self.time = landing.unwrap_or(self.time + dt);
        self.dt = dt;
        Ok(StepReport {
            step: self.steps,
            time: self.time,
            dt,
        })
    }
}

/// Sorts a CSR row by column (insertion sort: rows hold a few dozen entries).
fn sort_row(columns: &mut [u32], values: &mut [f64]) {
    for a in 1..columns.len() {
        let (c, v) = (columns[a], values[a]);
        let mut b = a;
        while b > 0 && columns[b - 1] > c {
            columns[b] = columns[b - 1];
            values[b] = values[b - 1];
            b -= 1;
        }
        columns[b] = c;
        values[b] = v;
    }
}

/// The CPU backend of MPS: builds an [`MpsSolver`] with the weight of Eq. (8) and wall + dummy
/// particles from a particle set and [`MpsParameters`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MpsCpuBackend;

impl<const D: usize> meshfree_core::Backend<f64, D, MpsParameters<D>> for MpsCpuBackend {
    type Solver = MpsSolver<D>;
    type Error = MpsError;

    fn name(&self) -> &str {
        "cpu"
    }

    fn build(
        &self,
        particles: ParticleSet<f64, D>,
        setup: &MpsParameters<D>,
    ) -> Result<MpsSolver<D>, MpsError> {
        MpsSolver::new(particles, setup.clone())
    }
}

/// The probe context is over all particles, through the solver's cell list (radius `r_e`); it
/// carries the solver itself.
impl<const D: usize, W: MpsWeight<f64> + 'static, B: MpsBoundary<D> + 'static> Solver<f64, D>
    for MpsSolver<D, W, B>
{
    type Error = MpsError;

    fn name(&self) -> &str {
        "MPS (CPU)"
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn steps(&self) -> u64 {
        self.steps
    }

    fn step(&mut self) -> Result<StepReport<f64>, MpsError> {
        MpsSolver::step(self)
    }

    fn read_state(&mut self, out: &mut ParticleSet<f64, D>) -> Result<(), MpsError> {
        out.clone_from(&self.particles);
        Ok(())
    }

    fn probe_context(&mut self) -> Result<ProbeContext<'_, f64, D>, MpsError> {
        let this: &Self = self;
        Ok(ProbeContext::new(this.time, &this.particles, &this.search).with_solver(this))
    }

    fn set_end_time(&mut self, end: Option<f64>) {
        MpsSolver::set_end_time(self, end)
    }

    fn escaped(&self) -> usize {
        self.escaped
    }

    fn warnings(&self) -> &[String] {
        &self.warnings
    }

    fn checkpoint(&mut self) -> Option<&mut dyn Checkpoint> {
        Some(self)
    }
}

/// The state that carries from step to step: the particles in memory order (their pressures
/// warm-start the next solve), the number density and free-surface flags, the moving solids'
/// bodies and origins, the clock and counters. The cell list is rebuilt at the start of every
/// step from the positions, so a restored run takes the same steps bit for bit.
impl<const D: usize, W: MpsWeight<f64>, B: MpsBoundary<D>> Checkpoint for MpsSolver<D, W, B> {
    fn save_state(&mut self, record: &mut StateRecord) -> Result<(), StateError> {
        record.put_solver("mps");
        record.put_particles("particles", &self.particles);
        record.put_f64("time", self.time);
        record.put_f64("dt", self.dt);
        record.put_u64("steps", self.steps);
        record.put_u64("escaped", self.escaped as u64);
        record.put_lines("warnings", &self.warnings);
        let f = &self.fields;
        record.put_f64s("number_density", f.number_density.clone());
        record.put_bytes("surface", f.surface.iter().map(|&s| s as u8).collect());
        if !f.body.is_empty() {
            record.put_u32s("body", f.body.clone());
            record.put_vectors("origin", &f.origin);
        }
        Ok(())
    }

    fn restore_state(&mut self, record: &StateRecord) -> Result<(), StateError> {
        record.expect_solver("mps")?;
        let particles: ParticleSet<f64, D> = record.particles("particles")?;
        let n = particles.len();
        let solid_ids = |p: &ParticleSet<f64, D>| {
            let mut ids: Vec<u32> = (0..p.len())
                .filter(|&i| p.kinds()[i].is_solid())
                .map(|i| p.ids()[i])
                .collect();
            ids.sort_unstable();
            ids
        };
        if n > self.particles.len() || solid_ids(&particles) != solid_ids(&self.particles) {
            return Err(StateError::Mismatch {
                reason: format!(
                    "{n} particles saved, {} here, or other solids",
                    self.particles.len()
                ),
            });
        }
        let number_density = record.f64s("number_density")?;
        state::check_length("number_density", n, number_density.len())?;
        let surface = record.bytes("surface")?;
        state::check_length("surface", n, surface.len())?;
        let f = &mut self.fields;
        f.number_density.clear();
        f.number_density.extend_from_slice(number_density);
        f.surface.clear();
        f.surface.extend(surface.iter().map(|&s| s != 0));
        f.velocity_change.clear();
        f.velocity_change.resize(n, Vector::zeros());
        if !f.body.is_empty() {
            f.body = record.u32s("body")?.to_vec();
            state::check_length("body", n, f.body.len())?;
            f.origin = record.vectors("origin", n)?;
        }
        self.particles = particles;
        self.time = record.f64("time")?;
        self.dt = record.f64("dt")?;
        self.steps = record.u64("steps")?;
        self.escaped = record.u64("escaped")? as usize;
        self.warnings = record.lines("warnings")?;
        Ok(())
    }
}
