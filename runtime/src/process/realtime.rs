//! Pacing and deadlines: when tick k begins in real time, sleeping until
//! then, counting deadline misses, stepping the ticks a node never saw, and
//! the trace of what each step read (which replay needs). In lockstep most
//! of this has nothing to do.

use std::sync::atomic::Ordering;

use super::{Clock, Process};
use crate::ipc::{mono_ns, IpcError, Wait, HOUSEKEEPING_PERIOD};

impl Process {
    /// Note input tick `tick` of the current step (`first`: it begins a step).
    pub(super) fn note_input(&mut self, tick: u64, defaulted: bool, first: bool) {
        let t = &mut self.step_inputs;
        if first {
            t.count = 0;
            t.defaulted = 0;
        }
        if let Some(slot) = t.inputs.get_mut(t.count as usize) {
            *slot = tick;
            if defaulted {
                t.defaulted |= 1 << t.count;
            }
            t.count += 1;
        }
    }

    /// Real time: publish what step `k` read (replay needs it; lockstep
    /// steps read tick k, nothing to say).
    fn send_trace(&mut self, k: u64) -> Result<(), IpcError> {
        if let Some(out) = &mut self.trace {
            self.step_inputs.tick = k;
            out.send(self.step_inputs)?;
        }
        Ok(())
    }

    /// Real time, for a node without `recv_next` (the plant): step `k` read
    /// these input ticks; published now.
    pub fn trace_step(&mut self, k: u64, inputs: &[u64]) -> Result<(), IpcError> {
        for (i, tick) in inputs.iter().enumerate() {
            self.note_input(*tick, false, i == 0);
        }
        self.send_trace(k)
    }

    /// Count finished tick `k`; in real time, a deadline miss if tick k+1
    /// has already begun. Heartbeat if one is due.
    #[inline]
    pub fn tick_done(&mut self, k: u64) -> Result<(), IpcError> {
        self.send_trace(k)?;
        self.ticks_done += 1;
        if self.args.clock == Clock::Realtime && mono_ns() > self.tick_start_ns(k + 1) {
            self.miss(k);
        }
        self.housekeeping()
    }

    pub fn realtime(&self) -> bool {
        self.args.clock == Clock::Realtime
    }

    /// Real time: when tick `k` begins (CLOCK_MONOTONIC ns).
    pub fn tick_start_ns(&self, k: u64) -> u64 {
        let epoch = self.epoch_ns.load(Ordering::Relaxed);
        epoch + (k as f64 * 1e9 / self.args.rate_hz).round() as u64
    }

    /// Count a deadline miss of tick `k` noticed by the node's own loop (the
    /// plant: coils not back in time). A tick counts once, however many of
    /// its inputs were late.
    pub fn miss(&mut self, k: u64) {
        if self.last_missed != Some(k) {
            self.last_missed = Some(k);
            self.deadline_misses += 1;
        }
    }

    pub fn deadline_misses(&self) -> u64 {
        self.deadline_misses
    }

    /// Real time: sleep until tick `k` begins, with housekeeping. Blocking
    /// waits sleep on the clock (absolute, so no drift); spin and hybrid
    /// sleep to 50 µs before it and poll the rest, for a sharper edge.
    pub fn sleep_until_tick(&mut self, k: u64) -> Result<(), IpcError> {
        let target = self.tick_start_ns(k);
        let sharp = self.args.wait != Wait::Block;
        loop {
            self.housekeeping()?;
            let now = mono_ns();
            if now >= target {
                return Ok(());
            }
            let left = target - now;
            let until = if sharp && left > 50_000 {
                target - 50_000
            } else if sharp {
                std::thread::yield_now();
                continue;
            } else {
                target
            };
            // At most one housekeeping period at a time.
            let until = until.min(now + HOUSEKEEPING_PERIOD.as_nanos() as u64);
            let ts = libc::timespec {
                tv_sec: (until / 1_000_000_000) as libc::time_t,
                tv_nsec: (until % 1_000_000_000) as libc::c_long,
            };
            // SAFETY: an absolute sleep on CLOCK_MONOTONIC with a timespec we own;
            // an interruption only ends the sleep early, and the loop looks again.
            unsafe {
                libc::clock_nanosleep(
                    libc::CLOCK_MONOTONIC,
                    libc::TIMER_ABSTIME,
                    &ts,
                    std::ptr::null_mut(),
                )
            };
        }
    }

    /// Real time: step `node` (`Node::step_missed`) on its last inputs `held`
    /// for every tick from `from` up to (not including) `to` that it never
    /// saw, its outputs unused, so that its filters and integrators keep time with the wall
    /// clock. Each skipped tick is a deadline miss. Nothing to do in lockstep,
    /// where no tick is ever skipped.
    pub fn catch_up<N: crate::Node>(
        &mut self,
        node: &mut N,
        held: &Option<N::Input>,
        from: u64,
        to: u64,
    ) {
        let Some(input) = held else { return };
        let clock = self.clock();
        for j in from..to {
            node.step_missed(clock.tick(j), input);
            self.miss(j);
        }
    }
}
