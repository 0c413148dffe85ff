//! The scene's probes, set up once for the run's method and sampled at their interval. Each
//! is a [`Probe`] that reads only the [`ProbeContext`] a solver hands it (and, for the SPH
//! force, the solver in it), so the same probes run on any solver; a user's probe joins them
//! through [`ProbeSet::push`].

use crate::dims::{project, scene_axes};
use crate::engine::SceneSphSolver;
use crate::error::SceneError;
use crate::generate::{Owner, SceneParticles};
use crate::spec::{Face, ProbeSpec, Scene, Shape};
use meshfree_boundary::interpolation::{Moments, MOMENTS_LEN};
use meshfree_core::{ParticleKind, Probe, ProbeContext, SphKernel, Vector};
use meshfree_kernels::WendlandC2;
use meshfree_probes::{
    kernel_fraction, nearest, shepard_sums, surface_moments, surface_pressure_from, surge_front,
    WaveGauge,
};

#[cfg(any(feature = "mpi", test))]
mod across;

/// A probe of a set: the scene's (which a decomposed run reads on every rank, [`across`]) or a
/// user's.
enum Entry<const D: usize> {
    Scene(SceneProbe<D>),
    Front(FrontProbe),
    User(Box<dyn Probe<f64, D>>),
}

impl<const D: usize> Entry<D> {
    fn probe(&self) -> &dyn Probe<f64, D> {
        match self {
            Self::Scene(p) => p,
            Self::Front(p) => p,
            Self::User(p) => p.as_ref(),
        }
    }

    fn probe_mut(&mut self) -> &mut dyn Probe<f64, D> {
        match self {
            Self::Scene(p) => p,
            Self::Front(p) => p,
            Self::User(p) => p.as_mut(),
        }
    }
}

/// What a scene probe measures, in the solver's coordinates.
enum Kind<const D: usize> {
    Gauge(WaveGauge<f64, D>),
    Pressure {
        /// The sensor on the face.
        position: Vector<f64, D>,
        /// The point of Eq. (16), moved into the fluid (SPH).
        shepard_point: Vector<f64, D>,
        /// `reading = "surface"`: the face's unit normal and the node's distance from it (SPH and
        /// MPS); otherwise SPH reads Eq. (16) and MPS the nearest wall particle.
        surface: Option<(Vector<f64, D>, f64)>,
    },
    Force {
        /// By particle id: whether the particle belongs to the face.
        members: Vec<bool>,
        into_solid: Vector<f64, D>,
        component: usize,
    },
}

/// How the method's particles are read.
#[derive(Clone, Debug)]
enum Reading<const D: usize> {
    /// SPH: volumes `m/ρ` and pressures of Eq. (6) from the densities, over the fluid.
    Sph {
        params: Box<meshfree_sph::SphParameters<f64, D>>,
        kernel: WendlandC2<f64, D>,
    },
    /// MPS: volumes `l0^D` of the fluid and the PPE's pressures; gauges through a smooth
    /// kernel of support `r_e` on the number density.
    Mps { l0: f64, kernel: WendlandC2<f64, D> },
}

/// One probe of a scene, a [`Probe`] with one column.
struct SceneProbe<const D: usize> {
    kind: Kind<D>,
    reading: Reading<D>,
    column: String,
}

impl<const D: usize> Probe<f64, D> for SceneProbe<D> {
    fn columns(&self) -> Vec<String> {
        vec![self.column.clone()]
    }

    /// Dry sensors read 0. A gauge reads its fractions from the top down and stops at the
    /// water; every other probe but SPH's force is the [`finish`](SceneProbe::finish) of its
    /// one part over the whole context, as a decomposed run puts the ranks' parts together.
    fn sample(&mut self, ctx: &ProbeContext<'_, f64, D>, out: &mut [f64]) {
        out[0] = match (&self.kind, &self.reading) {
            (Kind::Gauge(gauge), _) => gauge.height(|x| self.fraction(ctx, x)),
            // With the solver's own kernel where it lends one (a user's may differ from the
            // scene's Wendland C2), so a probe weights particles as the solver does.
            (Kind::Force { .. }, Reading::Sph { params, kernel }) => match ctx.kernel() {
                Some(lent) => sph_force(&self.kind, ctx, params, &lent),
                None => sph_force(&self.kind, ctx, params, kernel),
            },
            _ => {
                let mut part = [0.0; MOMENTS_LEN];
                let part = &mut part[..self.part_len()];
                self.part(ctx, part);
                self.finish(&[part])
            }
        };
    }
}

