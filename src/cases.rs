//! The validation cases of `../shared/reference/cases.md`, as particle sets any method can run:
//! the caller passes the solid layers its boundary model asks for
//! ([`BoundaryModel::layer_kinds`](meshfree_core::BoundaryModel::layer_kinds)).

use meshfree_core::{ParameterError, ParticleKind, ParticleSet, Real, Vector};

/// A 2D dam break: a water column of `column_width × column_height` against the left wall of an
/// open tank `tank_length` long and `tank_height` high (x along the tank, y up, origin at the
/// bottom-left inner corner).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DamBreak2d<T> {
    /// Inner length of the tank (m).
    pub tank_length: T,
    /// Inner height of the tank walls (m).
    pub tank_height: T,
    /// Width of the water column at rest (m).
    pub column_width: T,
    /// Height of the water column at rest (m), the `H_w` of the speed of sound.
    pub column_height: T,
}

impl<T: Real> DamBreak2d<T> {
    /// The Koshizuka & Oka (1996) case as scaled in `data/koshizuka_oka_1996_front.csv`:
    /// a 1 m × 2 m column in a 4 m long, 3 m high tank.
    pub fn koshizuka_oka() -> Self {
        Self {
            tank_length: T::of(4.0),
            tank_height: T::of(3.0),
            column_width: T::of(1.0),
            column_height: T::of(2.0),
        }
    }

    /// Fluid and solid particles at spacing `dp`, masses `rho0 dp²`. Densities are left at zero
    /// for the method to initialise (see [`depth_of_water_above`](Self::depth_of_water_above)).
    pub fn particles(
        &self,
        dp: T,
        layer_kinds: &[ParticleKind],
        rho0: T,
    ) -> Result<ParticleSet<T, 2>, ParameterError> {
        let lo = Vector::<T, 2>::zeros();
        let mut particles = ParticleSet::new();
        particles.fill_box(
            ParticleKind::Fluid,
            lo,
            Vector::from([self.column_width, self.column_height]),
            dp,
            rho0,
        )?;
        particles.fill_tank_walls(
            layer_kinds,
            lo,
            Vector::from([self.tank_length, self.tank_height]),
            dp,
            true,
            rho0,
        )?;
        Ok(particles)
    }

    /// Depth of still water above `x` at `t = 0`: under the column (walls beside it included)
    /// `column_height − y`, elsewhere 0. Solvers turn it into a hydrostatic initial state.
    pub fn depth_of_water_above(&self, x: &Vector<T, 2>, dp: T) -> T {
        if x[0] <= self.column_width + T::of(0.5) * dp {
            (self.column_height - x[1]).max(T::zero())
        } else {
            T::zero()
        }
    }

    /// Domain bounds: the tank with its solid layers, plus room above the walls for splashes.
    pub fn domain(&self, dp: T, layers: usize) -> (Vector<T, 2>, Vector<T, 2>) {
        let margin = dp * T::of(layers as f64 + 2.0);
        (
            Vector::from([-margin, -margin]),
            Vector::from([
                self.tank_length + margin,
                self.tank_height + self.column_height,
            ]),
        )
    }
}

/// Case 1 of `../shared/reference/cases.md`: the MARIN dam break with a box (Kleefsman et al.
/// 2005, SPHERIC Test 2). x along the tank (x = 0 at the wall on the box side), y across, z up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kleefsman2005<T> {
    /// Inner tank size (m): 3.22 × 1 × 1, open roof.
    pub tank: Vector<T, 3>,
    /// x of the door that holds the column at rest (m): the water fills `x ≥ column_start`.
    pub column_start: T,
    /// Water depth of the column at rest (m), `H_w` = 0.55.
    pub column_height: T,
    /// Lower corner of the rigid box (m).
    pub box_min: Vector<T, 3>,
    /// Upper corner of the rigid box (m).
    pub box_max: Vector<T, 3>,
}

impl<T: Real> Kleefsman2005<T> {
    /// The dimensions of `cases.md`.
    pub fn marin() -> Self {
        let v = |x: f64, y: f64, z: f64| Vector::from([T::of(x), T::of(y), T::of(z)]);
        Self {
            tank: v(3.22, 1.0, 1.0),
            column_start: T::of(1.992),
            column_height: T::of(0.55),
            box_min: v(0.6635, 0.2955, 0.0),
            box_max: v(0.8245, 0.6985, 0.161),
        }
    }

    /// Fluid, tank walls and the box at spacing `dp`. The tank walls and the box lie on the
    /// tank's lattice (centres at `(k + ½) dp`); the box's solid particles take
    /// `layer_kinds[k]` by their depth `k` under its faces (the floor face excluded), so MPS gets
    /// a wall skin over dummy particles and SPH boundary particles throughout. Densities are
    /// left at zero for the method to initialise.
    pub fn particles(
        &self,
        dp: T,
        layer_kinds: &[ParticleKind],
        rho0: T,
    ) -> Result<ParticleSet<T, 3>, ParameterError> {
        let zero = Vector::<T, 3>::zeros();
        let mut particles = ParticleSet::new();
        let column_lo = Vector::from([self.column_start, T::zero(), T::zero()]);
        let column_hi = Vector::from([self.tank[0], self.tank[1], self.column_height]);
        particles.fill_box(ParticleKind::Fluid, column_lo, column_hi, dp, rho0)?;
        particles.fill_tank_walls(layer_kinds, zero, self.tank, dp, true, rho0)?;

        let mass = rho0 * dp * dp * dp;
        let (d, half) = (dp.to_f64(), 0.5 * dp.to_f64());
        let range = |k: usize| {
            let (lo, hi) = (self.box_min[k].to_f64(), self.box_max[k].to_f64());
            ((lo / d - 0.5).ceil().max(0.0) as usize)..=((hi / d - 0.5).floor().max(0.0) as usize)
        };
        for iz in range(2) {
            for iy in range(1) {
                for ix in range(0) {
                    let x = [
                        ix as f64 * d + half,
                        iy as f64 * d + half,
                        iz as f64 * d + half,
                    ];
                    let depth = (0..3)
                        .map(|k| {
                            let below = x[k] - self.box_min[k].to_f64();
                            let above = self.box_max[k].to_f64() - x[k];
                            // The box stands on the floor: no face there.
                            if k == 2 {
                                above
                            } else {
                                below.min(above)
                            }
                        })
                        .fold(f64::INFINITY, f64::min);
                    if depth < 0.0 {
                        continue;
                    }
                    let layer = ((depth / d).floor() as usize).min(layer_kinds.len() - 1);
                    particles.push(layer_kinds[layer], Vector::from(x.map(T::of)), mass);
                }
            }
        }
        Ok(particles)
    }

    /// Depth of still water above `x` at `t = 0` (the walls beside the column included).
    pub fn depth_of_water_above(&self, x: &Vector<T, 3>, dp: T) -> T {
        if x[0] >= self.column_start - T::of(0.5) * dp {
            (self.column_height - x[2]).max(T::zero())
        } else {
            T::zero()
        }
    }

    /// Domain bounds: the tank and its solid layers, with half a tank height above the open
    /// roof for splashes (particles beyond it have escaped).
    pub fn domain(&self, dp: T, layers: usize) -> (Vector<T, 3>, Vector<T, 3>) {
        let margin = dp * T::of(layers as f64 + 2.0);
        let lo = Vector::repeat(-margin);
        let mut hi = self.tank + Vector::repeat(margin);
        hi[2] = self.tank[2] * T::of(1.5);
        (lo, hi)
    }
}
