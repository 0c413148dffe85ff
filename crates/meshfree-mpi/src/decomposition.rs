//! The domain cut into slabs, one a rank, along cell-grid planes of one axis, balanced by
//! particle count.

use crate::error::MpiError;
use meshfree_core::ParameterError;
use std::ops::Range;

/// Slabs along `axis`: rank `r` owns the particles whose coordinate lies in
/// `[plane(starts[r]), plane(starts[r + 1]))`, planes `lo + k · width` (the first and last slab
/// reach past the domain, so every position has an owner). A slab may be empty (no planes): its
/// rank then holds no particles and still takes part in every step.
#[derive(Clone, Debug, PartialEq)]
pub struct SlabDecomposition {
    axis: usize,
    lo: f64,
    width: f64,
    planes: usize,
    /// First plane of each rank, then `planes`: `ranks + 1` entries, non-decreasing.
    starts: Vec<usize>,
}

impl SlabDecomposition {
    /// Equal slabs of `[lo, hi)` along `axis`, cut at planes `width` apart.
    pub fn uniform(
        axis: usize,
        lo: f64,
        hi: f64,
        width: f64,
        ranks: usize,
    ) -> Result<Self, MpiError> {
        let planes = Self::plane_count(lo, hi, width, ranks)?;
        let starts = (0..=ranks).map(|r| r * planes / ranks).collect();
        Ok(Self {
            axis,
            lo,
            width,
            planes,
            starts,
        })
    }

    /// Slabs of `[lo, hi)` along `axis` holding nearly equal shares of the particles:
    /// `histogram[k]` is the number of particles between planes `k` and `k + 1`
    /// (`ceil((hi − lo) / width)` bins). Rank `r`'s slab starts at the first plane where the
    /// running count reaches `r / ranks` of the total; no cut can split a bin, so one rank may
    /// get up to one bin more than its share.
    pub fn balanced(
        axis: usize,
        lo: f64,
        hi: f64,
        width: f64,
        histogram: &[u64],
        ranks: usize,
    ) -> Result<Self, MpiError> {
        let planes = Self::plane_count(lo, hi, width, ranks)?;
        if histogram.len() != planes {
            return Err(MpiError::Parameter(ParameterError::invalid(
                "histogram",
                histogram.len() as f64,
                "one bin per slab of cells along the axis",
            )));
        }
        let total: u64 = histogram.iter().sum();
        if total == 0 {
            return Self::uniform(axis, lo, hi, width, ranks);
        }
        let mut starts = vec![0; ranks + 1];
        starts[ranks] = planes;
        let mut running = 0u64;
        let mut plane = 0;
        for (r, start) in starts.iter_mut().enumerate().take(ranks).skip(1) {
            // The first plane with `running ≥ r · total / ranks`, in integers.
            while plane < planes
                && running * ranks as u64 + histogram[plane] * ranks as u64 / 2 < r as u64 * total
            {
                running += histogram[plane];
                plane += 1;
            }
            *start = plane;
        }
        Ok(Self {
            axis,
            lo,
            width,
            planes,
            starts,
        })
    }

    fn plane_count(lo: f64, hi: f64, width: f64, ranks: usize) -> Result<usize, MpiError> {
        if ranks == 0 {
            return Err(MpiError::Parameter(ParameterError::invalid(
                "ranks",
                0.0,
                "at least 1",
            )));
        }
        if !(width.is_finite() && width > 0.0) {
            return Err(MpiError::Parameter(ParameterError::invalid(
                "slab plane spacing",
                width,
                "a finite length > 0 (the interaction radius)",
            )));
        }
        if !(lo.is_finite() && hi.is_finite() && hi > lo) {
            return Err(MpiError::Parameter(ParameterError::invalid(
                "domain extent along the cut axis",
                hi - lo,
                "a finite length > 0",
            )));
        }
        Ok((((hi - lo) / width).ceil() as usize).max(1))
    }

    /// The first plane of rank `rank`'s slab (`rank = ranks()`: the plane count).
    pub fn start_plane(&self, rank: usize) -> usize {
        self.starts[rank]
    }

