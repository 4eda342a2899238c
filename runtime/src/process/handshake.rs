//! The start-up handshake with the launcher: a process builds its node and
//! ports, prints `ready <name>` on stdout, and waits for `go` (`go EPOCH_NS`
//! in real time) on stdin; a `stop` line, or stdin closing (the launcher
//! ended, even by SIGKILL), raises its stop flag.

use std::io::{BufRead, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use msgs::port;

use super::{ChildArgs, Clock, Process, HEARTBEAT_PERIOD};
use crate::ipc::{install_signal_handlers, Delivery, Ipc, IpcError};

impl Process {
    pub(super) fn start(
        name: &'static str,
        args: ChildArgs,
    ) -> Result<Process, Box<dyn std::error::Error>> {
        let index = msgs::process_index(name).ok_or_else(|| format!("unknown process {name}"))?;
        install_signal_handlers();
        let stop = Arc::new(AtomicBool::new(false));
        let go = Arc::new(AtomicBool::new(false));
        let epoch_ns = Arc::new(AtomicU64::new(0));
        watch_stdin(stop.clone(), go.clone(), epoch_ns.clone())?;
        let mut ipc = Ipc::new(&args.run, name, args.wait, stop)?;
        ipc.set_rate(args.rate_hz);
        if args.latency.is_some() {
            ipc.measure_latency();
        }
        if args.clock == Clock::Realtime {
            // Real time never waits for a slow reader: it drops and counts.
            ipc.set_delivery(Delivery::DropAndCount);
        }
        let heartbeat = ipc.lossy_publisher(port::HEARTBEAT)?;
        let trace = match args.clock {
            Clock::Realtime => Some(ipc.publisher(port::TRACE)?),
            Clock::Lockstep => None,
        };
        Ok(Process {
            name,
            ipc,
            args,
            index: index as u32,
            go,
            epoch_ns,
            heartbeat,
            last_beat: Instant::now() - HEARTBEAT_PERIOD,
            seq: 0,
            ticks_done: 0,
            deadline_misses: 0,
            last_missed: None,
            watchdog: None,
            trace,
            step_inputs: msgs::Trace {
                process: index as u32,
                ..Default::default()
            },
        })
    }

    /// Tell the launcher this process is ready, then wait for its `go`.
    pub fn ready(&mut self) -> Result<(), IpcError> {
        let mut out = std::io::stdout().lock();
        writeln!(out, "ready {}", self.name)
            .and_then(|_| out.flush())
            .map_err(|_| IpcError::Stopped)?;
        drop(out);
        while !self.go.load(Ordering::SeqCst) {
            self.housekeeping()?;
            std::thread::sleep(Duration::from_micros(200));
        }
        Ok(())
    }
}

/// A thread reading the launcher's lines on stdin: `go` raises `go` (and
/// sets `epoch`, real time's start of tick 0); `stop`, or stdin closing,
/// raises `stop`.
fn watch_stdin(
    stop: Arc<AtomicBool>,
    go: Arc<AtomicBool>,
    epoch: Arc<AtomicU64>,
) -> std::io::Result<()> {
    std::thread::Builder::new()
        .name("stdin".into())
        .spawn(move || {
            let stdin = std::io::stdin();
            for line in stdin.lock().lines() {
                match line {
                    // `go` or `go EPOCH_NS` (real time).
                    Ok(l) if l.split_whitespace().next() == Some("go") => {
                        let e = l.split_whitespace().nth(1).and_then(|e| e.parse().ok());
                        epoch.store(e.unwrap_or(0), Ordering::SeqCst);
                        go.store(true, Ordering::SeqCst);
                    }
                    Ok(l) if l.trim() == "stop" => break,
                    Ok(_) => {}
                    Err(_) => break,
                }
            }
            // The launcher closed our stdin or asked us to stop.
            stop.store(true, Ordering::SeqCst);
        })
        .map(|_| ())
}
