//! Particles of a scene: water and solids on one lattice of spacing `dp`, shapes tested through
//! parry3d, solids given the layers the method's boundary model asks for.

use crate::dims::{lattice_indices, lift, project, scene_axes};
use crate::error::SceneError;
use crate::spec::{Placement, Point, Scene, Shape};
use meshfree_core::{ParticleKind, ParticleSet, Vector};
use parry3d::math::{Pose, Vector as PVector};
use std::collections::{HashMap, HashSet};

/// A shape as parry3d sees it. In a 2D scene it stands out of the x–z plane by
/// [`PLANE_EXTRUSION`] on either side, so that only its outline in the plane bounds a point of
/// the plane (a disc is then a cylinder along y, parry's own axis).
struct ParryShape {
    shape: Box<dyn parry3d::shape::Shape>,
    pose: Pose,
}

/// Half the thickness of a 2D scene's shapes across the plane, m: far beyond any depth a
/// layer kind depends on.
const PLANE_EXTRUSION: f32 = 1.0e4;

impl ParryShape {
    fn new(shape: &Shape, dimensions: usize) -> Self {
        let v = |p: [f64; 3]| PVector::new(p[0] as f32, p[1] as f32, p[2] as f32);
        let planar = dimensions == 2;
        match *shape {
            Shape::Cuboid { min, max } => {
                let half = [0, 1, 2].map(|k| 0.5 * (max[k] - min[k]));
                let centre = [0, 1, 2].map(|k| 0.5 * (max[k] + min[k]));
                let mut half = v(half);
                if planar {
                    half.y = PLANE_EXTRUSION;
                }
                Self {
                    shape: Box::new(parry3d::shape::Cuboid::new(half)),
                    pose: Pose::from_translation(v(centre)),
                }
            }
            Shape::Ball { centre, radius } if planar => Self {
                shape: Box::new(parry3d::shape::Cylinder::new(
                    PLANE_EXTRUSION,
                    radius as f32,
                )),
                pose: Pose::from_translation(v(centre)),
            },
            Shape::Ball { centre, radius } => Self {
                shape: Box::new(parry3d::shape::Ball::new(radius as f32)),
                pose: Pose::from_translation(v(centre)),
            },
            Shape::Cylinder {
                base,
                radius,
                height,
            } => {
                // parry's cylinders stand along y: a quarter turn about x stands them along z.
                let centre = [base[0], base[1], base[2] + 0.5 * height];
                Self {
                    shape: Box::new(parry3d::shape::Cylinder::new(
                        0.5 * height as f32,
                        radius as f32,
                    )),
                    pose: Pose::new(
                        v(centre),
                        PVector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0),
                    ),
                }
            }
        }
    }

    /// `Some(depth below the surface)` for a point inside, `None` outside.
    fn depth(&self, x: &[f64; 3]) -> Option<f64> {
        let p = PVector::new(x[0] as f32, x[1] as f32, x[2] as f32);
        let projection = self.shape.project_point(&self.pose, p, false);
        projection
            .is_inside
            .then(|| f64::from((projection.point - p).length()))
    }
}

/// Which part of the scene a particle belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Owner {
    /// Water.
    Fluid,
    /// The tank walls.
    Tank,
    /// The solid of this index in [`Scene::solids`].
    Solid(usize),
}

/// The particles of a scene and the part each belongs to, in the solver's coordinates
/// (`(x, z)` in 2D).
#[derive(Clone, Debug)]
pub struct SceneParticles<const D: usize = 3> {
    /// Water first, then the tank walls, then the solids in scene order; densities are zero
    /// until the method sets them (see [`SceneParticles::depth_of_water_above`]).
    pub particles: ParticleSet<f64, D>,
    /// Owner of each particle, indexed by particle id.
    pub owner: Vec<Owner>,
    /// Particle spacing.
    pub dp: f64,
    /// The water as generated against the water asked for, per fluid block.
    pub water: Vec<GeneratedWater>,
    /// Top of the water column over each lattice column (its index with the vertical one
    /// zero), for hydrostatic initial states.
    column_top: HashMap<[i64; D], f64>,
    origin: Point,
    layers: usize,
}

