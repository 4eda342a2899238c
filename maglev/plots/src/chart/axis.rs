//! Axis ranges and tick labels: the range each axis spans for the data it
//! shows (padded, never degenerate, within what plotters can tick) and how
//! its tick values are printed.

use plotters::prelude::*;

use super::prepare::{LOG_MAX, LOG_MIN};
use super::Scale;

/// Widest log axis, in decades; see `log_range`.
const MAX_LOG_DECADES: f64 = 300.0;
/// Dynamic range kept on a log y axis, as a fraction of the largest value.
const LOG_Y_FLOOR: f64 = 1e-10;

/// The range of an x axis: linear x axes are not padded, log ones only
/// widened to whole decades where needed.
pub(super) fn x_range(data: Option<(f64, f64)>, scale: Scale) -> (f64, f64) {
    match scale {
        Scale::Linear => linear_range(data, 0.0),
        Scale::Log => log_range(data, false),
    }
}

/// The range of a y axis, padded by 5 %; a log y axis keeps at most
/// `LOG_Y_FLOOR` of dynamic range below the largest value.
pub(super) fn y_range(data: Option<(f64, f64)>, scale: Scale) -> (f64, f64) {
    match scale {
        Scale::Linear => linear_range(data, 0.05),
        Scale::Log => {
            let floored = data.map(|(lo, hi)| (lo.max(hi * LOG_Y_FLOOR), hi));
            log_range(floored, true)
        }
    }
}

/// Axis range for a linear axis, padded by `pad_frac` of the span. Constant
/// (or empty) data get a non-zero range so the axis and ticks still render.
fn linear_range(data: Option<(f64, f64)>, pad_frac: f64) -> (f64, f64) {
    let Some((lo, hi)) = data else {
        return (0.0, 1.0);
    };
    let span = hi - lo;
    let mid = 0.5 * lo + 0.5 * hi;
    // Spans this small relative to the value cannot be labelled distinctly,
    // and absolutely tiny spans underflow plotters' tick computation.
    if span <= (mid.abs() * 1e-9).max(1e-200) {
        let half = if mid.abs() > 1e-200 {
            mid.abs() * 0.1
        } else {
            1.0
        };
        return (mid - half, mid + half);
    }
    let pad = span * pad_frac;
    (lo - pad, hi + pad)
}

/// Axis range for a log axis. With `pad`, adds 5 % of the decade span on each
/// side. A range narrower than one decade is widened to whole decades,
/// because plotters only places log ticks from a power of ten upwards and
/// would otherwise leave the axis with one label or none.
fn log_range(data: Option<(f64, f64)>, pad: bool) -> (f64, f64) {
    let Some((lo, hi)) = data else {
        return (1.0, 10.0);
    };
    // Work in decades: the data are clamped to [LOG_MIN, LOG_MAX], so these
    // are finite, while ratios like hi / lo could overflow.
    let (lo_min, lo_max) = (LOG_MIN.log10(), LOG_MAX.log10());
    let (mut a, mut b) = (lo.log10(), hi.log10());
    if b - a < 1e-9 {
        a -= 0.5;
        b += 0.5;
    } else if pad {
        let d = 0.05 * (b - a);
        a -= d;
        b += d;
    }
    // Fewer than two decade ticks inside: widen to whole decades.
    const EPS: f64 = 1e-9;
    if (b + EPS).floor() - (a - EPS).ceil() < 1.0 {
        a = (a + EPS).floor();
        b = (b - EPS).ceil();
    }
    // A hair of slack lets a range that starts or ends exactly on a decade
    // (0.1 Hz, 100 Hz) get that tick: plotters locates it via ln/ln, which
    // can land just outside the range.
    a = (a - EPS).clamp(lo_min, lo_max - 1.0);
    b = (b + EPS).clamp(a + 1.0, lo_max);
    // plotters' log tick search loops over hi / lo, which must stay finite
    // (an infinite ratio never terminates); keep the upper decades.
    a = a.max(b - MAX_LOG_DECADES);
    (10f64.powf(a), 10f64.powf(b))
}

/// Tick label formatting decided once per axis, so all labels on an axis use
/// the same number of decimals ("0.5", "1.0", "1.5" rather than "0.5", "1",
/// "1.5"), and very large or small magnitudes switch to scientific notation.
pub(super) struct TickFormat {
    scale: Scale,
    sci: bool,
    decimals: usize,
    /// Values closer to zero than this print as zero (avoids "-0.0" and
    /// "1.2e-17" at the origin caused by accumulated rounding).
    zero_eps: f64,
    /// The labels that will be drawn, for sizing the label area.
    pub(super) labels: Vec<String>,
}

