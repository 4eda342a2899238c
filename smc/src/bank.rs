//! The six-channel banks of crossover filters: [`CrossoverFilter6`], six
//! [`CrossoverFilter`]s side by side, and [`CrossoverBank`], the same six
//! filters laid out channel-minor for the controllers' per-tick update.

use crate::{Blend, ControlFile, CrossoverFilter, CrossoverOutput, CrossoverShape};

/// Channels of a bank: one per DOF.
const N: usize = 6;

/// Six crossover filters, one per DOF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossoverFilter6 {
    pub channels: [CrossoverFilter; 6],
}

impl CrossoverFilter6 {
    /// Translations (x, y, z) cross over at `translation_hz`, rotations at
    /// `rotation_hz`, both binomial.
    pub fn new(translation_hz: f64, rotation_hz: f64, dt_s: f64) -> Self {
        let t = CrossoverFilter::new(translation_hz, dt_s);
        let r = CrossoverFilter::new(rotation_hz, dt_s);
        CrossoverFilter6 {
            channels: [t, t, t, r, r, r],
        }
    }

    /// The isolation blend (`Blend::Isolation`: the shaped translation
    /// crossover of `[control]`) or the centring blend (`Blend::Centring`:
    /// the same shape at `centring_crossover_hz` for the translations,
    /// binomial at `centring_rotation_crossover_hz` for the rotations) of a
    /// control table.
    pub fn for_blend(control: &ControlFile, blend: Blend) -> Self {
        let dt = 1.0 / control.rate_hz;
        let (t, r) = match blend {
            Blend::Isolation => (
                CrossoverFilter::shaped(control.translation_shape(), dt),
                CrossoverFilter::new(control.rotation_crossover_hz, dt),
            ),
            Blend::Centring => (
                CrossoverFilter::shaped(
                    CrossoverShape {
                        pair_hz: control.centring_crossover_hz,
                        ..control.translation_shape()
                    },
                    dt,
                ),
                CrossoverFilter::new(control.centring_rotation_crossover_hz, dt),
            ),
        };
        CrossoverFilter6 {
            channels: [t, t, t, r, r, r],
        }
    }

    #[inline]
    pub fn update(&mut self, u: &[f64; 6]) -> [CrossoverOutput; 6] {
        std::array::from_fn(|i| self.channels[i].update(u[i]))
    }

    pub fn reset(&mut self) {
        for c in &mut self.channels {
            c.reset();
        }
    }
}

/// Six [`CrossoverFilter`]s stepped together, stored channel-minor (every
/// coefficient and state as six numbers side by side) so that one update is
/// a few operations over all six channels at once instead of six 4×4 matrix
/// products. Each channel's arithmetic is exactly that of
/// [`CrossoverFilter::update`] and [`CrossoverFilter::read`] — the same
/// operations on the same operands in the same order (nalgebra's matrix–vector
/// product accumulates column by column, `φ_ij z_j + y`) — so a bank gives the
/// same bits as the [`CrossoverFilter6`] it is made from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossoverBank {
    /// `phi[i][j][ch]`: row i, column j of channel ch's transition matrix.
    phi: [[[f64; N]; 4]; 4],
    /// `gamma[i][ch]`: the input column.
    gamma: [[f64; N]; 4],
    /// `d[i][ch]`: the denominator coefficients d0…d3.
    d: [[f64; N]; 4],
    /// `z[i][ch]`: the four states.
    z: [[f64; N]; 4],
    last_input: [f64; N],
}

impl From<&CrossoverFilter6> for CrossoverBank {
    fn from(f: &CrossoverFilter6) -> Self {
        let c = &f.channels;
        CrossoverBank {
            phi: std::array::from_fn(|i| {
                std::array::from_fn(|j| std::array::from_fn(|ch| c[ch].phi[(i, j)]))
            }),
            gamma: std::array::from_fn(|i| std::array::from_fn(|ch| c[ch].gamma[i])),
            d: std::array::from_fn(|i| std::array::from_fn(|ch| c[ch].d[i])),
            z: std::array::from_fn(|i| std::array::from_fn(|ch| c[ch].z[i])),
            last_input: std::array::from_fn(|ch| c[ch].last_input),
        }
    }
}