/// One fluid block as the lattice realised it: its particles' volume (`n dp³`) and the box
/// their cells span (each particle's cell reaches half a spacing around its centre), next to
/// the block's own volume and bounds. In a 2D scene the volumes are areas (`n dp²`, m²) and
/// the bounds have `y = 0`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct GeneratedWater {
    /// Volume of the block, m³.
    pub requested_volume_m3: f64,
    /// `n dp³` of its particles, m³.
    pub realised_volume_m3: f64,
    /// The block's bounds, m.
    pub requested_min: Point,
    /// The block's bounds, m.
    pub requested_max: Point,
    /// The bounds of its particles' cells, m.
    pub realised_min: Point,
    /// The bounds of its particles' cells, m.
    pub realised_max: Point,
}

impl GeneratedWater {
    /// The largest distance between a requested and a realised face, m.
    pub fn largest_face_shift(&self) -> f64 {
        (0..3)
            .map(|k| {
                (self.realised_min[k] - self.requested_min[k])
                    .abs()
                    .max((self.realised_max[k] - self.requested_max[k]).abs())
            })
            .fold(0.0, f64::max)
    }
}

/// A cuboid's own lattice along the solver axes: `n_k = round(L_k / dp)` layers (at least one)
/// of spacing `L_k / n_k`, so that its outermost layers lie half a (local) spacing inside its
/// faces.
fn fitted_lattice<const D: usize>(lo: Point, hi: Point, dp: f64) -> ([i64; D], [f64; D]) {
    let axes = scene_axes::<D>();
    let counts = axes.map(|a| (((hi[a] - lo[a]) / dp).round() as i64).max(1));
    let spacing = std::array::from_fn(|k| (hi[axes[k]] - lo[axes[k]]) / counts[k] as f64);
    (counts, spacing)
}

/// Lattice index range covering `[a, b]` on an axis with centres at `origin + (k + ½) dp`.
fn index_range(a: f64, b: f64, origin: f64, dp: f64) -> std::ops::RangeInclusive<i64> {
    let first = ((a - origin) / dp - 0.5 - 1e-9).ceil() as i64;
    let last = ((b - origin) / dp - 0.5 + 1e-9).floor() as i64;
    first..=last
}

/// The lattice of a block that gets its own ([`fitted_lattice`] of a cuboid whose placement is
/// fitted), or `None` for a block on the scene's lattice.
fn own_lattice<const D: usize>(
    block: &crate::spec::FluidBlock,
    dp: f64,
) -> Option<([i64; D], [f64; D])> {
    match (block.placement, &block.shape) {
        (Placement::Fitted, Shape::Cuboid { min, max }) => {
            Some(fitted_lattice::<D>(*min, *max, dp))
        }
        _ => None,
    }
}

impl Scene {
    /// The side of a water particle's mean volume, `(Σ_b n_b Π_k s_bk / Σ_b n_b)^(1/D)` over
    /// the fluid blocks (`dp` for blocks on the scene lattice, and for a scene without
    /// water): MPS's `l0`. MPS holds each particle's number density at `n0` of a lattice of
    /// spacing `l0` (Eq. (13) of the reference paper), so its water takes `N l0^D` of room
    /// whatever the spacing it was laid at; with `l0 = dp` a fitted block would grow by the
    /// ratio of `dp^D` to its particles' volume (1.8 % for the Kleefsman column at dp 0.05,
    /// which raised a still tank's level by 3 cm in 0.1 s).
    pub fn mean_fluid_spacing<const D: usize>(&self) -> f64 {
        let (mut count, mut volume) = (0.0, 0.0);
        for block in &self.fluid_blocks {
            let (n, particle_volume) = match own_lattice::<D>(block, self.dp) {
                Some((counts, spacing)) => (
                    counts.iter().map(|&c| c as f64).product::<f64>(),
                    spacing.iter().product::<f64>(),
                ),
                None => {
                    let cell = self.dp.powi(D as i32);
                    (block.shape.size_inset(D, 0.0) / cell, cell)
                }
            };
            count += n;
            volume += n * particle_volume;
        }
        if count > 0.0 {
            (volume / count).powf(1.0 / D as f64)
        } else {
            self.dp
        }
    }

