//! Particles of a scene: water and solids on one lattice of spacing `dp`, shapes tested through
//! parry3d, solids given the layers the method's boundary model asks for.

use crate::error::SceneError;
use crate::spec::{Point, Scene, Shape};
use meshfree_core::{ParticleKind, ParticleSet, Vector};
use parry3d::math::{Pose, Vector as PVector};
use std::collections::{HashMap, HashSet};

/// A shape as parry3d sees it.
struct ParryShape {
    shape: Box<dyn parry3d::shape::Shape>,
    pose: Pose,
}

impl ParryShape {
    fn new(shape: &Shape) -> Self {
        let v = |p: [f64; 3]| PVector::new(p[0] as f32, p[1] as f32, p[2] as f32);
        match *shape {
            Shape::Cuboid { min, max } => {
                let half = [0, 1, 2].map(|k| 0.5 * (max[k] - min[k]));
                let centre = [0, 1, 2].map(|k| 0.5 * (max[k] + min[k]));
                Self {
                    shape: Box::new(parry3d::shape::Cuboid::new(v(half))),
                    pose: Pose::from_translation(v(centre)),
                }
            }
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

/// The particles of a scene and the part each belongs to.
#[derive(Clone, Debug)]
pub struct SceneParticles {
    /// Water first, then the tank walls, then the solids in scene order; densities are zero
    /// until the method sets them (see [`SceneParticles::depth_of_water_above`]).
    pub particles: ParticleSet<f64, 3>,
    /// Owner of each particle, indexed by particle id.
    pub owner: Vec<Owner>,
    /// Particle spacing.
    pub dp: f64,
    /// The water as generated against the water asked for, per fluid block.
    pub water: Vec<GeneratedWater>,
    /// Top of the water column over each lattice column, for hydrostatic initial states.
    column_top: HashMap<(i64, i64), f64>,
    origin: Point,
    layers: usize,
}

/// One fluid block as the lattice realised it: its particles' volume (`n dp³`) and the box
/// their cells span (each particle's cell reaches half a spacing around its centre), next to
/// the block's own volume and bounds.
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

/// Lattice index range covering `[a, b]` on an axis with centres at `origin + (k + ½) dp`.
fn index_range(a: f64, b: f64, origin: f64, dp: f64) -> std::ops::RangeInclusive<i64> {
    let first = ((a - origin) / dp - 0.5 - 1e-9).ceil() as i64;
    let last = ((b - origin) / dp - 0.5 + 1e-9).floor() as i64;
    first..=last
}

impl Scene {
    /// The lattice anchor: the tank's inner corner, or the domain's lower corner.
    fn lattice_origin(&self) -> Point {
        match &self.tank {
            Some(t) => t.min,
            None => self.domain_bounds().0,
        }
    }

    /// Generates the scene's particles with `layer_kinds[k]` for solid particles `k` spacings
    /// under a surface (e.g. `[Boundary; 3]` for SPH, `[Wall, Dummy, Dummy]` for MPS).
    ///
    /// Water fills each fluid block on the lattice; the tank gets its walls outside its inner
    /// box; each solid is filled, its particles taking the layer kind of their depth (deeper
    /// ones the last kind). Errors if water overlaps a solid.
    pub fn generate(&self, layer_kinds: &[ParticleKind]) -> Result<SceneParticles, SceneError> {
        self.validate()?;
        if layer_kinds.is_empty() {
            return Err(SceneError::field(
                "layers",
                "the boundary model asked for no layer",
            ));
        }
        let dp = self.dp;
        let origin = self.lattice_origin();
        let mass = self.fluid.rho0 * dp * dp * dp;
        let centre = |i: [i64; 3]| [0, 1, 2].map(|k| origin[k] + (i[k] as f64 + 0.5) * dp);
        let solids: Vec<ParryShape> = self
            .solids
            .iter()
            .map(|s| ParryShape::new(&s.shape))
            .collect();
        let mut particles = ParticleSet::new();
        let mut owner = Vec::new();
        let mut taken = HashSet::new();
        let mut column_top: HashMap<(i64, i64), f64> = HashMap::new();
        let mut water = Vec::with_capacity(self.fluid_blocks.len());

        for (b, block) in self.fluid_blocks.iter().enumerate() {
            let shape = ParryShape::new(&block.shape);
            let (lo, hi) = block.shape.bounds();
            let first = particles.len();
            for ix in index_range(lo[0], hi[0], origin[0], dp) {
                for iy in index_range(lo[1], hi[1], origin[1], dp) {
                    for iz in index_range(lo[2], hi[2], origin[2], dp) {
                        let x = centre([ix, iy, iz]);
                        if shape.depth(&x).is_none() || !taken.insert([ix, iy, iz]) {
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
                        particles.push(ParticleKind::Fluid, Vector::from(x), mass);
                        owner.push(Owner::Fluid);
                        let top = column_top.entry((ix, iy)).or_insert(f64::NEG_INFINITY);
                        *top = top.max(x[2] + 0.5 * dp);
                    }
                }
            }
            let (mut realised_min, mut realised_max) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for x in &particles.positions()[first..] {
                for k in 0..3 {
                    realised_min[k] = realised_min[k].min(x[k] - 0.5 * dp);
                    realised_max[k] = realised_max[k].max(x[k] + 0.5 * dp);
                }
            }
            water.push(GeneratedWater {
                requested_volume_m3: block.shape.volume(),
                realised_volume_m3: (particles.len() - first) as f64 * dp * dp * dp,
                requested_min: lo,
                requested_max: hi,
                realised_min,
                realised_max,
            });
        }

        if let Some(tank) = &self.tank {
            let added = particles.fill_tank_walls(
                layer_kinds,
                Vector::from(tank.min),
                Vector::from(tank.max),
                dp,
                tank.open_top,
                self.fluid.rho0,
            )?;
            owner.extend(std::iter::repeat_n(Owner::Tank, added));
        }

        let inside_tank = |x: &Point| match &self.tank {
            Some(t) => (0..3).all(|k| x[k] > t.min[k] && x[k] < t.max[k]),
            None => true,
        };
        for (s, (solid, shape)) in self.solids.iter().zip(&solids).enumerate() {
            let (lo, hi) = solid.shape.bounds();
            // A solid particle `depth` under the surface, on a lattice of layer spacing
            // `layer`; where a solid reaches into the tank walls, the walls are the solid.
            let mut add = |x: Point, depth: f64, layer: f64, mass: f64| {
                if inside_tank(&x) {
                    let k = ((depth / layer).floor() as usize).min(layer_kinds.len() - 1);
                    particles.push(layer_kinds[k], Vector::from(x), mass);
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
                let counts = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / dp).round() as i64).max(1));
                let spacing = [0, 1, 2].map(|k| (hi[k] - lo[k]) / counts[k] as f64);
                let solid_mass = self.fluid.rho0 * spacing[0] * spacing[1] * spacing[2];
                let layer = spacing.iter().copied().fold(f64::INFINITY, f64::min);
                for ix in 0..counts[0] {
                    for iy in 0..counts[1] {
                        for iz in 0..counts[2] {
                            let i = [ix, iy, iz];
                            let x = [0, 1, 2].map(|k| lo[k] + (i[k] as f64 + 0.5) * spacing[k]);
                            add(x, shape.depth(&x).unwrap_or(0.0), layer, solid_mass);
                        }
                    }
                }
                continue;
            }
            for ix in index_range(lo[0], hi[0], origin[0], dp) {
                for iy in index_range(lo[1], hi[1], origin[1], dp) {
                    for iz in index_range(lo[2], hi[2], origin[2], dp) {
                        let x = centre([ix, iy, iz]);
                        if let Some(depth) = shape.depth(&x) {
                            if taken.insert([ix, iy, iz]) {
                                add(x, depth, dp, mass);
                            }
                        }
                    }
                }
            }
        }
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

impl SceneParticles {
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
    pub fn depth_of_water_above(&self, x: &Vector<f64, 3>, is_fluid: bool) -> f64 {
        let cell = |k: usize| ((x[k] - self.origin[k]) / self.dp - 0.5).round() as i64;
        let (ix, iy) = (cell(0), cell(1));
        let reach = if is_fluid { 0 } else { self.layers as i64 };
        let mut top = f64::NEG_INFINITY;
        for dx in -reach..=reach {
            for dy in -reach..=reach {
                if let Some(&t) = self.column_top.get(&(ix + dx, iy + dy)) {
                    top = top.max(t);
                }
            }
        }
        (top - x[2]).max(0.0)
    }

    /// Ids of the particles of solid `index` of the scene.
    pub fn solid_ids(&self, index: usize) -> Vec<u32> {
        (0..self.owner.len() as u32)
            .filter(|&id| self.owner[id as usize] == Owner::Solid(index))
            .collect()
    }
}
