use crate::error::SphError;
use meshfree_core::guard::GuardAction;
use meshfree_core::{ParameterError, Real, SphKernel, Vector};

/// Viscosity model of the momentum equation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Viscosity<T> {
    /// Monaghan's artificial viscosity `Π_ab`, Eq. (4), with coefficient `α`.
    Artificial {
        /// `α ≥ 0` (the paper uses 0.1 … 0.0001; DualSPHysics' usual value is 0.01).
        alpha: T,
    },
    /// Laminar viscosity `ν ∇²u` in the form of Lo & Shao (2002), as DualSPHysics writes it:
    /// `Σ_b m_b 4ν (r_ab·∇W_ab) / ((ρ_a + ρ_b)(r_ab² + η²)) v_ab`.
    Laminar {
        /// Kinematic viscosity `ν ≥ 0` (m²/s).
        nu: T,
    },
}

/// How the interaction pass evaluates the fluid–fluid pairs. Both give the same sums up to the
/// order of the additions (rounding).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PairEvaluation {
    /// Each pair once, from the particle that comes first in the cell list's pair order, adding
    /// the pair's share to both particles (momentum and continuity are antisymmetric in the
    /// pair, Newton's third law): half the candidates and half the pair arithmetic. Threads
    /// take alternate slabs of the grid, so no two write to one particle.
    #[default]
    Once,
    /// Each particle gathers from all its neighbours (every pair is evaluated from both
    /// sides): the reference the once-per-pair pass is tested against.
    BothSides,
}

/// Density diffusion in the continuity equation (the three terms of DualSPHysics).
///
/// With dynamic boundaries, a fluid particle near a wall sees a one-sided neighbourhood; the
/// diffusion of its hydrostatic density gradient would then drain mass into or out of the wall
/// region. DualSPHysics therefore switches the term off for fluid particles that have boundary
/// neighbours, and so do [`MolteniColagrossi`](Self::MolteniColagrossi) and
/// [`Fourtakas`](Self::Fourtakas) here; [`FourtakasFull`](Self::FourtakasFull) keeps it on and
/// only skips the fluid–boundary pairs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DensityDiffusion<T> {
    /// Plain continuity equation.
    None,
    /// The δ-SPH term of Molteni & Colagrossi (2009), Eq. (6) of the reference paper:
    /// `2δ h c0 Σ_b (ρ_a − ρ_b) (r_ab·∇_aW_ab) m_b / (ρ_b (r_ab² + η²))`.
    ///
    /// Eq. (6) as printed writes `(ρ_b − ρ_a)` with `r_ab = r_a − r_b`, which would be
    /// anti-diffusive; the sign here is the diffusive one of Molteni & Colagrossi and
    /// DualSPHysics. It also diffuses the hydrostatic density gradient where the neighbourhood
    /// is truncated (the free surface), so a column at rest slowly loses pressure.
    MolteniColagrossi {
        /// `δ ≥ 0` (0.1 in the paper).
        delta: T,
    },
    /// Fourtakas et al. (2019): the same term on the dynamic density only, with the hydrostatic
    /// difference `ρ0 [(1 + ρ0 g (z_a − z_b)/B)^(1/γ) − 1]` removed, so a column at rest feels no
    /// diffusion. DualSPHysics' default.
    Fourtakas {
        /// `δ ≥ 0` (0.1 by default in DualSPHysics).
        delta: T,
    },
    /// Fourtakas' term also for fluid particles next to boundaries (fluid–fluid pairs only).
    FourtakasFull {
        /// `δ ≥ 0`.
        delta: T,
    },
}