/// The surge front of a scene (`type = "front"`), the same for every method: the farthest
/// fluid particle along the solver axis `axis` (towards larger coordinates when `upper`) with
/// a fluid neighbour; NaN when no water is connected.
struct FrontProbe {
    axis: usize,
    upper: bool,
    column: String,
    /// In a decomposed run, between the two rounds of a sample: this rank's farthest reach of
    /// a fluid particle with a fluid neighbour on the rank (`across`).
    #[cfg_attr(not(any(feature = "mpi", test)), allow(dead_code))]
    own_farthest: Option<f64>,
}

impl<const D: usize> Probe<f64, D> for FrontProbe {
    fn columns(&self) -> Vec<String> {
        vec![self.column.clone()]
    }

    fn sample(&mut self, ctx: &ProbeContext<'_, f64, D>, out: &mut [f64]) {
        let p = ctx.particles;
        out[0] = surge_front(
            ctx,
            p.positions(),
            |b| p.kinds()[b].is_fluid(),
            self.axis,
            self.upper,
        )
        .unwrap_or(f64::NAN);
    }
}

/// Which particles a set of probes reads, from fewest to all.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum KindsRead {
    /// Fluid particles only (gauges, the front, SPH's pressure sensors).
    Fluid,
    /// Fluid and MPS wall particles (MPS's pressure sensors and forces).
    FluidAndWalls,
    /// Every particle (SPH's forces, a user's probe).
    All,
}

impl KindsRead {
    /// Whether a particle of `kind` is read.
    #[cfg_attr(not(feature = "mpi"), allow(dead_code))]
    pub(crate) fn includes(self, kind: ParticleKind) -> bool {
        match self {
            Self::Fluid => kind.is_fluid(),
            Self::FluidAndWalls => kind.is_fluid() || kind == ParticleKind::Wall,
            Self::All => true,
        }
    }
}

/// The probes of a run, in scene order, ready to sample, then any a user adds. `D` is the
/// scene's dimensions.
pub struct ProbeSet<const D: usize = 3> {
    probes: Vec<Entry<D>>,
    /// The particles the probes read.
    reads: KindsRead,
    /// The column range of each probe in a row.
    widths: Vec<usize>,
    columns: Vec<String>,
}

