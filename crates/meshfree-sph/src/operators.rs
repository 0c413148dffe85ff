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
        let x = self.hydrostatic_gz * dz;
        match self.hydrostatic_series {
            Some([c1, c2, c3, c4]) => self.rho0 * x * (c1 + x * (c2 + x * (c3 + x * c4))),
            None => self.rho0 * ((T::one() + x).powf(T::one() / self.gamma) - T::one()),
        }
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
                PressureDissipation::Riemann { eta } => Some(eta),
            },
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
        let approach = -v_dot_r / r;
        self.rho0 * (eta * approach).min(self.c0) * approach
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
    b_is_fluid: bool,
    sums: &mut FluidSums<T, D>,
) {
    let grad = offset * kernel.gradient_factor(r);
    let vab = a.velocity - b.velocity;
    let inv_r2_eta2 = T::one() / (r * r + c.eta2);
    let v_dot_r = vab.dot(offset);
    sums.viscous_rate = sums.viscous_rate.max(v_dot_r * inv_r2_eta2);

    let mut pressure_sum = a.pressure + b.pressure;
    if let Some(eta) = c.riemann.filter(|_| b_is_fluid) {
        pressure_sum += c.riemann_pressure(eta, v_dot_r, r);
    }
    if !b.pulls {
        // A wall that cannot pull: the pair only ever pushes the fluid particle away.
        pressure_sum = pressure_sum.max(T::zero());
    }
    let mut coefficient = pressure_sum * a.inverse_density * b.inverse_density;
    match c.viscosity {
        Viscosity::Artificial { alpha } => {
            if v_dot_r < T::zero() {
                // Π_ab = −α c̄ μ / ρ̄ with c̄ = (c_a + c_b)/2, ρ̄ = (ρ_a + ρ_b)/2: the halves cancel.
                let mu = c.h * v_dot_r * inv_r2_eta2;
                coefficient -=
                    alpha * (a.sound_speed + b.sound_speed) * mu / (a.density + b.density);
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

/// [`fluid_pair`] for a fluid pair `a`, `b` evaluated once: the kernel gradient, the
/// velocity difference and the pressure and viscous coefficient (symmetric in the pair) are
/// computed once, and each particle receives its share: `∓ m ∇W (p_a + p_b)/(ρ_a ρ_b) + Π` in
/// momentum, `m v_ab·∇W_ab` in continuity, and its own diffusion term (the density difference
/// and Fourtakas' hydrostatic difference change sign with the pair, the latter not exactly,
/// so it is evaluated for each side).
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
    let grad = offset * kernel.gradient_factor(r);
    let vab = a.velocity - b.velocity;
    let inv_r2_eta2 = T::one() / (r * r + c.eta2);
    let v_dot_r = vab.dot(offset);
    let viscous_rate = v_dot_r * inv_r2_eta2;
    sums_a.viscous_rate = sums_a.viscous_rate.max(viscous_rate);
    sums_b.viscous_rate = sums_b.viscous_rate.max(viscous_rate);

    let mut pressure_sum = a.pressure + b.pressure;
    if let Some(eta) = c.riemann {
        pressure_sum += c.riemann_pressure(eta, v_dot_r, r);
    }
    let mut coefficient = pressure_sum * a.inverse_density * b.inverse_density;
    match c.viscosity {
        Viscosity::Artificial { alpha } => {
            if v_dot_r < T::zero() {
                let mu = c.h * v_dot_r * inv_r2_eta2;
                coefficient -=
                    alpha * (a.sound_speed + b.sound_speed) * mu / (a.density + b.density);
            }
        }
        Viscosity::Laminar { nu } => {
            let r_dot_grad = offset.dot(&grad);
            let shared = T::of(4.0) * nu * r_dot_grad * inv_r2_eta2 / (a.density + b.density);
            sums_a.acceleration += vab * (b.mass * shared);
            sums_b.acceleration -= vab * (a.mass * shared);
        }
    }
    sums_a.acceleration -= grad * (b.mass * coefficient);
    sums_b.acceleration += grad * (a.mass * coefficient);
    let v_dot_grad = vab.dot(&grad);
    sums_a.density_rate += b.mass * v_dot_grad;
    sums_b.density_rate += a.mass * v_dot_grad;

    if let Some(d) = c.diffusion {
        let mut difference_a = a.density - b.density;
        let mut difference_b = b.density - a.density;
        if d.hydrostatic {
            let dz = offset.dot(&c.up);
            difference_a += c.hydrostatic_difference(dz);
            difference_b += c.hydrostatic_difference(-dz);
        }
        let shared = offset.dot(&grad) * inv_r2_eta2;
        sums_a.diffusion += difference_a * shared * b.mass * b.inverse_density;
        sums_b.diffusion += difference_b * shared * a.mass * a.inverse_density;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::PressureDissipation;

    fn constants() -> PairConstants<f64, 2> {
        let mut params = SphParameters::new(
            0.01,
            0.55,
            Vector::from([0.0, 0.0]),
            Vector::from([1.0, 1.0]),
        );
        params.pressure_dissipation = PressureDissipation::Riemann { eta: 3.0 };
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
        let gather = |c: &PairConstants<f64, 2>, b_is_fluid: bool| {
            let mut sums = FluidSums {
                acceleration: Vector::zeros(),
                density_rate: 0.0,
                push_only_rate: 0.0,
                diffusion: 0.0,
                near_solid: false,
                viscous_rate: 0.0,
            };
            fluid_pair(c, &kernel, &a, &b, &offset, r, b_is_fluid, &mut sums);
            sums.acceleration
        };
        assert!((gather(&c, true) - with.acceleration).norm() <= 1e-12 * expected);
        assert_eq!(
            gather(&c, false),
            gather(&plain, false),
            "walls: no dissipation"
        );
    }
}