    /// The same planes cut at other ranks' starts (a saved decomposition): `starts` has
    /// `ranks() + 1` entries, non-decreasing, from 0 to [`planes`](Self::planes).
    pub fn with_starts(&self, starts: Vec<usize>) -> Result<Self, MpiError> {
        let valid = starts.len() == self.starts.len()
            && starts.first() == Some(&0)
            && starts.last() == Some(&self.planes)
            && starts.windows(2).all(|w| w[0] <= w[1]);
        if !valid {
            return Err(MpiError::Parameter(ParameterError::invalid(
                "slab starts",
                starts.len() as f64,
                "one non-decreasing start plane per rank, from 0, then the plane count",
            )));
        }
        Ok(Self {
            starts,
            ..self.clone()
        })
    }

    /// The axis the slabs are cut along.
    pub fn axis(&self) -> usize {
        self.axis
    }

    /// Number of ranks (slabs).
    pub fn ranks(&self) -> usize {
        self.starts.len() - 1
    }

    /// Number of planes along the axis (bins of [`balanced`](Self::balanced)'s histogram).
    pub fn planes(&self) -> usize {
        self.planes
    }

    /// The bin of a coordinate along the axis, clamped to the domain's bins.
    pub fn bin(&self, coordinate: f64) -> usize {
        let k = ((coordinate - self.lo) / self.width).floor();
        if k.is_nan() || k < 0.0 {
            0
        } else {
            (k as usize).min(self.planes - 1)
        }
    }

    /// The rank that owns a particle at `coordinate` along the axis.
    pub fn owner(&self, coordinate: f64) -> usize {
        let bin = self.bin(coordinate);
        // The last rank whose slab starts at or before the bin (empty slabs are skipped).
        self.starts[1..].partition_point(|&s| s <= bin)
    }

    /// Rank `rank`'s slab, `[start, end)` along the axis (the first starts at −∞ and the last
    /// ends at +∞, so that particles past the domain's planes still have an owner).
    pub fn slab(&self, rank: usize) -> (f64, f64) {
        let plane = |k: usize| self.lo + k as f64 * self.width;
        let start = if self.starts[rank] == 0 {
            f64::NEG_INFINITY
        } else {
            plane(self.starts[rank])
        };
        let end = if self.starts[rank + 1] >= self.planes {
            f64::INFINITY
        } else {
            plane(self.starts[rank + 1])
        };
        (start, end)
    }

    /// Whether rank `rank`'s slab is empty (holds no plane).
    pub fn is_empty(&self, rank: usize) -> bool {
        self.starts[rank] == self.starts[rank + 1]
    }

    /// The ranks other than `owner` whose slab lies closer than `reach` to `coordinate` (where a
    /// particle there has ghost copies), as a range that may include `owner`.
    pub fn ranks_within(&self, coordinate: f64, reach: f64) -> Range<usize> {
        let first = self.owner(coordinate - reach);
        let last = self.owner(coordinate + reach);
        first..last + 1
    }

    /// Whether `coordinate` lies closer than `reach` to rank `rank`'s (non-empty) slab.
    pub fn near(&self, rank: usize, coordinate: f64, reach: f64) -> bool {
        if self.is_empty(rank) {
            return false;
        }
        let (start, end) = self.slab(rank);
        coordinate > start - reach && coordinate < end + reach
    }

    /// The imbalance ([`imbalance`](Self::imbalance)) these slabs would give a histogram of
    /// particles per plane.
    pub fn imbalance_of(&self, histogram: &[u64]) -> f64 {
        let mut counts = vec![0u64; self.ranks()];
        for (plane, &n) in histogram.iter().enumerate() {
            counts[self.starts[1..].partition_point(|&s| s <= plane)] += n;
        }
        Self::imbalance(&counts)
    }

    /// The imbalance of a particle count per rank: `max / mean − 1` (0 for equal shares).
    pub fn imbalance(counts: &[u64]) -> f64 {
        let total: u64 = counts.iter().sum();
        if total == 0 || counts.is_empty() {
            return 0.0;
        }
        let mean = total as f64 / counts.len() as f64;
        *counts.iter().max().expect("not empty") as f64 / mean - 1.0
    }
}

