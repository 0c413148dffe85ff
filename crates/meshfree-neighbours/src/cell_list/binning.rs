//! Binning and sorting: each particle's cell, found in parallel with a check for non-finite
//! and outside positions, then a stable counting sort into cell order.

use super::CellList;
use meshfree_core::{NeighbourError, Real, Vector};
use rayon::prelude::*;

/// Below this many particles per thread the sort runs on one thread (spawning costs more).
const PARTICLES_PER_CHUNK: usize = 16 * 1024;

/// A pointer that rayon tasks may share because each writes a disjoint set of indices.
#[derive(Clone, Copy)]
struct DisjointWrites(*mut u32);
// SAFETY: only used in the scatter of the counting sort, where the slots written by different
// tasks are disjoint by construction (each (chunk, cell) pair owns its own range of slots).
unsafe impl Send for DisjointWrites {}
unsafe impl Sync for DisjointWrites {}

/// Status of one particle while binning.
#[derive(Clone, Copy)]
enum Binning {
    Inside,
    Outside,
    NonFinite,
}

/// Reduction of the binning pass: first non-finite particle, and count and first index of the
/// particles outside the grid.
#[derive(Clone, Copy, Default)]
struct BinningSummary {
    first_non_finite: Option<usize>,
    outside: usize,
    first_outside: Option<usize>,
}

impl BinningSummary {
    fn of(i: usize, status: Binning) -> Self {
        match status {
            Binning::Inside => Self::default(),
            Binning::Outside => Self {
                outside: 1,
                first_outside: Some(i),
                ..Self::default()
            },
            Binning::NonFinite => Self {
                first_non_finite: Some(i),
                ..Self::default()
            },
        }
    }

    fn merge(self, other: Self) -> Self {
        let first = |a: Option<usize>, b: Option<usize>| match (a, b) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        Self {
            first_non_finite: first(self.first_non_finite, other.first_non_finite),
            outside: self.outside + other.outside,
            first_outside: first(self.first_outside, other.first_outside),
        }
    }
}

impl<T: Real, const D: usize> CellList<T, D> {
    pub(super) fn bin(&mut self, positions: &[Vector<T, D>]) -> Result<(), NeighbourError> {
        let n = positions.len();
        self.input_cell.resize(n, 0);
        let mut input_cell = std::mem::take(&mut self.input_cell);
        let this = &*self;
        let summary = input_cell
            .par_iter_mut()
            .zip(positions.par_iter())
            .enumerate()
            .with_min_len(4096)
            .map(|(i, (slot, x))| {
                let status = if x.iter().all(|c| c.finite()) {
                    let (cell, inside) = this.cell_of(x);
                    *slot = cell as u32;
                    if inside {
                        Binning::Inside
                    } else {
                        Binning::Outside
                    }
                } else {
                    Binning::NonFinite
                };
                BinningSummary::of(i, status)
            })
            .reduce(BinningSummary::default, BinningSummary::merge);
        self.input_cell = input_cell;

        if let Some(index) = summary.first_non_finite {
            return Err(NeighbourError::NonFinitePosition { index });
        }
        if let Some(first_index) = summary.first_outside {
            return Err(NeighbourError::OutsideGrid {
                count: summary.outside,
                first_index,
                position: positions[first_index].iter().map(|c| c.to_f64()).collect(),
            });
        }
        Ok(())
    }

    /// Stable counting sort of `input_cell` into `permutation`, `sorted_cell` and `cell_start`.
    pub(super) fn sort(&mut self) {
        let n = self.input_cell.len();
        let cells = self.cell_count;
        let threads = rayon::current_num_threads().max(1);
        // Per-chunk histograms cost chunks × cells; fall back to one chunk on sparse grids.
        let mut chunks = (n / PARTICLES_PER_CHUNK).clamp(1, threads);
        if cells > 4 * n.max(1) {
            chunks = 1;
        }
        let chunk_len = n.div_ceil(chunks).max(1);

        self.chunk_counts.clear();
        self.chunk_counts.resize(chunks * cells, 0);
        let input_cell = &self.input_cell;
        self.chunk_counts
            .par_chunks_mut(cells)
            .zip(input_cell.par_chunks(chunk_len))
            .for_each(|(counts, chunk)| {
                for &c in chunk {
                    counts[c as usize] += 1;
                }
            });

        // Exclusive prefix sum in (cell, chunk) order turns counts into write cursors.
        let mut running = 0u32;
        for c in 0..cells {
            self.cell_start[c] = running;
            for p in 0..chunks {
                let slot = &mut self.chunk_counts[p * cells + c];
                let count = *slot;
                *slot = running;
                running += count;
            }
        }
        self.cell_start[cells] = running;

        let order = self.permutation.order_mut_unchecked();
        order.resize(n, 0);
        self.sorted_cell.resize(n, 0);
        let order_ptr = DisjointWrites(order.as_mut_ptr());
        let cell_ptr = DisjointWrites(self.sorted_cell.as_mut_ptr());
        self.chunk_counts
            .par_chunks_mut(cells)
            .zip(input_cell.par_chunks(chunk_len))
            .enumerate()
            .for_each(|(p, (cursors, chunk))| {
                let (order_ptr, cell_ptr) = (order_ptr, cell_ptr);
                for (k, &c) in chunk.iter().enumerate() {
                    let slot = cursors[c as usize] as usize;
                    cursors[c as usize] += 1;
                    // SAFETY: `slot < n`, and each slot is owned by exactly one (chunk, cell)
                    // cursor range, so no two tasks write the same slot.
                    unsafe {
                        *order_ptr.0.add(slot) = (p * chunk_len + k) as u32;
                        *cell_ptr.0.add(slot) = c;
                    }
                }
            });
    }
}
