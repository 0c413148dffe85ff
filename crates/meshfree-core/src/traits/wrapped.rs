//! A search wrapped by a user: one trait of hooks, one wrapper that forwards every query.
//!
//! A type that wraps a neighbour search (to count queries, time rebuilds, log, check) would
//! have to implement [`PointQuery`], [`NeighbourSearch`] and [`PairSchedule`] and forward
//! twelve methods; one forgotten default (say [`PairSchedule::for_each_forward_batch`]) falls
//! back to a slower generic version without a word. [`Hooked`] forwards all of them to the
//! search it holds, every fast path included, and calls the [`SearchHooks`] it is given.

use crate::error::NeighbourError;
use crate::permutation::Permutation;
use crate::real::{Real, Vector};
use crate::traits::neighbour::{Neighbour, NeighbourSearch, PairSchedule, PointQuery};

/// Which query a [`Hooked`] search answers, as [`SearchHooks::on_query`] sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SearchQuery {
    /// The neighbours of particle `i` ([`NeighbourSearch::for_each_neighbour`]).
    Neighbours {
        /// The particle.
        particle: usize,
    },
    /// The neighbours of particle `i` within a smaller radius
    /// ([`NeighbourSearch::for_each_neighbour_within`]).
    NeighboursWithin {
        /// The particle.
        particle: usize,
    },
    /// The forward neighbours of particle `i`, one by one or in batches
    /// ([`PairSchedule::for_each_forward_neighbour`] and
    /// [`PairSchedule::for_each_forward_batch`]).
    ForwardNeighbours {
        /// The particle.
        particle: usize,
    },
    /// The particles near a point ([`PointQuery::visit_near_point`],
    /// [`PairSchedule::for_each_near_point`]).
    NearPoint,
}

/// What a user adds to a search: called by [`Hooked`] around the search's own work. Every
/// method has a default that does nothing, so a hook implements only what it needs.
///
/// Queries run from many threads at once (the solvers' passes are rayon-parallel), so a hook
/// that counts or records does so through atomics or a lock.
///
/// # Example
/// A search that counts its queries and rebuilds, used where any search is:
/// ```
/// use meshfree_core::{Hooked, NeighbourSearch, SearchHooks, SearchQuery, Vector};
/// use std::sync::atomic::{AtomicU64, Ordering};
/// # use meshfree_core::{Neighbour, NeighbourError, Permutation, PointQuery};
/// # struct Line { perm: Permutation }
/// # impl PointQuery<f64, 1> for Line {
/// #     fn visit_near_point(&self, pos: &[Vector<f64, 1>], p: &Vector<f64, 1>,
/// #                         visit: &mut dyn FnMut(Neighbour<f64, 1>)) {
/// #         for (j, x) in pos.iter().enumerate() {
/// #             let nb = Neighbour::at(j, p, x);
/// #             if nb.distance <= 1.0 { visit(nb) }
/// #         }
/// #     }
/// # }
/// # impl NeighbourSearch<f64, 1> for Line {
/// #     fn radius(&self) -> f64 { 1.0 }
/// #     fn len(&self) -> usize { self.perm.len() }
/// #     fn update(&mut self, pos: &[Vector<f64, 1>]) -> Result<&Permutation, NeighbourError> {
/// #         self.perm = Permutation::identity(pos.len());
/// #         Ok(&self.perm)
/// #     }
/// #     fn for_each_neighbour<F: FnMut(Neighbour<f64, 1>)>(&self, pos: &[Vector<f64, 1>], i: usize, mut visit: F) {
/// #         self.visit_near_point(pos, &pos[i], &mut |n| if n.index != i { visit(n) });
/// #     }
/// # }
///
/// #[derive(Default)]
/// struct Counter { queries: AtomicU64, rebuilds: u64 }
///
/// impl SearchHooks<f64, 1> for Counter {
///     fn before_update(&mut self, _positions: &[Vector<f64, 1>]) {
///         self.rebuilds += 1;
///     }
///     fn on_query(&self, _query: SearchQuery) {
///         self.queries.fetch_add(1, Ordering::Relaxed);
///     }
/// }
///
/// // `Line` is any search (a `meshfree_neighbours::CellList` in practice).
/// let mut search = Hooked::new(Line { perm: Permutation::default() }, Counter::default());
/// let positions = [Vector::from([0.0]), Vector::from([0.5]), Vector::from([2.0])];
/// search.update(&positions).unwrap();
/// let mut found = 0;
/// search.for_each_neighbour(&positions, 0, |_| found += 1);
/// assert_eq!((found, search.hooks().rebuilds), (1, 1));
/// assert_eq!(search.hooks().queries.load(Ordering::Relaxed), 1);
/// ```
pub trait SearchHooks<T: Real, const D: usize>: Send + Sync {
    /// Before the search is rebuilt for `positions`.
    fn before_update(&mut self, positions: &[Vector<T, D>]) {
        let _ = positions;
    }