    /// The scene-lattice cell nearest `x` (solver axes), the index [`depth_of_water_above`]
    /// looks columns up by.
    ///
    /// [`depth_of_water_above`]: SceneParticles::depth_of_water_above
    fn lattice_cell<const D: usize>(&self, x: &Point) -> [i64; D] {
        let (axes, origin) = (scene_axes::<D>(), self.lattice_origin());
        std::array::from_fn(|k| ((x[axes[k]] - origin[axes[k]]) / self.dp - 0.5).round() as i64)
    }

    /// The lattice anchor: the tank's inner corner, or the domain's lower corner.
    fn lattice_origin(&self) -> Point {
        match &self.tank {
            Some(t) => t.min,
            None => self.domain_bounds().0,
        }
    }

    /// Generates the particles of a 3D scene: [`generate_in`](Self::generate_in)`::<3>`.
    pub fn generate(&self, layer_kinds: &[ParticleKind]) -> Result<SceneParticles, SceneError> {
        self.generate_in::<3>(layer_kinds)
    }

    /// Generates the scene's particles with `layer_kinds[k]` for solid particles `k` spacings
    /// under a surface (e.g. `[Boundary; 3]` for SPH, `[Wall, Dummy, Dummy]` for MPS), in `D`
    /// dimensions (the scene's `dimensions`, or an error).
    ///
    /// Water fills each fluid block as its [`Placement`] says; the tank gets its walls outside its inner
    /// box; each solid is filled, its particles taking the layer kind of their depth (deeper
    /// ones the last kind). Errors if water overlaps a solid.
    pub fn generate_in<const D: usize>(
        &self,
        layer_kinds: &[ParticleKind],
    ) -> Result<SceneParticles<D>, SceneError> {
        self.validate()?;
        self.check_dimensions::<D>()?;
        if layer_kinds.is_empty() {
            return Err(SceneError::field(
                "layers",
                "the boundary model asked for no layer",
            ));
        }
        let dp = self.dp;
        let axes = scene_axes::<D>();
        let origin = self.lattice_origin();
        let mass = (0..D).fold(self.fluid.rho0, |m, _| m * dp);
        let centre = |i: [i64; D]| {
            lift::<D>(&std::array::from_fn::<_, D, _>(|k| {
                origin[axes[k]] + (i[k] as f64 + 0.5) * dp
            }))
        };
        let ranges = |lo: Point, hi: Point| axes.map(|a| index_range(lo[a], hi[a], origin[a], dp));
        let solids: Vec<ParryShape> = self
            .solids
            .iter()
            .map(|s| ParryShape::new(&s.shape, D))
            .collect();
        let mut particles = ParticleSet::new();
        let mut owner = Vec::new();
        let mut taken = HashSet::new();
        let mut column_top: HashMap<[i64; D], f64> = HashMap::new();
        let mut water = Vec::with_capacity(self.fluid_blocks.len());

        let mut earlier_blocks: Vec<ParryShape> = Vec::with_capacity(self.fluid_blocks.len());
        for (b, block) in self.fluid_blocks.iter().enumerate() {
            let shape = ParryShape::new(&block.shape, D);
            let (lo, hi) = block.shape.bounds();
            // The block's own lattice (a fitted cuboid) or the scene's: the centres to fill,
            // the spacing along each solver axis and one particle's mass.
            let (centres, spacing, block_mass): (Vec<Point>, [f64; D], f64) =
                match own_lattice::<D>(block, dp) {
                    Some((counts, spacing)) => {
                        let centres = lattice_indices(counts.map(|n| 0..=n - 1))
                            .map(|i| {
                                lift::<D>(&std::array::from_fn::<_, D, _>(|k| {
                                    lo[axes[k]] + (i[k] as f64 + 0.5) * spacing[k]
                                }))
                            })
                            .collect();
                        let mass = spacing.iter().fold(self.fluid.rho0, |m, s| m * s);
                        (centres, spacing, mass)
                    }
                    None => (
                        lattice_indices(ranges(lo, hi)).map(centre).collect(),
                        [dp; D],
                        mass,
                    ),
                };
            let first = particles.len();
            for x in centres {
                let cell = self.lattice_cell::<D>(&x);
                if shape.depth(&x).is_none() || earlier_blocks.iter().any(|e| e.depth(&x).is_some())
                {
                    continue;
                }
                // On the scene lattice a cell holds one particle; a fitted block's particle
                // also takes its nearest cell, so that no solid is laid on top of it.
                if !taken.insert(cell) && block.placement == Placement::Lattice {
                    continue;
                }
                if let Some(s) = solids.iter().position(|s| s.depth(&x).is_some()) {
                    return Err(SceneError::field(
                        format!("fluid_block[{b}]"),
                        format!(
                            "water at {x:?} lies inside solid `{}`: fluid and solids must not overlap",
                            self.solids[s].name
                        ),
                    ));
                }
                particles.push(ParticleKind::Fluid, project(x), block_mass);
                owner.push(Owner::Fluid);
                let mut column = cell;
                column[D - 1] = 0;
                let top = column_top.entry(column).or_insert(f64::NEG_INFINITY);
                *top = top.max(x[2] + 0.5 * spacing[D - 1]);
            }
            earlier_blocks.push(shape);
            let (mut realised_min, mut realised_max) = ([f64::INFINITY; D], [f64::NEG_INFINITY; D]);
            for x in &particles.positions()[first..] {
                for k in 0..D {
                    realised_min[k] = realised_min[k].min(x[k] - 0.5 * spacing[k]);
                    realised_max[k] = realised_max[k].max(x[k] + 0.5 * spacing[k]);
                }
            }
            let count = (particles.len() - first) as f64;
            water.push(GeneratedWater {
                requested_volume_m3: block.shape.size_inset(D, 0.0),
                realised_volume_m3: spacing.iter().fold(count, |v, s| v * s),
                requested_min: lo,
                requested_max: hi,
                realised_min: lift::<D>(&realised_min),
                realised_max: lift::<D>(&realised_max),
            });
        }

        if let Some(tank) = &self.tank {
            let added = match tank.placement {
                Placement::Fitted => {
                    let before = particles.len();
                    self.fill_fitted_tank_walls(&mut particles, layer_kinds, tank);
                    particles.len() - before
                }
                Placement::Lattice => particles.fill_tank_walls(
                    layer_kinds,
                    project(tank.min),
                    project(tank.max),
                    dp,
                    tank.open_top,
                    self.fluid.rho0,
                )?,
            };
            owner.extend(std::iter::repeat_n(Owner::Tank, added));
        }

        let inside_tank = |x: &Point| match &self.tank {
            Some(t) => axes.iter().all(|&k| x[k] > t.min[k] && x[k] < t.max[k]),
            None => true,
        };
        for (s, (solid, shape)) in self.solids.iter().zip(&solids).enumerate() {
            let (lo, hi) = solid.shape.bounds();
            // A solid particle `depth` under the surface, on a lattice of layer spacing
            // `layer`; where a solid reaches into the tank walls, the walls are the solid.
            let mut add = |x: Point, depth: f64, layer: f64, mass: f64| {
                if inside_tank(&x) {
                    let k = ((depth / layer).floor() as usize).min(layer_kinds.len() - 1);
                    particles.push(layer_kinds[k], project(x), mass);
                    owner.push(Owner::Solid(s));
                }
            };
            if let Shape::Cuboid { .. } = solid.shape {
                // A box gets a lattice of its own, fitted to its faces: n_k = round(L_k / dp)
                // layers of spacing L_k / n_k along each axis, so that its outermost layer lies
                // half a (local) spacing inside every face, as the tank's first wall layer
                // lies outside its inner faces. On the scene's lattice a face could sit up to
                // a whole spacing in front of the box's first layer (the Kleefsman box's front
                // face at dp 0.05: 0.0495 m), which moves the wall the fluid sees.
                let (counts, spacing) = fitted_lattice::<D>(lo, hi, dp);
                let solid_mass = spacing.iter().fold(self.fluid.rho0, |m, s| m * s);
                let layer = spacing.iter().copied().fold(f64::INFINITY, f64::min);
                for i in lattice_indices(counts.map(|n| 0..=n - 1)) {
                    let x = lift::<D>(&std::array::from_fn::<_, D, _>(|k| {
                        lo[axes[k]] + (i[k] as f64 + 0.5) * spacing[k]
                    }));
                    add(x, shape.depth(&x).unwrap_or(0.0), layer, solid_mass);
                }
                continue;
            }
            for i in lattice_indices(ranges(lo, hi)) {
                let x = centre(i);
                if let Some(depth) = shape.depth(&x) {
                    if taken.insert(i) {
                        add(x, depth, dp, mass);
                    }
                }
            }
        }
        self.check_solids_inside_domain(&particles)?;
        Ok(SceneParticles {
            particles,
            owner,
            dp,
            water,
            column_top,
            origin,
            layers: layer_kinds.len(),
        })
    }
}