impl<const D: usize> ProbeSet<D> {
    /// Sets up the probes of `scene` for its method, on its generated particles.
    pub fn new(scene: &Scene, generated: &SceneParticles<D>) -> Result<Self, SceneError> {
        scene.check_dimensions::<D>()?;
        let axes = scene_axes::<D>();
        // The solver axis of a scene axis (validated: a 2D scene has no y face or component).
        let solver_axis = |a: usize| axes.iter().position(|&b| b == a).unwrap_or(0);
        let (lo, hi) = scene.domain_bounds();
        let (floor, top) = match &scene.tank {
            Some(t) => (t.min[2], t.max[2]),
            None => (lo[2], hi[2]),
        };
        let dp = scene.dp;
        let is_mps = scene.method == crate::spec::Method::Mps;
        let reading = if is_mps {
            let params = scene.mps_parameters_in::<D>();
            Reading::Mps {
                l0: params.l0,
                kernel: WendlandC2::new(0.5 * params.effective_radius())?,
            }
        } else {
            let params = scene.sph_parameters_in::<D>();
            Reading::Sph {
                kernel: WendlandC2::new(params.smoothing_length())?,
                params: Box::new(params),
            }
        };
        let layers = scene.boundary_layers();
        let initial = &generated.particles;
        let mut set = Self {
            reads: KindsRead::Fluid,
            probes: Vec::with_capacity(scene.probes.len()),
            widths: Vec::new(),
            columns: Vec::new(),
        };
        for (i, spec) in scene.probes.iter().enumerate() {
            let field = format!("probe[{i}]");
            let kind = match spec {
                ProbeSpec::Gauge {
                    x, y, z_min, z_max, ..
                } => {
                    let base = project([*x, *y, z_min.unwrap_or(floor)]);
                    Kind::Gauge(
                        WaveGauge::new(base, z_max.unwrap_or(top), 0.25 * dp)
                            .map_err(|e| SceneError::field(field, e.to_string()))?,
                    )
                }
                ProbeSpec::Pressure {
                    position,
                    normal,
                    offset,
                    reading,
                    ..
                } => {
                    let n = project::<D>(*normal).normalize();
                    let h = scene.sph.h_over_dp.unwrap_or(1.5) * dp;
                    let position = project(*position);
                    Kind::Pressure {
                        position,
                        shepard_point: position + n * offset.unwrap_or(h),
                        surface: (reading.as_deref() == Some("surface")).then_some((n, 0.5 * dp)),
                    }
                }
                ProbeSpec::Force {
                    solid,
                    face,
                    component,
                    ..
                } => {
                    let (axis, upper) = face.axis_and_side();
                    let k = solver_axis(axis);
                    let mut members = vec![false; generated.owner.len()];
                    let thickness = if is_mps { dp } else { layers as f64 * dp };
                    let (owner, into_solid_sign, plane, lateral) = if solid == "tank" {
                        let t = scene
                            .tank
                            .as_ref()
                            .expect("validated: the scene has a tank");
                        // The wall outside the inner box: fluid pushes it outwards.
                        let plane = if upper { t.max[axis] } else { t.min[axis] };
                        (
                            Owner::Tank,
                            if upper { 1.0 } else { -1.0 },
                            plane,
                            Some((project::<D>(t.min), project::<D>(t.max))),
                        )
                    } else {
                        let s = scene
                            .solids
                            .iter()
                            .position(|s| &s.name == solid)
                            .expect("validated: the solid exists");
                        let Shape::Cuboid { min, max } = scene.solids[s].shape else {
                            unreachable!("validated: force probes are on cuboids")
                        };
                        let plane = if upper { max[axis] } else { min[axis] };
                        (Owner::Solid(s), if upper { -1.0 } else { 1.0 }, plane, None)
                    };
                    for j in 0..initial.len() {
                        let id = initial.ids()[j] as usize;
                        if generated.owner[id] != owner {
                            continue;
                        }
                        let x = initial.positions()[j];
                        // Depth behind the face, into the solid.
                        let depth = (x[k] - plane) * into_solid_sign;
                        let in_slab = depth > 0.0 && depth < thickness;
                        // SPH: the wall's edges and corners carry part of the force the fluid
                        // exerts near them, so they count (only the fluid-side component is
                        // reported). MPS: the wall particles that tile the face's area.
                        let reach = if is_mps { 0.0 } else { thickness };
                        let in_face = lateral.is_none_or(|(a, b)| {
                            (0..D)
                                .filter(|&m| m != k)
                                .all(|m| x[m] > a[m] - reach && x[m] < b[m] + reach)
                        });
                        let kind_ok = !is_mps || initial.kinds()[j] == ParticleKind::Wall;
                        members[id] = in_slab && in_face && kind_ok;
                    }
                    let mut into_solid = Vector::zeros();
                    into_solid[k] = into_solid_sign;
                    Kind::Force {
                        members,
                        into_solid,
                        component: component.map_or(k, solver_axis),
                    }
                }
                ProbeSpec::Front { toward, .. } => {
                    let (axis, upper) = toward.unwrap_or(Face::MaxX).axis_and_side();
                    let front = FrontProbe {
                        axis: solver_axis(axis),
                        upper,
                        column: spec.column(),
                        own_farthest: None,
                    };
                    set.push_entry(Entry::Front(front), KindsRead::Fluid);
                    continue;
                }
            };
            let reads = match &kind {
                Kind::Gauge(_) => KindsRead::Fluid,
                // MPS reads the nearest wall particle's pressure; SPH the fluid's.
                Kind::Pressure { surface: None, .. } if is_mps => KindsRead::FluidAndWalls,
                Kind::Pressure { .. } => KindsRead::Fluid,
                // MPS sums its walls' pressures, SPH every solid's near the face.
                Kind::Force { .. } if is_mps => KindsRead::FluidAndWalls,
                Kind::Force { .. } => KindsRead::All,
            };
            let probe = SceneProbe {
                kind,
                reading: reading.clone(),
                column: spec.column(),
            };
            set.push_entry(Entry::Scene(probe), reads);
        }
        Ok(set)
    }