/// How the domain is cut and kept balanced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DecompositionSettings {
    /// The axis cut into slabs; `None`: the domain's longest.
    pub axis: Option<usize>,
    /// Halo depth beyond the interaction radius (SPH: the kernel support; MPS: the effective
    /// radius `r_e`), as a fraction of it: the particles of two ranks may close this gap
    /// during a step (checked after each step: twice the fastest particle's step displacement
    /// must stay below it).
    pub halo_skin: f64,
    /// The cuts move, by the fluid's particle count per plane, when `max / mean − 1` of the
    /// ranks' fluid counts passes this (checked before every step).
    pub rebalance_threshold: f64,
}

impl DecompositionSettings {
    /// The defaults for MPS: a skin of 30 % of `r_e`. At the paper's CFL number 0.2 a particle
    /// moves up to 0.2 `l0` ≈ 0.1 `r_e` a step, two approaching particles twice that, and the
    /// collision model and the correction add to it; 10 % would stop the run.
    pub fn mps() -> Self {
        Self {
            halo_skin: 0.3,
            ..Self::default()
        }
    }
}

impl Default for DecompositionSettings {
    /// The longest axis, a skin of 10 % of the interaction radius (SPH's support), rebalancing
    /// past 10 % imbalance.
    fn default() -> Self {
        Self {
            axis: None,
            halo_skin: 0.1,
            rebalance_threshold: 0.1,
        }
    }
}

impl DecompositionSettings {
    /// Errs, naming the setting, if the skin or the threshold is out of range.
    pub(crate) fn check(&self) -> Result<(), MpiError> {
        if !(self.halo_skin.is_finite() && self.halo_skin > 0.0) {
            return Err(MpiError::Parameter(ParameterError::invalid(
                "halo_skin",
                self.halo_skin,
                "a fraction of the interaction radius > 0",
            )));
        }
        if !(self.rebalance_threshold.is_finite() && self.rebalance_threshold >= 0.0) {
            return Err(MpiError::Parameter(ParameterError::invalid(
                "rebalance_threshold",
                self.rebalance_threshold,
                "an imbalance ≥ 0",
            )));
        }
        Ok(())
    }

    /// The axis to cut, for a domain of these extents (m): the chosen one, or the longest.
    pub(crate) fn cut_axis(&self, extent: &[f64]) -> Result<usize, MpiError> {
        match self.axis {
            Some(a) if a < extent.len() => Ok(a),
            Some(a) => Err(MpiError::Parameter(ParameterError::invalid(
                "axis",
                a as f64,
                "an axis of the domain (0, 1 or 2)",
            ))),
            None => Ok((0..extent.len())
                .max_by(|&a, &b| extent[a].total_cmp(&extent[b]))
                .expect("a domain has an axis")),
        }
    }
}

