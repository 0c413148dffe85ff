use meshfree_core::{
    Neighbour, NeighbourError, NeighbourSearch, PairSchedule, ParameterError, Permutation,
    PointQuery, Real, Vector, FORWARD_BATCH,
};

mod binning;

/// Grids with more cells than this are refused: `cell_start` alone would take over 1 GiB.
const MAX_CELLS: f64 = (1u64 << 28) as f64;

/// Which part of a stencil row holds the forward neighbours of a particle (see
/// [`CellList::for_each_forward_neighbour`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ForwardRow {
    /// The whole row.
    Whole,
    /// From the row's centre cell (axis 0 offset 0) on.
    FromCentre,
    /// From the cell after the row's centre on.
    AfterCentre,
    /// The particle's own row: the particles after it.
    AfterParticle,
}

/// Uniform-grid cell list over the box `[min, max]` (inclusive) for pairs within `radius`.
///
/// * Cells are at least `radius` wide, so the neighbours of a particle lie in the 3^D cells
///   around its own. The grid carries one empty ghost layer on every side so that stencils
///   need no bounds checks.
/// * [`update`](NeighbourSearch::update) is O(N + cells): a parallel binning pass, a parallel
///   per-chunk histogram, a prefix sum and a parallel scatter. The sort is stable (particles of
///   a cell keep their relative order), so the result does not depend on the thread count.
/// * Particles outside `[min, max]` or with non-finite coordinates make `update` fail with
///   their count and first index; none is dropped or indexed out of bounds.
/// * No allocation happens after the first update of a given particle count.
///
/// Precision: positions are binned in the precision `T` of the simulation. To keep rounding in
/// `(x − min) / cell` from putting two particles closer than `radius` two cells apart, the cell
/// is widened by a relative `8 ε (2 + cells along the longest axis)`, at most 2 % for `f32`
/// with 10⁴ cells per axis, and negligible for `f64`.
#[derive(Clone, Debug)]
pub struct CellList<T: Real, const D: usize> {
    min: Vector<T, D>,
    max: Vector<T, D>,
    radius: T,
    radius2: T,
    cell_size: T,
    inv_cell_size: T,
    /// Cells per axis, ghost layers included.
    dims: [usize; D],
    /// Cells per search radius (`reach`): the stencil spans `2 reach + 1` cells per axis and
    /// the grid carries `reach` ghost layers on each side.
    reach: usize,
    strides: [usize; D],
    cell_count: usize,
    /// Linear offsets of the (2 reach + 1)^(D−1) stencil rows (axes 1..D) around a cell.
    row_offsets: Vec<isize>,
    /// The axis with most cells: pairs are ordered and the pair schedule's slabs are cut
    /// along it (see [`CellList::for_each_forward_neighbour`]).
    slab_axis: usize,
    /// The part of each stencil row that holds forward neighbours, for `slab_axis`.
    forward_rows: Vec<(isize, ForwardRow)>,
    /// `cell_start[c]..cell_start[c + 1]` are the sorted indices of the particles in cell `c`.
    cell_start: Vec<u32>,
    /// Cell of each particle, in sorted order.
    sorted_cell: Vec<u32>,
    permutation: Permutation,
    /// Cell of each particle, in input order (scratch of `update`).
    input_cell: Vec<u32>,
    /// Per-chunk histograms, then write cursors (scratch of `update`).
    chunk_counts: Vec<u32>,
}

impl<T: Real, const D: usize> CellList<T, D> {
    /// Cell list over `[min, max]` with cells as small as `radius` allows.
    pub fn new(min: Vector<T, D>, max: Vector<T, D>, radius: T) -> Result<Self, NeighbourError> {
        Self::build(min, max, radius, radius, 1)
    }

    /// Cell list with cells of at least `cell_size ≥ radius` (larger cells suit a search that
    /// is rebuilt only every few steps, with a skin).
    pub fn with_cell_size(
        min: Vector<T, D>,
        max: Vector<T, D>,
        radius: T,
        cell_size: T,
    ) -> Result<Self, NeighbourError> {
        Self::build(min, max, radius, cell_size, 1)
    }