    /// Adds a probe (a user's): its columns follow those already in the set.
    pub fn push(&mut self, probe: Box<dyn Probe<f64, D>>) {
        // A probe from outside may read any particle.
        self.push_entry(Entry::User(probe), KindsRead::All);
    }

    /// Adds a probe that reads the particles `reads` says.
    fn push_entry(&mut self, probe: Entry<D>, reads: KindsRead) {
        self.reads = self.reads.max(reads);
        let columns = probe.probe().columns();
        self.widths.push(columns.len());
        self.columns.extend(columns);
        self.probes.push(probe);
    }

    /// The particles the probes read (rank 0 of a decomposed run gathers only those).
    #[cfg_attr(not(feature = "mpi"), allow(dead_code))]
    pub(crate) fn reads(&self) -> KindsRead {
        self.reads
    }

    /// Column names (`<name>_<unit>` for the scene's), one per value of a row.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// Samples every probe into `out` (one value per column).
    pub fn sample(&mut self, ctx: &ProbeContext<'_, f64, D>, out: &mut [f64]) {
        let mut at = 0;
        for (probe, &width) in self.probes.iter_mut().zip(&self.widths) {
            probe.probe_mut().sample(ctx, &mut out[at..at + width]);
            at += width;
        }
    }
}

/// SPH's force on the face's solid particles ([`meshfree_sph::force_on_solids`]).
fn sph_force<const D: usize, K: SphKernel<f64, D>>(
    probe: &Kind<D>,
    ctx: &ProbeContext<'_, f64, D>,
    params: &meshfree_sph::SphParameters<f64, D>,
    kernel: &K,
) -> f64 {
    let Kind::Force {
        members, component, ..
    } = probe
    else {
        unreachable!("called for a force probe")
    };
    let p = ctx.particles;
    // SPH solvers hold their solids first.
    let solid = p.kinds().partition_point(|k| !k.is_fluid());
    // Which walls may pull: the solver's, when the context carries a scene solver
    // (a solver that wraps one passes on its context); otherwise every wall may.
    let (tension, normals): (&[bool], &[Vector<f64, D>]) = match (
        ctx.solver::<SceneSphSolver<D>>(),
        ctx.solver::<GatheredWalls<D>>(),
    ) {
        (Some(s), _) => (s.solid_tension(), s.wall_normals()),
        (None, Some(w)) => (&w.tension, &w.normals),
        (None, None) => gpu_walls(ctx),
    };
    meshfree_sph::force_on_solids(params, kernel, tension, normals, p, solid, ctx, &|id| {
        members[id as usize]
    })[*component]
}

/// Which solids of a context may pull the fluid and their walls' normals, in the context's solid
/// order: what rank 0's context over the particles gathered from every rank of a decomposed run
/// carries for the force probe, from the ranks that own the solids (the solver is not in it).
#[derive(Clone, Debug, Default)]
pub(crate) struct GatheredWalls<const D: usize> {
    pub(crate) tension: Vec<bool>,
    pub(crate) normals: Vec<Vector<f64, D>>,
}

/// Which walls may pull and the walls' normals of the GPU engine's state (in its solid order).
#[cfg(feature = "gpu")]
fn gpu_walls<'a, const D: usize>(
    ctx: &ProbeContext<'a, f64, D>,
) -> (&'a [bool], &'a [Vector<f64, D>]) {
    ctx.solver::<crate::gpu_engine::GpuEngine>()
        .map_or((&[], &[]), |g| (&g.solid_tension, g.wall_normals::<D>()))
}

