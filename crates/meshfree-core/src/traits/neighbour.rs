use crate::error::NeighbourError;
use crate::permutation::Permutation;
use crate::real::{Real, Vector};

/// One neighbour `j` of a particle or point `i`, as handed to a visitor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Neighbour<T: Real, const D: usize> {
    /// Index of the neighbour in the (cell-sorted) particle arrays.
    pub index: usize,
    /// `r_ij = x_i − x_j` (the SPH convention of Eq. (3); MPS's `r_j − r_i` is its negative).
    pub offset: Vector<T, D>,
    /// `|r_ij|`, never above the search radius.
    pub distance: T,
}

impl<T: Real, const D: usize> Neighbour<T, D> {
    /// Neighbour `index`, at `position`, of the particle or point at `point`:
    /// `offset = point − position` and `distance = √(offset · offset)`, the arithmetic every
    /// search of the workspace uses, so that they hand out the same bits for the same pair.
    #[inline]
    pub fn at(index: usize, point: &Vector<T, D>, position: &Vector<T, D>) -> Self {
        let offset = point - position;
        Self {
            index,
            offset,
            distance: offset.norm_squared().sqrt(),
        }
    }
}

/// Queries around an arbitrary point, object-safe so that probes can hold `&dyn PointQuery`.
///
/// # Example
/// Particles on a line, found by binary search (a query of the kind a probe makes):
/// ```
/// use meshfree_core::{Neighbour, PointQuery, Vector};
///
/// /// Positions sorted by x; visits those within `radius` of the point.
/// struct SortedLine { radius: f64 }
/// impl PointQuery<f64, 1> for SortedLine {
///     fn visit_near_point(&self, positions: &[Vector<f64, 1>], point: &Vector<f64, 1>,
///                         visit: &mut dyn FnMut(Neighbour<f64, 1>)) {
///         let first = positions.partition_point(|x| x.x < point.x - self.radius);
///         for (index, x) in positions.iter().enumerate().skip(first) {
///             if x.x > point.x + self.radius { break; }
///             visit(Neighbour::at(index, point, x));
///         }
///     }
/// }
/// let line: Vec<Vector<f64, 1>> = (0..10).map(|i| Vector::from([0.1 * i as f64])).collect();
/// let query: &dyn PointQuery<f64, 1> = &SortedLine { radius: 0.15 };
/// let mut found = Vec::new();
/// query.visit_near_point(&line, &Vector::from([0.42]), &mut |nb| found.push(nb.index));
/// assert_eq!(found, [3, 4, 5]);
/// ```
pub trait PointQuery<T: Real, const D: usize>: Send + Sync {
    /// Calls `visit` for every particle within the search radius of `point`
    /// (`offset = point − x_j`). `positions` are the sorted positions the search was built for.
    fn visit_near_point(
        &self,
        positions: &[Vector<T, D>],
        point: &Vector<T, D>,
        visit: &mut dyn FnMut(Neighbour<T, D>),
    );
}