/// Dissipation of the pressure term across each fluid pair, from the acoustic Riemann problem
/// along the line between the two particles (Zhang, Hu & Adams 2017, "A weakly compressible
/// SPH method based on a low-dissipation Riemann solver", J. Comput. Phys. 335): Eq. (3)'s
/// `p_a + p_b` becomes `2 p* = p_a + p_b + ρ0 β u` for a pair approaching at a speed
/// `u = −v_ab·r_ab/r` above 0 (the left state of the pair's Riemann problem overtaking the
/// right one: a compression),
/// with their low-dissipation limiter `β = min(η u, c0)`; separating pairs are left alone.
/// Unlike the artificial viscosity (linear in `u`) it grows like `u²` until `u = c0/η`, so it
/// leaves the slow bulk flow alone and damps the fast approaches of an impact.
///
/// Between fluid and wall particles the line of centres is not the wall's normal: the term
/// along it would drag water sliding along the wall (measured on the Kleefsman case: the front
/// reached the box late; docs/validation-history.md, "The impact noise"). With `walls` the term acts on
/// fluid–wall pairs along the wall's normal `n` (into the fluid) instead, as SPHinXsys solves
/// the wall's Riemann problem against the fluid particle's mirror state: the jump is twice the
/// fluid's approach to the wall, `u = 2 (v_wall − v_a)·n` when positive, and the pair's
/// `p_a + p_b` gains `ρ0 min(η u, c0) u`. Water sliding along the wall (`u = 0`) feels
/// nothing. The normals come from the boundary model
/// ([`SphBoundary::solid_normals`](meshfree_core::SphBoundary::solid_normals): mDBC's ghost
/// directions); the solver refuses `walls` with a model that has none. Measured on the
/// Kleefsman case at dp 0.04 (docs/validation-history.md, "The wall's share along its normal"): the
/// first P1 peak and the impact noise fall by half against fluid pairs only, but the water
/// stopped at the box's face piles up in front of it (H2 RMSE 0.050 against 0.033 m): off by
/// default.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PressureDissipation<T> {
    /// Eq. (3) as printed.
    None,
    /// The Riemann dissipation.
    Riemann {
        /// The limiter's slope `η` (3 in Zhang et al.).
        eta: T,
        /// Also between fluid and wall particles, along the wall's normal.
        walls: bool,
    },
}

impl<T: Real> PressureDissipation<T> {
    /// The same dissipation in another precision.
    pub fn convert<U: Real>(self) -> PressureDissipation<U> {
        match self {
            Self::None => PressureDissipation::None,
            Self::Riemann { eta, walls } => PressureDissipation::Riemann {
                eta: U::of(eta.to_f64()),
                walls,
            },
        }
    }
}

/// The pressure of fluid particles at a free surface.
///
/// A weakly-compressible fluid answers any stretching with a negative pressure, and at a free
/// surface that tension holds a thin sheet of water onto the corner it runs round (the jet
/// thrown up the Kleefsman box's face attaches to its top instead of leaving the edge) and rings
/// acoustically after an impact, where real water is bounded by the atmosphere and lets go.
/// [`NonNegative`](Self::NonNegative) applies the free-surface condition `p ≥ 0` where the
/// surface is: a free-surface particle takes `max(p, 0)` in the momentum equation and in what
/// probes read, and its density, integrated by continuity, is never let below `ρ0`. Both are
/// needed: with the pressure floor alone the surface particles, no longer pulled back, go on
/// stretching, and read a large tension as soon as they have neighbours again (measured on the
/// Kleefsman case at dp 0.05: −150 kPa on the box top against −35 kPa without a floor). The bulk
/// keeps its tension, which the weakly-compressible fluid needs to hold its density (a floor
/// everywhere lets the water expand without limit and trips the density guard).
/// A particle is at the free surface when the divergence of position,
/// `∇·r_a = −Σ_b V_b r_ab·∇_aW_ab` over fluid and solid neighbours, falls below the threshold:
/// `D` in a full neighbourhood, about `D/2` on a flat surface (Lee et al. 2008, J. Comput. Phys.
/// 227; the detection of Lind et al. 2012's and DualSPHysics' shifting). Computed afresh before
/// every interaction pass from the current positions, so it carries no state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum FreeSurfacePressure<T> {
    /// The equation of state's pressure everywhere (the reference paper).
    #[default]
    Unbounded,
    /// `max(p, 0)` for fluid particles whose `∇·r` is below `divergence_threshold`.
    NonNegative {
        /// `∇·r` below which a particle is at the free surface: `D − 1/2` (1.5 in 2D as in Lee
        /// et al. 2008; 2.5 in 3D) by [`FreeSurfacePressure::non_negative`].
        divergence_threshold: T,
    },
}

impl<T: Real> FreeSurfacePressure<T> {
    /// [`NonNegative`](Self::NonNegative) with the threshold `D − 1/2`.
    pub fn non_negative(dimension: usize) -> Self {
        Self::NonNegative {
            divergence_threshold: T::of(dimension as f64 - 0.5),
        }
    }