impl Scene {
    /// The tank's wall layers on the tank's own lattice ([`fitted_lattice`] of its inner box;
    /// vertically dp from the floor when its top is open): layer `k` (`layer_kinds[k]`) lies
    /// `(k + ½)` local spacings outside the nearest face, corners and edges included; an open
    /// tank has none above its top.
    fn fill_fitted_tank_walls<const D: usize>(
        &self,
        particles: &mut ParticleSet<f64, D>,
        layer_kinds: &[ParticleKind],
        tank: &crate::spec::Tank,
    ) {
        let axes = scene_axes::<D>();
        let (mut counts, mut spacing) = fitted_lattice::<D>(tank.min, tank.max, self.dp);
        if tank.open_top {
            // No face above: the side walls rise in layers of dp from the floor, as high as
            // the tank, and the floor's layers are a spacing thick. (Fitting the height too
            // would squeeze every layer of the floor: 0.0375 m at dp 0.04 in a 0.3 m tank.)
            let height = tank.max[2] - tank.min[2];
            counts[D - 1] = ((height / self.dp - 0.5 + 1e-9).floor() as i64 + 1).max(1);
            spacing[D - 1] = self.dp;
        }
        let layers = layer_kinds.len() as i64;
        let ranges: [_; D] = std::array::from_fn(|k| {
            let above = if tank.open_top && k == D - 1 {
                0
            } else {
                layers
            };
            -layers..=counts[k] - 1 + above
        });
        let mass = spacing.iter().fold(self.fluid.rho0, |m, s| m * s);
        for i in lattice_indices(ranges) {
            // Cells outside the inner box along the axis where the centre lies farthest out.
            let outside = (0..D)
                .map(|k| (-i[k]).max(i[k] - counts[k] + 1).max(0))
                .max()
                .unwrap_or(0);
            if outside > 0 {
                let x = lift::<D>(&std::array::from_fn::<_, D, _>(|k| {
                    tank.min[axes[k]] + (i[k] as f64 + 0.5) * spacing[k]
                }));
                let kind = layer_kinds[((outside - 1) as usize).min(layer_kinds.len() - 1)];
                particles.push(kind, project(x), mass);
            }
        }
    }

