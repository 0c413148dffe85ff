//! Run-time guards shared by the solvers: cheap checks, always on, that stop a run (or warn)
//! the moment it leaves the physics instead of producing plausible-looking garbage.

use crate::real::{Real, Vector};

/// What a guard does when it trips.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum GuardAction {
    /// End the run with the guard's error (default).
    #[default]
    Stop,
    /// Record a warning (see the solvers' `warnings()`) and go on.
    Warn,
}

impl GuardAction {
    /// Most warnings a solver keeps under [`GuardAction::Warn`].
    pub const MAX_WARNINGS: usize = 100;

    /// What a solver does with a guard's verdict: `Err` when it tripped under `Stop`; under
    /// `Warn`, the message joins `warnings` (up to [`MAX_WARNINGS`](Self::MAX_WARNINGS)) and
    /// the run goes on.
    pub fn handle<E: std::fmt::Display>(
        self,
        tripped: Option<E>,
        warnings: &mut Vec<String>,
    ) -> Result<(), E> {
        match (tripped, self) {
            (None, _) => Ok(()),
            (Some(e), GuardAction::Stop) => Err(e),
            (Some(e), GuardAction::Warn) => {
                if warnings.len() < Self::MAX_WARNINGS {
                    warnings.push(e.to_string());
                }
                Ok(())
            }
        }
    }
}

/// Detects fluid particles that went through a wall: a grid of cells of size `dp` centred on
/// the solid lattice, where a cell is *inner* when it and all its 3^D − 1 neighbours hold
/// solid particles (the layers behind a wall's first one). Edge and corner neighbours count
/// too, so the cells of a floor under the edge of a box standing on it (whose diagonal
/// neighbour is open fluid) are not inner: a particle squeezed into that corner has not gone
/// through anything. A fluid particle in an inner cell
/// has crossed the first layer. One bit per cell of the solids' bounding box; a lookup per
/// fluid particle per step.
#[derive(Clone, Debug)]
pub struct WallGuard<T: Real, const D: usize> {
    origin: Vector<T, D>,
    inverse_dp: T,
    dims: [usize; D],
    inner: Vec<u64>,
}

impl<T: Real, const D: usize> WallGuard<T, D> {
    /// The guard of solids at `positions` on a lattice of spacing `dp`; `None` when there are
    /// no solids or their bounding box would need more than 2^32 cells.
    pub fn new(positions: &[Vector<T, D>], dp: T) -> Option<Self> {
        let first = positions.first()?;
        let (mut lo, mut hi) = (*first, *first);
        for x in positions {
            lo = lo.inf(x);
            hi = hi.sup(x);
        }
        // Cells centred on the particles, with one spare cell on each side.
        let origin = lo - Vector::repeat(dp * T::of(1.5));
        let inverse_dp = T::one() / dp;
        let mut dims = [0usize; D];
        let mut total = 1usize;
        for k in 0..D {
            dims[k] = ((hi[k] - origin[k]) * inverse_dp).to_f64().floor() as usize + 2;
            total = total.checked_mul(dims[k])?;
        }
        if total > 1 << 32 {
            return None;
        }
        let mut occupied = vec![false; total];
        let guard = Self {
            origin,
            inverse_dp,
            dims,
            inner: vec![0; total.div_ceil(64)],
        };
        for x in positions {
            if let Some(c) = guard.cell(x) {
                occupied[c] = true;
            }
        }
        let mut inner = guard.inner.clone();
        let mut stride = [1usize; D];
        for k in 1..D {
            stride[k] = stride[k - 1] * dims[k - 1];
        }
        // Offsets of the 3^D − 1 neighbours (faces, edges and corners) in the flat index.
        let mut offsets: Vec<isize> = vec![0];
        for &step in &stride {
            offsets = offsets
                .iter()
                .flat_map(|&o| [-1isize, 0, 1].map(|d| o + d * step as isize))
                .collect();
        }
        for (c, &occ) in occupied.iter().enumerate() {
            if !occ {
                continue;
            }
            let interior = (0..D).all(|k| {
                let i = (c / stride[k]) % dims[k];
                i > 0 && i + 1 < dims[k]
            });
            if interior && offsets.iter().all(|&o| occupied[(c as isize + o) as usize]) {
                inner[c / 64] |= 1 << (c % 64);
            }
        }
        Some(Self { inner, ..guard })
    }

    fn cell(&self, x: &Vector<T, D>) -> Option<usize> {
        let mut c = 0;
        let mut stride = 1;
        for k in 0..D {
            let f = ((x[k] - self.origin[k]) * self.inverse_dp).to_f64();
            if f.is_nan() || f < 0.0 {
                return None;
            }
            let i = f as usize;
            if i >= self.dims[k] {
                return None;
            }
            c += i * stride;
            stride *= self.dims[k];
        }
        Some(c)
    }