    /// The same rule in another precision.
    pub fn convert<U: Real>(self) -> FreeSurfacePressure<U> {
        match self {
            Self::Unbounded => FreeSurfacePressure::Unbounded,
            Self::NonNegative {
                divergence_threshold,
            } => FreeSurfacePressure::NonNegative {
                divergence_threshold: U::of(divergence_threshold.to_f64()),
            },
        }
    }
}

/// Time integration scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    /// DualSPHysics' two-stage symplectic position-Verlet scheme (second order), with the
    /// density update `ρ^{n+1} = ρ^n (2 − ε)/(2 + ε)`, `ε = −(Dρ/ρ) Δt`.
    Symplectic,
    /// Verlet (Monaghan 1992) with an Euler step every `euler_interval` steps to keep the
    /// leap-frog halves coupled.
    Verlet {
        /// Steps between Euler steps (DualSPHysics: 40).
        euler_interval: u32,
    },
}

/// What to do with particles that leave the domain.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EscapePolicy {
    /// Stop with [`SphError::Escaped`](crate::SphError::Escaped).
    Stop,
    /// Remove them and count them ([`SphSolver::escaped`](crate::SphSolver::escaped)).
    Remove,
}

/// Parameters of the SPH solver. [`SphParameters::new`] fills in the reference paper's
/// defaults (Section 3 and Table 1); every field can be changed before building the solver.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct SphParameters<T: Real, const D: usize> {
    /// Initial particle spacing `dp` (m).
    pub dp: T,
    /// `h / dp`; 1.5 gives the paper's support `2h = 3 l0`.
    pub h_over_dp: T,
    /// Reference density `ρ0` (kg/m³).
    pub rho0: T,
    /// Gravity (m/s²), `−9.81` along the last axis by default.
    pub gravity: Vector<T, D>,
    /// `c0 = coef_sound · sqrt(|g| H)`; 20 in the paper.
    pub coef_sound: T,
    /// `H`, the reference water depth for the speed of sound (m), e.g. the column height `H_w`.
    pub reference_height: T,
    /// Polytropic exponent `γ` of the Tait equation, Eq. (7); 7 for water.
    pub gamma: T,
    /// Viscosity model; artificial with `α = 0.01` by default.
    pub viscosity: Viscosity<T>,
    /// Density diffusion; Eq. (6) with `δ = 0.1` by default, as in the paper.
    pub density_diffusion: DensityDiffusion<T>,
    /// Courant number of the variable time step, in `(0, 1]`; 0.2 in the paper.
    pub cfl: T,
    /// Time integration scheme; symplectic by default.
    pub integrator: Integrator,
    /// Floor of the time step (s): a step below it stops the run. Default `1e-4 · h / c0`,
    /// three orders of magnitude below the acoustic step.
    pub dt_min: T,
    /// Lower corner of the domain; particles outside it have escaped.
    pub domain_min: Vector<T, D>,
    /// Upper corner of the domain.
    pub domain_max: Vector<T, D>,
    /// Escaped particles stop the run (default) or are removed.
    pub escape: EscapePolicy,
    /// Neighbour lists and the memory order are rebuilt at least every this many interaction
    /// passes (1: before every pass, like DualSPHysics).
    pub rebuild_interval: u32,
    /// Cells of the neighbour grid per search radius (1 to 8): 2 scans 125 cells of
    /// (radius/2)³ in 3D instead of 27 of radius³, 42 % fewer candidate pairs.
    pub cells_per_support: u32,
    /// Extra search radius (m) that lets the neighbour structure be reused between rebuilds; a
    /// rebuild happens early whenever particles may have moved more than half of it.
    pub neighbour_skin: T,
    /// How the fluid–fluid pairs are evaluated; once per pair by default.
    pub pair_evaluation: PairEvaluation,
    /// Dissipation of the pressure term across pairs (none by default).
    pub pressure_dissipation: PressureDissipation<T>,
    /// The pressure of free-surface particles (the equation of state's by default).
    pub free_surface_pressure: FreeSurfacePressure<T>,
    /// Relative density error `|ρ/ρ0 − 1|` of a fluid particle at which the density guard
    /// trips (default 0.3, the [700, 1300] kg/m³ window outside which DualSPHysics excludes
    /// particles: weakly-compressible SPH aims at ~1 %, and 30 % means the run is blowing up
    /// or the speed of sound is far too low for the flow); `None` switches it off.
    pub density_error_limit: Option<T>,
    /// Trip when a fluid particle crosses the first layer of a wall (into the cells of the
    /// layers behind it; needs at least three layers). Default on.
    pub wall_guard: bool,
    /// What a tripped guard does: stop with its error (default) or record a warning.
    pub guard_action: GuardAction,
}