    /// The walls' layers inside the domain: an explicit `domain` fitted to the layers of one
    /// spacing (as `scenes/aureli.toml`'s, made at dp 0.02) is too small at a coarser one, which
    /// the solvers would report as one particle outside their grid.
    fn check_solids_inside_domain<const D: usize>(
        &self,
        particles: &ParticleSet<f64, D>,
    ) -> Result<(), SceneError> {
        let (min, max) = self.domain_bounds();
        let (lo, hi) = (project::<D>(min), project::<D>(max));
        let outside = (0..particles.len()).find(|&i| {
            let x = particles.positions()[i];
            !particles.kinds()[i].is_fluid() && (0..D).any(|k| x[k] < lo[k] || x[k] > hi[k])
        });
        match outside {
            None => Ok(()),
            Some(i) => Err(SceneError::field(
                "domain",
                format!(
                    "the solid layers at dp = {} m reach {:?}, outside the domain {:?} to {:?}: \
                     widen the domain by the {} layers of {} m, or leave it out (the default \
                     fits the layers of any dp)",
                    self.dp,
                    lift::<D>(particles.positions()[i].as_slice()),
                    min,
                    max,
                    self.boundary_layers(),
                    self.dp
                ),
            )),
        }
    }
}

impl<const D: usize> SceneParticles<D> {
    /// The solid layers the walls and solids were laid with.
    pub fn wall_layers(&self) -> usize {
        self.layers
    }

