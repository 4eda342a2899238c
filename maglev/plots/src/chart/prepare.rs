//! Data preparation: the drawable points of a line, clamped to what plotters
//! can map, split into runs at gaps and min/max-decimated to a bounded count.

use super::{Line, Scale};

/// Beyond this magnitude plotters' tick search and pixel mapping overflow to
/// inf/NaN (and its key-point loop may not terminate), so data are clamped.
const LINEAR_LIMIT: f64 = 1e300;
/// Log axes must stay strictly positive and finite for the same reason.
pub(super) const LOG_MIN: f64 = 1e-300;
pub(super) const LOG_MAX: f64 = 1e300;
/// Above this many drawable points per line, min/max decimation kicks in.
const MAX_DRAWN_POINTS: usize = 4000;

/// Drawable points of one line, split into runs wherever a sample cannot be
/// drawn (non-finite, or <= 0 on a log axis) so gaps show as gaps instead of
/// a straight line bridging them.
pub(super) struct Prepared {
    pub(super) runs: Vec<Vec<(f64, f64)>>,
    /// Extremes of all drawable samples, taken before decimation so the axes
    /// cover the data exactly.
    pub(super) x_range: Option<(f64, f64)>,
    pub(super) y_range: Option<(f64, f64)>,
}

pub(super) fn prepare(line: &Line, x_scale: Scale, y_scale: Scale) -> Prepared {
    let fit = |v: f64, scale: Scale| -> Option<f64> {
        if !v.is_finite() {
            return None;
        }
        match scale {
            Scale::Linear => Some(v.clamp(-LINEAR_LIMIT, LINEAR_LIMIT)),
            Scale::Log if v > 0.0 => Some(v.clamp(LOG_MIN, LOG_MAX)),
            Scale::Log => None,
        }
    };
    let points = || {
        line.x
            .iter()
            .zip(line.y.iter())
            .map(|(&x, &y)| fit(x, x_scale).zip(fit(y, y_scale)))
    };

    // Counting first lets the decimation run in the same pass that splits
    // runs, so a long line is never copied in full (6e6 samples = 96 MB).
    let total = points().flatten().count();
    // Each bucket contributes at most two points, so this lands at or below
    // the cap (plus one partial bucket per gap).
    let bucket = if total > MAX_DRAWN_POINTS {
        total.div_ceil(MAX_DRAWN_POINTS / 2)
    } else {
        1
    };

    let mut out = Prepared {
        runs: Vec::new(),
        x_range: None,
        y_range: None,
    };
    let mut current = Vec::new();
    let mut acc = MinMaxBucket::default();
    for p in points() {
        match p {
            Some(p) => {
                out.x_range = Some(widen(out.x_range, p.0));
                out.y_range = Some(widen(out.y_range, p.1));
                acc.push(p);
                if acc.count == bucket {
                    acc.flush_into(&mut current);
                }
            }
            None => {
                acc.flush_into(&mut current);
                if !current.is_empty() {
                    out.runs.push(std::mem::take(&mut current));
                }
            }
        }
    }
    acc.flush_into(&mut current);
    if !current.is_empty() {
        out.runs.push(current);
    }
    out
}

pub(super) fn widen(range: Option<(f64, f64)>, v: f64) -> (f64, f64) {
    match range {
        None => (v, v),
        Some((lo, hi)) => (lo.min(v), hi.max(v)),
    }
}

/// Min/max decimation: of each bucket of consecutive samples only the lowest
/// and highest (in their original order) are kept, so peaks and spikes
/// survive where plain subsampling would drop them.
#[derive(Default)]
struct MinMaxBucket {
    count: usize,
    /// (sample index within the bucket, point)
    min: Option<(usize, (f64, f64))>,
    max: Option<(usize, (f64, f64))>,
}

impl MinMaxBucket {
    fn push(&mut self, p: (f64, f64)) {
        let i = self.count;
        self.count += 1;
        // Written as matches (not `Option::is_none_or`) to stay within the
        // workspace's rust-version 1.80.
        let new_min = match self.min {
            None => true,
            Some((_, m)) => p.1 < m.1,
        };
        if new_min {
            self.min = Some((i, p));
        }
        let new_max = match self.max {
            None => true,
            Some((_, m)) => p.1 > m.1,
        };
        if new_max {
            self.max = Some((i, p));
        }
    }

    fn flush_into(&mut self, out: &mut Vec<(f64, f64)>) {
        if let (Some(lo), Some(hi)) = (self.min, self.max) {
            let (first, second) = if lo.0 <= hi.0 { (lo, hi) } else { (hi, lo) };
            out.push(first.1);
            if second.0 != first.0 {
                out.push(second.1);
            }
        }
        *self = MinMaxBucket::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_peaks_and_caps_points() {
        let n = 100_000;
        let x: Vec<f64> = (0..n).map(f64::from).collect();
        let mut y = vec![0.0; n as usize];
        y[54_321] = 7.0;
        y[12_345] = -3.0;
        let runs = prepare(
            &Line {
                label: "",
                x: &x,
                y: &y,
            },
            Scale::Linear,
            Scale::Linear,
        );
        assert_eq!(runs.x_range, Some((0.0, f64::from(n - 1))));
        assert_eq!(runs.y_range, Some((-3.0, 7.0)));
        let pts: Vec<_> = runs.runs.into_iter().flatten().collect();
        assert!(pts.len() <= MAX_DRAWN_POINTS, "{} points", pts.len());
        assert!(pts.iter().any(|p| p.1 == 7.0));
        assert!(pts.iter().any(|p| p.1 == -3.0));
        assert!(pts.windows(2).all(|w| w[0].0 < w[1].0));
    }
}