impl<T: Real> Viscosity<T> {
    /// The same viscosity in another precision.
    pub fn convert<U: Real>(self) -> Viscosity<U> {
        match self {
            Self::Artificial { alpha } => Viscosity::Artificial {
                alpha: U::of(alpha.to_f64()),
            },
            Self::Laminar { nu } => Viscosity::Laminar {
                nu: U::of(nu.to_f64()),
            },
        }
    }
}

impl<T: Real> DensityDiffusion<T> {
    /// The same density diffusion in another precision.
    pub fn convert<U: Real>(self) -> DensityDiffusion<U> {
        let delta = |d: T| U::of(d.to_f64());
        match self {
            Self::None => DensityDiffusion::None,
            Self::MolteniColagrossi { delta: d } => {
                DensityDiffusion::MolteniColagrossi { delta: delta(d) }
            }
            Self::Fourtakas { delta: d } => DensityDiffusion::Fourtakas { delta: delta(d) },
            Self::FourtakasFull { delta: d } => DensityDiffusion::FourtakasFull { delta: delta(d) },
        }
    }
}

impl<T: Real, const D: usize> SphParameters<T, D> {
    /// Checks that `kernel`'s smoothing length is these parameters' `h_over_dp · dp` (to
    /// 1e-6 relative), from which every constant of the pair law is derived, and that a
    /// sound speed exists for Fourtakas' diffusion over the kernel's support. Whether the
    /// support fits the wall layers is a property of the particles, not of the parameters:
    /// the scene layer checks it (`SceneParticles::check_kernel_support`, and `run_engine`).
    pub fn check_kernel<K: SphKernel<T, D>>(&self, kernel: &K) -> Result<(), ParameterError> {
        let h = self.smoothing_length();
        let kh = kernel.smoothing_length();
        if (kh - h).abs() > T::of(1e-6) * h {
            return Err(ParameterError::Invalid {
                name: "kernel smoothing length",
                value: kh.to_f64(),
                expected: "the smoothing length h_over_dp · dp of the parameters",
            });
        }
        // Fourtakas' hydrostatic density difference ρ0 [(1 + ρ0 |g| dz / B)^(1/γ) − 1] exists
        // for dz down to −support only while ρ0 |g| · support / B < 1 (= γ |g| support / c0²):
        // below that sound speed the power's base turns negative and the density NaN (at
        // coef_sound = 1, or reference_height = 1e-9 m).
        if matches!(
            self.density_diffusion,
            DensityDiffusion::Fourtakas { .. } | DensityDiffusion::FourtakasFull { .. }
        ) {
            let c0 = self.sound_speed();
            let reach = self.gamma * self.gravity.norm() * kernel.support_radius() / (c0 * c0);
            if reach.partial_cmp(&T::one()) != Some(std::cmp::Ordering::Less) {
                return Err(ParameterError::Invalid {
                    name: "coef_sound",
                    value: self.coef_sound.to_f64(),
                    expected: "with Fourtakas' diffusion, a sound speed c0 = coef_sound · \
                               sqrt(|g| reference_height) with c0² > γ |g| · (the kernel's \
                               support): raise coef_sound or reference_height, or use Molteni's \
                               diffusion",
                });
            }
        }
        Ok(())
    }

    /// The same parameters in another precision (every field: the GPU backend runs the f32
    /// copy of a scene's f64 parameters).
    pub fn convert<U: Real>(&self) -> SphParameters<U, D> {
        let real = |x: T| U::of(x.to_f64());
        let vector = |v: &Vector<T, D>| v.map(real);
        SphParameters {
            dp: real(self.dp),
            h_over_dp: real(self.h_over_dp),
            rho0: real(self.rho0),
            gravity: vector(&self.gravity),
            coef_sound: real(self.coef_sound),
            reference_height: real(self.reference_height),
            gamma: real(self.gamma),
            viscosity: self.viscosity.convert(),
            density_diffusion: self.density_diffusion.convert(),
            cfl: real(self.cfl),
            integrator: self.integrator,
            dt_min: real(self.dt_min),
            domain_min: vector(&self.domain_min),
            domain_max: vector(&self.domain_max),
            escape: self.escape,
            rebuild_interval: self.rebuild_interval,
            cells_per_support: self.cells_per_support,
            neighbour_skin: real(self.neighbour_skin),
            pair_evaluation: self.pair_evaluation,
            pressure_dissipation: self.pressure_dissipation.convert(),
            free_surface_pressure: self.free_surface_pressure.convert(),
            density_error_limit: self.density_error_limit.map(real),
            wall_guard: self.wall_guard,
            guard_action: self.guard_action,
        }
    }