    /// After a rebuild, with its outcome (the order the caller applies, or the error).
    fn after_update(&mut self, outcome: Result<&Permutation, &NeighbourError>) {
        let _ = outcome;
    }

    /// Before the search answers `query`.
    fn on_query(&self, query: SearchQuery) {
        let _ = query;
    }
}

/// A search `S` with the user's [`SearchHooks`] `H`: every query of [`PointQuery`],
/// [`NeighbourSearch`] and [`PairSchedule`] goes to `S`'s own method (its overrides, the fast
/// paths, included), with `H` called around it. A solver takes it wherever it takes `S`
/// (`SphSolver::with_search`, `MpsSolver::with_search`).
#[derive(Clone, Debug, Default)]
pub struct Hooked<S, H> {
    search: S,
    hooks: H,
}

impl<S, H> Hooked<S, H> {
    /// `search` with `hooks`.
    pub fn new(search: S, hooks: H) -> Self {
        Self { search, hooks }
    }

    /// The search wrapped.
    pub fn search(&self) -> &S {
        &self.search
    }

    /// The hooks.
    pub fn hooks(&self) -> &H {
        &self.hooks
    }

    /// The hooks, to reset or read what they gathered.
    pub fn hooks_mut(&mut self) -> &mut H {
        &mut self.hooks
    }

    /// The search and the hooks.
    pub fn into_parts(self) -> (S, H) {
        (self.search, self.hooks)
    }
}

impl<T: Real, const D: usize, S: PointQuery<T, D>, H: SearchHooks<T, D>> PointQuery<T, D>
    for Hooked<S, H>
{
    fn visit_near_point(
        &self,
        positions: &[Vector<T, D>],
        point: &Vector<T, D>,
        visit: &mut dyn FnMut(Neighbour<T, D>),
    ) {
        self.hooks.on_query(SearchQuery::NearPoint);
        self.search.visit_near_point(positions, point, visit)
    }
}

impl<T: Real, const D: usize, S: NeighbourSearch<T, D>, H: SearchHooks<T, D>> NeighbourSearch<T, D>
    for Hooked<S, H>
{
    fn radius(&self) -> T {
        self.search.radius()
    }

    fn len(&self) -> usize {
        self.search.len()
    }

    fn is_empty(&self) -> bool {
        self.search.is_empty()
    }

    fn update(&mut self, positions: &[Vector<T, D>]) -> Result<&Permutation, NeighbourError> {
        self.hooks.before_update(positions);
        let outcome = self.search.update(positions);
        self.hooks.after_update(outcome.as_ref().map(|p| *p));
        outcome
    }

    #[inline]
    fn for_each_neighbour<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        visit: F,
    ) {
        self.hooks.on_query(SearchQuery::Neighbours { particle: i });
        self.search.for_each_neighbour(positions, i, visit)
    }

    #[inline]
    fn for_each_neighbour_within<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        radius: T,
        visit: F,
    ) {
        self.hooks
            .on_query(SearchQuery::NeighboursWithin { particle: i });
        self.search
            .for_each_neighbour_within(positions, i, radius, visit)
    }
}