#[cfg(not(feature = "gpu"))]
fn gpu_walls<'a, const D: usize>(
    _: &ProbeContext<'a, f64, D>,
) -> (&'a [bool], &'a [Vector<f64, D>]) {
    (&[], &[])
}

impl<const D: usize> SceneProbe<D> {
    /// The filling fraction at `x` over the context's fluid ([`kernel_fraction`]): SPH's
    /// volumes `m/ρ` with the solver's kernel where it lends one, MPS's `l0^D`.
    fn fraction(&self, ctx: &ProbeContext<'_, f64, D>, x: &Vector<f64, D>) -> f64 {
        let p = ctx.particles;
        match &self.reading {
            Reading::Sph { kernel, .. } => {
                let volume = |b: usize| {
                    if p.kinds()[b].is_fluid() {
                        p.masses()[b] / p.densities()[b]
                    } else {
                        0.0
                    }
                };
                match ctx.kernel() {
                    Some(lent) => kernel_fraction(&lent, ctx, p.positions(), volume, x),
                    None => kernel_fraction(kernel, ctx, p.positions(), volume, x),
                }
            }
            Reading::Mps { l0, kernel } => {
                // The volume l0^D of a particle (written as the product, as in 3D l0 · l0 · l0).
                let volume = (0..D).fold(1.0, |v, _| v * l0);
                let fluid = |b: usize| if p.kinds()[b].is_fluid() { volume } else { 0.0 };
                kernel_fraction(kernel, ctx, p.positions(), fluid, x)
            }
        }
    }

    /// How many numbers this probe's part holds.
    fn part_len(&self) -> usize {
        match (&self.kind, &self.reading) {
            (Kind::Gauge(gauge), _) => gauge.samples(),
            (
                Kind::Pressure {
                    surface: Some(_), ..
                },
                _,
            ) => MOMENTS_LEN,
            // Eq. (16)'s two sums; MPS's nearest wall particle's distance and pressure.
            (Kind::Pressure { surface: None, .. }, _) => 2,
            (Kind::Force { .. }, _) => 1,
        }
    }

    /// The probe's part over the context's particles (one rank's own in a decomposed run):
    /// the numbers whose sum, maximum or nearest over the ranks [`finish`](Self::finish)
    /// reads. SPH's force probe has none (it is read over all the particles at once).
    fn part(&self, ctx: &ProbeContext<'_, f64, D>, out: &mut [f64]) {
        if let Kind::Gauge(gauge) = &self.kind {
            for (k, value) in out.iter_mut().enumerate() {
                *value = self.fraction(ctx, &gauge.point(k));
            }
            return;
        }
        match &self.reading {
            Reading::Sph { params, kernel } => match ctx.kernel() {
                Some(lent) => part_sph(&self.kind, ctx, params, &lent, out),
                None => part_sph(&self.kind, ctx, params, kernel, out),
            },
            Reading::Mps { l0, kernel } => part_mps(&self.kind, ctx, *l0, kernel, out),
        }
    }

    /// The value from every rank's part (dry sensors read 0, as in one process).
    fn finish(&self, parts: &[&[f64]]) -> f64 {
        let sum = |k: usize| parts.iter().fold(0.0, |s, p| s + p[k]);
        match (&self.kind, &self.reading) {
            (Kind::Gauge(gauge), _) => gauge.height_from_samples(sum),
            (
                Kind::Pressure {
                    surface: Some((normal, distance)),
                    ..
                },
                _,
            ) => {
                let mut moments = Moments::<D>::new();
                for p in parts {
                    // A surface reading's part is its MOMENTS_LEN sums (part_len).
                    if let Ok(sums) = <&[f64; MOMENTS_LEN]>::try_from(*p) {
                        moments.add_array(sums);
                    }
                }
                surface_pressure_from(&moments, normal, *distance).unwrap_or(0.0)
            }
            (Kind::Pressure { surface: None, .. }, Reading::Sph { .. }) => {
                let (weighted, weights) = (sum(0), sum(1));
                if weights > 0.0 {
                    weighted / weights
                } else {
                    0.0
                }
            }
            (Kind::Pressure { surface: None, .. }, Reading::Mps { .. }) => {
                let mut best = (f64::INFINITY, 0.0);
                for p in parts {
                    if p[0] < best.0 {
                        best = (p[0], p[1]);
                    }
                }
                best.1
            }
            (
                Kind::Force {
                    into_solid,
                    component,
                    ..
                },
                _,
            ) => (into_solid * sum(0))[*component],
        }
    }
}

