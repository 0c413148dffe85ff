//! The SPH operators, apart from any step loop: the pair law — momentum, Eq. (3) with Π_ab of
//! Eq. (4) (or laminar viscosity), and continuity with the density diffusion of Eq. (6) — for
//! one fluid particle and a neighbour ([`fluid_pair`]) or for both particles of a fluid pair at
//! once ([`fluid_pair_once`], the schedule of
//! [`PairEvaluation::Once`](crate::PairEvaluation::Once)); the equation of state, Eq. (7), with
//! its sound speed ([`PairConstants::pressure`], [`PairConstants::sound_speed`]); and the
//! time-step criteria ([`PassLimits::time_step`]). [`PairConstants`] holds what they share,
//! derived once from the parameters and the kernel: the CPU step loop and the GPU backend's
//! uniforms both take it from here.

use crate::params::{DensityDiffusion, Power, PressureDissipation, SphParameters, Viscosity};
use meshfree_core::{Real, SphKernel, Vector};

/// What the time-step criteria need from one interaction pass.
#[derive(Clone, Copy, Debug)]
pub struct PassLimits<T> {
    /// max |a|² over fluid particles.
    pub acceleration2: T,
    /// max over pairs of `v_ab·r_ab / (r_ab² + η²)`.
    pub viscous_rate: T,
    /// max sound speed over particles.
    pub sound_speed: T,
}

impl<T: Real> PassLimits<T> {
    /// Nothing seen yet.
    pub fn zero() -> Self {
        Self {
            acceleration2: T::zero(),
            viscous_rate: T::zero(),
            sound_speed: T::zero(),
        }
    }
    /// The larger of each criterion.
    pub fn merge(self, o: Self) -> Self {
        Self {
            acceleration2: self.acceleration2.max(o.acceleration2),
            viscous_rate: self.viscous_rate.max(o.viscous_rate),
            sound_speed: self.sound_speed.max(o.sound_speed),
        }
    }
}

/// Density diffusion as the interaction needs it.
#[derive(Clone, Copy, Debug)]
pub struct Diffusion<T> {
    /// `2 δ h c0`.
    pub coefficient: T,
    /// Remove the hydrostatic density difference (Fourtakas et al. 2019).
    pub hydrostatic: bool,
    /// Switch the term off for fluid particles with boundary neighbours (DualSPHysics).
    pub off_near_boundary: bool,
}

/// PairConstants of the interaction, derived once from the parameters.
#[derive(Clone, Copy, Debug)]
pub struct PairConstants<T: Real, const D: usize> {
    /// Smoothing length `h`.
    pub h: T,
    /// The kernel's support, the interaction radius.
    pub support: T,
    /// `η² = 0.01 h²`, the regularisation of `1/(r² + η²)` in Eq. (4).
    pub eta2: T,
    /// Reference density ρ0.
    pub rho0: T,
    /// Tait exponent γ.
    pub gamma: T,
    /// `(ρ/ρ0)^γ` of the Tait equation.
    pub tait_power: Power<T>,
    /// `(ρ/ρ0)^((γ−1)/2)` of the sound speed.
    pub sound_power: Power<T>,
    /// Reference sound speed `c0`.
    pub c0: T,
    /// Tait stiffness `B = c0² ρ0 / γ`.
    pub tait_b: T,
    /// Gravity.
    pub gravity: Vector<T, D>,
    /// Unit vector against gravity (the "up" of the hydrostatic correction).
    pub up: Vector<T, D>,
    /// The viscosity of Eq. (3): Eq. (4)'s artificial one or laminar.
    pub viscosity: Viscosity<T>,
    /// The density diffusion, if any.
    pub diffusion: Option<Diffusion<T>>,
    /// The Riemann dissipation's slope `η`, if any (see [`PairConstants::riemann_pressure`]).
    pub riemann: Option<T>,
    /// The Riemann dissipation acts on fluid–wall pairs too, along the wall's normal
    /// ([`PairConstants::wall_riemann_pressure`]).
    pub riemann_walls: bool,
    /// `ρ0 |g| / B`, for Fourtakas' hydrostatic density difference.
    pub hydrostatic_gz: T,
    /// Taylor coefficients of `(1 + x)^(1/γ) − 1` up to `x⁴`, used instead of `powf` in the
    /// pair loop when `|x| ≤ ρ0 |g| · support / B` is small enough for them to be exact to
    /// rounding (see [`PairConstants::hydrostatic_difference`]).
    pub hydrostatic_series: Option<[T; 4]>,
}

impl<T: Real, const D: usize> PairConstants<T, D> {
    /// `ρ0 [(1 + ρ0 |g| dz / B)^(1/γ) − 1]`, Fourtakas' hydrostatic density difference.
    #[inline(always)]
    pub fn hydrostatic_difference(&self, dz: T) -> T {
        match self.hydrostatic_series {
            Some(series) => self.hydrostatic_series_difference(series, dz),
            None => {
                let x = self.hydrostatic_gz * dz;
                self.rho0 * ((T::one() + x).powf(T::one() / self.gamma) - T::one())
            }
        }
    }

    /// [`hydrostatic_difference`](Self::hydrostatic_difference) by the series `[c1, c2, c3,
    /// c4]` (those of [`PairConstants::hydrostatic_series`]).
    #[inline(always)]
    fn hydrostatic_series_difference(&self, [c1, c2, c3, c4]: [T; 4], dz: T) -> T {
        let x = self.hydrostatic_gz * dz;
        self.rho0 * x * (c1 + x * (c2 + x * (c3 + x * c4)))
    }
}

impl<T: Real, const D: usize> PairConstants<T, D> {
    /// The constants of `params` with `kernel` (whose support is the interaction radius).
    pub fn new<K: SphKernel<T, D>>(params: &SphParameters<T, D>, kernel: &K) -> Self {
        Self::with_support(params, kernel.support_radius())
    }