    /// Cell list with cells of `radius / subdivision`, scanned with a stencil of
    /// `2 subdivision + 1` cells per axis: fewer candidates per query (in 3D, 27 cells of
    /// radius³ hold 27 radius³ of candidates, 125 cells of (radius/2)³ only 15.6) for more, shorter
    /// index ranges. `subdivision = 1` is [`new`](Self::new).
    pub fn with_subdivision(
        min: Vector<T, D>,
        max: Vector<T, D>,
        radius: T,
        subdivision: usize,
    ) -> Result<Self, NeighbourError> {
        if subdivision == 0 || subdivision > 8 {
            return Err(ParameterError::Invalid {
                name: "subdivision",
                value: subdivision as f64,
                expected: "1 to 8 cells per search radius",
            }
            .into());
        }
        ParameterError::check_positive("radius", radius.to_f64())?;
        Self::build(
            min,
            max,
            radius,
            radius / T::of(subdivision as f64),
            subdivision,
        )
    }

    fn build(
        min: Vector<T, D>,
        max: Vector<T, D>,
        radius: T,
        cell_size: T,
        reach: usize,
    ) -> Result<Self, NeighbourError> {
        ParameterError::check_dimension("cell list", D).map_err(NeighbourError::Parameter)?;
        ParameterError::check_positive("radius", radius.to_f64())?;
        ParameterError::check_positive("cell_size", cell_size.to_f64())?;
        if cell_size * T::of(reach as f64) < radius {
            return Err(ParameterError::Invalid {
                name: "cell_size",
                value: cell_size.to_f64(),
                expected: "a cell size at least as large as the search radius",
            }
            .into());
        }
        for k in 0..D {
            let (lo, hi) = (min[k].to_f64(), max[k].to_f64());
            if !lo.is_finite() {
                return Err(ParameterError::Invalid {
                    name: "min",
                    value: lo,
                    expected: "finite grid bounds",
                }
                .into());
            }
            if !(hi.is_finite() && hi >= lo) {
                return Err(ParameterError::Invalid {
                    name: "max",
                    value: hi,
                    expected: "finite grid bounds with max >= min on every axis",
                }
                .into());
            }
        }

        let extent = max - min;
        let longest = extent.iter().fold(T::zero(), |a, &b| a.max(b));
        let cells_longest = (longest / cell_size).to_f64();
        let widening = 1.0 + 8.0 * T::EPSILON.to_f64() * (2.0 + cells_longest);
        let cell_size = cell_size * T::of(widening);

        let mut dims = [0usize; D];
        let mut total = 1.0_f64;
        for k in 0..D {
            let interior = (extent[k] / cell_size).to_f64().floor() + 1.0;
            total *= interior + 2.0 * reach as f64;
            dims[k] = interior as usize + 2 * reach;
        }
        if total > MAX_CELLS {
            return Err(NeighbourError::GridTooLarge { cells: total });
        }
        let mut strides = [1usize; D];
        for k in 1..D {
            strides[k] = strides[k - 1] * dims[k - 1];
        }
        let cell_count = strides[D - 1] * dims[D - 1];

        let width = 2 * reach + 1;
        let rows = width.pow(D as u32 - 1);
        let row_offsets = (0..rows)
            .map(|row| {
                let mut rest = row;
                let mut offset = 0isize;
                for stride in &strides[1..] {
                    offset += ((rest % width) as isize - reach as isize) * *stride as isize;
                    rest /= width;
                }
                offset
            })
            .collect::<Vec<isize>>();
        let slab_axis = (0..D).fold(0, |best, k| if dims[k] > dims[best] { k } else { best });
        let forward_rows = (0..rows)
            .filter_map(|row| {
                // The row's offset along the slab axis, and whether it lies after the centre row
                // in memory order.
                let mut rest = row;
                let mut slab_offset = 0isize;
                for k in 1..D {
                    let d = (rest % width) as isize - reach as isize;
                    if k == slab_axis {
                        slab_offset = d;
                    }
                    rest /= width;
                }
                let linear = row_offsets[row];
                let kind = if slab_axis == 0 {
                    match linear.cmp(&0) {
                        std::cmp::Ordering::Greater => ForwardRow::FromCentre,
                        std::cmp::Ordering::Less => ForwardRow::AfterCentre,
                        std::cmp::Ordering::Equal => ForwardRow::AfterParticle,
                    }
                } else {
                    match (slab_offset.cmp(&0), linear.cmp(&0)) {
                        (std::cmp::Ordering::Greater, _) => ForwardRow::Whole,
                        (std::cmp::Ordering::Less, _) => return None,
                        (_, std::cmp::Ordering::Greater) => ForwardRow::Whole,
                        (_, std::cmp::Ordering::Less) => return None,
                        (_, std::cmp::Ordering::Equal) => ForwardRow::AfterParticle,
                    }
                };
                Some((linear, kind))
            })
            .collect();

        Ok(Self {
            min,
            max,
            radius,
            radius2: radius * radius,
            cell_size,
            inv_cell_size: T::one() / cell_size,
            dims,
            reach,
            strides,
            cell_count,
            row_offsets,
            slab_axis,
            forward_rows,
            cell_start: vec![0; cell_count + 1],
            sorted_cell: Vec::new(),
            permutation: Permutation::identity(0),
            input_cell: Vec::new(),
            chunk_counts: Vec::new(),
        })
    }

