//! A scene's points are `[x, y, z]` whatever its dimensions; a D-dimensional solver runs along
//! the scene's axes ([`crate::spec::axes`]): x, y, z in 3D, x and z in 2D. These map between
//! the two.

use crate::error::SceneError;
use crate::spec::{Face, Point, ProbeSpec, Scene, Shape};
use meshfree_core::Vector;
use std::ops::RangeInclusive;

/// The scene axis of each solver axis: `[0, 1, 2]` in 3D, `[0, 2]` in 2D.
pub(crate) fn scene_axes<const D: usize>() -> [usize; D] {
    std::array::from_fn(|k| if D == 2 && k == 1 { 2 } else { k })
}

/// A scene point (or vector) in the solver's coordinates.
pub(crate) fn project<const D: usize>(p: Point) -> Vector<f64, D> {
    Vector::from(scene_axes::<D>().map(|a| p[a]))
}

/// Solver coordinates (`D` of them: an array or a vector's slice) as a scene point (`y = 0`
/// in 2D).
pub(crate) fn lift<const D: usize>(x: &[f64]) -> Point {
    let mut p = [0.0; 3];
    for (k, a) in scene_axes::<D>().into_iter().enumerate() {
        p[a] = x[k];
    }
    p
}

/// Every index of the box `ranges`, the last axis fastest (the order of loops over x, y, z
/// nested in that order).
pub(crate) fn lattice_indices<const D: usize>(
    ranges: [RangeInclusive<i64>; D],
) -> impl Iterator<Item = [i64; D]> {
    let mut next = (!ranges.iter().any(RangeInclusive::is_empty))
        .then(|| std::array::from_fn(|k| *ranges[k].start()));
    std::iter::from_fn(move || {
        let current: [i64; D] = next?;
        let mut index = current;
        next = None;
        for k in (0..D).rev() {
            if index[k] < *ranges[k].end() {
                index[k] += 1;
                next = Some(index);
                break;
            }
            index[k] = *ranges[k].start();
        }
        Some(current)
    })
}

impl Scene {
    /// An error unless the scene has `D` dimensions (a 2D scene asked for as 3D, or the other
    /// way round).
    pub(crate) fn check_dimensions<const D: usize>(&self) -> Result<(), SceneError> {
        if self.dimensions == D {
            Ok(())
        } else {
            Err(SceneError::field(
                "dimensions",
                format!(
                    "the scene is {}D, but was asked for as {D}D (the `_in::<{}>` methods, or \
                     `run`, which picks by itself)",
                    self.dimensions, self.dimensions
                ),
            ))
        }
    }
}

impl Scene {
    /// `dimensions` is 2 or 3, and a 2D scene lies in the x–z plane: every point with `y = 0`,
    /// no cylinder, no face or direction along y.
    pub(crate) fn check_plane(&self) -> Result<(), SceneError> {
        match self.dimensions {
            3 => return Ok(()),
            2 => {}
            d => {
                return Err(SceneError::field(
                    "dimensions",
                    format!("{d} (expected 2 or 3)"),
                ))
            }
        }
        let in_plane = |field: String, p: &Point| {
            if p[1] == 0.0 {
                Ok(())
            } else {
                Err(SceneError::field(
                    field,
                    format!(
                        "{p:?} has y = {}: a 2D scene lies in the x–z plane (y = 0)",
                        p[1]
                    ),
                ))
            }
        };
        let along_y = |field: String, face: &Face| {
            if face.axis_and_side().0 == 1 {
                Err(SceneError::field(
                    field,
                    format!("{face:?} is along y: a 2D scene has only x and z"),
                ))
            } else {
                Ok(())
            }
        };
        let shape_in_plane = |field: String, shape: &Shape| {
            match shape {
            Shape::Cuboid { min, max } => {
                in_plane(format!("{field}.min"), min)?;
                in_plane(format!("{field}.max"), max)
            }
            Shape::Ball { centre, .. } => in_plane(format!("{field}.centre"), centre),
            Shape::Cylinder { .. } => Err(SceneError::field(
                field,
                "a cylinder has no 2D section of its own: use a cuboid (its x–z rectangle) in a 2D scene",
            )),
        }
        };
        in_plane("fluid.gravity".into(), &self.fluid.gravity)?;
        if let Some(t) = &self.tank {
            in_plane("tank.min".into(), &t.min)?;
            in_plane("tank.max".into(), &t.max)?;
        }
        if let Some(d) = &self.domain {
            in_plane("domain.min".into(), &d.min)?;
            in_plane("domain.max".into(), &d.max)?;
        }
        for (i, block) in self.fluid_blocks.iter().enumerate() {
            shape_in_plane(format!("fluid_block[{i}].shape"), &block.shape)?;
        }
        for (i, solid) in self.solids.iter().enumerate() {
            shape_in_plane(format!("solid[{i}].shape"), &solid.shape)?;
            if let Some(m) = &solid.motion {
                in_plane(format!("solid[{i}].motion.velocity"), &m.velocity)?;
            }
        }
        for (i, probe) in self.probes.iter().enumerate() {
            let field = format!("probe[{i}]");
            match probe {
                ProbeSpec::Gauge { y, .. } => in_plane(format!("{field}.y"), &[0.0, *y, 0.0])?,
                ProbeSpec::Pressure {
                    position, normal, ..
                } => {
                    in_plane(format!("{field}.position"), position)?;
                    in_plane(format!("{field}.normal"), normal)?;
                }
                ProbeSpec::Force { face, .. } => along_y(format!("{field}.face"), face)?,
                ProbeSpec::Front {
                    toward: Some(face), ..
                } => along_y(format!("{field}.toward"), face)?,
                ProbeSpec::Front { .. } => {}
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lattice_indices_run_like_nested_loops() {
        let mut nested = Vec::new();
        for i in 0..=1 {
            for j in -1..=0 {
                for k in 2..=4 {
                    nested.push([i, j, k]);
                }
            }
        }
        let visited: Vec<_> = lattice_indices([0..=1, -1..=0, 2..=4]).collect();
        #[allow(clippy::reversed_empty_ranges)]
        let empty = 1..=0;
        assert_eq!(visited, nested);
        assert_eq!(
            lattice_indices([0..=3, empty.clone()]).count(),
            0,
            "an empty axis is an empty box"
        );
        assert_eq!(
            lattice_indices::<2>([0..=0, 5..=5]).collect::<Vec<_>>(),
            vec![[0, 5]]
        );
    }

    #[test]
    fn two_dimensional_points_lie_in_the_x_z_plane() {
        assert_eq!(project::<2>([1.0, 0.0, 3.0]), Vector::from([1.0, 3.0]));
        assert_eq!(lift::<2>(&[1.0, 3.0]), [1.0, 0.0, 3.0]);
        assert_eq!(lift::<3>(&[1.0, 2.0, 3.0]), [1.0, 2.0, 3.0]);
    }
}
