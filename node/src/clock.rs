//! Logical time: a [`Tick`] and the [`LockstepClock`] that counts them.

/// The logical time of one control tick. `t = index · dt` is computed by
/// multiplication every time (never accumulated) so every transport agrees on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    pub index: u64,
    /// Control period (s).
    pub dt_s: f64,
}

impl Tick {
    /// Logical time of this tick (s).
    #[inline]
    pub fn t_s(&self) -> f64 {
        self.index as f64 * self.dt_s
    }

    /// The following tick.
    #[inline]
    pub fn next(&self) -> Tick {
        Tick {
            index: self.index + 1,
            dt_s: self.dt_s,
        }
    }
}

/// The lockstep clock: the plant is the clock, ticks 0, 1, … at a fixed rate.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LockstepClock {
    pub rate_hz: f64,
    pub ticks: u64,
}

impl LockstepClock {
    /// A clock of `duration_s` at `rate_hz`: `round(duration · rate)` ticks.
    pub fn new(rate_hz: f64, duration_s: f64) -> Self {
        LockstepClock {
            rate_hz,
            ticks: (duration_s * rate_hz).round().max(0.0) as u64,
        }
    }

    pub fn dt_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// Tick number `index`.
    pub fn tick(&self, index: u64) -> Tick {
        Tick {
            index,
            dt_s: self.dt_s(),
        }
    }

    /// All ticks of the run.
    pub fn iter(&self) -> impl Iterator<Item = Tick> {
        let dt = self.dt_s();
        (0..self.ticks).map(move |index| Tick { index, dt_s: dt })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_is_multiplied_not_accumulated() {
        let clock = LockstepClock::new(5000.0, 1.0);
        assert_eq!(clock.ticks, 5000);
        let t = clock.tick(4999);
        assert_eq!(t.t_s(), 4999.0 * (1.0 / 5000.0));
    }
}