    /// Lower corner of the grid bounds.
    pub fn min(&self) -> &Vector<T, D> {
        &self.min
    }

    /// Upper corner of the grid bounds.
    pub fn max(&self) -> &Vector<T, D> {
        &self.max
    }

    /// Width of a cell (the requested cell size, widened as the type docs explain).
    pub fn cell_size(&self) -> T {
        self.cell_size
    }

    /// Cells per axis, without the ghost layers.
    pub fn cells_per_axis(&self) -> [usize; D] {
        self.dims.map(|d| d - 2 * self.reach)
    }

    /// Permutation of the last update (`new → old`).
    pub fn permutation(&self) -> &Permutation {
        &self.permutation
    }

    /// Sorted indices of the particles in the cell of grid coordinates `coords` (without ghost
    /// layers); empty outside the grid.
    pub fn cell_particles(&self, coords: [usize; D]) -> std::ops::Range<usize> {
        if (0..D).any(|k| coords[k] + 2 * self.reach >= self.dims[k]) {
            return 0..0;
        }
        let cell: usize = (0..D)
            .map(|k| (coords[k] + self.reach) * self.strides[k])
            .sum();
        self.cell_start[cell] as usize..self.cell_start[cell + 1] as usize
    }

    /// Calls `visit` for every particle within the search radius of `point`
    /// (`offset = point − x_j`): the statically dispatched form of
    /// [`PointQuery::visit_near_point`], for hot loops that query one set of particles from
    /// another (fluid against walls, say).
    #[inline]
    pub fn for_each_near_point<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        point: &Vector<T, D>,
        mut visit: F,
    ) {
        if !point.iter().all(|c| c.finite()) || self.sorted_cell.is_empty() {
            return;
        }
        let (cell, _) = self.cell_of(point);
        let rows = self.row_offsets.iter().map(|&offset| {
            let centre = (cell as isize + offset) as usize;
            self.cell_start[centre - self.reach] as usize
                ..self.cell_start[centre + self.reach + 1] as usize
        });
        self.scan(positions, point, rows, usize::MAX, &mut visit);
    }

    /// The axis along which pairs are ordered for [`for_each_forward_neighbour`] and the slabs
    /// of [`for_each_slab_range`] are cut: the axis with most cells.
    ///
    /// [`for_each_forward_neighbour`]: Self::for_each_forward_neighbour
    /// [`for_each_slab_range`]: Self::for_each_slab_range
    pub fn slab_axis(&self) -> usize {
        self.slab_axis
    }

    /// Number of slabs of the pair schedule: the grid cut across [`slab_axis`](Self::slab_axis)
    /// into slabs one search radius thick.
    pub fn slab_count(&self) -> usize {
        let interior = self.dims[self.slab_axis] - 2 * self.reach;
        interior.div_ceil(self.reach)
    }

    /// Calls `visit` with the ranges of sorted indices (one per row of cells along axis 0,
    /// empty ones left out) that make up slab `slab` (`< slab_count()`).
    ///
    /// The schedule that visits every pair once without two threads writing to one particle:
    /// the forward neighbours of a particle in slab `k` lie in slabs `k` and `k + 1`, so the
    /// even slabs may be processed in parallel, then the odd ones.
    pub fn for_each_slab_range(&self, slab: usize, mut visit: impl FnMut(std::ops::Range<usize>)) {
        let s = self.slab_axis;
        let interior = |k: usize| self.reach..self.dims[k] - self.reach;
        let slab_cells = {
            let lo = self.reach + slab * self.reach;
            lo..(lo + self.reach).min(self.dims[s] - self.reach)
        };
        // Rows along axis 0: every interior coordinate of axes 1..D (only the slab's along s).
        let along_0 = if s == 0 {
            slab_cells.clone()
        } else {
            interior(0)
        };
        let mut coords = [0usize; D];
        for (k, c) in coords.iter_mut().enumerate().skip(1) {
            *c = if k == s { slab_cells.start } else { self.reach };
        }
        if D == 1 {
            let range =
                self.cell_start[along_0.start] as usize..self.cell_start[along_0.end] as usize;
            if !range.is_empty() {
                visit(range);
            }
            return;
        }
        loop {
            let base: usize = (1..D).map(|k| coords[k] * self.strides[k]).sum();
            let range = self.cell_start[base + along_0.start] as usize
                ..self.cell_start[base + along_0.end] as usize;
            if !range.is_empty() {
                visit(range);
            }
            // Next row, axis 1 fastest.
            let mut k = 1;
            loop {
                coords[k] += 1;
                let end = if k == s {
                    slab_cells.end
                } else {
                    interior(k).end
                };
                if coords[k] < end {
                    break;
                }
                coords[k] = if k == s { slab_cells.start } else { self.reach };
                k += 1;
                if k == D {
                    return;
                }
            }
        }
    }

    /// Calls `visit` for every neighbour `j` of particle `i` within the search radius that comes
    /// after `i` in the pair order: a larger cell coordinate along
    /// [`slab_axis`](Self::slab_axis), or the same one and a larger sorted index. Every pair
    /// within the radius is visited from exactly one of its two particles, and only from half
    /// the stencil, so a symmetric pair interaction costs half the both-sides pass.
    #[inline]
    pub fn for_each_forward_neighbour<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        mut visit: F,
    ) {
        let Some(cell) = self.sorted_cell_of(positions, i) else {
            return;
        };
        let rows = self.forward_ranges(cell, i);
        self.scan(positions, &positions[i], rows, usize::MAX, &mut visit);
    }

    /// [`for_each_forward_neighbour`](Self::for_each_forward_neighbour)'s neighbours as index
    /// batches of at most [`FORWARD_BATCH`], in the same order (see
    /// [`PairSchedule::for_each_forward_batch`]).
    #[inline]
    pub fn for_each_forward_batch<F: FnMut(&[u32])>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        visit: F,
    ) {
        let Some(cell) = self.sorted_cell_of(positions, i) else {
            return;
        };
        let rows = self.forward_ranges(cell, i);
        self.scan_batches(
            positions,
            &positions[i],
            rows,
            usize::MAX,
            self.radius2,
            visit,
        );
    }

    /// The index ranges of the forward half-stencil of sorted particle `i` in cell `cell`.
    #[inline(always)]
    fn forward_ranges(
        &self,
        cell: usize,
        i: usize,
    ) -> impl Iterator<Item = std::ops::Range<usize>> + '_ {
        self.forward_rows.iter().map(move |&(offset, kind)| {
            let centre = (cell as isize + offset) as usize;
            let start = match kind {
                ForwardRow::Whole => self.cell_start[centre - self.reach] as usize,
                ForwardRow::FromCentre => self.cell_start[centre] as usize,
                ForwardRow::AfterCentre => self.cell_start[centre + 1] as usize,
                ForwardRow::AfterParticle => i + 1,
            };
            start..self.cell_start[centre + self.reach + 1] as usize
        })
    }

    /// Cell of sorted particle `i`; `None` for a particle the last update did not see (or a
    /// search never updated), which then has no neighbours rather than an out-of-bounds panic.
    #[inline(always)]
    fn sorted_cell_of(&self, positions: &[Vector<T, D>], i: usize) -> Option<usize> {
        debug_assert_eq!(
            positions.len(),
            self.sorted_cell.len(),
            "positions do not match the last update"
        );
        self.sorted_cell.get(i).map(|&c| c as usize)
    }

    /// Linear cell index of a position known to be finite, with ghost layers, clamped into the
    /// interior; also says whether the position lies inside `[min, max]`.
    #[inline(always)]
    fn cell_of(&self, x: &Vector<T, D>) -> (usize, bool) {
        let mut cell = 0usize;
        let mut inside = true;
        for k in 0..D {
            inside &= x[k] >= self.min[k] && x[k] <= self.max[k];
            cell += self.axis_cell(k, x[k]) * self.strides[k];
        }
        (cell, inside)
    }

    /// Cell coordinate along axis `k` (ghost layers included) of coordinate `x`, clamped into
    /// the interior.
    #[inline(always)]
    fn axis_cell(&self, k: usize, x: T) -> usize {
        let u = ((x - self.min[k]) * self.inv_cell_size).to_f64();
        let interior = self.dims[k] - 2 * self.reach;
        // `as` saturates: negative and NaN go to 0, so the clamp below is all that is needed.
        (u.floor().max(0.0) as usize).min(interior - 1) + self.reach
    }

    /// Calls `visit` for the particles `j ≠ exclude` of the index ranges `rows` within the search
    /// radius of `point`, in order (the hits of [`scan_batches`](Self::scan_batches), one by
    /// one).
    #[inline(always)]
    fn scan<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        point: &Vector<T, D>,
        rows: impl Iterator<Item = std::ops::Range<usize>>,
        exclude: usize,
        visit: &mut F,
    ) {
        self.scan_batches(positions, point, rows, exclude, self.radius2, |hits| {
            for &j in hits {
                let j = j as usize;
                visit(Neighbour::at(j, point, &positions[j]));
            }
        });
    }

    /// The indices `j ≠ exclude` of the index ranges `rows` within `√radius2` (the search radius
    /// but for [`for_each_neighbour_within`](NeighbourSearch::for_each_neighbour_within)) of
    /// `point`, in order, handed to `visit` in batches of at most [`FORWARD_BATCH`]. The distance test
    /// runs branch-free over the candidates, writing every index and advancing only over hits,
    /// so the roughly three in four candidates that miss cost no mispredicted branch.
    #[inline(always)]
    fn scan_batches(
        &self,
        positions: &[Vector<T, D>],
        point: &Vector<T, D>,
        rows: impl Iterator<Item = std::ops::Range<usize>>,
        exclude: usize,
        radius2: T,
        mut visit: impl FnMut(&[u32]),
    ) {
        let mut hits = [0u32; FORWARD_BATCH];
        let mut count = 0usize;
        for row in rows {
            for j in row {
                let offset = point - positions[j];
                let inside = (offset.norm_squared() <= radius2) & (j != exclude);
                hits[count] = j as u32;
                count += inside as usize;
                if count == FORWARD_BATCH {
                    visit(&hits);
                    count = 0;
                }
            }
        }
        if count > 0 {
            visit(&hits[..count]);
        }
    }
}