/// A neighbour search: after [`update`](Self::update) on a set of positions, it knows for each
/// particle the others within [`radius`](Self::radius) (distance `≤ radius`, self excluded).
///
/// `update` may reorder particles (a cell list sorts them by cell for memory locality). The
/// order is returned as a [`Permutation`]; the caller applies it to every per-particle field,
/// and all later queries take the *reordered* positions and hand out reordered indices.
///
/// # Example
/// ```
/// use meshfree_core::{NeighbourSearch, NeighbourError, Neighbour, Permutation, PointQuery, Real, Vector};
///
/// /// The O(N²) search: a reference for tests.
/// struct AllPairs { radius: f64, perm: Permutation }
/// impl PointQuery<f64, 1> for AllPairs {
///     fn visit_near_point(&self, pos: &[Vector<f64, 1>], p: &Vector<f64, 1>,
///                         visit: &mut dyn FnMut(Neighbour<f64, 1>)) {
///         for (index, x) in pos.iter().enumerate() {
///             let offset = p - x;
///             let distance = offset.norm();
///             if distance <= self.radius { visit(Neighbour { index, offset, distance }) }
///         }
///     }
/// }
/// impl NeighbourSearch<f64, 1> for AllPairs {
///     fn radius(&self) -> f64 { self.radius }
///     fn len(&self) -> usize { self.perm.len() }
///     fn update(&mut self, pos: &[Vector<f64, 1>]) -> Result<&Permutation, NeighbourError> {
///         self.perm = Permutation::identity(pos.len());
///         Ok(&self.perm)
///     }
///     fn for_each_neighbour<F: FnMut(Neighbour<f64, 1>)>(&self, pos: &[Vector<f64, 1>], i: usize, mut visit: F) {
///         self.visit_near_point(pos, &pos[i], &mut |n| if n.index != i { visit(n) });
///     }
/// }
///
/// let positions = [Vector::from([0.0]), Vector::from([0.5]), Vector::from([2.0])];
/// let mut search = AllPairs { radius: 1.0, perm: Permutation::default() };
/// search.update(&positions).unwrap();
/// let mut count = 0;
/// search.for_each_neighbour(&positions, 0, |_| count += 1);
/// assert_eq!(count, 1);
/// ```
pub trait NeighbourSearch<T: Real, const D: usize>: PointQuery<T, D> {
    /// Search radius: pairs with `|r_ij| ≤ radius` are reported.
    fn radius(&self) -> T;

    /// Number of particles of the last update.
    fn len(&self) -> usize;

    /// `true` when the last update had no particle.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Rebuilds the search for `positions` (in their current order) and returns the order the
    /// caller must apply before querying. On error the previous state is left unusable for the
    /// new positions and nothing is reordered.
    fn update(&mut self, positions: &[Vector<T, D>]) -> Result<&Permutation, NeighbourError>;

    /// Calls `visit` for every neighbour `j ≠ i` of particle `i` with `|r_ij| ≤ radius`.
    /// `positions` must be the reordered positions of the last update (particles may have
    /// moved since, by less than whatever margin the caller built into the radius).
    fn for_each_neighbour<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        visit: F,
    );

    /// Calls `visit` for the neighbours `j ≠ i` of particle `i` with `|r_ij| ≤ radius`, where
    /// `radius` is at most [`radius`](Self::radius) (a larger one counts as the search radius):
    /// those of [`for_each_neighbour`](Self::for_each_neighbour), in its order, for a pass
    /// that needs only the close ones (a collision model, say). A search may scan only the
    /// part of its structure that can hold them; motion since the last update is allowed as
    /// for `for_each_neighbour`, within whatever margin the caller built into `radius`.
    ///
    /// The default filters [`for_each_neighbour`](Self::for_each_neighbour).
    fn for_each_neighbour_within<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        radius: T,
        mut visit: F,
    ) {
        self.for_each_neighbour(positions, i, |nb| {
            if nb.distance <= radius {
                visit(nb)
            }
        });
    }
}

/// The most neighbour indices one call of [`PairSchedule::for_each_forward_batch`] hands out.
pub const FORWARD_BATCH: usize = 64;