    /// The constants of `params` for a kernel of support `support` (all they take of it).
    pub fn with_support(params: &SphParameters<T, D>, support: T) -> Self {
        let h = params.smoothing_length();
        let c0 = params.sound_speed();
        let g = params.gravity.norm();
        let diffusion = |delta: T, hydrostatic, off_near_boundary| {
            Some(Diffusion {
                coefficient: T::of(2.0) * delta * h * c0,
                hydrostatic,
                off_near_boundary,
            })
        };
        let diffusion = match params.density_diffusion {
            DensityDiffusion::None => None,
            DensityDiffusion::MolteniColagrossi { delta } => diffusion(delta, false, true),
            DensityDiffusion::Fourtakas { delta } => diffusion(delta, true, true),
            DensityDiffusion::FourtakasFull { delta } => diffusion(delta, true, false),
        };
        let constants = PairConstants {
            h,
            support,
            eta2: T::of(0.01) * h * h,
            rho0: params.rho0,
            gamma: params.gamma,
            tait_power: Power::new(params.gamma),
            sound_power: Power::new(T::of(0.5) * (params.gamma - T::one())),
            c0,
            tait_b: params.tait_stiffness(),
            gravity: params.gravity,
            up: -params.gravity / g,
            viscosity: params.viscosity,
            diffusion,
            riemann: match params.pressure_dissipation {
                PressureDissipation::None => None,
                PressureDissipation::Riemann { eta, .. } => Some(eta),
            },
            riemann_walls: matches!(
                params.pressure_dissipation,
                PressureDissipation::Riemann { walls: true, .. }
            ),
            hydrostatic_gz: params.rho0 * g / params.tait_stiffness(),
            hydrostatic_series: None,
        };
        // Four terms of the binomial series of (1 + x)^(1/γ) − 1 leave an error below
        // 0.1 |x|⁵ ≤ 3e-10 (relative to ρ0) for |x| ≤ 0.02, far below f32 rounding; x reaches
        // 0.02 only for a support of 0.6 m at coef_sound = 20 and H = 0.55 m. Beyond, `powf`.
        let x_max = (constants.hydrostatic_gz * support).to_f64();
        if x_max <= 0.02 {
            let a = 1.0 / params.gamma.to_f64();
            let c1 = a;
            let c2 = c1 * (a - 1.0) / 2.0;
            let c3 = c2 * (a - 2.0) / 3.0;
            let c4 = c3 * (a - 3.0) / 4.0;
            PairConstants {
                hydrostatic_series: Some([T::of(c1), T::of(c2), T::of(c3), T::of(c4)]),
                ..constants
            }
        } else {
            constants
        }
    }
}

impl<T: Real, const D: usize> PairConstants<T, D> {
    /// Pressure of the Tait equation, Eq. (7): `B [(ρ/ρ0)^γ − 1]`, with the power evaluated
    /// by [`Power`]'s fixed sequence of multiplications (what the GPU evaluates too).
    #[inline(always)]
    pub fn pressure(&self, rho: T) -> T {
        self.tait_b * (self.tait_power.of(rho / self.rho0) - T::one())
    }

    /// Sound speed at density ρ: `c0 (ρ/ρ0)^((γ−1)/2)`.
    #[inline(always)]
    pub fn sound_speed(&self, rho: T) -> T {
        self.c0 * self.sound_power.of(rho / self.rho0)
    }

    /// What the Riemann dissipation of slope `eta` adds to a fluid pair's `p_a + p_b`
    /// ([`PressureDissipation`]): `ρ0 β u` with `β = min(η u, c0)` for a pair approaching at
    /// `u = −v_ab·r_ab / r > 0`, 0 for a separating one. Symmetric in the pair.
    #[inline(always)]
    pub fn riemann_pressure(&self, eta: T, v_dot_r: T, r: T) -> T {
        if r <= T::zero() || v_dot_r >= T::zero() {
            return T::zero();
        }
        self.riemann_jump_pressure(eta, -v_dot_r / r)
    }

    /// `ρ0 min(η u, c0) u` for a velocity jump `u > 0` (a compression), 0 otherwise.
    #[inline(always)]
    fn riemann_jump_pressure(&self, eta: T, jump: T) -> T {
        if jump <= T::zero() {
            return T::zero();
        }
        self.rho0 * (eta * jump).min(self.c0) * jump
    }

    /// The jump of the wall's Riemann problem for fluid particle `a` at velocity `v_a` and a
    /// wall moving at `v_wall` with unit normal `n` into the fluid: against its mirror state,
    /// twice the fluid's approach, `u = 2 (v_wall − v_a)·n` (positive when approaching). The
    /// [`Neighbour::Solid`] of a fluid–wall pair when [`PairConstants::riemann_walls`] is set.
    #[inline(always)]
    pub fn wall_jump(&self, v_a: &Vector<T, D>, v_wall: &Vector<T, D>, n: &Vector<T, D>) -> T {
        T::of(2.0) * (v_wall - v_a).dot(n)
    }

    /// What the Riemann dissipation of slope `eta` adds to a fluid–wall pair's `p_a + p_b`
    /// for the wall's jump `u` ([`PairConstants::wall_jump`]): `ρ0 min(η u, c0) u` when
    /// `u > 0`, 0 otherwise ([`PressureDissipation`] with `walls`).
    #[inline(always)]
    pub fn wall_riemann_pressure(&self, eta: T, jump: T) -> T {
        self.riemann_jump_pressure(eta, jump)
    }
}

impl<T: Real> PassLimits<T> {
    /// Time step from the force and the CFL/viscous criteria (DualSPHysics):
    /// `Δt = CFL · min(√(h/|a|max), h / (c_max + h · max v_ab·r_ab/(r²+η²)))`, and under
    /// laminar viscosity also `0.125 h²/ν` (Morris et al. 1997).
    pub fn time_step<const D: usize>(&self, c: &PairConstants<T, D>, cfl: T) -> T {
        let h = c.h;
        let force = if self.acceleration2 > T::zero() {
            (h / self.acceleration2.sqrt()).sqrt()
        } else {
            T::max_value().unwrap_or(T::of(f64::MAX))
        };
        let acoustic = h / (self.sound_speed + h * self.viscous_rate.max(T::zero()));
        let mut dt = cfl * force.min(acoustic);
        if let Viscosity::Laminar { nu } = c.viscosity {
            if nu > T::zero() {
                dt = dt.min(T::of(0.125) * h * h / nu);
            }
        }
        dt
    }
}

/// The state of a particle that a pair interaction reads.
#[derive(Clone, Copy, Debug)]
pub struct PairSide<T: Real, const D: usize> {
    /// Velocity (a solid's: the velocity the fluid sees there).
    pub velocity: Vector<T, D>,
    /// Density ρ.
    pub density: T,
    /// `1/ρ`.
    pub inverse_density: T,
    /// Pressure of Eq. (7).
    pub pressure: T,
    /// Sound speed at ρ.
    pub sound_speed: T,
    /// Mass.
    pub mass: T,
    /// A solid that may pull the fluid (a negative `p_a + p_b`); always `true` for fluid.
    pub pulls: bool,
}

impl<T: Real, const D: usize> PairSide<T, D> {
    /// The side of a particle of density `rho`: its pressure and sound speed from the equation
    /// of state.
    #[inline(always)]
    pub fn new(
        c: &PairConstants<T, D>,
        velocity: Vector<T, D>,
        rho: T,
        mass: T,
        pulls: bool,
    ) -> Self {
        Self {
            velocity,
            density: rho,
            inverse_density: T::one() / rho,
            pressure: c.pressure(rho),
            sound_speed: c.sound_speed(rho),
            mass,
            pulls,
        }
    }
}