impl CrossoverBank {
    /// The bank of [`CrossoverFilter6::for_blend`].
    pub fn for_blend(control: &ControlFile, blend: Blend) -> Self {
        Self::from(&CrossoverFilter6::for_blend(control, blend))
    }

    /// Feed one sample per channel: `z ← φz + γu` as [`CrossoverFilter::update`].
    /// Read the outputs with [`Self::low`], [`Self::high`], [`Self::band`].
    // `φ_ij z_j + y` keeps nalgebra's operand order (which NaN payload wins).
    #[allow(clippy::assign_op_pattern)]
    #[inline]
    pub fn update(&mut self, u: &[f64; N]) {
        let (phi, gamma, z) = (&self.phi, &self.gamma, self.z);
        let mut next = [[0.0; N]; 4];
        for ch in 0..N {
            for i in 0..4 {
                let mut y = phi[i][0][ch] * z[0][ch];
                for j in 1..4 {
                    y = phi[i][j][ch] * z[j][ch] + y;
                }
                next[i][ch] = y + gamma[i][ch] * u[ch];
            }
        }
        self.z = next;
        self.last_input = *u;
    }

    /// L(s)·u per channel ([`CrossoverOutput::low`]).
    #[inline]
    pub fn low(&self) -> [f64; N] {
        let (d, z) = (&self.d, &self.z);
        std::array::from_fn(|ch| d[0][ch] * z[0][ch] + d[1][ch] * z[1][ch] + d[2][ch] * z[2][ch])
    }

    /// H(s)·u per channel ([`CrossoverOutput::high`]).
    #[inline]
    pub fn high(&self) -> [f64; N] {
        let low = self.low();
        std::array::from_fn(|ch| self.last_input[ch] - low[ch])
    }

    /// H(s)/s²·u and H(s)/s·u per channel ([`CrossoverOutput::high_over_s2`],
    /// [`CrossoverOutput::high_over_s`]).
    #[inline]
    pub fn band(&self) -> ([f64; N], [f64; N]) {
        let (d, z) = (&self.d, &self.z);
        (
            std::array::from_fn(|ch| d[3][ch] * z[1][ch] + z[2][ch]),
            std::array::from_fn(|ch| d[3][ch] * z[2][ch] + z[3][ch]),
        )
    }

    /// Forget the past: all states to zero ([`CrossoverFilter::reset`]).
    pub fn reset(&mut self) {
        self.z = [[0.0; N]; 4];
        self.last_input = [0.0; N];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every output and state of a bank has the bits of the six filters it
    /// is made from, on both blends, through resets and extreme inputs.
    #[test]
    fn a_bank_gives_the_bits_of_its_six_filters() {
        let control = ControlFile::paper();
        for blend in [Blend::Isolation, Blend::Centring] {
            let mut six = CrossoverFilter6::for_blend(&control, blend);
            let mut bank = CrossoverBank::for_blend(&control, blend);
            let mut x = 0x9e37_79b9_7f4a_7c15u64;
            for k in 0..20_000u64 {
                let u: [f64; N] = std::array::from_fn(|ch| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    let v = (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                    match (k % 5000, ch) {
                        (100, 0) => f64::NAN,
                        (200, 1) => f64::INFINITY,
                        (300, 2) => -0.0,
                        (400, _) => 1e300,
                        _ => v * 10f64.powi((ch as i32) - 3),
                    }
                });
                let out = six.update(&u);
                bank.update(&u);
                let (s2, s1) = bank.band();
                let (low, high) = (bank.low(), bank.high());
                for ch in 0..N {
                    let o = out[ch];
                    assert_eq!(o.low.to_bits(), low[ch].to_bits(), "low {k} {ch}");
                    assert_eq!(o.high.to_bits(), high[ch].to_bits(), "high {k} {ch}");
                    assert_eq!(o.high_over_s2.to_bits(), s2[ch].to_bits(), "s2 {k} {ch}");
                    assert_eq!(o.high_over_s.to_bits(), s1[ch].to_bits(), "s1 {k} {ch}");
                }
                if k % 1000 == 999 {
                    let (a, b) = (CrossoverBank::from(&six), bank);
                    let bits = |z: [[f64; N]; 4]| z.map(|r| r.map(f64::to_bits));
                    assert_eq!(bits(a.z), bits(b.z), "states {k}");
                    // After a NaN or an infinity, start again.
                    six.reset();
                    bank.reset();
                }
            }
        }
    }
}
