//! The status block the kernels share with the host (slots mirror `S_*` in `sph.wgsl`).

use meshfree_core::ParticleSet;
use meshfree_sph::{SphError, SphParameters};

pub(crate) const SLOTS: usize = 64;
pub(crate) const BYTES: u64 = 4 * SLOTS as u64;

pub(crate) const ACTIVE: usize = 0;
const ERROR: usize = 1;
const ERR_PARTICLE: usize = 2;
const ERR_QUANTITY: usize = 3;
const ERR_VALUE: usize = 4;
const ERR_X: usize = 5;
const ERR_COUNT: usize = 8;
pub(crate) const DT: usize = 15;
pub(crate) const TIME_HI: usize = 16;
pub(crate) const TIME_LO: usize = 17;
pub(crate) const STEPS: usize = 18;
const TARGET_HI: usize = 19;
const TARGET_LO: usize = 20;
const BUDGET: usize = 21;
pub(crate) const ESCAPED: usize = 22;
pub(crate) const BATCH_STEPS: usize = 23;
pub(crate) const WARN_COUNT: usize = 24;
const WARN_CODE: usize = 25;
const WARN_PARTICLE: usize = 26;
const WARN_STEP: usize = 27;
const WARN_VALUE: usize = 28;
const WARN_TIME: usize = 29;
const WARN_X: usize = 30;
const ERR_STEP: usize = 33;
const ERR_TIME: usize = 34;
pub(crate) const FLUID_ALIVE: usize = 35;
/// The end time no step passes (two floats; `f32::MAX` when unset).
pub(crate) const END_HI: usize = 36;
pub(crate) const END_LO: usize = 37;

const E_NON_FINITE: u32 = 1;
const E_ESCAPED: u32 = 2;
const E_TIME_STEP: u32 = 3;
const E_DENSITY: u32 = 4;
const E_WALL: u32 = 5;

/// A copy of the status block.
#[derive(Clone, Debug)]
pub(crate) struct Status {
    slots: [u32; SLOTS],
}

/// What a recorded error or warning holds.
struct Record {
    code: u32,
    particle: u32,
    quantity: u32,
    value: f32,
    position: [f32; 3],
    step: u32,
    time: f32,
    count: u32,
}

impl Status {
    pub fn initial(fluid: u32) -> Self {
        let mut slots = [0; SLOTS];
        slots[FLUID_ALIVE] = fluid;
        slots[END_HI] = f32::MAX.to_bits();
        Self { slots }
    }

    pub fn from_bytes(bytes: &[u8]) -> Self {
        let mut slots = [0; SLOTS];
        slots.copy_from_slice(bytemuck::cast_slice(&bytes[..BYTES as usize]));
        Self { slots }
    }

    pub fn slots(&self) -> &[u32] {
        &self.slots
    }

    pub fn get(&self, slot: usize) -> u32 {
        self.slots[slot]
    }

    pub fn set(&mut self, slot: usize, value: u32) {
        self.slots[slot] = value;
    }

    pub fn f32(&self, slot: usize) -> f32 {
        f32::from_bits(self.slots[slot])
    }

    /// Clears the error and the per-batch counters and sets the batch's target and budget.
    pub fn start_batch(&mut self, target_hi: f32, target_lo: f32, budget: u32) {
        for slot in [ACTIVE, ERROR, ERR_COUNT, BATCH_STEPS, WARN_COUNT] {
            self.slots[slot] = 0;
        }
        self.slots[TARGET_HI] = target_hi.to_bits();
        self.slots[TARGET_LO] = target_lo.to_bits();
        self.slots[BUDGET] = budget;
    }

    fn record(&self, base: [usize; 6]) -> Record {
        let [code, particle, value, x, step, time] = base;
        Record {
            code: self.slots[code],
            particle: self.slots[particle],
            quantity: self.slots[ERR_QUANTITY],
            value: self.f32(value),
            position: [self.f32(x), self.f32(x + 1), self.f32(x + 2)],
            step: self.slots[step],
            time: self.f32(time),
            count: self.slots[ERR_COUNT],
        }
    }

    /// The error the batch stopped on, as the CPU solver reports it.
    pub fn error(
        &self,
        host: &ParticleSet<f32, 3>,
        params: &SphParameters<f32, 3>,
    ) -> Option<SphError> {
        if self.slots[ERROR] == 0 {
            return None;
        }
        let r = self.record([ERROR, ERR_PARTICLE, ERR_VALUE, ERR_X, ERR_STEP, ERR_TIME]);
        Some(to_error(&r, host, params))
    }

    /// The first guard warning of the batch (under `GuardAction::Warn`).
    pub fn warning(
        &self,
        host: &ParticleSet<f32, 3>,
        params: &SphParameters<f32, 3>,
    ) -> Option<SphError> {
        if self.slots[WARN_COUNT] == 0 {
            return None;
        }
        let r = self.record([
            WARN_CODE,
            WARN_PARTICLE,
            WARN_VALUE,
            WARN_X,
            WARN_STEP,
            WARN_TIME,
        ]);
        Some(to_error(&r, host, params))
    }
}

fn to_error(r: &Record, host: &ParticleSet<f32, 3>, params: &SphParameters<f32, 3>) -> SphError {
    let step = r.step as u64;
    let time = r.time as f64;
    let particle = host
        .ids()
        .get(r.particle as usize)
        .copied()
        .unwrap_or(r.particle);
    let position = r.position.iter().map(|&c| c as f64).collect();
    match r.code {
        E_NON_FINITE => SphError::NonFinite {
            step,
            time,
            particle,
            quantity: match r.quantity {
                0 => "position",
                1 => "velocity",
                _ => "density",
            },
        },
        E_ESCAPED => SphError::Escaped {
            step,
            time,
            count: r.count.max(1) as usize,
            particle,
            position,
        },
        E_TIME_STEP => SphError::TimeStepCollapsed {
            step,
            time,
            dt: r.value as f64,
            dt_min: params.dt_min as f64,
        },
        E_DENSITY => SphError::DensityRunaway {
            step,
            time,
            particle,
            error: r.value as f64,
            limit: params.density_error_limit.unwrap_or(0.0) as f64,
        },
        E_WALL => SphError::WallPenetration {
            step,
            time,
            particle,
            position,
        },
        code => SphError::NonFinite {
            step,
            time,
            particle,
            quantity: if code == 0 {
                "nothing"
            } else {
                "an unknown GPU status"
            },
        },
    }
}