impl<T: Real, const D: usize> Default for PairSide<T, D> {
    fn default() -> Self {
        Self {
            velocity: Vector::zeros(),
            density: T::zero(),
            inverse_density: T::zero(),
            pressure: T::zero(),
            sound_speed: T::zero(),
            mass: T::zero(),
            pulls: true,
        }
    }
}

/// What the neighbours of a fluid particle add up to.
#[derive(Clone, Copy)]
pub struct FluidSums<T: Real, const D: usize> {
    /// Σ of the momentum equation, Eq. (3) (gravity not included).
    pub acceleration: Vector<T, D>,
    /// Σ of the continuity equation from fluid and pulling solids.
    pub density_rate: T,
    /// The part of the continuity sum from solids that may not pull (kept apart: such a wall
    /// may compress the particle but not stretch it below ρ0).
    pub push_only_rate: T,
    /// Σ of the diffusion term of Eq. (6), before its coefficient `2δhc0`.
    pub diffusion: T,
    /// Whether a solid neighbour was seen (the diffusion switches off near solids).
    pub near_solid: bool,
    /// max `v_ab·r_ab/(r² + η²)` over the neighbours.
    pub viscous_rate: T,
}

impl<T: Real, const D: usize> Default for FluidSums<T, D> {
    /// Nothing added yet.
    fn default() -> Self {
        Self {
            acceleration: Vector::zeros(),
            density_rate: T::zero(),
            push_only_rate: T::zero(),
            diffusion: T::zero(),
            near_solid: false,
            viscous_rate: T::zero(),
        }
    }
}

/// What every pair law starts from: `∇W_ab`, `v_ab`, `1/(r² + η²)` and `v_ab·r_ab`.
#[inline(always)]
fn pair_kinematics<T: Real, const D: usize, K: SphKernel<T, D>>(
    c: &PairConstants<T, D>,
    kernel: &K,
    a: &PairSide<T, D>,
    b: &PairSide<T, D>,
    offset: &Vector<T, D>,
    r: T,
) -> (Vector<T, D>, Vector<T, D>, T, T) {
    let grad = offset * kernel.gradient_factor(r);
    let vab = a.velocity - b.velocity;
    let inv_r2_eta2 = T::one() / (r * r + c.eta2);
    (grad, vab, inv_r2_eta2, vab.dot(offset))
}

/// `−Π_ab` of Eq. (4) for an approaching pair (`v_ab·r_ab < 0`), the amount taken off the
/// pair's pressure coefficient: `α c̄ μ / ρ̄` with `μ = h v_ab·r_ab / (r² + η²)`,
/// `c̄ = (c_a + c_b)/2`, `ρ̄ = (ρ_a + ρ_b)/2` (the halves cancel).
#[inline(always)]
fn artificial_viscosity<T: Real, const D: usize>(
    c: &PairConstants<T, D>,
    alpha: T,
    a: &PairSide<T, D>,
    b: &PairSide<T, D>,
    v_dot_r: T,
    inv_r2_eta2: T,
) -> T {
    let mu = c.h * v_dot_r * inv_r2_eta2;
    alpha * (a.sound_speed + b.sound_speed) * mu / (a.density + b.density)
}

/// What the neighbour `b` of a fluid particle is, for [`fluid_pair`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Neighbour<T> {
    /// A fluid particle.
    Fluid,
    /// A solid particle, with the jump of its wall's Riemann problem
    /// ([`PairConstants::wall_jump`]; read only when [`PairConstants::riemann_walls`] is set,
    /// 0 where the wall has no normal).
    Solid {
        /// `u = 2 (v_wall − v_a)·n`.
        wall_jump: T,
    },
}

impl<T: Real> Neighbour<T> {
    /// A solid neighbour without a wall term.
    pub fn solid() -> Self {
        Self::Solid {
            wall_jump: T::zero(),
        }
    }
}

/// Momentum, Eq. (3) with Π_ab of Eq. (4) (or laminar viscosity), and continuity with the
/// diffusion of Eq. (6) (fluid pairs only), for fluid particle `a` and neighbour `b` at
/// `r_ab = offset`, `|r_ab| = r < support`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn fluid_pair<T: Real, const D: usize, K: SphKernel<T, D>>(
    c: &PairConstants<T, D>,
    kernel: &K,
    a: &PairSide<T, D>,
    b: &PairSide<T, D>,
    offset: &Vector<T, D>,
    r: T,
    neighbour: Neighbour<T>,
    sums: &mut FluidSums<T, D>,
) {
    let (grad, vab, inv_r2_eta2, v_dot_r) = pair_kinematics(c, kernel, a, b, offset, r);
    sums.viscous_rate = sums.viscous_rate.max(v_dot_r * inv_r2_eta2);

    let b_is_fluid = neighbour == Neighbour::Fluid;
    let mut pressure_sum = a.pressure + b.pressure;
    if let Some(eta) = c.riemann {
        match neighbour {
            Neighbour::Fluid => pressure_sum += c.riemann_pressure(eta, v_dot_r, r),
            Neighbour::Solid { wall_jump } if c.riemann_walls => {
                pressure_sum += c.wall_riemann_pressure(eta, wall_jump)
            }
            Neighbour::Solid { .. } => {}
        }
    }
    if !b.pulls {
        // A wall that cannot pull: the pair only ever pushes the fluid particle away.
        pressure_sum = pressure_sum.max(T::zero());
    }
    let mut coefficient = pressure_sum * a.inverse_density * b.inverse_density;
    match c.viscosity {
        Viscosity::Artificial { alpha } => {
            if v_dot_r < T::zero() {
                coefficient -= artificial_viscosity(c, alpha, a, b, v_dot_r, inv_r2_eta2);
            }
        }
        Viscosity::Laminar { nu } => {
            let r_dot_grad = offset.dot(&grad);
            sums.acceleration += vab
                * (b.mass * T::of(4.0) * nu * r_dot_grad * inv_r2_eta2 / (a.density + b.density));
        }
    }
    sums.acceleration -= grad * (b.mass * coefficient);
    if b.pulls {
        sums.density_rate += b.mass * vab.dot(&grad);
    } else {
        sums.push_only_rate += b.mass * vab.dot(&grad);
    }

    if let Some(d) = c.diffusion {
        if b_is_fluid {
            let mut difference = a.density - b.density;
            if d.hydrostatic {
                difference += c.hydrostatic_difference(offset.dot(&c.up));
            }
            sums.diffusion +=
                difference * offset.dot(&grad) * b.mass * b.inverse_density * inv_r2_eta2;
        } else {
            sums.near_solid = true;
        }
    }
}

