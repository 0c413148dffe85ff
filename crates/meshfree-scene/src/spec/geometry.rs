//! Where the water and the solids are: the domain, the tank, shapes, solids and their motion.

use super::{axes, point, Point};
use serde::{Deserialize, Serialize};

/// Domain bounds, m; particles beyond them have escaped.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    /// Lower corner.
    #[serde(deserialize_with = "point")]
    pub min: Point,
    /// Upper corner.
    #[serde(deserialize_with = "point")]
    pub max: Point,
}

/// A rectangular tank: the inner box; its walls (the layers the method needs) lie outside it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tank {
    /// Inner lower corner; the particle lattice is anchored here.
    #[serde(deserialize_with = "point")]
    pub min: Point,
    /// Inner upper corner.
    #[serde(deserialize_with = "point")]
    pub max: Point,
    /// No roof (default true).
    #[serde(default = "yes")]
    pub open_top: bool,
}

fn yes() -> bool {
    true
}

/// A geometric shape (parry3d), for fluid blocks and solids.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    /// An axis-aligned box.
    Cuboid {
        /// Lower corner.
        #[serde(deserialize_with = "point")]
        min: Point,
        /// Upper corner.
        #[serde(deserialize_with = "point")]
        max: Point,
    },
    /// A sphere.
    Ball {
        /// Centre.
        #[serde(deserialize_with = "point")]
        centre: Point,
        /// Radius.
        radius: f64,
    },
    /// A vertical cylinder (axis along z).
    Cylinder {
        /// Centre of the bottom disc.
        #[serde(deserialize_with = "point")]
        base: Point,
        /// Radius.
        radius: f64,
        /// Height.
        height: f64,
    },
}

impl Shape {
    /// An axis-aligned box.
    pub fn cuboid(min: Point, max: Point) -> Self {
        Self::Cuboid { min, max }
    }

    /// Volume, m³.
    pub fn volume(&self) -> f64 {
        self.volume_inset(0.0)
    }

    /// Volume of the shape shrunk by `depth` on every side (0 once it vanishes), m³.
    pub fn volume_inset(&self, depth: f64) -> f64 {
        self.size_inset(3, depth)
    }

    /// Volume (3D) or area in the x–z plane (2D, m²) of the shape shrunk by `depth` on every
    /// side. A cylinder has no 2D size (2D scenes refuse it).
    pub(crate) fn size_inset(&self, dimensions: usize, depth: f64) -> f64 {
        use std::f64::consts::PI;
        match *self {
            Self::Cuboid { min, max } => axes(dimensions)
                .iter()
                .map(|&k| (max[k] - min[k] - 2.0 * depth).max(0.0))
                .product(),
            Self::Ball { radius, .. } if dimensions == 2 => PI * (radius - depth).max(0.0).powi(2),
            Self::Ball { radius, .. } => 4.0 / 3.0 * PI * (radius - depth).max(0.0).powi(3),
            Self::Cylinder { radius, height, .. } => {
                PI * (radius - depth).max(0.0).powi(2) * (height - 2.0 * depth).max(0.0)
            }
        }
    }

    /// The smallest side of the axis-aligned bounds, m.
    pub fn thinnest_side(&self) -> f64 {
        self.thinnest_side_in(3)
    }

    /// The smallest side of the bounds along the scene's axes ([`axes`]), m.
    pub(crate) fn thinnest_side_in(&self, dimensions: usize) -> f64 {
        let (a, b) = self.bounds();
        axes(dimensions)
            .iter()
            .map(|&k| b[k] - a[k])
            .fold(f64::INFINITY, f64::min)
    }

    /// Axis-aligned bounds.
    pub fn bounds(&self) -> (Point, Point) {
        match *self {
            Self::Cuboid { min, max } => (min, max),
            Self::Ball {
                centre: c,
                radius: r,
            } => (
                [c[0] - r, c[1] - r, c[2] - r],
                [c[0] + r, c[1] + r, c[2] + r],
            ),
            Self::Cylinder {
                base: b,
                radius: r,
                height,
            } => (
                [b[0] - r, b[1] - r, b[2]],
                [b[0] + r, b[1] + r, b[2] + height],
            ),
        }
    }
}

/// Water at rest at t = 0, filling a shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidBlock {
    /// The region filled with water.
    pub shape: Shape,
}

/// A rigid solid filled with particles (the method's layers under its surface).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Solid {
    /// Name, used by force probes.
    pub name: String,
    /// Its shape.
    pub shape: Shape,
    /// An imposed motion; fixed when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<LinearMotionSpec>,
}

/// Translation at constant velocity from `start` to `stop`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearMotionSpec {
    /// Velocity, m/s.
    #[serde(deserialize_with = "point")]
    pub velocity: Point,
    /// Start time, s (default 0).
    #[serde(default)]
    pub start: f64,
    /// Stop time, s (default: never).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop: Option<f64>,
}
