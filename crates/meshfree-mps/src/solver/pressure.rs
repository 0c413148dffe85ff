//! The implicit part of a step: free-surface detection, the pressure Poisson equation,
//! Eq. (13), assembled into CSR (rows filled in parallel over disjoint row blocks) and solved,
//! and the pressure gradient, Eq. (14).

use super::*;

/// Calls `fill(r, columns, values, rhs)` for every row `r` of a CSR matrix (its entries
/// `row_start[r]..row_start[r + 1]` of `columns` and `values`, and `rhs[r]`), in parallel:
/// the arrays are split into disjoint blocks of rows, halved until a block has at most 256
/// rows, each block filled by one task.
pub(super) fn for_each_row_mut<F>(
    row_start: &[usize],
    first_row: usize,
    columns: &mut [u32],
    values: &mut [f64],
    rhs: &mut [f64],
    fill: &F,
) where
    F: Fn(usize, &mut [u32], &mut [f64], &mut f64) + Sync,
{
    let rows = rhs.len();
    let base = row_start[first_row];
    if rows <= 256 {
        for (k, b) in rhs.iter_mut().enumerate() {
            let r = first_row + k;
            let (start, end) = (row_start[r] - base, row_start[r + 1] - base);
            fill(r, &mut columns[start..end], &mut values[start..end], b);
        }
        return;
    }
    let mid = rows / 2;
    let split = row_start[first_row + mid] - base;
    let (columns_a, columns_b) = columns.split_at_mut(split);
    let (values_a, values_b) = values.split_at_mut(split);
    let (rhs_a, rhs_b) = rhs.split_at_mut(mid);
    rayon::join(
        || for_each_row_mut(row_start, first_row, columns_a, values_a, rhs_a, fill),
        || for_each_row_mut(row_start, first_row + mid, columns_b, values_b, rhs_b, fill),
    );
}

/// Sorts a CSR row by column (insertion sort: rows hold a few dozen entries).
pub(super) fn sort_row(columns: &mut [u32], values: &mut [f64]) {
    for a in 1..columns.len() {
        let (c, v) = (columns[a], values[a]);
        let mut b = a;
        while b > 0 && columns[b - 1] > c {
            columns[b] = columns[b - 1];
            values[b] = values[b - 1];
            b -= 1;
        }
        columns[b] = c;
        values[b] = v;
    }
}