/// What the fluid–fluid pairs of the once-per-pair schedule add up to for one fluid particle.
#[derive(Clone, Copy, Debug)]
pub struct FluidPartial<T: Real, const D: usize> {
    /// Σ of the momentum equation.
    pub acceleration: Vector<T, D>,
    /// Σ of the continuity equation.
    pub density_rate: T,
    /// Σ of the diffusion term, before its coefficient.
    pub diffusion: T,
    /// max `v_ab·r_ab/(r² + η²)`.
    pub viscous_rate: T,
}

impl<T: Real, const D: usize> Default for FluidPartial<T, D> {
    fn default() -> Self {
        Self {
            acceleration: Vector::zeros(),
            density_rate: T::zero(),
            diffusion: T::zero(),
            viscous_rate: T::zero(),
        }
    }
}

impl<T: Real, const D: usize> FluidPartial<T, D> {
    /// Adds another particle's-worth of pair sums (the maximum for the viscous rate).
    #[inline(always)]
    pub fn add(&mut self, o: &Self) {
        self.acceleration += o.acceleration;
        self.density_rate += o.density_rate;
        self.diffusion += o.diffusion;
        self.viscous_rate = self.viscous_rate.max(o.viscous_rate);
    }
}

/// What one fluid pair `a`, `b` evaluated once gives each of its particles
/// ([`fluid_pair_shares`]): each particle's share of Eq. (3), of continuity and of the diffusion
/// term of Eq. (6). [`FluidPartial::take_a`] and [`FluidPartial::take_b`] add them.
#[derive(Clone, Copy, Debug)]
pub struct PairShares<T: Real, const D: usize> {
    /// `m_b ∇W_ab (p_a + p_b + …)/(ρ_a ρ_b) − Π_ab`, subtracted from `a`'s momentum sum.
    pub push_a: Vector<T, D>,
    /// `m_a ∇W_ab (…)`, added to `b`'s (∇W_ba = −∇W_ab).
    pub push_b: Vector<T, D>,
    /// Laminar viscosity's `m_b 4ν v_ab (r·∇W)/((ρ_a + ρ_b)(r² + η²))`, added to `a`'s sum
    /// (zero under artificial viscosity).
    pub shear_a: Vector<T, D>,
    /// The same with `m_a`, subtracted from `b`'s.
    pub shear_b: Vector<T, D>,
    /// `m_b v_ab·∇W_ab`, `a`'s continuity share.
    pub rate_a: T,
    /// `m_a v_ab·∇W_ab`, `b`'s.
    pub rate_b: T,
    /// `a`'s diffusion term, before its coefficient (zero without diffusion).
    pub diffusion_a: T,
    /// `b`'s.
    pub diffusion_b: T,
    /// `v_ab·r_ab / (r² + η²)`.
    pub viscous_rate: T,
}

/// [`fluid_pair`] for a fluid pair `a`, `b` evaluated once: the kernel gradient, the
/// velocity difference and the pressure and viscous coefficient (symmetric in the pair) are
/// computed once, and each particle receives its share: `∓ m ∇W (p_a + p_b)/(ρ_a ρ_b) + Π` in
/// momentum, `m v_ab·∇W_ab` in continuity, and its own diffusion term (the density difference
/// and Fourtakas' hydrostatic difference change sign with the pair, the latter not exactly,
/// so it is evaluated for each side). Pure: the pass that vectorises over a particle's
/// neighbours ([`FluidLanes`]) evaluates exactly this for each.
#[inline(always)]
pub fn fluid_pair_shares<T: Real, const D: usize, K: SphKernel<T, D>>(
    c: &PairConstants<T, D>,
    kernel: &K,
    a: &PairSide<T, D>,
    b: &PairSide<T, D>,
    offset: &Vector<T, D>,
    r: T,
) -> PairShares<T, D> {
    let law = PairLaw::of(c);
    with_pair_law!(law, pair_shares_with(c, &law, kernel, a, b, offset, r))
}

/// Calls `f::<RIEMANN, LAMINAR, DIFFUSION, _, D, _>(args)` with the switches of `law`, a
/// [`PairLaw`]: one compiled loop per combination of the pair law's options, none of them
/// branched on inside it.
macro_rules! with_pair_law {
    ($law:expr, $f:ident($($arg:expr),* $(,)?)) => {{
        use diffusion_kind as L;
        match ($law.riemann, $law.laminar, $law.diffusion) {
            (false, false, L::NONE) => $f::<false, false, { L::NONE }, _, D, _>($($arg),*),
            (false, false, L::MOLTENI) => $f::<false, false, { L::MOLTENI }, _, D, _>($($arg),*),
            (false, false, L::SERIES) => $f::<false, false, { L::SERIES }, _, D, _>($($arg),*),
            (false, false, _) => $f::<false, false, { L::POWF }, _, D, _>($($arg),*),
            (false, true, L::NONE) => $f::<false, true, { L::NONE }, _, D, _>($($arg),*),
            (false, true, L::MOLTENI) => $f::<false, true, { L::MOLTENI }, _, D, _>($($arg),*),
            (false, true, L::SERIES) => $f::<false, true, { L::SERIES }, _, D, _>($($arg),*),
            (false, true, _) => $f::<false, true, { L::POWF }, _, D, _>($($arg),*),
            (true, false, L::NONE) => $f::<true, false, { L::NONE }, _, D, _>($($arg),*),
            (true, false, L::MOLTENI) => $f::<true, false, { L::MOLTENI }, _, D, _>($($arg),*),
            (true, false, L::SERIES) => $f::<true, false, { L::SERIES }, _, D, _>($($arg),*),
            (true, false, _) => $f::<true, false, { L::POWF }, _, D, _>($($arg),*),
            (true, true, L::NONE) => $f::<true, true, { L::NONE }, _, D, _>($($arg),*),
            (true, true, L::MOLTENI) => $f::<true, true, { L::MOLTENI }, _, D, _>($($arg),*),
            (true, true, L::SERIES) => $f::<true, true, { L::SERIES }, _, D, _>($($arg),*),
            (true, true, _) => $f::<true, true, { L::POWF }, _, D, _>($($arg),*),
        }
    }};
}
use with_pair_law;

/// The pair law's options, taken out of [`PairConstants`] once.
#[derive(Clone, Copy, Debug)]
struct PairLaw<T> {
    /// The Riemann dissipation is on.
    riemann: bool,
    /// Laminar viscosity (else artificial).
    laminar: bool,
    /// Which density diffusion (one of [`diffusion_kind`]).
    diffusion: u8,
    /// The Riemann slope η.
    eta: T,
    /// The artificial viscosity's α.
    alpha: T,
    /// The laminar viscosity's ν.
    nu: T,
    /// The hydrostatic series (under [`diffusion_kind::SERIES`]).
    series: [T; 4],
}

