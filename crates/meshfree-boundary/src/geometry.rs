//! The wall surface behind each solid particle: where mDBC mirrors it to a ghost node.

use meshfree_core::{Vector, WallSurface};

/// A tank: fluid inside the box `[min, max]`, walls outside it (no wall above `max` along the
/// last axis when `open_top`).
#[derive(Clone, Debug, PartialEq)]
pub struct TankBox<const D: usize> {
    /// Inner lower corner.
    pub min: Vector<f64, D>,
    /// Inner upper corner.
    pub max: Vector<f64, D>,
    /// Whether the top (the upper end of the last axis) is open.
    pub open_top: bool,
}

/// A solid body filled with particles.
#[derive(Clone, Debug, PartialEq)]
pub enum SolidShape<const D: usize> {
    /// An axis-aligned box.
    Cuboid {
        /// Lower corner.
        min: Vector<f64, D>,
        /// Upper corner.
        max: Vector<f64, D>,
    },
    /// A ball (a disc in 2D).
    Ball {
        /// Centre.
        centre: Vector<f64, D>,
        /// Radius.
        radius: f64,
    },
    /// A cylinder standing along the last axis.
    Cylinder {
        /// Centre of its base.
        base: Vector<f64, D>,
        /// Radius.
        radius: f64,
        /// Height.
        height: f64,
    },
}

/// The solid walls of a scene: a tank and solid bodies. For a solid particle it finds the
/// nearest point of a *wetted* surface (one with the fluid region on its other side: not a
/// face pressed against another solid or the tank floor), which mDBC mirrors the particle
/// across (English et al. 2022, Section 2.3). At a tank's inner edges and corners that point
/// is the edge or corner itself, so the ghost node lies on the diagonal, as in DualSPHysics.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WallGeometry<const D: usize> {
    /// The tank, if any.
    pub tank: Option<TankBox<D>>,
    /// The solid bodies that stay where they are.
    pub solids: Vec<SolidShape<D>>,
    /// Solids that move (gates…), where they are at t = 0: their own particles mirror across
    /// their surfaces, but they hide no other wall, since the faces they cover at t = 0 (the
    /// floor under a gate) are wetted once they move away.
    pub moving_solids: Vec<SolidShape<D>>,
}

