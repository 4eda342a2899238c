//! The clock every process of a run shares, and the [`Stamp`] the transport
//! puts on every message with it.

use iceoryx2::prelude::*;

/// What the transport adds to every message, beside the payload the node
/// wrote: when it was sent and its place in its publisher's sequence. Nodes
/// never see it (it is not part of their deterministic output); latency
/// figures, gap checks and recordings read it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("maglev::runtime::Stamp/v1")]
pub struct Stamp {
    /// CLOCK_MONOTONIC at the send (ns): one clock for every process of the machine.
    pub sent_mono_ns: u64,
    /// 1 for the publisher's first message, then +1 per message.
    pub seq: u64,
}

/// CLOCK_MONOTONIC (ns), the clock every process of a run shares.
#[inline]
pub fn mono_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec we own; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}