    /// Refuses a kernel whose support radius reaches past the solid layers (`layers × dp`,
    /// the rule of [`BoundaryModel::layer_kinds`](meshfree_core::BoundaryModel::layer_kinds)
    /// for DBC and mDBC): a fluid particle at a wall would miss part of its kernel, and its
    /// density and pressure with it. [`SceneError::KernelBeyondWalls`] names both lengths.
    pub fn check_kernel_support(&self, support: f64) -> Result<(), SceneError> {
        let thickness = self.layers as f64 * self.dp;
        // The layer rule rounds `support / dp` up with a tolerance of 1e-6 (3 dp is 3 layers).
        if support > thickness * (1.0 + 1e-6) {
            return Err(SceneError::KernelBeyondWalls {
                support,
                layers: self.layers,
                thickness,
            });
        }
        Ok(())
    }

    /// Warnings for water the lattice realised more than a quarter spacing away from where the
    /// scene put it (e.g. the Kleefsman column, 0.55 m, at dp 0.1: six layers, 0.60 m).
    pub fn warnings(&self) -> Vec<String> {
        self.water
            .iter()
            .enumerate()
            // A shift of exactly a quarter spacing (dp 0.04 on 0.55 m) is not over it.
            .filter(|(_, w)| w.largest_face_shift() > 0.25 * self.dp * (1.0 + 1e-9))
            .map(|(i, w)| {
                format!(
                    "fluid_block[{i}]: dp = {} m fills {:.4?} to {:.4?} ({:.4} m³) where the scene \
                     asks for {:.4?} to {:.4?} ({:.4} m³): a face moves {:.3} m, over a quarter \
                     spacing (a dp that divides the block's sides and offsets avoids it)",
                    self.dp,
                    w.realised_min,
                    w.realised_max,
                    w.realised_volume_m3,
                    w.requested_min,
                    w.requested_max,
                    w.requested_volume_m3,
                    w.largest_face_shift()
                )
            })
            .collect()
    }

    /// Depth of still water above `x` at t = 0: under a water column, its top minus the height
    /// of `x`; solids beside water (within the layer thickness) take the nearest column's; 0
    /// elsewhere. SPH turns it into a hydrostatic initial density.
    pub fn depth_of_water_above(&self, x: &Vector<f64, D>, is_fluid: bool) -> f64 {
        let axes = scene_axes::<D>();
        let cell: [i64; D] =
            std::array::from_fn(|k| ((x[k] - self.origin[axes[k]]) / self.dp - 0.5).round() as i64);
        let reach = if is_fluid { 0 } else { self.layers as i64 };
        // The columns within `reach` across the horizontal axes (the vertical index is zero).
        let across: [_; D] =
            std::array::from_fn(|k| if k + 1 < D { -reach..=reach } else { 0..=0 });
        let mut top = f64::NEG_INFINITY;
        for offset in lattice_indices(across) {
            let mut column: [i64; D] = std::array::from_fn(|k| cell[k] + offset[k]);
            column[D - 1] = 0;
            if let Some(&t) = self.column_top.get(&column) {
                top = top.max(t);
            }
        }
        (top - x[D - 1]).max(0.0)
    }

    /// Ids of the particles of solid `index` of the scene.
    pub fn solid_ids(&self, index: usize) -> Vec<u32> {
        (0..self.owner.len() as u32)
            .filter(|&id| self.owner[id as usize] == Owner::Solid(index))
            .collect()
    }
}