impl<const D: usize> SolidShape<D> {
    /// Whether `x` lies strictly inside (by more than `margin`).
    fn contains(&self, x: &Vector<f64, D>, margin: f64) -> bool {
        match self {
            Self::Cuboid { min, max } => {
                (0..D).all(|k| x[k] > min[k] + margin && x[k] < max[k] - margin)
            }
            Self::Ball { centre, radius } => (x - centre).norm() < radius - margin,
            Self::Cylinder {
                base,
                radius,
                height,
            } => {
                let axial = x[D - 1] - base[D - 1];
                let radial = (0..D - 1)
                    .map(|k| (x[k] - base[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                axial > margin && axial < height - margin && radial < radius - margin
            }
        }
    }

    /// Candidate surface points for a particle at `x` inside (or on) the shape.
    fn surface_candidates(&self, x: &Vector<f64, D>, out: &mut Vec<Vector<f64, D>>) {
        if !self.contains(x, -1e-12) {
            return;
        }
        match self {
            Self::Cuboid { min, max } => {
                for k in 0..D {
                    for bound in [min[k], max[k]] {
                        let mut s = *x;
                        s[k] = bound;
                        out.push(s);
                    }
                }
            }
            Self::Ball { centre, radius } => {
                let d = x - centre;
                if d.norm() > 0.0 {
                    out.push(centre + d * (radius / d.norm()));
                }
            }
            Self::Cylinder {
                base,
                radius,
                height,
            } => {
                let mut bottom = *x;
                bottom[D - 1] = base[D - 1];
                out.push(bottom);
                let mut top = *x;
                top[D - 1] = base[D - 1] + height;
                out.push(top);
                let mut d = x - base;
                d[D - 1] = 0.0;
                if d.norm() > 0.0 {
                    let mut side = base + d * (radius / d.norm());
                    side[D - 1] = x[D - 1];
                    out.push(side);
                }
            }
        }
    }
}

impl<const D: usize> WallGeometry<D> {
    /// Whether `q` is in the fluid region: inside the tank (if any; its inner faces included,
    /// so a point on a tank wall's surface is wetted) and outside every solid. Inclusive
    /// because a wall lattice can put a column of floor particles exactly in the plane of a
    /// tank wall (the Kleefsman tank's 3.22 m at dp 0.04): the probe point above such a
    /// particle lies on that plane, and with a strict test the column got no ghost node.
    pub fn in_fluid_region(&self, q: &Vector<f64, D>) -> bool {
        let in_tank = self.tank.as_ref().is_none_or(|t| {
            (0..D).all(|k| q[k] >= t.min[k] && (q[k] <= t.max[k] || (t.open_top && k == D - 1)))
        });
        in_tank && !self.solids.iter().any(|s| s.contains(q, 0.0))
    }

    /// The nearest point of a wetted wall surface to the solid particle at `x`, for particles
    /// of spacing `spacing`; `None` if none is within reach (a particle buried between solids,
    /// or one that is not in a wall at all).
    pub fn surface_point(&self, x: &Vector<f64, D>, spacing: f64) -> Option<Vector<f64, D>> {
        let mut candidates = Vec::new();
        self.projections(x, &mut candidates);
        let mut best: Option<(f64, Vector<f64, D>)> = None;
        let mut next = Vec::new();
        // Candidates are the projections of `x` onto each surface it lies behind (the tank's
        // inner box, the faces of the solids that contain it); one that lands on a face covered
        // by another solid (the floor under a box) is projected again onto that solid's faces,
        // twice at most: that finds the concave edges (and, in 3D, corners) where a box meets
        // the floor.
        for _generation in 0..3 {
            for &s in &candidates {
                let d = s - x;
                let distance = d.norm();
                if distance == 0.0 {
                    continue;
                }
                // A candidate counts if a point a quarter spacing beyond it is in the fluid.
                if self.in_fluid_region(&(s + d * (0.25 * spacing / distance))) {
                    if best.is_none_or(|(b, _)| distance < b) {
                        best = Some((distance, s));
                    }
                } else {
                    self.projections(&s, &mut next);
                }
            }
            if best.is_some() || next.is_empty() {
                break;
            }
            candidates = std::mem::take(&mut next);
        }
        best.map(|(_, s)| s)
    }

    /// Projections of `x` onto the tank's inner box (if outside it) and onto the faces of
    /// every solid that contains it.
    fn projections(&self, x: &Vector<f64, D>, out: &mut Vec<Vector<f64, D>>) {
        if let Some(t) = &self.tank {
            let mut s = *x;
            for k in 0..D {
                let upper = if t.open_top && k == D - 1 {
                    f64::INFINITY
                } else {
                    t.max[k]
                };
                s[k] = x[k].clamp(t.min[k], upper);
            }
            if s != *x {
                out.push(s);
            }
        }
        for solid in self.solids.iter().chain(&self.moving_solids) {
            solid.surface_candidates(x, out);
        }
    }

    /// The vector from the solid particle at `x` to its ghost node, `2 (s − x)` with `s` its
    /// [`surface_point`](Self::surface_point).
    pub fn ghost_offset(&self, x: &Vector<f64, D>, spacing: f64) -> Option<Vector<f64, D>> {
        self.surface_point(x, spacing).map(|s| (s - x) * 2.0)
    }
}

/// `sign` times the unit vector along axis `k`.
fn axis<const D: usize>(k: usize, sign: f64) -> Vector<f64, D> {
    let mut n = Vector::zeros();
    n[k] = sign;
    n
}

impl<const D: usize> SolidShape<D> {
    /// Calls `visit(distance, outward normal)` for the surfaces of the shape nearer to `q`
    /// than `reach`: from outside, the nearest point of the shape (on an edge or corner the
    /// normal is diagonal); from inside, each face (negative distance) for which `wetted`
    /// holds of a point just outside it.
    fn visit_surfaces(
        &self,
        q: &Vector<f64, D>,
        reach: f64,
        wetted: &dyn Fn(&Vector<f64, D>) -> bool,
        visit: &mut dyn FnMut(f64, Vector<f64, D>),
    ) {
        let mut from_nearest = |nearest: Vector<f64, D>| {
            let d = q - nearest;
            let distance = d.norm();
            if distance < reach && distance > 0.0 {
                visit(distance, d / distance);
            }
        };
        match self {
            Self::Cuboid { min, max } => {
                if !self.contains(q, 0.0) {
                    from_nearest(Vector::from_fn(|k, _| q[k].clamp(min[k], max[k])));
                    return;
                }
                for k in 0..D {
                    for (depth, sign) in [(q[k] - min[k], -1.0), (max[k] - q[k], 1.0)] {
                        let n = axis(k, sign);
                        if depth < reach && wetted(&(q + n * (depth + 1e-9))) {
                            visit(-depth, n);
                        }
                    }
                }
            }
            Self::Ball { centre, radius } => {
                let d = q - centre;
                let r = d.norm();
                if r > 0.0 && r - radius < reach {
                    visit(r - radius, d / r);
                }
            }
            Self::Cylinder {
                base,
                radius,
                height,
            } => {
                let axial = q[D - 1] - base[D - 1];
                let mut radial = q - base;
                radial[D - 1] = 0.0;
                let r = radial.norm();
                if !self.contains(q, 0.0) {
                    let scale = if r > *radius { radius / r } else { 1.0 };
                    let mut nearest = base + radial * scale;
                    nearest[D - 1] = base[D - 1] + axial.clamp(0.0, *height);
                    from_nearest(nearest);
                    return;
                }
                let faces = [
                    (axial, axis(D - 1, -1.0)),
                    (height - axial, axis(D - 1, 1.0)),
                ];
                for (depth, n) in faces {
                    if depth < reach && wetted(&(q + n * (depth + 1e-9))) {
                        visit(-depth, n);
                    }
                }
                if r > 0.0 && radius - r < reach {
                    let n = radial / r;
                    if wetted(&(q + n * (radius - r + 1e-9))) {
                        visit(r - radius, n);
                    }
                }
            }
        }
    }
}

/// The tank's inner faces and the fixed solids' faces; moving solids are not included (their
/// shapes are where they were at t = 0).
impl<const D: usize> WallSurface<D> for WallGeometry<D> {
    fn visit_surfaces(
        &self,
        q: &Vector<f64, D>,
        reach: f64,
        visit: &mut dyn FnMut(f64, Vector<f64, D>),
    ) {
        if let Some(t) = &self.tank {
            for k in 0..D {
                let n = axis::<D>(k, 1.0);
                let below = q[k] - t.min[k];
                if below < reach {
                    visit(below, n);
                }
                let above = t.max[k] - q[k];
                if above < reach && !(t.open_top && k == D - 1) {
                    visit(above, -n);
                }
            }
        }
        let wetted = |x: &Vector<f64, D>| self.in_fluid_region(x);
        for solid in &self.solids {
            solid.visit_surfaces(q, reach, &wetted, visit);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: [f64; 3]) -> Vector<f64, 3> {
        Vector::from(x)
    }

    fn tank_and_box() -> WallGeometry<3> {
        WallGeometry {
            tank: Some(TankBox {
                min: v([0.0; 3]),
                max: v([1.0, 1.0, 1.0]),
                open_top: true,
            }),
            solids: vec![SolidShape::Cuboid {
                min: v([0.5, 0.4, 0.0]),
                max: v([0.6, 0.6, 0.2]),
            }],
            moving_solids: vec![],
        }
    }

    #[test]
    fn wall_particles_mirror_across_their_wall_and_corners_diagonally() {
        let g = tank_and_box();
        let dp = 0.02;
        // Floor, second layer: straight up.
        let off = g.ghost_offset(&v([0.3, 0.3, -0.03]), dp).unwrap();
        assert!((off - v([0.0, 0.0, 0.06])).norm() < 1e-12, "{off:?}");
        // The corner of floor and two walls: through the corner point.
        let off = g.ghost_offset(&v([-0.01, -0.01, -0.01]), dp).unwrap();
        assert!((off - v([0.02, 0.02, 0.02])).norm() < 1e-12, "{off:?}");
        // Above the open top there is no wall: a side-wall particle mirrors sideways.
        let off = g.ghost_offset(&v([1.01, 0.5, 0.99]), dp).unwrap();
        assert!((off - v([-0.02, 0.0, 0.0])).norm() < 1e-12, "{off:?}");
        // Inside the box: the nearer face...
        let off = g.ghost_offset(&v([0.51, 0.5, 0.1]), dp).unwrap();
        assert!((off - v([-0.02, 0.0, 0.0])).norm() < 1e-12, "{off:?}");
        // ...but never the face standing on the floor, even when it is as near.
        let off = g.ghost_offset(&v([0.51, 0.5, 0.01]), dp).unwrap();
        assert!((off - v([-0.02, 0.0, 0.0])).norm() < 1e-12, "{off:?}");
        // A floor particle under the box's edge mirrors through the edge where box and floor
        // meet; one under its middle, through the nearer edge (beyond the kernel's reach).
        let off = g.ghost_offset(&v([0.51, 0.5, -0.01]), dp).unwrap();
        assert!((off - v([-0.02, 0.0, 0.02])).norm() < 1e-12, "{off:?}");
        let off = g.ghost_offset(&v([0.55, 0.5, -0.01]), dp).unwrap();
        assert!(off.norm() > 0.09, "{off:?}");
        // A floor particle exactly in the plane of a side wall (a lattice whose spacing does
        // not divide the tank: the Kleefsman tank at dp 0.04) mirrors across the floor; it
        // had no ghost node while the tank's faces were not part of the fluid region.
        for x in [v([1.0, 0.5, -0.01]), v([0.0, 0.5, -0.03])] {
            let off = g.ghost_offset(&x, dp).unwrap();
            assert!(
                (off - v([0.0, 0.0, -2.0 * x.z])).norm() < 1e-12,
                "{x:?}: {off:?}"
            );
        }
    }

    #[test]
    fn surfaces_near_a_point_have_signed_distances_and_fluid_side_normals() {
        let g = tank_and_box();
        let seen = |q: [f64; 3], reach: f64| {
            let mut out = Vec::new();
            g.visit_surfaces(&v(q), reach, &mut |d, n| out.push((d, n)));
            out
        };
        let near = |(d, n): (f64, Vector<f64, 3>), d0: f64, n0: [f64; 3]| {
            (d - d0).abs() < 1e-12 && (n - v(n0)).norm() < 1e-12
        };
        // Above the floor, away from everything: the floor only.
        let s = seen([0.3, 0.3, 0.01], 0.02);
        assert!(s.len() == 1 && near(s[0], 0.01, [0.0, 0.0, 1.0]), "{s:?}");
        // Below the floor (inside the wall): a negative distance, still pointing up.
        let s = seen([0.3, 0.3, -0.005], 0.02);
        assert!(s.len() == 1 && near(s[0], -0.005, [0.0, 0.0, 1.0]), "{s:?}");
        // Beside the box's upstream face, outside it: the face, normal away from the box.
        let s = seen([0.61, 0.5, 0.1], 0.02);
        assert!(s.len() == 1 && near(s[0], 0.01, [1.0, 0.0, 0.0]), "{s:?}");
        // Off the box's vertical edge: the edge, with a diagonal normal.
        let s = seen([0.61, 0.61, 0.1], 0.02);
        let r = 0.01 * 2f64.sqrt();
        assert!(
            s.len() == 1 && near(s[0], r, [0.5f64.sqrt(), 0.5f64.sqrt(), 0.0]),
            "{s:?}"
        );
        // Inside the box near its face: that face with a negative distance (and the tank's
        // floor below); never the face the box stands on (the floor is there, not fluid), even
        // when nearer.
        let s = seen([0.595, 0.5, 0.004], 0.02);
        assert!(s.len() == 2, "{s:?}");
        assert!(near(s[0], 0.004, [0.0, 0.0, 1.0]), "{s:?}");
        assert!(near(s[1], -0.005, [1.0, 0.0, 0.0]), "{s:?}");
        // The open top has no surface.
        assert!(seen([0.3, 0.3, 0.995], 0.02).is_empty());
    }

    #[test]
    fn balls_and_cylinders_mirror_radially() {
        let g = WallGeometry::<3> {
            tank: None,
            solids: vec![
                SolidShape::Ball {
                    centre: v([0.0; 3]),
                    radius: 0.1,
                },
                SolidShape::Cylinder {
                    base: v([1.0, 0.0, 0.0]),
                    radius: 0.1,
                    height: 1.0,
                },
            ],
            moving_solids: vec![],
        };
        let off = g.ghost_offset(&v([0.09, 0.0, 0.0]), 0.02).unwrap();
        assert!((off - v([0.02, 0.0, 0.0])).norm() < 1e-12);
        let off = g.ghost_offset(&v([1.0, 0.09, 0.5]), 0.02).unwrap();
        assert!((off - v([0.0, 0.02, 0.0])).norm() < 1e-12);
        let off = g.ghost_offset(&v([1.0, 0.0, 0.99]), 0.02).unwrap();
        assert!((off - v([0.0, 0.0, 0.02])).norm() < 1e-12);
    }
}