/// The surface reading's part: the moments of its node (`sensor`: position on the face, unit
/// normal into the fluid, the node's distance), from `volume_pressure(b)` of the particles
/// that count.
fn surface_part<const D: usize, K: SphKernel<f64, D>>(
    kernel: &K,
    ctx: &ProbeContext<'_, f64, D>,
    volume_pressure: impl Fn(usize) -> Option<(f64, f64)>,
    (position, normal, distance): (&Vector<f64, D>, &Vector<f64, D>, f64),
    out: &mut [f64],
) {
    let sums = surface_moments(
        kernel,
        ctx,
        ctx.particles.positions(),
        volume_pressure,
        position,
        normal,
        distance,
    );
    out.copy_from_slice(&sums.to_array());
}

fn part_sph<const D: usize, K: SphKernel<f64, D>>(
    probe: &Kind<D>,
    ctx: &ProbeContext<'_, f64, D>,
    params: &meshfree_sph::SphParameters<f64, D>,
    kernel: &K,
    out: &mut [f64],
) {
    let p = ctx.particles;
    let positions = p.positions();
    let fluid = |b: usize| p.kinds()[b].is_fluid();
    match probe {
        Kind::Gauge(_) => unreachable!("a gauge's part is its fractions (SceneProbe::part)"),
        Kind::Pressure {
            position,
            surface: Some((normal, distance)),
            ..
        } => surface_part(
            kernel,
            ctx,
            |b| {
                let rho = p.densities()[b];
                fluid(b).then(|| (p.masses()[b] / rho, params.pressure(rho)))
            },
            (position, normal, *distance),
            out,
        ),
        Kind::Pressure { shepard_point, .. } => {
            out.copy_from_slice(&shepard_sums(
                kernel,
                ctx,
                positions,
                |b| fluid(b).then(|| params.pressure(p.densities()[b])),
                shepard_point,
            ));
        }
        Kind::Force { .. } => unreachable!("SPH's force probe is gathered"),
    }
}

fn part_mps<const D: usize>(
    probe: &Kind<D>,
    ctx: &ProbeContext<'_, f64, D>,
    l0: f64,
    kernel: &WendlandC2<f64, D>,
    out: &mut [f64],
) {
    let p = ctx.particles;
    // The volume l0^D of a particle and the face area l0^(D−1) it stands for.
    let volume = (0..D).fold(1.0, |v, _| v * l0);
    match probe {
        Kind::Gauge(_) => unreachable!("a gauge's part is its fractions (SceneProbe::part)"),
        Kind::Pressure {
            position,
            surface: Some((normal, distance)),
            ..
        } => surface_part(
            kernel,
            ctx,
            |b| p.kinds()[b].is_fluid().then(|| (volume, p.pressures()[b])),
            (position, normal, *distance),
            out,
        ),
        Kind::Pressure { position, .. } => {
            let near = nearest(
                ctx,
                p.positions(),
                |b| (p.kinds()[b] == ParticleKind::Wall).then(|| p.pressures()[b]),
                position,
            );
            let (distance, pressure) = near.map_or((f64::INFINITY, 0.0), |(r, _, p)| (r, p));
            out.copy_from_slice(&[distance, pressure]);
        }
        Kind::Force { members, .. } => {
            let area = (1..D).fold(1.0, |a, _| a * l0);
            out[0] = (0..p.len())
                .filter(|&b| members[p.ids()[b] as usize])
                .fold(0.0, |sum, b| sum + p.pressures()[b] * area);
        }
    }
}