impl<T: Real, const D: usize, S: PairSchedule<T, D>, H: SearchHooks<T, D>> PairSchedule<T, D>
    for Hooked<S, H>
{
    fn slab_count(&self) -> usize {
        self.search.slab_count()
    }

    fn for_each_slab_range(&self, slab: usize, visit: impl FnMut(std::ops::Range<usize>)) {
        self.search.for_each_slab_range(slab, visit)
    }

    #[inline]
    fn for_each_forward_neighbour<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        visit: F,
    ) {
        self.hooks
            .on_query(SearchQuery::ForwardNeighbours { particle: i });
        self.search.for_each_forward_neighbour(positions, i, visit)
    }

    #[inline]
    fn for_each_forward_batch<F: FnMut(&[u32])>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        visit: F,
    ) {
        self.hooks
            .on_query(SearchQuery::ForwardNeighbours { particle: i });
        self.search.for_each_forward_batch(positions, i, visit)
    }

    #[inline]
    fn for_each_near_point<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        point: &Vector<T, D>,
        visit: F,
    ) {
        self.hooks.on_query(SearchQuery::NearPoint);
        self.search.for_each_near_point(positions, point, visit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicU64, Ordering};

    /// A search whose every overridable method marks that it ran, so a wrapper that falls back
    /// to a trait default instead of forwarding shows up as an unmarked method.
    #[derive(Default)]
    struct Marking {
        perm: Permutation,
        marks: AtomicU64,
    }

    impl Marking {
        fn mark(&self, bit: u32) {
            self.marks.fetch_or(1 << bit, Ordering::Relaxed);
        }
    }

    impl PointQuery<f64, 1> for Marking {
        fn visit_near_point(
            &self,
            pos: &[Vector<f64, 1>],
            p: &Vector<f64, 1>,
            visit: &mut dyn FnMut(Neighbour<f64, 1>),
        ) {
            self.mark(0);
            for (j, x) in pos.iter().enumerate() {
                let nb = Neighbour::at(j, p, x);
                if nb.distance <= 1.0 {
                    visit(nb)
                }
            }
        }
    }

    impl NeighbourSearch<f64, 1> for Marking {
        fn radius(&self) -> f64 {
            self.mark(1);
            1.0
        }
        fn len(&self) -> usize {
            self.mark(2);
            self.perm.len()
        }
        fn is_empty(&self) -> bool {
            self.mark(3);
            self.perm.len() == 0
        }
        fn update(&mut self, pos: &[Vector<f64, 1>]) -> Result<&Permutation, NeighbourError> {
            self.mark(4);
            self.perm = Permutation::identity(pos.len());
            Ok(&self.perm)
        }
        fn for_each_neighbour<F: FnMut(Neighbour<f64, 1>)>(
            &self,
            pos: &[Vector<f64, 1>],
            i: usize,
            mut visit: F,
        ) {
            self.mark(5);
            for (j, x) in pos.iter().enumerate() {
                let nb = Neighbour::at(j, &pos[i], x);
                if j != i && nb.distance <= 1.0 {
                    visit(nb)
                }
            }
        }
        fn for_each_neighbour_within<F: FnMut(Neighbour<f64, 1>)>(
            &self,
            pos: &[Vector<f64, 1>],
            i: usize,
            radius: f64,
            mut visit: F,
        ) {
            self.mark(6);
            self.for_each_neighbour(pos, i, |nb| {
                if nb.distance <= radius {
                    visit(nb)
                }
            })
        }
    }

    impl PairSchedule<f64, 1> for Marking {
        fn slab_count(&self) -> usize {
            self.mark(7);
            1
        }
        fn for_each_slab_range(&self, _slab: usize, mut visit: impl FnMut(std::ops::Range<usize>)) {
            self.mark(8);
            visit(0..self.perm.len())
        }
        fn for_each_forward_neighbour<F: FnMut(Neighbour<f64, 1>)>(
            &self,
            pos: &[Vector<f64, 1>],
            i: usize,
            mut visit: F,
        ) {
            self.mark(9);
            self.for_each_neighbour(pos, i, |nb| {
                if nb.index > i {
                    visit(nb)
                }
            })
        }
        fn for_each_forward_batch<F: FnMut(&[u32])>(
            &self,
            pos: &[Vector<f64, 1>],
            i: usize,
            mut visit: F,
        ) {
            self.mark(10);
            let mut batch = Vec::new();
            self.for_each_forward_neighbour(pos, i, |nb| batch.push(nb.index as u32));
            visit(&batch)
        }
        fn for_each_near_point<F: FnMut(Neighbour<f64, 1>)>(
            &self,
            pos: &[Vector<f64, 1>],
            p: &Vector<f64, 1>,
            mut visit: F,
        ) {
            self.mark(11);
            self.visit_near_point(pos, p, &mut visit)
        }
    }

    #[derive(Default)]
    struct Counting {
        queries: AtomicU64,
        updates: (u64, u64),
    }

    impl SearchHooks<f64, 1> for Counting {
        fn before_update(&mut self, _: &[Vector<f64, 1>]) {
            self.updates.0 += 1;
        }
        fn after_update(&mut self, outcome: Result<&Permutation, &NeighbourError>) {
            assert!(outcome.is_ok());
            self.updates.1 += 1;
        }
        fn on_query(&self, _: SearchQuery) {
            self.queries.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Every one of the twelve methods reaches the wrapped search's own version (bit k set by
    /// method k: all twelve bits), and every query and rebuild reaches the hooks.
    #[test]
    fn every_method_reaches_the_wrapped_search() {
        let pos = [0.0, 0.5, 0.9, 3.0].map(|x| Vector::from([x]));
        let mut s = Hooked::new(Marking::default(), Counting::default());
        s.update(&pos).unwrap();
        let mut pairs = 0;
        let _ = (s.radius(), s.len(), s.is_empty(), s.slab_count());
        s.for_each_slab_range(0, |_| {});
        s.visit_near_point(&pos, &pos[0], &mut |_| pairs += 1);
        s.for_each_neighbour(&pos, 0, |_| pairs += 1);
        s.for_each_neighbour_within(&pos, 0, 0.6, |_| pairs += 1);
        s.for_each_forward_neighbour(&pos, 0, |_| pairs += 1);
        s.for_each_forward_batch(&pos, 0, |b| pairs += b.len());
        s.for_each_near_point(&pos, &pos[3], |_| pairs += 1);
        // 3 + 2 + 1 + 2 + 2 + 1 neighbours from the six queries.
        assert_eq!(pairs, 11);
        assert_eq!(s.search().marks.load(Ordering::Relaxed), (1 << 12) - 1);
        assert_eq!(s.hooks().queries.load(Ordering::Relaxed), 6);
        assert_eq!(s.hooks().updates, (1, 1));
    }
}
