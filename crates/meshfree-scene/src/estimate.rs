//! What a scene will cost before anything is allocated: particles, neighbour pairs, grid cells,
//! memory, probe rows and snapshot bytes, from the geometry and the parameters alone; and the
//! limits a run is refused beyond.

use crate::error::SceneError;
use crate::spec::{axes, Method, Point, Scene, Shape};
use serde::{Deserialize, Serialize};

/// Bytes of memory per particle of each method, measured as the growth of the peak resident
/// set of `meshfree run scenes/kleefsman.toml` from dp 0.05 to 0.035 m (21,612 → 48,928
/// particles): SPH 457 B, MPS 830 B (its matrix and multigrid levels); rounded up by a third
/// for other scenes' proportions of fluid and solid.
const SPH_BYTES_PER_PARTICLE: f64 = 600.0;
const MPS_BYTES_PER_PARTICLE: f64 = 1100.0;
/// Cell-list bytes per grid cell (its start index and count in each grid).
const BYTES_PER_CELL: f64 = 16.0;
/// What the program holds before any particle (code, the scene, buffers).
const BASE_BYTES: f64 = 16e6;
/// Bytes per particle of a VTU snapshot (position, velocity, pressure, density, kind, id,
/// connectivity, offset, type).
const SNAPSHOT_BYTES_PER_PARTICLE: f64 = 97.0;

/// The estimate of a scene (see the [module](self) docs). Particle counts are the lattice
/// counts of the shapes, exact for boxes aligned with the lattice and within a few per cent
/// otherwise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResourceEstimate {
    /// Fluid particles.
    pub fluid_particles: f64,
    /// Solid particles (tank walls and solids, with the method's layers).
    pub solid_particles: f64,
    /// Neighbour pairs within the support (each pair once).
    pub neighbour_pairs: f64,
    /// Cells of the neighbour grid over the domain.
    pub grid_cells: f64,
    /// Peak memory, bytes.
    pub memory_bytes: f64,
    /// Rows of `probes.csv` over the run (0 without probes).
    pub probe_rows: f64,
    /// Bytes of all VTU snapshots over the run (0 without snapshots).
    pub snapshot_bytes: f64,
}

impl ResourceEstimate {
    /// Fluid and solid particles.
    pub fn particles(&self) -> f64 {
        self.fluid_particles + self.solid_particles
    }

    /// One line for people: particles, pairs, memory, outputs.
    pub fn describe(&self) -> String {
        format!(
            "about {:.0} particles ({:.0} fluid, {:.0} solid), {:.2e} neighbour pairs, {:.2e} grid cells, {:.0} MB of memory, {:.0} probe rows, {:.0} MB of snapshots",
            self.particles(),
            self.fluid_particles,
            self.solid_particles,
            self.neighbour_pairs,
            self.grid_cells,
            self.memory_bytes / 1e6,
            self.probe_rows,
            self.snapshot_bytes / 1e6
        )
    }
}

/// What a run may use (`[limits]` in a scene file); beyond it the run is refused before it
/// allocates, with the estimate in the message.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[non_exhaustive]
pub struct Limits {
    /// Most particles (default 50 million: about 30 GB for SPH).
    pub max_particles: f64,
    /// Most memory, GB (default: 90 % of the memory the system reports available).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_memory_gb: Option<f64>,
    /// Most rows of `probes.csv` (default 10 million).
    pub max_probe_rows: f64,
    /// Most snapshots (default 100,000).
    pub max_snapshots: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_particles: 5e7,
            max_memory_gb: None,
            max_probe_rows: 1e7,
            max_snapshots: 1e5,
        }
    }
}

/// Memory the system reports available (`MemAvailable` of `/proc/meminfo`), bytes; `None`
/// where there is no such file.
pub fn available_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

/// Lattice points of a box, `Π round(L_k / dp)` (a box gets a lattice fitted to its faces).
fn box_count(extent: &[f64], dp: f64) -> f64 {
    extent.iter().map(|l| (l / dp).round().max(0.0)).product()
}

impl Scene {
    /// Support radius of the scene's method in spacings: `2h/dp` for SPH, `r_e/l0` for MPS.
    pub fn support_over_dp(&self) -> f64 {
        match self.method {
            Method::Sph => 2.0 * self.sph.h_over_dp.unwrap_or(1.5),
            Method::Mps => self.mps.re_over_l0.unwrap_or(2.1),
        }
    }

