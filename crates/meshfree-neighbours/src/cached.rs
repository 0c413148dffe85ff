use meshfree_core::{
    Neighbour, NeighbourError, NeighbourSearch, Permutation, PointQuery, Real, Vector,
};
use rayon::prelude::*;

/// Particles per block of the stored lists (one parallel task each).
const BLOCK: usize = 1024;

/// The stored neighbours of one block of consecutive particles.
#[derive(Clone, Debug, Default)]
struct Block {
    /// `start[k]..start[k + 1]` index the neighbours of the block's `k`-th particle.
    start: Vec<u32>,
    neighbours: Vec<u32>,
    /// Whether the `k`-th particle's neighbours were stored.
    stored: Vec<bool>,
}

/// A neighbour search that can store the neighbours it finds, so that several passes over
/// positions that have not moved read a list of indices instead of searching again.
///
/// [`cache`](Self::cache) runs the inner search once for the chosen particles and keeps each
/// one's neighbour indices in the order the search visited them; until
/// [`clear_cache`](Self::clear_cache) or the next [`update`](NeighbourSearch::update),
/// [`for_each_neighbour`](NeighbourSearch::for_each_neighbour) of a stored particle walks its
/// list, recomputing offset and distance from the positions it is given with
/// [`Neighbour::at`], as [`CellList`](crate::CellList) and [`BruteForce`](crate::BruteForce)
/// compute them, so a pass over the list gives the same bits as a pass over the search. Particles not
/// stored, and every point query, go to the inner search.
///
/// The list describes the positions it was built from: the caller clears it before moving
/// particles (a stale list would still report distances from the new positions, but miss pairs
/// that came within the radius).
///
/// ```
/// use meshfree_core::{NeighbourSearch, Vector};
/// use meshfree_neighbours::{CachedSearch, CellList};
///
/// let positions: Vec<Vector<f64, 2>> =
///     (0..100).map(|k| Vector::from([(k % 10) as f64 * 0.1, (k / 10) as f64 * 0.1])).collect();
/// let cells = CellList::new(Vector::from([0.0, 0.0]), Vector::from([1.0, 1.0]), 0.15)?;
/// let mut search = CachedSearch::new(cells);
/// let perm = search.update(&positions)?.clone();
/// let sorted: Vec<_> = (0..positions.len()).map(|k| positions[perm.old_index(k)]).collect();
/// search.cache(&sorted, |_| true);
/// let (mut listed, mut searched) = (0, 0);
/// search.for_each_neighbour(&sorted, 42, |_| listed += 1);
/// search.inner().for_each_neighbour(&sorted, 42, |_| searched += 1);
/// assert_eq!((listed, searched), (8, 8));
/// # Ok::<(), meshfree_core::NeighbourError>(())
/// ```
#[derive(Clone, Debug)]
pub struct CachedSearch<S> {
    search: S,
    blocks: Vec<Block>,
    cached: bool,
}

impl<S> CachedSearch<S> {
    /// Wraps `search`, with nothing stored.
    pub fn new(search: S) -> Self {
        Self {
            search,
            blocks: Vec::new(),
            cached: false,
        }
    }

    /// The inner search.
    pub fn inner(&self) -> &S {
        &self.search
    }

    /// The inner search, the stored lists dropped.
    pub fn into_inner(self) -> S {
        self.search
    }

    /// Forgets the stored lists (their buffers are kept for the next [`cache`](Self::cache)).
    pub fn clear_cache(&mut self) {
        self.cached = false;
    }

    /// Whether particle `i`'s neighbours are stored.
    pub fn is_cached(&self, i: usize) -> bool {
        self.stored(i).is_some()
    }

    /// Particle `i`'s stored neighbour indices, if it has a list.
    #[inline]
    fn stored(&self, i: usize) -> Option<&[u32]> {
        if !self.cached {
            return None;
        }
        let (block, k) = (self.blocks.get(i / BLOCK)?, i % BLOCK);
        (*block.stored.get(k)?)
            .then(|| &block.neighbours[block.start[k] as usize..block.start[k + 1] as usize])
    }

    /// Number of stored neighbour indices.
    pub fn cached_pairs(&self) -> usize {
        if self.cached {
            self.blocks.iter().map(|b| b.neighbours.len()).sum()
        } else {
            0
        }
    }

    /// Runs the inner search for every particle `i` with `include(i)` (in parallel, blocks of
    /// consecutive particles) and stores the indices it visits. `positions` are those of the
    /// last [`update`](NeighbourSearch::update), reordered.
    pub fn cache<T: Real, const D: usize>(
        &mut self,
        positions: &[Vector<T, D>],
        include: impl Fn(usize) -> bool + Sync,
    ) where
        S: NeighbourSearch<T, D>,
    {
        let n = positions.len();
        self.blocks.resize_with(n.div_ceil(BLOCK), Block::default);
        let search = &self.search;
        self.blocks
            .par_iter_mut()
            .enumerate()
            .for_each(|(b, block)| {
                block.start.clear();
                block.neighbours.clear();
                block.stored.clear();
                block.start.push(0);
                for i in b * BLOCK..((b + 1) * BLOCK).min(n) {
                    let keep = include(i);
                    if keep {
                        let list = &mut block.neighbours;
                        search.for_each_neighbour(positions, i, |nb| list.push(nb.index as u32));
                    }
                    block.stored.push(keep);
                    block.start.push(block.neighbours.len() as u32);
                }
            });
        self.cached = true;
    }
}

