//! Latency logs: HDR histograms (ns) filled by a process's readers or by a
//! node's wrapper, and the percentiles a process writes out at its end.

/// A latency histogram (ns) under a name, filled by a reader or by a node's
/// wrapper, written out when the process ends.
pub struct LatencyLog {
    pub name: String,
    pub histogram: hdrhistogram::Histogram<u64>,
}

/// The latency logs of one process, shared by its readers.
pub type LatencyLogs = std::rc::Rc<std::cell::RefCell<Vec<LatencyLog>>>;

/// A handle on one log of [`LatencyLogs`].
#[derive(Clone)]
pub struct LatencyHandle {
    logs: LatencyLogs,
    index: usize,
}

impl LatencyHandle {
    /// A new, empty log named `name` in `logs`, and the handle to fill it.
    pub(super) fn add(logs: &LatencyLogs, name: &str) -> LatencyHandle {
        logs.borrow_mut().push(LatencyLog {
            name: name.to_string(),
            histogram: new_histogram(),
        });
        LatencyHandle {
            logs: logs.clone(),
            index: logs.borrow().len() - 1,
        }
    }

    /// Record one latency (ns). No allocation: the histogram's buckets exist.
    #[inline]
    pub fn record_ns(&self, ns: u64) {
        if let Some(log) = self.logs.borrow_mut().get_mut(self.index) {
            // Out of range (over 100 s) saturates rather than being lost.
            log.histogram.saturating_record(ns.max(1));
        }
    }
}

/// Percentiles of one latency log (µs), as processes write them and the
/// launcher reads them.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatencySummary {
    pub name: String,
    pub count: u64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p99_9_us: f64,
    pub max_us: f64,
}

impl LatencySummary {
    pub fn of(name: &str, h: &hdrhistogram::Histogram<u64>) -> LatencySummary {
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
        LatencySummary {
            name: name.to_string(),
            count: h.len(),
            p50_us: us(0.5),
            p90_us: us(0.9),
            p99_us: us(0.99),
            p99_9_us: us(0.999),
            max_us: h.max() as f64 / 1000.0,
        }
    }
}

/// What one process measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatencyReport {
    pub process: String,
    pub logs: Vec<LatencySummary>,
}

fn new_histogram() -> hdrhistogram::Histogram<u64> {
    // 1 ns to 100 s at 3 significant digits: fixed buckets, allocated here once.
    hdrhistogram::Histogram::new_with_bounds(1, 100_000_000_000, 3)
        .unwrap_or_else(|_| hdrhistogram::Histogram::new(3).expect("3 significant digits"))
}