/// The density diffusions of [`PairLaw::diffusion`].
mod diffusion_kind {
    /// No diffusion.
    pub const NONE: u8 = 0;
    /// Molteni & Colagrossi's (no hydrostatic difference).
    pub const MOLTENI: u8 = 1;
    /// Fourtakas', the hydrostatic difference by its series.
    pub const SERIES: u8 = 2;
    /// Fourtakas', the hydrostatic difference by `powf`.
    pub const POWF: u8 = 3;
}

impl<T: Real> PairLaw<T> {
    #[inline(always)]
    fn of<const D: usize>(c: &PairConstants<T, D>) -> Self {
        let (laminar, alpha, nu) = match c.viscosity {
            Viscosity::Artificial { alpha } => (false, alpha, T::zero()),
            Viscosity::Laminar { nu } => (true, T::zero(), nu),
        };
        let diffusion = match (c.diffusion, c.hydrostatic_series) {
            (None, _) => diffusion_kind::NONE,
            (Some(d), _) if !d.hydrostatic => diffusion_kind::MOLTENI,
            (Some(_), Some(_)) => diffusion_kind::SERIES,
            (Some(_), None) => diffusion_kind::POWF,
        };
        Self {
            riemann: c.riemann.is_some(),
            laminar,
            diffusion,
            eta: c.riemann.unwrap_or(T::zero()),
            alpha,
            nu,
            series: c.hydrostatic_series.unwrap_or([T::zero(); 4]),
        }
    }
}

/// [`fluid_pair_shares`] with its options as compile-time switches (see [`with_pair_law`]).
#[inline(always)]
fn pair_shares_with<
    const RIEMANN: bool,
    const LAMINAR: bool,
    const DIFFUSION: u8,
    T: Real,
    const D: usize,
    K: SphKernel<T, D>,
>(
    c: &PairConstants<T, D>,
    law: &PairLaw<T>,
    kernel: &K,
    a: &PairSide<T, D>,
    b: &PairSide<T, D>,
    offset: &Vector<T, D>,
    r: T,
) -> PairShares<T, D> {
    let (grad, vab, inv_r2_eta2, v_dot_r) = pair_kinematics(c, kernel, a, b, offset, r);
    let mut pressure_sum = a.pressure + b.pressure;
    if RIEMANN {
        pressure_sum += c.riemann_pressure(law.eta, v_dot_r, r);
    }
    let mut coefficient = pressure_sum * a.inverse_density * b.inverse_density;
    let (mut shear_a, mut shear_b) = (Vector::zeros(), Vector::zeros());
    if LAMINAR {
        let r_dot_grad = offset.dot(&grad);
        let shared = T::of(4.0) * law.nu * r_dot_grad * inv_r2_eta2 / (a.density + b.density);
        shear_a = vab * (b.mass * shared);
        shear_b = vab * (a.mass * shared);
    } else if v_dot_r < T::zero() {
        coefficient -= artificial_viscosity(c, law.alpha, a, b, v_dot_r, inv_r2_eta2);
    }
    let v_dot_grad = vab.dot(&grad);
    let (mut diffusion_a, mut diffusion_b) = (T::zero(), T::zero());
    if DIFFUSION != diffusion_kind::NONE {
        let mut difference_a = a.density - b.density;
        let mut difference_b = b.density - a.density;
        if DIFFUSION == diffusion_kind::SERIES {
            let dz = offset.dot(&c.up);
            difference_a += c.hydrostatic_series_difference(law.series, dz);
            difference_b += c.hydrostatic_series_difference(law.series, -dz);
        } else if DIFFUSION == diffusion_kind::POWF {
            let dz = offset.dot(&c.up);
            difference_a += c.hydrostatic_difference(dz);
            difference_b += c.hydrostatic_difference(-dz);
        }
        let shared = offset.dot(&grad) * inv_r2_eta2;
        diffusion_a = difference_a * shared * b.mass * b.inverse_density;
        diffusion_b = difference_b * shared * a.mass * a.inverse_density;
    }
    PairShares {
        push_a: grad * (b.mass * coefficient),
        push_b: grad * (a.mass * coefficient),
        shear_a,
        shear_b,
        rate_a: b.mass * v_dot_grad,
        rate_b: a.mass * v_dot_grad,
        diffusion_a,
        diffusion_b,
        viscous_rate: v_dot_r * inv_r2_eta2,
    }
}

impl<T: Real, const D: usize> FluidPartial<T, D> {
    /// Adds particle `a`'s shares of a pair (`laminar`: whether the viscosity is laminar, so
    /// that under artificial viscosity nothing is added that is zero).
    #[inline(always)]
    pub fn take_a(&mut self, s: &PairShares<T, D>, laminar: bool) {
        self.viscous_rate = self.viscous_rate.max(s.viscous_rate);
        if laminar {
            self.acceleration += s.shear_a;
        }
        self.acceleration -= s.push_a;
        self.density_rate += s.rate_a;
        self.diffusion += s.diffusion_a;
    }

    /// Adds particle `b`'s shares of a pair (as [`take_a`](Self::take_a)).
    #[inline(always)]
    pub fn take_b(&mut self, s: &PairShares<T, D>, laminar: bool) {
        self.viscous_rate = self.viscous_rate.max(s.viscous_rate);
        if laminar {
            self.acceleration -= s.shear_b;
        }
        self.acceleration += s.push_b;
        self.density_rate += s.rate_b;
        self.diffusion += s.diffusion_b;
    }
}

/// [`fluid_pair_shares`] added to both particles' sums.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn fluid_pair_once<T: Real, const D: usize, K: SphKernel<T, D>>(
    c: &PairConstants<T, D>,
    kernel: &K,
    a: &PairSide<T, D>,
    b: &PairSide<T, D>,
    offset: &Vector<T, D>,
    r: T,
    sums_a: &mut FluidPartial<T, D>,
    sums_b: &mut FluidPartial<T, D>,
) {
    let law = PairLaw::of(c);
    let shares = with_pair_law!(law, pair_shares_with(c, &law, kernel, a, b, offset, r));
    sums_a.take_a(&shares, law.laminar);
    sums_b.take_b(&shares, law.laminar);
}