/// The slab schedule of the cell list (slabs one radius thick across its longest axis).
impl<T: Real, const D: usize> PairSchedule<T, D> for CellList<T, D> {
    fn slab_count(&self) -> usize {
        CellList::slab_count(self)
    }

    fn for_each_slab_range(&self, slab: usize, visit: impl FnMut(std::ops::Range<usize>)) {
        CellList::for_each_slab_range(self, slab, visit)
    }

    #[inline]
    fn for_each_forward_neighbour<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        visit: F,
    ) {
        CellList::for_each_forward_neighbour(self, positions, i, visit)
    }

    #[inline]
    fn for_each_forward_batch<F: FnMut(&[u32])>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        visit: F,
    ) {
        CellList::for_each_forward_batch(self, positions, i, visit)
    }

    #[inline]
    fn for_each_near_point<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        point: &Vector<T, D>,
        visit: F,
    ) {
        CellList::for_each_near_point(self, positions, point, visit)
    }
}

impl<T: Real, const D: usize> PointQuery<T, D> for CellList<T, D> {
    fn visit_near_point(
        &self,
        positions: &[Vector<T, D>],
        point: &Vector<T, D>,
        visit: &mut dyn FnMut(Neighbour<T, D>),
    ) {
        self.for_each_near_point(positions, point, visit);
    }
}