impl TickFormat {
    pub(super) fn new<R: Ranged<ValueType = f64>>(scale: Scale, coord: &R, n: usize) -> Self {
        let ticks = coord.key_points(n);
        let range = coord.range();
        let mut f = TickFormat {
            scale,
            sci: false,
            decimals: 0,
            zero_eps: 0.0,
            labels: Vec::new(),
        };
        if scale == Scale::Linear {
            let step = match ticks.as_slice() {
                [a, b, ..] => (b - a).abs(),
                _ => (range.end - range.start).abs(),
            };
            let step = if step > 0.0 && step.is_finite() {
                step
            } else {
                1.0
            };
            let mag = range.start.abs().max(range.end.abs());
            f.zero_eps = step * 1e-6;
            // The small epsilon keeps exact powers of ten (log10 = 1.0000001)
            // from asking for one decimal too many.
            if !(1e-3..1e5).contains(&mag) {
                f.sci = true;
                f.decimals = ((mag / step).log10() - 1e-6).ceil().clamp(0.0, 10.0) as usize;
            } else {
                f.decimals = (-step.log10() - 1e-6).ceil().clamp(0.0, 12.0) as usize;
            }
        }
        f.labels = ticks.iter().map(|v| f.format(*v)).collect();
        f
    }

    pub(super) fn format(&self, v: f64) -> String {
        match self.scale {
            Scale::Log => format_log_tick(v),
            Scale::Linear => {
                let v = if v.abs() < self.zero_eps { 0.0 } else { v };
                if v == 0.0 && self.sci {
                    "0".to_string()
                } else if self.sci {
                    format!("{:.*e}", self.decimals, v)
                } else {
                    format!("{:.*}", self.decimals, v)
                }
            }
        }
    }
}

/// Log ticks are 1..9 times a power of ten; print them compactly ("0.01",
/// "200", "1e6") with the float noise of `10^k` arithmetic rounded away.
fn format_log_tick(v: f64) -> String {
    if !v.is_finite() || v <= 0.0 {
        return String::new();
    }
    let mut exp = v.log10().floor();
    // Rounding the mantissa (not the value) keeps this exact at 1e±300,
    // where scaling the value itself would underflow or overflow.
    let mut mantissa = ((v / 10f64.powf(exp)) * 1e4).round() / 1e4;
    if mantissa >= 10.0 {
        mantissa /= 10.0;
        exp += 1.0;
    }
    if (-3.0..5.0).contains(&exp) {
        // Plain decimal; the mantissa has at most 4 decimals, so this
        // precision reproduces it without float noise.
        let decimals = (4.0 - exp).max(0.0) as usize;
        let text = format!("{:.*}", decimals, mantissa * 10f64.powf(exp));
        if text.contains('.') {
            text.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            text
        }
    } else {
        format!("{mantissa}e{exp}")
    }
}

#[cfg(test)]
mod tests {
    use plotters::coord::types::RangedCoordf64;

    use super::*;

    #[test]
    fn tick_formats() {
        assert_eq!(format_log_tick(1000.0), "1000");
        assert_eq!(format_log_tick(0.30000000000000004), "0.3");
        assert_eq!(format_log_tick(1e6), "1e6");
        assert_eq!(format_log_tick(2e-5), "2e-5");
        assert_eq!(format_log_tick(0.001), "0.001");
        assert_eq!(format_log_tick(1e290), "1e290");
        assert_eq!(format_log_tick(3e-300), "3e-300");
        assert_eq!(format_log_tick(99999.99999), "1e5");
        let f = TickFormat::new(Scale::Linear, &RangedCoordf64::from(0.0..2.0), 6);
        assert!(
            f.labels.iter().any(|l| l == "0.5" || l == "0.4"),
            "{:?}",
            f.labels
        );
        assert!(f.labels.iter().all(|l| l.contains('.')), "{:?}", f.labels);
        let f = TickFormat::new(Scale::Linear, &RangedCoordf64::from(-3e-6..3e-6), 6);
        assert!(
            f.labels.iter().all(|l| l == "0" || l.contains('e')),
            "{:?}",
            f.labels
        );
    }

    #[test]
    fn ranges_are_never_degenerate() {
        for data in [
            None,
            Some((1.0, 1.0)),
            Some((0.0, 0.0)),
            Some((-1e300, 1e300)),
        ] {
            let (lo, hi) = linear_range(data, 0.05);
            assert!(lo.is_finite() && hi.is_finite() && hi > lo, "{data:?}");
        }
        for data in [
            None,
            Some((1.0, 1.0)),
            Some((2.0, 8.0)),
            Some((1e-300, 1e300)),
        ] {
            let (lo, hi) = log_range(data, true);
            assert!(lo > 0.0 && hi.is_finite() && hi > lo, "{data:?}");
        }
    }
}