    /// Defaults of the reference paper for spacing `dp`, reference depth `reference_height` and
    /// the domain `[domain_min, domain_max]`.
    pub fn new(
        dp: T,
        reference_height: T,
        domain_min: Vector<T, D>,
        domain_max: Vector<T, D>,
    ) -> Self {
        let mut gravity = Vector::zeros();
        gravity[D - 1] = T::of(-9.81);
        let h = T::of(1.5) * dp;
        let c0 = T::of(20.0) * (T::of(9.81) * reference_height).sqrt();
        Self {
            dp,
            h_over_dp: T::of(1.5),
            rho0: T::of(1000.0),
            gravity,
            coef_sound: T::of(20.0),
            reference_height,
            gamma: T::of(7.0),
            viscosity: Viscosity::Artificial { alpha: T::of(0.01) },
            density_diffusion: DensityDiffusion::MolteniColagrossi { delta: T::of(0.1) },
            cfl: T::of(0.2),
            integrator: Integrator::Symplectic,
            dt_min: T::of(1e-4) * h / c0,
            domain_min,
            domain_max,
            escape: EscapePolicy::Stop,
            rebuild_interval: 1,
            cells_per_support: 2,
            neighbour_skin: T::zero(),
            pair_evaluation: PairEvaluation::Once,
            pressure_dissipation: PressureDissipation::None,
            free_surface_pressure: FreeSurfacePressure::Unbounded,
            density_error_limit: Some(T::of(0.3)),
            wall_guard: true,
            guard_action: GuardAction::Stop,
        }
    }

    /// Smoothing length `h = h_over_dp · dp`.
    pub fn smoothing_length(&self) -> T {
        self.h_over_dp * self.dp
    }

    /// Speed of sound `c0 = coef_sound · sqrt(|g| H)` (Section 3 of the reference paper).
    pub fn sound_speed(&self) -> T {
        self.coef_sound * (self.gravity.norm() * self.reference_height).sqrt()
    }

    /// `B = c0² ρ0 / γ`, the stiffness of the Tait equation, Eq. (7).
    pub fn tait_stiffness(&self) -> T {
        let c0 = self.sound_speed();
        c0 * c0 * self.rho0 / self.gamma
    }

    /// What a boundary model reads of these parameters ([`meshfree_core::SphPhysics`]).
    pub fn physics(&self) -> meshfree_core::SphPhysics<T, D> {
        let (artificial_viscosity, kinematic_viscosity) = match self.viscosity {
            Viscosity::Artificial { alpha } => (alpha, T::zero()),
            Viscosity::Laminar { nu } => (T::zero(), nu),
        };
        meshfree_core::SphPhysics {
            dp: self.dp,
            smoothing_length: self.smoothing_length(),
            rho0: self.rho0,
            sound_speed: self.sound_speed(),
            gamma: self.gamma,
            tait_stiffness: self.tait_stiffness(),
            gravity: self.gravity,
            artificial_viscosity,
            kinematic_viscosity,
        }
    }

    /// Pressure of density `rho` by the Tait equation, Eq. (7): `B [(ρ/ρ0)^γ − 1]`.
    pub fn pressure(&self, rho: T) -> T {
        self.tait_stiffness() * (Power::new(self.gamma).of(rho / self.rho0) - T::one())
    }

    /// Density whose Tait pressure is the hydrostatic `ρ0 |g| depth`:
    /// `ρ0 (1 + ρ0 |g| depth / B)^(1/γ)`; `ρ0` for `depth ≤ 0`.
    pub fn hydrostatic_density(&self, depth: T) -> T {
        let depth = depth.max(T::zero());
        self.rho0
            * (T::one() + self.rho0 * self.gravity.norm() * depth / self.tait_stiffness())
                .powf(T::one() / self.gamma)
    }

    /// The laminar viscosity equivalent to artificial viscosity `alpha` by the continuum limit
    /// `ν0 = α h c0 / 10` (Section 3.1 of the reference paper, after Monaghan).
    pub fn equivalent_laminar_viscosity(&self, alpha: T) -> T {
        alpha * self.smoothing_length() * self.sound_speed() / T::of(10.0)
    }