    /// Whether `x` lies in an inner solid cell (behind a wall's first layer).
    #[inline]
    pub fn penetrated(&self, x: &Vector<T, D>) -> bool {
        self.cell(x)
            .is_some_and(|c| self.inner[c / 64] & (1 << (c % 64)) != 0)
    }

    /// The grid as a backend uploads it: lower corner, `1/dp`, cells per axis, and the inner
    /// bits (cell `c`, with x fastest, is bit `c % 64` of word `c / 64`).
    pub fn raw_parts(&self) -> (&Vector<T, D>, T, &[usize; D], &[u64]) {
        (&self.origin, self.inverse_dp, &self.dims, &self.inner)
    }

    /// Number of inner cells.
    pub fn inner_cells(&self) -> usize {
        self.inner.iter().map(|w| w.count_ones() as usize).sum()
    }
}

/// What one pass of a solver's guards found over its fluid particles: the largest error (and
/// its particle) and the first particle through a wall. Reduced in parallel with
/// [`merge`](Self::merge).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GuardScan<T> {
    /// Largest error and the index of its particle (`usize::MAX` when none was seen).
    pub worst: (T, usize),
    /// Lowest index of a particle in an inner wall cell.
    pub crossed: Option<usize>,
}

impl<T: Real> GuardScan<T> {
    /// Nothing seen.
    pub fn none() -> Self {
        Self {
            worst: (T::zero(), usize::MAX),
            crossed: None,
        }
    }

    /// Particle `i` with `error`, inside an inner wall cell or not.
    pub fn of(i: usize, error: T, crossed: bool) -> Self {
        Self {
            worst: (error, i),
            crossed: crossed.then_some(i),
        }
    }

    /// The larger error and the lower crossing index of two scans.
    pub fn merge(self, other: Self) -> Self {
        Self {
            worst: if other.worst.0 > self.worst.0 {
                other.worst
            } else {
                self.worst
            },
            crossed: match (self.crossed, other.crossed) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2D floor of three layers under y = 0, ten cells from x = 0.
    fn floor(dp: f64) -> Vec<Vector<f64, 2>> {
        let mut solids = Vec::new();
        for i in 0..10 {
            for layer in 0..3 {
                solids.push(Vector::from([
                    (i as f64 + 0.5) * dp,
                    -(layer as f64 + 0.5) * dp,
                ]));
            }
        }
        solids
    }

    #[test]
    fn a_three_layer_wall_has_one_inner_layer() {
        // A 2D floor of three layers under y = 0, x from 0 to 1 (dp = 0.1): its middle layer
        // (y = −0.15) is inner except at the two ends of the row.
        let dp = 0.1;
        let solids = floor(dp);
        let guard = WallGuard::new(&solids, dp).unwrap();
        assert_eq!(guard.inner_cells(), 8);
        assert!(guard.penetrated(&Vector::from([0.45, -0.15])));
        assert!(guard.penetrated(&Vector::from([0.41, -0.11])));
        assert!(
            !guard.penetrated(&Vector::from([0.45, -0.05])),
            "first layer is not inner"
        );
        assert!(!guard.penetrated(&Vector::from([0.45, 0.05])), "fluid side");
        assert!(
            !guard.penetrated(&Vector::from([0.45, -0.25])),
            "outer layer"
        );
        assert!(!guard.penetrated(&Vector::from([f64::NAN, 0.0])));
        assert!(WallGuard::<f64, 2>::new(&[], dp).is_none());
    }

    #[test]
    fn the_floor_under_a_box_edge_is_not_inner() {
        // Floor as above, with a block of 3 × 2 cells standing on it at x ∈ [0.3, 0.6]: the
        // floor's first layer under the block's middle column is enclosed (inner), under its
        // edge columns the open fluid touches it diagonally (not inner).
        let dp = 0.1;
        let mut solids = floor(dp);
        for i in 3..6 {
            for k in 0..2 {
                solids.push(Vector::from([(i as f64 + 0.5) * dp, (k as f64 + 0.5) * dp]));
            }
        }
        let guard = WallGuard::new(&solids, dp).unwrap();
        assert!(
            guard.penetrated(&Vector::from([0.45, -0.05])),
            "under the middle of the block"
        );
        assert!(
            !guard.penetrated(&Vector::from([0.59, -0.01])),
            "under the block's edge"
        );
        assert!(
            !guard.penetrated(&Vector::from([0.35, -0.05])),
            "under the other edge"
        );
    }
}