    /// Estimates what the scene will cost (see [`ResourceEstimate`]). Call after
    /// [`validate`](Self::validate)'s field checks; it never allocates per particle.
    pub fn estimate(&self) -> ResourceEstimate {
        let dp = self.dp;
        let axes = axes(self.dimensions);
        let cell_size = dp.powi(axes.len() as i32);
        let extent =
            |min: Point, max: Point| axes.iter().map(|&k| max[k] - min[k]).collect::<Vec<_>>();
        let fluid: f64 = self
            .fluid_blocks
            .iter()
            .map(|b| match b.shape {
                Shape::Cuboid { min, max } => box_count(&extent(min, max), dp),
                ref other => other.size_inset(self.dimensions, 0.0) / cell_size,
            })
            .sum();
        let layers = self.boundary_layers() as f64;
        let wall = layers * dp;
        let tank = self.tank.as_ref().map_or(0.0, |t| {
            let inner = extent(t.min, t.max);
            let roof = if t.open_top { 1.0 } else { 2.0 };
            // The last axis is the vertical one: walls below (and above with a roof).
            let last = inner.len() - 1;
            let outer: Vec<f64> = inner
                .iter()
                .enumerate()
                .map(|(k, l)| l + if k == last { roof } else { 2.0 } * wall)
                .collect();
            box_count(&outer, dp) - box_count(&inner, dp)
        });
        let solids: f64 = self
            .solids
            .iter()
            .map(|s| {
                (s.shape.size_inset(self.dimensions, 0.0)
                    - s.shape.size_inset(self.dimensions, wall))
                    / cell_size
            })
            .sum();
        let particles = fluid + tank + solids;
        let support = self.support_over_dp();
        let neighbours = match axes.len() {
            2 => std::f64::consts::PI * support.powi(2),
            _ => 4.0 / 3.0 * std::f64::consts::PI * support.powi(3),
        };
        let (lo, hi) = self.domain_bounds();
        let cell = support * dp;
        let grid_cells: f64 = axes
            .iter()
            .map(|&k| ((hi[k] - lo[k]) / cell).ceil().max(1.0))
            .product();
        let per_particle = match self.method {
            Method::Sph => SPH_BYTES_PER_PARTICLE,
            Method::Mps => MPS_BYTES_PER_PARTICLE,
        };
        let probe_rows = if self.probes.is_empty() {
            0.0
        } else {
            (self.t_end / self.output.probe_interval).floor() + 1.0
        };
        let snapshots = self
            .output
            .snapshot_interval
            .map_or(0.0, |s| (self.t_end / s).floor() + 1.0);
        ResourceEstimate {
            fluid_particles: fluid,
            solid_particles: tank + solids,
            neighbour_pairs: 0.5 * particles * neighbours,
            grid_cells,
            memory_bytes: BASE_BYTES + particles * per_particle + grid_cells * BYTES_PER_CELL,
            probe_rows,
            snapshot_bytes: snapshots * particles * SNAPSHOT_BYTES_PER_PARTICLE,
        }
    }

    /// Refuses a scene whose estimate exceeds its [`Limits`] or the memory available, with the
    /// estimate and the limit in the message.
    pub fn check_resources(&self) -> Result<ResourceEstimate, SceneError> {
        let estimate = self.estimate();
        let limits = &self.limits;
        let refuse = |field: &str, what: String| {
            Err(SceneError::Resources {
                field: field.into(),
                problem: what,
                estimate: estimate.describe(),
            })
        };
        if exceeds(estimate.particles(), limits.max_particles) {
            return refuse(
                "limits.max_particles",
                format!(
                    "dp = {} m gives about {:.3e} particles, over the limit of {:.3e}",
                    self.dp,
                    estimate.particles(),
                    limits.max_particles
                ),
            );
        }
        let memory_limit = match limits.max_memory_gb {
            Some(gb) => Some((gb * 1e9, "`limits.max_memory_gb`")),
            None => available_memory().map(|m| (0.9 * m, "90 % of the available memory")),
        };
        if let Some((limit, source)) = memory_limit {
            if exceeds(estimate.memory_bytes, limit) {
                return refuse(
                    "limits.max_memory_gb",
                    format!(
                        "the run needs about {:.2} GB, over {source} ({:.2} GB)",
                        estimate.memory_bytes / 1e9,
                        limit / 1e9
                    ),
                );
            }
        }
        if exceeds(estimate.probe_rows, limits.max_probe_rows) {
            return refuse(
                "output.probe_interval",
                format!(
                    "{} s over t_end = {} s gives {:.3e} probe rows, over `limits.max_probe_rows` ({:.3e})",
                    self.output.probe_interval, self.t_end, estimate.probe_rows, limits.max_probe_rows
                ),
            );
        }
        if let Some(s) = self.output.snapshot_interval {
            let count = (self.t_end / s).floor() + 1.0;
            if exceeds(count, limits.max_snapshots) {
                return refuse(
                    "output.snapshot_interval",
                    format!(
                        "{s} s over t_end = {} s gives {count:.3e} snapshots, over `limits.max_snapshots` ({:.3e})",
                        self.t_end, limits.max_snapshots
                    ),
                );
            }
        }
        Ok(estimate)
    }
}

/// Whether an estimate is over its limit; a non-finite estimate (an overflowing count) is.
fn exceeds(estimate: f64, limit: f64) -> bool {
    estimate.is_nan() || estimate > limit
}
