//! The lines between the amplifiers and the flight computer besides the
//! current command (issue 12): each amplifier's current sense, which makes
//! the coils sensors, and its inhibit, which switches the coil out.
//!
//! Neither may draw randomness (the sensor noise streams must stay those of
//! the run without them) or allocate.

use model::N_COILS;

/// Steps of the coils' current sense over ±I_max (16 bits).
pub const CURRENT_SENSE_STEPS: f64 = 65536.0;

/// What the current senses read of `currents_a` (A): with the sensor errors
/// on, a 16-bit reading over ±`limit_a` (61 µA at 2 A); exact without.
pub(crate) fn sensed(currents_a: &[f64; N_COILS], limit_a: f64, errors_on: bool) -> [f64; N_COILS] {
    let lsb_a = if errors_on {
        2.0 * limit_a / CURRENT_SENSE_STEPS
    } else {
        0.0
    };
    currents_a.map(|i| {
        if lsb_a > 0.0 {
            (i / lsb_a).round() * lsb_a
        } else {
            i
        }
    })
}

/// Switch the coils of `mask` (bit a: coil a + 1) out of their circuits
/// for a tick: they carry nothing at once, whatever their amplifiers do (a
/// stuck or railed one included), from the start `i0` and toward the end
/// `ic` (A). The allocator inhibits the coils it flies around
/// (`Coils::failed_coils`).
pub(crate) fn inhibit(mask: u64, i0: &mut [f64; N_COILS], ic: &mut [f64; N_COILS]) {
    for a in 0..N_COILS {
        if mask & (1 << a) != 0 {
            i0[a] = 0.0;
            ic[a] = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sense_reads_in_steps_and_the_inhibit_cuts_only_its_coils() {
        let i = [0.123_456, -1.999, 2.0, 0.0, 1e-6, -3e-5, 0.5, -0.5];
        let read = sensed(&i, 2.0, true);
        let lsb = 4.0 / CURRENT_SENSE_STEPS;
        for (r, x) in read.iter().zip(i) {
            assert!((r - x).abs() <= lsb / 2.0, "{r} {x}");
            assert_eq!((r / lsb).fract(), 0.0);
        }
        assert_eq!(sensed(&i, 2.0, false), i);
        let (mut i0, mut ic) = (i, i);
        inhibit(0b101, &mut i0, &mut ic);
        assert_eq!((i0[0], ic[0], i0[2], ic[2]), (0.0, 0.0, 0.0, 0.0));
        assert_eq!((i0[1], ic[7]), (i[1], i[7]));
    }
}