/// The solver and its hook may move between threads (their MPI calls never overlap): MPI must
/// run at `Threading::Serialized` or above.
pub(crate) fn check_threading() -> Result<(), MpiError> {
    if matches!(
        mpi::environment::threading_support(),
        mpi::Threading::Serialized | mpi::Threading::Multiple
    ) {
        Ok(())
    } else {
        Err(MpiError::Parameter(ParameterError::invalid(
            "MPI threading level",
            f64::NAN,
            "Serialized or Multiple (initialise with mpi::initialize_with_threading)",
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_slabs_cover_the_line_without_overlap() {
        let d = SlabDecomposition::uniform(0, 0.0, 1.0, 0.1, 3).unwrap();
        assert_eq!(d.planes(), 10);
        assert_eq!(d.ranks(), 3);
        // Every point has exactly one owner, whose slab holds it.
        for k in -50..150 {
            let x = k as f64 * 0.01 + 0.005;
            let r = d.owner(x);
            let (a, b) = d.slab(r);
            assert!(a <= x && x < b, "x = {x} owned by {r} with slab {a}..{b}");
        }
        assert_eq!(d.owner(-5.0), 0);
        assert_eq!(d.owner(5.0), 2);
    }

    #[test]
    fn balanced_slabs_share_the_particles_to_one_bin() {
        // Water in the left third of a tank: 90 % of the particles in bins 0..3.
        let mut histogram = vec![10u64; 10];
        for h in &mut histogram[..3] {
            *h = 300;
        }
        for ranks in 2..=5 {
            let d = SlabDecomposition::balanced(0, 0.0, 1.0, 0.1, &histogram, ranks).unwrap();
            let mut counts = vec![0u64; ranks];
            for (bin, &n) in histogram.iter().enumerate() {
                counts[d.owner(0.1 * bin as f64 + 0.05)] += n;
            }
            let total: u64 = histogram.iter().sum();
            let share = total as f64 / ranks as f64;
            // No cut splits a bin: each rank is within half the largest bin of its share.
            for &c in &counts {
                assert!(
                    (c as f64 - share).abs() <= 300.0,
                    "{ranks} ranks: counts {counts:?}"
                );
            }
            let uniform = SlabDecomposition::uniform(0, 0.0, 1.0, 0.1, ranks).unwrap();
            let mut uniform_counts = vec![0u64; ranks];
            for (bin, &n) in histogram.iter().enumerate() {
                uniform_counts[uniform.owner(0.1 * bin as f64 + 0.05)] += n;
            }
            assert!(
                SlabDecomposition::imbalance(&counts)
                    < SlabDecomposition::imbalance(&uniform_counts)
            );
        }
    }

    #[test]
    fn more_ranks_than_bins_leaves_empty_slabs_with_no_owner_role() {
        let histogram = vec![5u64, 5];
        let d = SlabDecomposition::balanced(0, 0.0, 0.2, 0.1, &histogram, 4).unwrap();
        let empty: Vec<usize> = (0..4).filter(|&r| d.is_empty(r)).collect();
        assert_eq!(empty.len(), 2, "{d:?}");
        for x in [-1.0, 0.05, 0.15, 1.0] {
            assert!(!d.is_empty(d.owner(x)), "x = {x}: {d:?}");
        }
        for &r in &empty {
            assert!(!d.near(r, 0.1, 0.05));
        }
    }

    #[test]
    fn ghosts_go_to_the_slabs_within_reach_only() {
        let d = SlabDecomposition::uniform(0, 0.0, 0.9, 0.1, 3).unwrap();
        // Cuts at 0.3 and 0.6.
        let near = |x: f64| -> Vec<usize> {
            d.ranks_within(x, 0.05)
                .filter(|&r| r != d.owner(x) && d.near(r, x, 0.05))
                .collect()
        };
        assert_eq!(near(0.1), Vec::<usize>::new());
        assert_eq!(near(0.27), vec![1]);
        assert_eq!(near(0.32), vec![0]);
        assert_eq!(near(0.45), Vec::<usize>::new());
        assert_eq!(near(0.58), vec![2]);
        let wide: Vec<usize> = d.ranks_within(0.45, 0.2).collect();
        assert_eq!(wide, vec![0, 1, 2]);
    }

    #[test]
    fn bad_input_is_a_named_error() {
        let e = SlabDecomposition::uniform(0, 0.0, 1.0, 0.0, 2).unwrap_err();
        assert!(e.to_string().contains("slab plane spacing"), "{e}");
        let e = SlabDecomposition::uniform(0, 0.0, 1.0, 0.1, 0).unwrap_err();
        assert!(e.to_string().contains("ranks"), "{e}");
        let e = SlabDecomposition::balanced(0, 0.0, 1.0, 0.1, &[1, 2], 2).unwrap_err();
        assert!(e.to_string().contains("histogram"), "{e}");
        assert_eq!(SlabDecomposition::imbalance(&[10, 10, 10]), 0.0);
        assert!((SlabDecomposition::imbalance(&[20, 10, 0]) - 1.0).abs() < 1e-12);
    }
}
