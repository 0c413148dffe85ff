//! What a scene measures: its probes.

use super::{point, Point};
use serde::{Deserialize, Serialize};

/// A face of a cuboid solid, or a wall of the tank, by its outward normal: `-x` is the face at
/// the smallest x (for the tank: the wall at `tank.min[0]`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Face {
    /// Face at the smallest x.
    #[serde(rename = "-x")]
    MinX,
    /// Face at the largest x.
    #[serde(rename = "+x")]
    MaxX,
    /// Face at the smallest y.
    #[serde(rename = "-y")]
    MinY,
    /// Face at the largest y.
    #[serde(rename = "+y")]
    MaxY,
    /// Face at the smallest z.
    #[serde(rename = "-z")]
    MinZ,
    /// Face at the largest z.
    #[serde(rename = "+z")]
    MaxZ,
}

impl Face {
    /// Axis (0, 1, 2) and whether the face is at the upper end of it.
    pub fn axis_and_side(self) -> (usize, bool) {
        match self {
            Self::MinX => (0, false),
            Self::MaxX => (0, true),
            Self::MinY => (1, false),
            Self::MaxY => (1, true),
            Self::MinZ => (2, false),
            Self::MaxZ => (2, true),
        }
    }
}

/// A probe, sampled every `output.probe_interval`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ProbeSpec {
    /// Water height at `(x, y)` (column `<name>_m`), read on a vertical line from `z_min`
    /// (default: the tank floor) to `z_max` (default: the top of the tank walls).
    Gauge {
        /// Name (the column is `<name>_m`).
        name: String,
        /// x of the line.
        x: f64,
        /// y of the line.
        y: f64,
        /// Bottom of the line.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        z_min: Option<f64>,
        /// Top of the line.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        z_max: Option<f64>,
    },
    /// Pressure at a point on a solid face (column `<name>_Pa`). SPH, `reading = "shepard"`
    /// (default): Eq. (16) at the point moved `offset` along `normal` into the fluid (default
    /// offset: the smoothing length h); SPH, `reading = "surface"`: the pressure on the face
    /// at the point itself, the fluid's pressure interpolated to first order at a node half a
    /// spacing into the fluid and extrapolated to the face along the normal (the operator of
    /// mDBC's ghost nodes). MPS, `reading = "surface"`: the same operator on the fluid
    /// particles' pressures (the kernel of support r_e), so no wall particle, and no corner or
    /// edge of another face, enters the reading; MPS, any other reading: the wall particle
    /// nearest to the point (the reference paper's sensor).
    Pressure {
        /// Name (the column is `<name>_Pa`).
        name: String,
        /// Point on the face.
        #[serde(deserialize_with = "point")]
        position: Point,
        /// Unit normal of the face, pointing into the fluid.
        #[serde(deserialize_with = "point")]
        normal: Point,
        /// SPH offset into the fluid, m (`reading = "shepard"` only).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        offset: Option<f64>,
        /// `"shepard"` (default: SPH Eq. (16), MPS the nearest wall particle) or `"surface"`
        /// (on the face itself, both methods).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        reading: Option<String>,
    },
    /// Force of the fluid on a face of a cuboid solid or a tank wall, one component (column
    /// `<name>_N`). SPH: `Σ m a` of the face's boundary particles; MPS: `Σ P A` of its wall
    /// particles (Section 3.2).
    Force {
        /// Name (the column is `<name>_N`).
        name: String,
        /// The solid's name, or `"tank"`.
        solid: String,
        /// Which face.
        face: Face,
        /// Component reported: 0 = x, 1 = y, 2 = z (default: the face's axis).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        component: Option<usize>,
    },
    /// The surge front (column `<name>_m`): the farthest coordinate along `toward` (default
    /// `+x`: the largest x; `-x`: the smallest) of a fluid particle that has another fluid
    /// particle within the method's support, so that spray alone does not count (the front of
    /// the Koshizuka & Oka and Martin & Moyce comparisons).
    Front {
        /// Name (the column is `<name>_m`).
        name: String,
        /// The direction the front travels, by the face it travels towards.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        toward: Option<Face>,
    },
}

impl ProbeSpec {
    /// The probe's name.
    pub fn name(&self) -> &str {
        match self {
            Self::Gauge { name, .. }
            | Self::Pressure { name, .. }
            | Self::Force { name, .. }
            | Self::Front { name, .. } => name,
        }
    }

    /// The column of `probes.csv`: the name and the unit.
    pub fn column(&self) -> String {
        let unit = match self {
            Self::Gauge { .. } | Self::Front { .. } => "m",
            Self::Pressure { .. } => "Pa",
            Self::Force { .. } => "N",
        };
        format!("{}_{unit}", self.name())
    }
}
