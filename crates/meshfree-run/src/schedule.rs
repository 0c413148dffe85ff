//! When outputs are due: times `k · interval`.

/// Output times `k · interval`, `k = 0, 1, …`: the next one is computed, never counted up to,
/// so any interval costs O(1) per output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    /// Seconds between outputs.
    pub interval: f64,
    /// The index `k` of the next output.
    pub next: u64,
}

impl Schedule {
    /// Tolerance of "at or past an output time", s.
    pub const SLACK: f64 = 1e-12;

    /// Outputs every `interval` seconds, the first at t = 0.
    pub fn new(interval: f64) -> Self {
        Self { interval, next: 0 }
    }

    /// The next output's time.
    pub fn time(&self) -> f64 {
        self.next as f64 * self.interval
    }

    /// Whether the next output is due at time `t` (within [`SLACK`](Self::SLACK)).
    pub fn due(&self, t: f64) -> bool {
        t >= self.time() - Self::SLACK
    }

    /// Moves to the first output time after `t`.
    pub fn passed(&mut self, t: f64) {
        let k = ((t + Self::SLACK) / self.interval).floor();
        // An interval so short that the count passes u64 (1e-22 s at 0.01 s) saturates; a
        // loop that outputs at most once a step is not taken over by it.
        let k = if k.is_finite() && k >= 0.0 && k < u64::MAX as f64 {
            k as u64
        } else {
            u64::MAX - 1
        };
        self.next = k.saturating_add(1).max(self.next.saturating_add(1));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_are_multiples_and_passing_skips_to_the_next_one() {
        let mut s = Schedule::new(0.1);
        assert!(s.due(0.0) && !s.due(-1e-9));
        s.passed(0.0);
        assert_eq!(s.time(), 0.1);
        // Slack: a time a rounding short of 0.1 is at it.
        assert!(s.due(0.1 - 1e-13));
        s.passed(0.35);
        assert_eq!(s.next, 4);
        // An absurd interval saturates instead of overflowing.
        let mut tiny = Schedule::new(1e-300);
        tiny.passed(1.0);
        assert_eq!(tiny.next, u64::MAX);
    }
}