/// [`FluidLanes::evaluate`] under one combination of the pair law's options: a loop over the
/// lanes with no branch on the options and no early exit, which the compiler vectorises
/// (a function of its own, so that everything it calls is inlined into the loop).
#[inline(never)]
fn evaluate_lanes<
    const RIEMANN: bool,
    const LAMINAR: bool,
    const DIFFUSION: u8,
    T: Real,
    const D: usize,
    K: SphKernel<T, D>,
>(
    lanes: &mut FluidLanes<T, D>,
    c: &PairConstants<T, D>,
    law: &PairLaw<T>,
    kernel: &K,
    a: &PairSide<T, D>,
) {
    // `len ≤ FLUID_LANES` always; saying so removes the bounds checks, whose panic paths
    // would keep the loop from being vectorised.
    for k in 0..lanes.len.min(FLUID_LANES) {
        let b = PairSide {
            velocity: Vector::from_fn(|d, _| lanes.velocity[d][k]),
            density: lanes.density[k],
            inverse_density: lanes.inverse_density[k],
            pressure: lanes.pressure[k],
            sound_speed: lanes.sound_speed[k],
            mass: lanes.mass[k],
            pulls: true,
        };
        let offset: Vector<T, D> = Vector::from_fn(|d, _| lanes.offset[d][k]);
        // Neighbour::at's distance, here so that its square root is vectorised too.
        let r = offset.norm_squared().sqrt();
        lanes.distance[k] = r;
        let s = pair_shares_with::<RIEMANN, LAMINAR, DIFFUSION, T, D, K>(
            c, law, kernel, a, &b, &offset, r,
        );
        for d in 0..D {
            lanes.push_a[d][k] = s.push_a[d];
            lanes.push_b[d][k] = s.push_b[d];
            lanes.shear_a[d][k] = s.shear_a[d];
            lanes.shear_b[d][k] = s.shear_b[d];
        }
        lanes.rate_a[k] = s.rate_a;
        lanes.rate_b[k] = s.rate_b;
        lanes.diffusion_a[k] = s.diffusion_a;
        lanes.diffusion_b[k] = s.diffusion_b;
        lanes.viscous_rate[k] = s.viscous_rate;
    }
}

/// The most neighbours [`FluidLanes`] holds: one batch of
/// [`PairSchedule::for_each_forward_batch`](meshfree_core::PairSchedule::for_each_forward_batch).
pub const FLUID_LANES: usize = meshfree_core::FORWARD_BATCH;

/// A batch of one fluid particle's forward neighbours in structure-of-arrays form, and their
/// pair shares: the shape in which [`fluid_pair_shares`] is evaluated over the neighbours
/// with the compiler's vector instructions (gathered once, evaluated lane by lane in a loop
/// with no early exit, then added in the neighbours' order, so the sums are bit for bit those
/// of [`fluid_pair_once`] called neighbour by neighbour). About 14 KB in f64, 3D: keep one per
/// task, not one per particle.
#[derive(Clone, Debug)]
pub struct FluidLanes<T: Real, const D: usize> {
    law: PairLaw<T>,
    len: usize,
    offset: [[T; FLUID_LANES]; D],
    distance: [T; FLUID_LANES],
    velocity: [[T; FLUID_LANES]; D],
    density: [T; FLUID_LANES],
    inverse_density: [T; FLUID_LANES],
    pressure: [T; FLUID_LANES],
    sound_speed: [T; FLUID_LANES],
    mass: [T; FLUID_LANES],
    push_a: [[T; FLUID_LANES]; D],
    push_b: [[T; FLUID_LANES]; D],
    shear_a: [[T; FLUID_LANES]; D],
    shear_b: [[T; FLUID_LANES]; D],
    rate_a: [T; FLUID_LANES],
    rate_b: [T; FLUID_LANES],
    diffusion_a: [T; FLUID_LANES],
    diffusion_b: [T; FLUID_LANES],
    viscous_rate: [T; FLUID_LANES],
}

impl<T: Real, const D: usize> FluidLanes<T, D> {
    /// Empty lanes for the pair law of `c` (its options read once, here, not per batch).
    pub fn new(c: &PairConstants<T, D>) -> Self {
        let lane = [T::zero(); FLUID_LANES];
        Self {
            law: PairLaw::of(c),
            len: 0,
            offset: [lane; D],
            distance: lane,
            velocity: [lane; D],
            density: lane,
            inverse_density: lane,
            pressure: lane,
            sound_speed: lane,
            mass: lane,
            push_a: [lane; D],
            push_b: [lane; D],
            shear_a: [lane; D],
            shear_b: [lane; D],
            rate_a: lane,
            rate_b: lane,
            diffusion_a: lane,
            diffusion_b: lane,
            viscous_rate: lane,
        }
    }

    /// Gathers the neighbours `batch` (at most [`FLUID_LANES`]) of the particle at `point`:
    /// offsets by [`Neighbour::at`](meshfree_core::Neighbour::at)'s arithmetic (the distances
    /// follow in [`evaluate`](Self::evaluate)), and each neighbour's side.
    #[inline(always)]
    pub fn gather(
        &mut self,
        point: &Vector<T, D>,
        positions: &[Vector<T, D>],
        sides: &[PairSide<T, D>],
        batch: &[u32],
    ) {
        assert!(batch.len() <= FLUID_LANES, "at most FLUID_LANES neighbours");
        self.len = batch.len();
        for (k, &j) in batch.iter().enumerate() {
            let j = j as usize;
            let offset = point - positions[j];
            let side = &sides[j];
            for d in 0..D {
                self.offset[d][k] = offset[d];
                self.velocity[d][k] = side.velocity[d];
            }
            self.density[k] = side.density;
            self.inverse_density[k] = side.inverse_density;
            self.pressure[k] = side.pressure;
            self.sound_speed[k] = side.sound_speed;
            self.mass[k] = side.mass;
        }
    }

    /// [`fluid_pair_shares`] of particle `a` with every gathered neighbour (those beyond the
    /// support too: the sums skip them); `c` is the constants the lanes were made for.
    #[inline(always)]
    pub fn evaluate<K: SphKernel<T, D>>(
        &mut self,
        c: &PairConstants<T, D>,
        kernel: &K,
        a: &PairSide<T, D>,
    ) {
        let law = self.law;
        with_pair_law!(law, evaluate_lanes(self, c, &law, kernel, a));
    }