    /// The artificial viscosity equivalent to laminar viscosity `nu`: `α0 = 10 ν0 / (h c0)`.
    pub fn equivalent_artificial_viscosity(&self, nu: T) -> T {
        T::of(10.0) * nu / (self.smoothing_length() * self.sound_speed())
    }

    /// Checks every parameter; the error names the first one out of range and its value.
    pub fn validate(&self) -> Result<(), SphError> {
        let positive = |name, v: T| ParameterError::check_positive(name, v.to_f64());
        positive("dp", self.dp)?;
        positive("h_over_dp", self.h_over_dp)?;
        positive("rho0", self.rho0)?;
        positive("coef_sound", self.coef_sound)?;
        positive("reference_height", self.reference_height)?;
        positive("dt_min", self.dt_min)?;
        let g = self.gravity.norm().to_f64();
        if !g.is_finite() {
            return Err(invalid("gravity", g, "a finite gravity vector"));
        }
        if g == 0.0 {
            return Err(invalid(
                "gravity",
                g,
                "a non-zero gravity (it sets the speed of sound through c0 = coef_sound·sqrt(g H))",
            ));
        }
        let gamma = self.gamma.to_f64();
        if !(gamma.is_finite() && gamma >= 1.0) {
            return Err(invalid("gamma", gamma, "a finite value >= 1"));
        }
        let cfl = self.cfl.to_f64();
        if !(cfl > 0.0 && cfl <= 1.0) {
            return Err(invalid("cfl", cfl, "a value in (0, 1]"));
        }
        match self.viscosity {
            Viscosity::Artificial { alpha } => non_negative("alpha", alpha)?,
            Viscosity::Laminar { nu } => non_negative("nu", nu)?,
        }
        match self.density_diffusion {
            DensityDiffusion::None => {}
            DensityDiffusion::MolteniColagrossi { delta }
            | DensityDiffusion::Fourtakas { delta }
            | DensityDiffusion::FourtakasFull { delta } => non_negative("delta", delta)?,
        }
        if let PressureDissipation::Riemann { eta, .. } = self.pressure_dissipation {
            non_negative("eta", eta)?;
        }
        if let FreeSurfacePressure::NonNegative {
            divergence_threshold,
        } = self.free_surface_pressure
        {
            let t = divergence_threshold.to_f64();
            if !(t > 0.0 && t <= D as f64) {
                return Err(invalid(
                    "divergence_threshold",
                    t,
                    "a divergence of position in (0, D]: D in a full neighbourhood, about D/2 \
                     on a flat free surface",
                ));
            }
        }
        if let Integrator::Verlet { euler_interval } = self.integrator {
            if euler_interval == 0 {
                return Err(invalid("euler_interval", 0.0, "at least 1 step"));
            }
        }
        if let Some(limit) = self.density_error_limit {
            ParameterError::check_positive("density_error_limit", limit.to_f64())?;
        }
        if self.rebuild_interval == 0 {
            return Err(invalid("rebuild_interval", 0.0, "at least 1 pass"));
        }
        if !(1..=8).contains(&self.cells_per_support) {
            return Err(invalid(
                "cells_per_support",
                self.cells_per_support as f64,
                "1 to 8 cells per search radius",
            ));
        }
        non_negative("neighbour_skin", self.neighbour_skin)?;
        if self.rebuild_interval > 1 && self.neighbour_skin <= T::zero() {
            return Err(invalid(
                "neighbour_skin",
                self.neighbour_skin.to_f64(),
                "a skin > 0 when rebuild_interval > 1 (neighbours must stay inside the search radius)",
            ));
        }
        ParameterError::check_domain(&self.domain_min, &self.domain_max)?;
        Ok(())
    }
}

fn invalid(name: &'static str, value: f64, expected: &'static str) -> SphError {
    ParameterError::invalid(name, value, expected).into()
}

fn non_negative<T: Real>(name: &'static str, v: T) -> Result<(), SphError> {
    Ok(ParameterError::check_non_negative(name, v.to_f64())?)
}