/// A neighbour search that also schedules each pair once for parallel evaluation: what the SPH
/// solver's once-per-pair pass (Newton's third law) needs of its fluid search.
///
/// The particles split into [`slab_count`](Self::slab_count) slabs, each given as ranges of
/// (reordered) indices; the forward neighbours of a particle of slab `k`
/// ([`for_each_forward_neighbour`](Self::for_each_forward_neighbour): every pair within the
/// radius from exactly one of its two particles) lie in slabs `k` and `k + 1`. So the even slabs
/// can be processed in parallel, then the odd ones, with no two tasks writing one particle.
/// One slab holding everything is a valid (serial) schedule.
///
/// # Example
/// The O(N²) search as one slab, each pair from its lower index:
/// ```
/// use meshfree_core::{Neighbour, NeighbourError, NeighbourSearch, PairSchedule, Permutation,
///     PointQuery, Vector};
///
/// struct OneSlab { radius: f64, perm: Permutation }
/// impl PointQuery<f64, 2> for OneSlab {
///     fn visit_near_point(&self, pos: &[Vector<f64, 2>], p: &Vector<f64, 2>,
///                         visit: &mut dyn FnMut(Neighbour<f64, 2>)) {
///         for (index, x) in pos.iter().enumerate() {
///             let nb = Neighbour::at(index, p, x);
///             if nb.distance <= self.radius { visit(nb) }
///         }
///     }
/// }
/// impl NeighbourSearch<f64, 2> for OneSlab {
///     fn radius(&self) -> f64 { self.radius }
///     fn len(&self) -> usize { self.perm.len() }
///     fn update(&mut self, pos: &[Vector<f64, 2>]) -> Result<&Permutation, NeighbourError> {
///         self.perm = Permutation::identity(pos.len());
///         Ok(&self.perm)
///     }
///     fn for_each_neighbour<F: FnMut(Neighbour<f64, 2>)>(&self, pos: &[Vector<f64, 2>], i: usize, mut visit: F) {
///         self.visit_near_point(pos, &pos[i], &mut |n| if n.index != i { visit(n) });
///     }
/// }
/// impl PairSchedule<f64, 2> for OneSlab {
///     fn slab_count(&self) -> usize { 1 }
///     fn for_each_slab_range(&self, _slab: usize, mut visit: impl FnMut(std::ops::Range<usize>)) {
///         visit(0..self.perm.len());
///     }
///     fn for_each_forward_neighbour<F: FnMut(Neighbour<f64, 2>)>(&self, pos: &[Vector<f64, 2>], i: usize, mut visit: F) {
///         self.for_each_neighbour(pos, i, |n| if n.index > i { visit(n) });
///     }
/// }
/// let pos = [Vector::from([0.0, 0.0]), Vector::from([0.1, 0.0]), Vector::from([0.0, 0.1])];
/// let mut search = OneSlab { radius: 0.12, perm: Permutation::default() };
/// search.update(&pos).unwrap();
/// let mut pairs = Vec::new();
/// for i in 0..pos.len() {
///     search.for_each_forward_batch(&pos, i, |batch| pairs.extend(batch.iter().map(|&j| (i, j))));
/// }
/// assert_eq!(pairs, [(0, 1), (0, 2)]); // each pair once; (1, 2) is 0.141 apart
/// ```
pub trait PairSchedule<T: Real, const D: usize>: NeighbourSearch<T, D> {
    /// Number of slabs.
    fn slab_count(&self) -> usize;

    /// Calls `visit` with the index ranges that make up slab `slab` (`< slab_count()`).
    fn for_each_slab_range(&self, slab: usize, visit: impl FnMut(std::ops::Range<usize>));

    /// Calls `visit` for every neighbour `j` of particle `i` within the radius that comes after
    /// `i` in the pair order.
    fn for_each_forward_neighbour<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        visit: F,
    );

    /// The forward neighbours of [`for_each_forward_neighbour`](Self::for_each_forward_neighbour)
    /// as their indices, in the same order, handed to `visit` in batches of at most
    /// [`FORWARD_BATCH`] (the shape a pair loop vectorised over neighbours reads). The caller
    /// recomputes offsets and distances with [`Neighbour::at`]'s arithmetic; a batch may hold
    /// candidates up to the search radius (`≤`), as the per-neighbour visit does.
    fn for_each_forward_batch<F: FnMut(&[u32])>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        mut visit: F,
    ) {
        let mut batch = [0u32; FORWARD_BATCH];
        let mut count = 0;
        self.for_each_forward_neighbour(positions, i, |nb| {
            batch[count] = nb.index as u32;
            count += 1;
            if count == FORWARD_BATCH {
                visit(&batch);
                count = 0;
            }
        });
        if count > 0 {
            visit(&batch[..count]);
        }
    }

    /// [`PointQuery::visit_near_point`] without dynamic dispatch, for hot loops.
    fn for_each_near_point<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        point: &Vector<T, D>,
        mut visit: F,
    ) {
        self.visit_near_point(positions, point, &mut visit)
    }
}