    /// Adds the evaluated shares of the neighbours within `support` (`r < support`), in the
    /// batch's order: `a`'s to `sums_a`, each neighbour's through `neighbour(k)` (the `k`-th
    /// of the batch).
    #[inline(always)]
    pub fn add_to<'s>(
        &self,
        support: T,
        sums_a: &mut FluidPartial<T, D>,
        mut neighbour: impl FnMut(usize) -> &'s mut FluidPartial<T, D>,
    ) where
        T: 's,
    {
        for k in 0..self.len.min(FLUID_LANES) {
            if self.distance[k] >= support {
                continue;
            }
            let shares = PairShares {
                push_a: Vector::from_fn(|d, _| self.push_a[d][k]),
                push_b: Vector::from_fn(|d, _| self.push_b[d][k]),
                shear_a: Vector::from_fn(|d, _| self.shear_a[d][k]),
                shear_b: Vector::from_fn(|d, _| self.shear_b[d][k]),
                rate_a: self.rate_a[k],
                rate_b: self.rate_b[k],
                diffusion_a: self.diffusion_a[k],
                diffusion_b: self.diffusion_b[k],
                viscous_rate: self.viscous_rate[k],
            };
            sums_a.take_a(&shares, self.law.laminar);
            neighbour(k).take_b(&shares, self.law.laminar);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{DensityDiffusion, PressureDissipation};

    fn constants() -> PairConstants<f64, 2> {
        let mut params = SphParameters::new(
            0.01,
            0.55,
            Vector::from([0.0, 0.0]),
            Vector::from([1.0, 1.0]),
        );
        params.pressure_dissipation = PressureDissipation::Riemann {
            eta: 3.0,
            walls: false,
        };
        PairConstants::with_support(&params, 0.03)
    }

    /// `ρ0 min(η u, c0) u` on approaching pairs, 0 on separating ones: exact to rounding (1e-9
    /// relative) at 1 m/s (the quadratic branch) and 30 m/s (c0 ≈ 46.5 m/s caps it).
    #[test]
    fn riemann_pressure_is_the_limited_acoustic_jump() {
        let c = constants();
        let (eta, r) = (3.0, 0.02);
        for (u, expected) in [(1.0, 1000.0 * 3.0), (30.0, 1000.0 * c.c0 * 30.0)] {
            let approach = -u * r;
            let got = c.riemann_pressure(eta, approach, r);
            assert!(
                (got - expected).abs() <= 1e-9 * expected,
                "{u} m/s: {got} vs {expected}"
            );
            assert_eq!(
                c.riemann_pressure(eta, -approach, r),
                0.0,
                "separating: nothing"
            );
        }
        assert_eq!(c.riemann_pressure(eta, 0.0, 0.0), 0.0, "coincident: no 0/0");
    }

    /// The pair law with the dissipation: an approaching fluid pair is pushed apart harder by
    /// exactly `m_b ρ0 β u |∇W| / (ρ_a ρ_b)`, both particles of a once-evaluated pair get
    /// equal and opposite shares, the gathering pass agrees (to 1e-12 relative), and a wall
    /// neighbour gets no dissipation.
    #[test]
    fn riemann_dissipation_enters_the_fluid_pair_law_antisymmetrically() {
        let kernel = meshfree_kernels::WendlandC2::<f64, 2>::new(0.015).unwrap();
        let c = constants();
        let mut plain = c;
        plain.riemann = None;
        let side = |v: [f64; 2]| PairSide::new(&c, Vector::from(v), 1002.0, 0.1, true);
        let (a, b) = (side([1.0, 0.0]), side([-1.0, 0.0]));
        let offset = Vector::from([-0.012, 0.0]);
        let r = 0.012;
        let pair = |c: &PairConstants<f64, 2>| {
            let (mut sa, mut sb) = (FluidPartial::default(), FluidPartial::default());
            fluid_pair_once(c, &kernel, &a, &b, &offset, r, &mut sa, &mut sb);
            (sa, sb)
        };
        let ((with, with_b), (without, _)) = (pair(&c), pair(&plain));
        let extra = with.acceleration - without.acceleration;
        let u: f64 = 2.0;
        let expected = 0.1 * 1000.0 * (3.0 * u).min(c.c0) * u / (1002.0 * 1002.0)
            * kernel.gradient_factor(r).abs()
            * r;
        assert!(
            extra.x < 0.0,
            "a is pushed back from b (towards −x): {extra:?}"
        );
        assert!(
            (extra.x.abs() - expected).abs() <= 1e-12 * expected,
            "{extra:?} vs {expected}"
        );
        let sum = with.acceleration + with_b.acceleration;
        assert!(
            sum.norm() <= 1e-12 * with.acceleration.norm(),
            "Newton's third law: {sum:?}"
        );
        let gather = |c: &PairConstants<f64, 2>, neighbour: Neighbour<f64>| {
            let mut sums = FluidSums::default();
            fluid_pair(c, &kernel, &a, &b, &offset, r, neighbour, &mut sums);
            sums.acceleration
        };
        let fluid = Neighbour::Fluid;
        assert!((gather(&c, fluid) - with.acceleration).norm() <= 1e-12 * expected);
        let wall = Neighbour::Solid { wall_jump: 2.0 };
        assert_eq!(
            gather(&c, wall),
            gather(&plain, wall),
            "walls without `walls`: no dissipation"
        );
    }

    /// The wall's share along its normal: the jump is twice the fluid's approach
    /// (`2 (v_wall − v_a)·n`, exact), a pair approaching at `u` gains exactly
    /// `m_b ρ0 β u |∇W| r / (ρ_a ρ_b)` (1e-12 relative), and water sliding along the wall or
    /// leaving it gains nothing (bit for bit).
    #[test]
    fn riemann_dissipation_at_walls_acts_along_the_wall_normal_only() {
        let kernel = meshfree_kernels::WendlandC2::<f64, 2>::new(0.015).unwrap();
        let mut c = constants();
        c.riemann_walls = true;
        let mut plain = c;
        plain.riemann = None;
        let n = Vector::from([0.0, 1.0]);
        let wall_velocity = Vector::from([0.5, 0.0]);
        // Fluid above a floor moving at 0.5 m/s along x; the wall particle below and behind.
        let falling = Vector::from([2.0, -1.5]);
        assert_eq!(c.wall_jump(&falling, &wall_velocity, &n), 3.0);
        let sliding = Vector::from([-2.0, 0.0]);
        assert_eq!(c.wall_jump(&sliding, &wall_velocity, &n), 0.0);
        let rising = Vector::from([0.0, 1.0]);
        assert_eq!(c.wall_jump(&rising, &wall_velocity, &n), -2.0);

        let wall = PairSide::new(&c, wall_velocity, 1001.0, 0.1, true);
        let offset = Vector::from([-0.006, 0.01]);
        let r = offset.norm();
        let push = |c: &PairConstants<f64, 2>, v: Vector<f64, 2>| {
            let a = PairSide::new(c, v, 1002.0, 0.1, true);
            let mut sums = FluidSums::default();
            let wall_jump = c.wall_jump(&v, &wall_velocity, &n);
            let neighbour = Neighbour::Solid { wall_jump };
            fluid_pair(c, &kernel, &a, &wall, &offset, r, neighbour, &mut sums);
            sums.acceleration
        };
        let extra = push(&c, falling) - push(&plain, falling);
        let u: f64 = 3.0;
        let expected = 0.1 * 1000.0 * (3.0 * u).min(c.c0) * u / (1002.0 * 1001.0)
            * kernel.gradient_factor(r).abs()
            * r;
        assert!(
            (extra.norm() - expected).abs() <= 1e-12 * expected,
            "{extra:?} vs {expected}"
        );
        assert!(
            extra.dot(&offset) > 0.0,
            "pushed away from the wall particle"
        );
        for v in [sliding, rising] {
            assert_eq!(push(&c, v), push(&plain, v), "{v:?}: nothing");
        }
    }

    /// A reproducible stream of numbers in [0, 1) (no dependency for one test).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// The vectorised pass over a particle's neighbours ([`FluidLanes`]: gathered, evaluated
    /// lane by lane, added in order) gives **the same bits** as [`fluid_pair_once`] called
    /// neighbour by neighbour, for every combination of the pair law's options that
    /// [`with_pair_law`] compiles: artificial or laminar viscosity, Riemann on or off, no
    /// diffusion, Molteni's, Fourtakas' by series and by `powf`. 150 neighbours (three
    /// batches, the last one partial), some beyond the support (which both skip); f64 in 3D
    /// and f32 in 2D. Bitwise, since the solver's checkpoints and resumed runs rely on it.
    #[test]
    fn vectorised_pair_lanes_give_the_per_pair_bits() {
        lanes_match_per_pair::<f64, 3>();
        lanes_match_per_pair::<f32, 2>();
    }

    fn lanes_match_per_pair<T: Real, const D: usize>() {
        let dp = 0.02;
        let kernel = meshfree_kernels::WendlandC2::<T, D>::new(T::of(1.5 * dp)).unwrap();
        let support = kernel.support_radius();
        let base = SphParameters::<T, D>::new(
            T::of(dp),
            T::of(0.55),
            Vector::zeros(),
            Vector::repeat(T::one()),
        );
        let n = 150;
        let mut rng = Lcg(7);
        let point = Vector::<T, D>::repeat(T::of(0.5));
        let c0 = PairConstants::new(&base, &kernel);
        let mut side = || {
            let v = Vector::<T, D>::from_fn(|_, _| T::of(2.0 * rng.next() - 1.0));
            let rho = T::of(990.0 + 25.0 * rng.next());
            let offset = Vector::<T, D>::from_fn(|_, _| T::of(1.9 * rng.next() - 0.95));
            let side = PairSide::new(&c0, v, rho, T::of(8e-3 * (1.0 + rng.next())), true);
            (point - offset * support, side)
        };
        let (mut positions, mut sides): (Vec<_>, Vec<_>) = (0..=n).map(|_| side()).unzip();
        positions[0] = point;
        let beyond = (1..=n)
            .filter(|&j| (point - positions[j]).norm() >= support)
            .count();
        assert!(beyond > 10 && beyond < n - 10, "{beyond} of {n} beyond");
        sides[0].velocity = Vector::zeros();

        let mut cases = Vec::new();
        for viscosity in [
            Viscosity::Artificial { alpha: T::of(0.01) },
            Viscosity::Laminar { nu: T::of(1e-6) },
        ] {
            for riemann in [
                PressureDissipation::None,
                PressureDissipation::Riemann {
                    eta: T::of(3.0),
                    walls: false,
                },
            ] {
                for diffusion in [
                    DensityDiffusion::None,
                    DensityDiffusion::MolteniColagrossi { delta: T::of(0.1) },
                    DensityDiffusion::Fourtakas { delta: T::of(0.1) },
                ] {
                    // Fourtakas' series or, with a (nominal) support too large for it, `powf`.
                    for nominal_support in [support, T::of(1.0)] {
                        let mut params = base.clone();
                        params.viscosity = viscosity;
                        params.pressure_dissipation = riemann;
                        params.density_diffusion = diffusion;
                        let mut c = PairConstants::with_support(&params, nominal_support);
                        c.support = support;
                        cases.push(c);
                    }
                }
            }
        }
        let mut kinds_seen = [false; 4];
        for c in &cases {
            let law = PairLaw::of(c);
            kinds_seen[law.diffusion as usize] = true;
            let case = format!(
                "{D}D, {:?}, {:?}, kind {}",
                c.viscosity, c.riemann, law.diffusion
            );

            let mut own_ref = FluidPartial::default();
            let mut others_ref = vec![FluidPartial::default(); n + 1];
            for j in 1..=n {
                let nb = meshfree_core::Neighbour::at(j, &point, &positions[j]);
                if nb.distance < support {
                    let (a, b) = (&sides[0], &sides[j]);
                    let (offset, r) = (&nb.offset, nb.distance);
                    fluid_pair_once(
                        c,
                        &kernel,
                        a,
                        b,
                        offset,
                        r,
                        &mut own_ref,
                        &mut others_ref[j],
                    );
                }
            }

            let mut own = FluidPartial::default();
            let mut others = vec![FluidPartial::default(); n + 1];
            let indices: Vec<u32> = (1..=n as u32).collect();
            let mut lanes = FluidLanes::new(c);
            for batch in indices.chunks(FLUID_LANES) {
                lanes.gather(&point, &positions, &sides, batch);
                lanes.evaluate(c, &kernel, &sides[0]);
                let first = batch[0] as usize;
                let slots = &mut others[first..first + batch.len()];
                let slots: Vec<&mut FluidPartial<T, D>> = slots.iter_mut().collect();
                let mut slots = slots.into_iter().map(Some).collect::<Vec<_>>();
                lanes.add_to(support, &mut own, |k| slots[k].take().unwrap());
            }

            assert!(
                own_ref.acceleration.norm() > T::zero(),
                "{case}: nothing summed"
            );
            assert_eq!(
                partial_bits(&own),
                partial_bits(&own_ref),
                "own sums, {case}"
            );
            for j in 1..=n {
                let (got, expected) = (partial_bits(&others[j]), partial_bits(&others_ref[j]));
                assert_eq!(got, expected, "neighbour {j}, {case}");
            }
        }
        assert_eq!(kinds_seen, [true; 4], "every diffusion kind tested");
    }

    fn partial_bits<T: Real, const D: usize>(p: &FluidPartial<T, D>) -> Vec<u64> {
        let scalars = [p.density_rate, p.diffusion, p.viscous_rate];
        p.acceleration
            .iter()
            .chain(scalars.iter())
            .map(|x| x.to_f64().to_bits())
            .collect()
    }
}