impl<const D: usize, W: MpsWeight<f64>, B: MpsBoundary<f64, D>, S: NeighbourSearch<f64, D>>
    MpsSolver<f64, D, W, B, S>
{
    /// Step 3: number density (Eq. (9)) of fluid and pressure-solving solids, and the
    /// free-surface flags.
    pub(super) fn detect_surface(&mut self) {
        let p = &self.particles;
        let (positions, kinds) = (p.positions(), p.kinds());
        let (search, ops, boundary) = (&self.search, &self.operators, &self.boundary);
        let (n0, l0) = (ops.n0(), self.params.l0);
        let rule = self.params.free_surface;
        let ghost = &self.fields.ghost;
        self.fields
            .number_density
            .par_iter_mut()
            .zip(self.fields.surface.par_iter_mut())
            .enumerate()
            .with_min_len(256)
            .for_each(|(i, (n, surface))| {
                // A ghost's flag is its owner's (the halo brings it below).
                if !boundary.solves_pressure(kinds[i]) || ghost.get(i) == Some(&true) {
                    *n = 0.0;
                    *surface = false;
                    return;
                }
                *n = ops.number_density(search, positions, i, |_| true);
                *surface = match rule {
                    FreeSurface::NumberDensity { beta } => *n < beta * n0,
                    FreeSurface::Npcd {
                        beta,
                        centroid_threshold,
                        min_neighbours,
                    } => {
                        *n < beta * n0 && {
                            let (deviation, count) =
                                ops.centroid_deviation(search, positions, i, |_| true);
                            count < min_neighbours || deviation > centroid_threshold * l0
                        }
                    }
                };
            });
        if let Some(halo) = self.halo.as_deref() {
            let f = &mut self.fields;
            f.scratch_scalar.clear();
            f.scratch_scalar
                .extend(f.surface.iter().map(|&s| if s { 1.0 } else { 0.0 }));
            halo.refresh_values(&mut f.scratch_scalar);
            for (i, s) in f.surface.iter_mut().enumerate() {
                if f.ghost.get(i) == Some(&true) {
                    *s = f.scratch_scalar[i] != 0.0;
                }
            }
        }
    }

    /// Step 4: assembles Eq. (13) (negated, so that the matrix is positive definite) for the
    /// unknowns and solves it.
    pub(super) fn solve_pressure(&mut self, dt: f64) -> Result<SolveReport, MpsError> {
        let p = &self.particles;
        let (positions, kinds) = (p.positions(), p.kinds());
        let n = p.len();
        let boundary = &self.boundary;
        let surface = &self.fields.surface;

        // Unknown numbering: fluid and wall particles off the surface, this rank's own first
        // (the rows), then the ghosts' (columns only) in a decomposed run.
        self.unknown.clear();
        self.ghost_rows.clear();
        let ghost = &self.fields.ghost;
        let mut count = 0u32;
        for i in 0..n {
            let is_unknown = boundary.solves_pressure(kinds[i]) && !surface[i];
            if is_unknown && ghost.get(i) != Some(&true) {
                self.unknown.push(count);
                count += 1;
            } else {
                if is_unknown {
                    self.ghost_rows.push(i);
                }
                self.unknown.push(NOT_UNKNOWN);
            }
        }
        let m = count as usize;
        for (g, &i) in self.ghost_rows.iter().enumerate() {
            self.unknown[i] = (m + g) as u32;
        }
        let unknown = &self.unknown;
        let (search, ops) = (&self.search, &self.operators);
        let rho_dt2 = self.params.rho / (dt * dt);
        let lambda_rule = self.params.lambda;
        let n0 = ops.n0();
        // With α_c = 0 a cluster of fluid that touches no surface particle would make the
        // matrix singular; the smallest compressibility that keeps it definite is used then.
        let base = 2.0 * D as f64 / (ops.lambda0() * n0);
        let shift = if self.params.compressibility > 0.0 {
            self.params.compressibility * rho_dt2
        } else {
            1e-10 * base * n0
        };

        if self.params.surface_pressure == SurfacePressure::HalfSpacingHydrostatic {
            let g = self.params.gravity.norm();
            let up = if g > 0.0 {
                -self.params.gravity / g
            } else {
                Vector::zeros()
            };
            let scale = self.params.rho * g * 0.5 * self.params.l0;
            let values = &mut self.fields.surface_pressure;
            values.resize(n, 0.0);
            values
                .par_iter_mut()
                .enumerate()
                .with_min_len(1024)
                .for_each(|(i, value)| {
                    *value = 0.0;
                    // The free surface is the fluid's: a dry wall particle stays at zero.
                    if !surface[i] || !kinds[i].is_fluid() {
                        return;
                    }
                    // The outward normal points away from the neighbourhood's centroid.
                    if let Some((inward, _)) = ops.centroid_offset(search, positions, i, |_| true) {
                        let norm = inward.norm();
                        if norm > 0.0 {
                            *value = scale * (-inward.dot(&up) / norm).max(0.0);
                        }
                    }
                });
            if let Some(halo) = self.halo.as_deref() {
                halo.refresh_values(values);
            }
        }
        let surface_values = &self.fields.surface_pressure;

        // Row sizes: the unknown neighbours plus the diagonal.
        self.row_particle.clear();
        self.row_particle
            .extend((0..n).filter(|&i| (unknown[i] as usize) < m));
        let row_of = &self.row_particle;
        self.row_size.clear();
        self.row_size.resize(m, 0);
        self.row_size
            .par_iter_mut()
            .enumerate()
            .with_min_len(256)
            .for_each(|(r, size)| {
                let i = row_of[r];
                let mut count = 1;
                search.for_each_neighbour(positions, i, |nb| {
                    if unknown[nb.index] != NOT_UNKNOWN && ops.weight().value(nb.distance) > 0.0 {
                        count += 1;
                    }
                });
                *size = count;
            });
        let matrix = &mut self.matrix;
        matrix.row_start.clear();
        matrix.row_start.push(0);
        let mut total = 0;
        for &s in &self.row_size {
            total += s;
            matrix.row_start.push(total);
        }
        matrix.column.resize(total, 0);
        matrix.value.resize(total, 0.0);
        self.rhs.resize(m, 0.0);
        let row_start = &matrix.row_start;
        let number_density = &self.fields.number_density;
        let gamma = self.params.relaxation;
        let (rho, gravity) = (self.params.rho, self.params.gravity);
        let source = self.params.source;
        let velocities = self.particles.velocities();
        let fill = |r: usize, columns: &mut [u32], values: &mut [f64], b: &mut f64| {
            let i = row_of[r];
            let coefficient = match lambda_rule {
                LaplacianLambda::Initial => base,
                LaplacianLambda::PerParticle => {
                    let lambda =
                        ops.lambda(search, positions, i, |j| boundary.solves_pressure(kinds[j]));
                    2.0 * D as f64 / (lambda * n0)
                }
            };
            let mut k = 1;
            let mut diagonal = shift;
            let mut known = 0.0;
            search.for_each_neighbour(positions, i, |nb| {
                let j = nb.index;
                if !boundary.solves_pressure(kinds[j]) {
                    if boundary.extrapolates_hydrostatic(kinds[j]) {
                        // c w (P_j − P_i) with P_j − P_i = ρ g·(r_j − r_i), r_j − r_i = −offset.
                        let w = ops.weight().value(nb.distance);
                        known += coefficient * w * rho * gravity.dot(&(-nb.offset));
                    }
                    return;
                }
                let a = coefficient * ops.weight().value(nb.distance);
                if a <= 0.0 {
                    return;
                }
                diagonal += a;
                if unknown[j] != NOT_UNKNOWN {
                    columns[k] = unknown[j];
                    values[k] = -a;
                    k += 1;
                } else if let Some(&value) = surface_values.get(j) {
                    // A surface neighbour's known pressure moves to the right-hand side.
                    known += a * value;
                }
            });
            columns[0] = r as u32;
            values[0] = diagonal;
            // Sorted columns: IC(0) and the diagonal lookup rely on them.
            sort_row(columns, values);
            let compression = (number_density[i] - n0) / n0;
            let rate = || ops.number_density_rate(search, positions, velocities, i, |_| true);
            *b = known
                + match source {
                    SourceTerm::NumberDensity => gamma * rho_dt2 * compression,
                    SourceTerm::HigherOrder => rho / (n0 * dt) * rate(),
                    SourceTerm::Mixed => rho / (n0 * dt) * rate() + gamma * rho_dt2 * compression,
                    SourceTerm::ErrorCompensating => {
                        let rate = rate();
                        let rate_weight = (dt * rate / n0).abs();
                        rho / (n0 * dt) * rate * (1.0 + compression.abs())
                            + rate_weight * rho_dt2 * compression
                    }
                };
        };
        if m > 0 {
            for_each_row_mut(
                row_start,
                0,
                &mut matrix.column,
                &mut matrix.value,
                &mut self.rhs[..m],
                &fill,
            );
        }

        // Warm start from the last pressures.
        self.solution.clear();
        let pressures = self.particles.pressures();
        self.solution.extend(row_of.iter().map(|&i| pressures[i]));
        self.solution
            .extend(self.ghost_rows.iter().map(|&i| pressures[i]));
        let method = match self.params.lambda {
            LaplacianLambda::Initial => Method::ConjugateGradient,
            LaplacianLambda::PerParticle => Method::BiCgStab,
        };
        let settings = SolveSettings {
            method,
            preconditioner: self.params.preconditioner,
            tolerance: self.params.tolerance,
            max_iterations: self.params.max_iterations,
        };
        let report = match self.halo.as_deref() {
            None => {
                self.pressure_solver
                    .solve(&self.matrix, &self.rhs, &mut self.solution, settings)
            }
            Some(halo) => {
                let unknowns = halo::UnknownHalo {
                    halo,
                    unknown: &self.unknown,
                    ghost_rows: &self.ghost_rows,
                    own_rows: &self.row_particle,
                    scratch: std::cell::RefCell::new(&mut self.fields.scratch_scalar),
                };
                self.pressure_solver.solve_decomposed(
                    &self.matrix,
                    &self.rhs,
                    &mut self.solution,
                    settings,
                    &unknowns,
                )
            }
        };
        if !report.converged || !report.residual.is_finite() {
            return Err(MpsError::PressureSolveFailed {
                step: self.steps + 1,
                time: self.time,
                iterations: report.iterations,
                residual: report.residual,
                tolerance: self.params.tolerance,
            });
        }
        let solution = &self.solution;
        let unknown = &self.unknown;
        let clamp = self.params.clamp_negative_pressure;
        let surface_values = &self.fields.surface_pressure;
        self.particles
            .pressures_mut()
            .par_iter_mut()
            .enumerate()
            .with_min_len(1024)
            .for_each(|(i, pressure)| {
                let solved = if (unknown[i] as usize) < m {
                    solution[unknown[i] as usize]
                } else {
                    surface_values.get(i).copied().unwrap_or(0.0)
                };
                *pressure = if clamp { solved.max(0.0) } else { solved };
            });
        if let Some(halo) = self.halo.as_deref() {
            halo.refresh_values(self.particles.pressures_mut());
        }
        self.info.unknowns = m;
        Ok(report)
    }

    /// Step 5: `Δu = −(Δt/ρ) ∇P` with Eq. (14) (Eq. (10) where its matrix is ill-conditioned),
    /// `P̂_i` the minimum pressure over the neighbourhood.
    pub(super) fn pressure_gradient(&mut self, dt: f64) {
        let p = &self.particles;
        let (positions, kinds, pressures) = (p.positions(), p.kinds(), p.pressures());
        let (search, ops, boundary) = (&self.search, &self.operators, &self.boundary);
        let scale = dt / self.params.rho;
        let with_pressure = |j: usize| boundary.solves_pressure(kinds[j]);
        let rule = self.params.pressure_gradient;
        if rule == PressureGradient::Symmetric {
            // CMPS needs every neighbour's P̂ as well as the particle's own.
            let minimum = &mut self.fields.minimum_pressure;
            minimum.resize(p.len(), 0.0);
            minimum
                .par_iter_mut()
                .enumerate()
                .with_min_len(1024)
                .for_each(|(i, m)| {
                    *m = ops.neighbourhood_minimum(search, positions, pressures, i, with_pressure);
                });
            if let Some(halo) = self.halo.as_deref() {
                halo.refresh_values(minimum);
            }
        }
        let minima = &self.fields.minimum_pressure;
        let ghost = &self.fields.ghost;
        self.fields
            .velocity_change
            .par_iter_mut()
            .enumerate()
            .with_min_len(256)
            .for_each(|(i, dv)| {
                if !kinds[i].is_fluid() || ghost.get(i) == Some(&true) {
                    *dv = Vector::zeros();
                    return;
                }
                let gradient = match rule {
                    PressureGradient::Symmetric => ops.symmetric_gradient(
                        search,
                        positions,
                        pressures,
                        minima,
                        i,
                        with_pressure,
                    ),
                    PressureGradient::Corrected => {
                        let minimum = ops.neighbourhood_minimum(
                            search,
                            positions,
                            pressures,
                            i,
                            with_pressure,
                        );
                        ops.corrected_gradient(
                            search,
                            positions,
                            pressures,
                            i,
                            minimum,
                            with_pressure,
                        )
                        .unwrap_or_else(|| {
                            ops.gradient(search, positions, pressures, i, minimum, with_pressure)
                        })
                    }
                };
                *dv = -gradient * scale;
            });
    }
}
