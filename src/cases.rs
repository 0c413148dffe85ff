//! The 2D validation case, as particle sets any method can run: the caller passes the solid
//! layers its boundary model asks for
//! ([`BoundaryModel::layer_kinds`](meshfree_core::BoundaryModel::layer_kinds)). The 3D cases
//! (Kleefsman, Aureli) are built once, as scenes: `meshfree::scene::cases`.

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