/// `x^e` as the equation of state evaluates it: by repeated squaring when `e` is an integer
/// from 1 to 32 (`γ = 7` of water, and the sound-speed exponent `(γ − 1)/2 = 3`), by `powf`
/// otherwise.
///
/// Squaring is the exact sequence of multiplications that the GPU backend's WGSL runs, so
/// both backends round the Tait pressure alike in f32; `powf` there would differ by a few ulps,
/// which `B [(ρ/ρ0)^γ − 1]` amplifies by `1 / (ρ/ρ0 − 1)` ≈ 100 near rest.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Power<T> {
    exponent: T,
    integer: Option<u32>,
}

impl<T: Real> Power<T> {
    /// The power `x ↦ x^exponent`.
    pub fn new(exponent: T) -> Self {
        let e = exponent.to_f64();
        let integer = (e.fract() == 0.0 && (1.0..=32.0).contains(&e)).then_some(e as u32);
        Self { exponent, integer }
    }

    /// The exponent.
    pub fn exponent(&self) -> T {
        self.exponent
    }

    /// The exponent when it is an integer the power squares for.
    pub fn integer(&self) -> Option<u32> {
        self.integer
    }

    /// `x^exponent`.
    #[inline(always)]
    pub fn of(&self, x: T) -> T {
        match self.integer {
            Some(n) => {
                let (mut result, mut base, mut n) = (T::one(), x, n);
                while n > 0 {
                    if n & 1 == 1 {
                        result *= base;
                    }
                    n >>= 1;
                    if n > 0 {
                        base *= base;
                    }
                }
                result
            }
            None => x.powf(self.exponent),
        }
    }
}

/// Everything an SPH backend builds a solver from: the parameters, the kernel and the boundary
/// model (Wendland C2 and dynamic boundaries by default). The CPU backend runs any of them; the
/// GPU backend runs the kernels that give their WGSL and refuses boundary models it does not
/// implement, naming them.
#[derive(Clone, Debug)]
pub struct SphSetup<
    T: Real,
    const D: usize,
    K = meshfree_kernels::WendlandC2<T, D>,
    B = meshfree_boundary::DynamicBoundary,
> {
    /// The method's parameters.
    pub params: SphParameters<T, D>,
    /// The smoothing kernel (its smoothing length must be `params.smoothing_length()`).
    pub kernel: K,
    /// The solid-boundary model.
    pub boundary: B,
}

impl<T: Real, const D: usize> SphSetup<T, D> {
    /// `params` with the Wendland C2 kernel of Eq. (5) and dynamic boundaries.
    pub fn new(params: SphParameters<T, D>) -> Result<Self, crate::SphError> {
        let kernel = meshfree_kernels::WendlandC2::new(params.smoothing_length())?;
        Ok(Self {
            params,
            kernel,
            boundary: meshfree_boundary::DynamicBoundary,
        })
    }
}

impl<T: Real, const D: usize, K, B> SphSetup<T, D, K, B> {
    /// `params` with `kernel` and `boundary`.
    pub fn with(params: SphParameters<T, D>, kernel: K, boundary: B) -> Self {
        Self {
            params,
            kernel,
            boundary,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every field reaches the other precision, the neighbour settings the GPU reads included.
    #[test]
    fn parameters_convert_every_field() {
        let mut p =
            SphParameters::<f64, 3>::new(0.02, 0.5, Vector::zeros(), Vector::from([1.0, 1.0, 1.0]));
        p.cells_per_support = 3;
        p.rebuild_interval = 4;
        p.neighbour_skin = 0.001;
        p.pair_evaluation = PairEvaluation::BothSides;
        p.viscosity = Viscosity::Laminar { nu: 1e-6 };
        p.density_diffusion = DensityDiffusion::Fourtakas { delta: 0.2 };
        p.density_error_limit = None;
        let q = p.convert::<f32>();
        assert_eq!(
            (q.cells_per_support, q.rebuild_interval, q.pair_evaluation),
            (3, 4, PairEvaluation::BothSides)
        );
        assert_eq!(q.neighbour_skin, 0.001f32);
        assert_eq!(q.viscosity, Viscosity::Laminar { nu: 1e-6f32 });
        assert_eq!(
            q.density_diffusion,
            DensityDiffusion::Fourtakas { delta: 0.2f32 }
        );
        assert_eq!(q.density_error_limit, None);
        // Back to f64: equal to f32 rounding (relative 6e-8).
        let r = q.convert::<f64>();
        assert!((r.dp - p.dp).abs() < 1e-7 * p.dp && (r.cfl - p.cfl).abs() < 1e-7 * p.cfl);
        assert_eq!(r.domain_max, p.domain_max);
    }
}