impl<T: Real, const D: usize> NeighbourSearch<T, D> for CellList<T, D> {
    fn radius(&self) -> T {
        self.radius
    }

    fn len(&self) -> usize {
        self.sorted_cell.len()
    }

    fn update(&mut self, positions: &[Vector<T, D>]) -> Result<&Permutation, NeighbourError> {
        if positions.len() > u32::MAX as usize {
            return Err(NeighbourError::TooManyParticles {
                count: positions.len(),
            });
        }
        // A failed update leaves an empty search rather than one describing other positions.
        self.sorted_cell.clear();
        self.bin(positions)?;
        self.sort();
        Ok(&self.permutation)
    }

    #[inline]
    fn for_each_neighbour<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        mut visit: F,
    ) {
        let Some(cell) = self.sorted_cell_of(positions, i) else {
            return;
        };
        let rows = self.row_offsets.iter().map(|&offset| {
            let centre = (cell as isize + offset) as usize;
            self.cell_start[centre - self.reach] as usize
                ..self.cell_start[centre + self.reach + 1] as usize
        });
        self.scan(positions, &positions[i], rows, i, &mut visit);
    }

    /// Scans only the cells within `radius` of the particle (widened by a thousandth of a cell
    /// against rounding), not the whole stencil: with a radius of half the search radius, an
    /// eighth of the candidates in 3D. Sorted indices follow the cells' memory order, so the
    /// neighbours come in increasing index, as [`for_each_neighbour`]'s do.
    ///
    /// [`for_each_neighbour`]: NeighbourSearch::for_each_neighbour
    #[inline]
    fn for_each_neighbour_within<F: FnMut(Neighbour<T, D>)>(
        &self,
        positions: &[Vector<T, D>],
        i: usize,
        radius: T,
        mut visit: F,
    ) {
        if self.sorted_cell_of(positions, i).is_none() {
            return;
        }
        let point = &positions[i];
        if !point.iter().all(|c| c.finite()) {
            return;
        }
        let radius = radius.min(self.radius);
        let reach = radius + self.cell_size * T::of(1e-3);
        // Cell coordinates (ghost layers included) of the box [point − reach, point + reach].
        let low: [usize; D] = std::array::from_fn(|k| self.axis_cell(k, point[k] - reach));
        let high: [usize; D] = std::array::from_fn(|k| self.axis_cell(k, point[k] + reach));
        // One index range along axis 0 per row, the other axes counted with axis 1 fastest
        // (memory order), as `row_offsets` are.
        let row_count: usize = (1..D).map(|k| high[k] - low[k] + 1).product();
        let rows = (0..row_count).map(move |row| {
            let mut rest = row;
            let mut base = 0;
            for k in 1..D {
                let width = high[k] - low[k] + 1;
                base += (low[k] + rest % width) * self.strides[k];
                rest /= width;
            }
            self.cell_start[base + low[0]] as usize..self.cell_start[base + high[0] + 1] as usize
        });
        self.scan_batches(positions, point, rows, i, radius * radius, |hits| {
            for &j in hits {
                let j = j as usize;
                visit(Neighbour::at(j, point, &positions[j]));
            }
        });
    }
}
