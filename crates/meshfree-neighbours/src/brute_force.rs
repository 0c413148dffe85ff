use meshfree_core::{
    Neighbour, NeighbourError, NeighbourSearch, PairSchedule, ParameterError, Permutation,
    PointQuery, Real, Vector,
};

/// The O(N²) neighbour search: checks every pair. A reference for tests and a fallback for
/// tiny sets; it never reorders particles.
#[derive(Clone, Debug)]
pub struct BruteForce<T: Real, const D: usize> {
    radius: T,
    radius2: T,
    identity: Permutation,
}

impl<T: Real, const D: usize> BruteForce<T, D> {
    /// Search for pairs with `|r_ij| ≤ radius`; errors unless `radius > 0`.
    pub fn new(radius: T) -> Result<Self, NeighbourError> {
        ParameterError::check_positive("radius", radius.to_f64())?;
        Ok(Self {
            radius,
            radius2: radius * radius,
            identity: Permutation::identity(0),
        })
    }
}

impl<T: Real, const D: usize> BruteForce<T, D> {
    /// Calls `visit` for every particle of `candidates` (indices into `positions`, `skip`
    /// excepted) within the radius of `point`.
    fn scan(
        &self,
        positions: &[Vector<T, D>],
        point: &Vector<T, D>,
        candidates: std::ops::Range<usize>,
        skip: usize,
        mut visit: impl FnMut(Neighbour<T, D>),
    ) {
        for index in candidates.filter(|&j| j != skip) {
            let offset = point - positions[index];
            let r2 = offset.norm_squared();
            if r2 <= self.radius2 {
                visit(Neighbour {
                    index,
                    offset,
                    distance: r2.sqrt(),
                });
            }
        }
    }
}

impl<T: Real, const D: usize> PointQuery<T, D> for BruteForce<T, D> {
    fn visit_near_point(
        &self,
        positions: &[Vector<T, D>],
        point: &Vector<T, D>,
        visit: &mut dyn FnMut(Neighbour<T, D>),
    ) {
        self.scan(positions, point, 0..positions.len(), usize::MAX, visit);
    }
}

/// One slab holding every particle (a serial schedule); a particle's forward neighbours are
/// those of larger index.
impl<T: Real, const D: usize> PairSchedule<T, D> for BruteForce<T, D> {
    fn slab_count(&self) -> usize {
        1
    }

    fn for_each_slab_range(&self, _slab: usize, mut visit: impl FnMut(std::ops::Range<usize>)) {
        visit(0..self.identity.len())
    }

    fn for_each_forward_neighbour<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        visit: F,
    ) {
        self.scan(positions, &positions[i], i + 1..positions.len(), i, visit);
    }
}

impl<T: Real, const D: usize> NeighbourSearch<T, D> for BruteForce<T, D> {
    fn radius(&self) -> T {
        self.radius
    }

    fn len(&self) -> usize {
        self.identity.len()
    }

    fn update(&mut self, positions: &[Vector<T, D>]) -> Result<&Permutation, NeighbourError> {
        if let Some(index) = positions.iter().position(|x| x.iter().any(|c| !c.finite())) {
            return Err(NeighbourError::NonFinitePosition { index });
        }
        if self.identity.len() != positions.len() {
            self.identity = Permutation::identity(positions.len());
        }
        Ok(&self.identity)
    }

    fn for_each_neighbour<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        visit: F,
    ) {
        self.scan(positions, &positions[i], 0..positions.len(), i, visit);
    }
}