impl<T: Real, const D: usize, S: NeighbourSearch<T, D>> PointQuery<T, D> for CachedSearch<S> {
    fn visit_near_point(
        &self,
        positions: &[Vector<T, D>],
        point: &Vector<T, D>,
        visit: &mut dyn FnMut(Neighbour<T, D>),
    ) {
        self.search.visit_near_point(positions, point, visit);
    }
}

impl<T: Real, const D: usize, S: NeighbourSearch<T, D>> NeighbourSearch<T, D> for CachedSearch<S> {
    fn radius(&self) -> T {
        self.search.radius()
    }

    fn len(&self) -> usize {
        self.search.len()
    }

    fn update(&mut self, positions: &[Vector<T, D>]) -> Result<&Permutation, NeighbourError> {
        self.cached = false;
        self.search.update(positions)
    }

    #[inline]
    fn for_each_neighbour<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        mut visit: F,
    ) {
        if let Some(list) = self.stored(i) {
            let point = &positions[i];
            for &j in list {
                let j = j as usize;
                visit(Neighbour::at(j, point, &positions[j]));
            }
            return;
        }
        self.search.for_each_neighbour(positions, i, visit);
    }

    #[inline]
    fn for_each_neighbour_within<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        radius: T,
        mut visit: F,
    ) {
        if self.stored(i).is_some() {
            // The list holds every neighbour: filter it.
            self.for_each_neighbour(positions, i, |nb| {
                if nb.distance <= radius {
                    visit(nb)
                }
            });
            return;
        }
        self.search
            .for_each_neighbour_within(positions, i, radius, visit);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{BruteForce, CellList};
    use rand::{Rng, SeedableRng};

    fn cloud(n: usize, seed: u64) -> Vec<Vector<f64, 3>> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        (0..n)
            .map(|_| Vector::from([rng.gen::<f64>(), rng.gen::<f64>(), 0.5 * rng.gen::<f64>()]))
            .collect()
    }

    fn visits<S: NeighbourSearch<f64, 3>>(
        search: &S,
        positions: &[Vector<f64, 3>],
        i: usize,
    ) -> Vec<(usize, [u64; 3], u64)> {
        let mut out = Vec::new();
        search.for_each_neighbour(positions, i, |nb| {
            out.push((
                nb.index,
                [0, 1, 2].map(|a| nb.offset[a].to_bits()),
                nb.distance.to_bits(),
            ))
        });
        out
    }

    /// The stored lists give the inner search's neighbours in its order, to the bit, for the
    /// particles asked for (more than one block of them), and its close ones for
    /// `for_each_neighbour_within`; the others go to the inner search; an update or a clear
    /// drops the lists.
    #[test]
    fn stored_lists_repeat_the_search_bit_for_bit() {
        let raw = cloud(3000, 7);
        let cells =
            CellList::new(Vector::from([0.0; 3]), Vector::from([1.0, 1.0, 0.5]), 0.08).unwrap();
        let mut search = CachedSearch::new(cells);
        let perm = search.update(&raw).unwrap().clone();
        let positions: Vec<_> = (0..raw.len()).map(|k| raw[perm.old_index(k)]).collect();
        search.cache(&positions, |i| i % 3 != 0);
        assert!(search.cached_pairs() > 10 * raw.len() / 2);
        for i in 0..positions.len() {
            assert_eq!(search.is_cached(i), i % 3 != 0);
            assert_eq!(
                visits(&search, &positions, i),
                visits(search.inner(), &positions, i),
                "particle {i}"
            );
            // The close ones, from the list (stored particles) or the cell scan (the others).
            let (mut listed, mut filtered) = (Vec::new(), Vec::new());
            search.for_each_neighbour_within(&positions, i, 0.03, |nb| {
                listed.push((nb.index, nb.distance.to_bits()))
            });
            search.inner().for_each_neighbour(&positions, i, |nb| {
                if nb.distance <= 0.03 {
                    filtered.push((nb.index, nb.distance.to_bits()))
                }
            });
            assert_eq!(listed, filtered, "particle {i} within 0.03");
        }
        // The same holds over a search that never reorders.
        let mut brute = CachedSearch::new(BruteForce::new(0.08).unwrap());
        brute.update(&raw).unwrap();
        brute.cache(&raw, |_| true);
        for i in (0..raw.len()).step_by(97) {
            assert_eq!(visits(&brute, &raw, i), visits(brute.inner(), &raw, i));
        }
        search.update(&positions).unwrap();
        assert!(!search.is_cached(1));
        assert_eq!(search.cached_pairs(), 0);
        search.cache(&positions, |_| true);
        search.clear_cache();
        assert!(!search.is_cached(1));
    }

    /// A list is of the positions it was built from: moved particles keep their old
    /// neighbours (the reason the caller clears it before moving them).
    #[test]
    fn a_list_keeps_the_pairs_of_its_own_positions() {
        let mut positions = vec![
            Vector::from([0.1, 0.1, 0.1]),
            Vector::from([0.15, 0.1, 0.1]),
        ];
        let cells = CellList::new(Vector::from([0.0; 3]), Vector::from([1.0; 3]), 0.1).unwrap();
        let mut search = CachedSearch::new(cells);
        search.update(&positions).unwrap();
        search.cache(&positions, |_| true);
        positions[1][0] = 0.3;
        let mut listed: Vec<f64> = Vec::new();
        search.for_each_neighbour(&positions, 0, |nb| listed.push(nb.distance));
        assert_eq!(listed.len(), 1);
        assert!((listed[0] - 0.2).abs() < 1e-15);
        search.clear_cache();
        let mut searched = 0;
        search.for_each_neighbour(&positions, 0, |_| searched += 1);
        assert_eq!(searched, 0);
    }
}
