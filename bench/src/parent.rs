//! The parent: start the peer, time `warmup + round_trips` round trips,
//! stop the peer, clean up the run, print the table (and write the JSON).

use std::io::Write;
use std::process::Command;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use runtime::crew::{describe_status, Crew, Member};
use runtime::ipc::{install_signal_handlers, signalled, RunId, Wait};

use crate::payload::Payload;
use crate::ports::{Halt, Ports};
use crate::{Opts, PING, PONG};

/// How long the peer may take to open its ports and say `ready`.
const READY_TIMEOUT: Duration = Duration::from_secs(10);
/// A round trip longer than this means the peer hangs: it is killed.
const PONG_TIMEOUT: Duration = Duration::from_secs(2);
/// How long the peer may take to end after `stop` (and again after SIGTERM).
const STOP_TIMEOUT: Duration = Duration::from_secs(2);
/// Highest round trip the histogram holds (ns); longer ones saturate.
const HISTOGRAM_MAX_NS: u64 = 60_000_000_000;

pub fn parent_main(opts: &Opts) -> Result<(), String> {
    install_signal_handlers();
    let mut crew = Crew::new(RunId::fresh()).with_grace(2 * STOP_TIMEOUT);
    // Our node and ports are gone and the peer has ended when this returns.
    let measured = measure_run(&mut crew, opts);
    let cleaned = crew.close().map_err(|e| e.to_string());
    let rtt = measured?;
    cleaned?;
    report(opts, &rtt)
}

fn measure_run(crew: &mut Crew, opts: &Opts) -> Result<Histogram<u64>, String> {
    // Our subscriber exists before the peer can send, and the peer's before
    // it says `ready`: no message is published to nobody.
    let ports = Ports::open(crew.run(), "pingpong", opts.wait, PING, PONG)?;
    let peer = spawn_peer(crew, opts.wait)?;
    let measured = ping_pong(&ports, &mut crew.members_mut()[peer], opts);
    let stopped = stop_peer(crew, peer);
    let rtt = measured?;
    stopped?;
    Ok(rtt)
}

/// Start the peer (a copy of this program with `--peer`) and wait for its
/// `ready`. Returns its index in the crew.
fn spawn_peer(crew: &mut Crew, wait: Wait) -> Result<usize, String> {
    let exe = std::env::current_exe().map_err(|e| format!("finding this program: {e}"))?;
    let mut command = Command::new(&exe);
    command.args([
        "--peer",
        "--run",
        crew.run().as_str(),
        "--wait",
        wait.name(),
    ]);
    let peer = crew
        .spawn("peer", &mut command)
        .map_err(|e| format!("starting the peer {}: {e}", exe.display()))?;
    let deadline = Instant::now() + READY_TIMEOUT;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let line = crew.next_line(left);
        let member = &mut crew.members_mut()[peer];
        match line {
            Ok((_, Some(line))) if line.trim() == "ready" => return Ok(peer),
            Ok((_, Some(_))) => {}
            Ok((_, None)) => {
                let status = member.exited_within(STOP_TIMEOUT);
                member.kill();
                let status = status.map(describe_status);
                return Err(format!(
                    "the peer closed its output before it was ready ({})",
                    status.as_deref().unwrap_or("still running")
                ));
            }
            Err(_) => {
                member.kill();
                return Err(format!(
                    "the peer did not say `ready` within {} s: killed it",
                    READY_TIMEOUT.as_secs()
                ));
            }
        }
    }
}

/// Ask the peer to stop and wait for it; SIGTERM, then SIGKILL, if it does not.
fn stop_peer(crew: &mut Crew, peer: usize) -> Result<(), String> {
    crew.stop_all(2 * STOP_TIMEOUT);
    let member = &crew.members()[peer];
    match (member.forced, member.status) {
        (Some(signal), _) => Err(format!(
            "the peer did not stop within {} s: sent it {signal}",
            STOP_TIMEOUT.as_secs()
        )),
        (None, Some(s)) if s.success() => Ok(()),
        (None, Some(s)) => Err(format!("the peer ended with {}", describe_status(s))),
        (None, None) => Err("the peer could not be reaped".into()),
    }
}

/// `warmup` unrecorded round trips, then `round_trips` recorded ones (ns).
fn ping_pong(ports: &Ports, peer: &mut Member, opts: &Opts) -> Result<Histogram<u64>, String> {
    let mut rtt = Histogram::<u64>::new_with_bounds(1, HISTOGRAM_MAX_NS, 3)
        .map_err(|e| format!("histogram: {e}"))?;
    let epoch = Instant::now();
    for seq in 0..opts.warmup + opts.round_trips {
        let sent_ns = epoch.elapsed().as_nanos() as u64;
        let ping = Payload::new(seq, sent_ns);
        ports.send(ping)?;
        let waited = ports.recv(|| {
            if signalled() {
                return Err(Halt::Fail("interrupted".into()));
            }
            if let Some(status) = peer.exited() {
                let status = describe_status(status);
                return Err(Halt::Fail(format!("the peer ended early ({status})")));
            }
            let late =
                Duration::from_nanos((epoch.elapsed().as_nanos() as u64).saturating_sub(sent_ns));
            if late > PONG_TIMEOUT {
                peer.kill();
                return Err(Halt::Fail(format!(
                    "no pong to ping {seq} within {} s: killed the peer",
                    PONG_TIMEOUT.as_secs()
                )));
            }
            Ok(())
        });
        let pong = match waited {
            Ok(p) => p,
            Err(Halt::Fail(e)) => return Err(e),
            Err(Halt::Stop) => return Err("stopped".into()),
        };
        let now_ns = epoch.elapsed().as_nanos() as u64;
        if pong != ping {
            peer.kill();
            return Err(format!(
                "the peer echoed message {} for ping {seq}, or changed it: killed the peer",
                pong.words[0]
            ));
        }
        if seq >= opts.warmup {
            rtt.saturating_record(now_ns.saturating_sub(pong.words[1]).max(1));
        }
        // Housekeeping runs only when a wait runs dry; a signal must not wait
        // for that.
        if signalled() {
            return Err("interrupted".into());
        }
    }
    Ok(rtt)
}

/// p50, p90, p99, p99.9, max of `h` (ns), scaled by `scale` into µs.
fn quantiles(h: &Histogram<u64>, scale: f64) -> [(&'static str, f64); 5] {
    let us = |ns: u64| ns as f64 * scale / 1000.0;
    [
        ("p50", us(h.value_at_quantile(0.5))),
        ("p90", us(h.value_at_quantile(0.9))),
        ("p99", us(h.value_at_quantile(0.99))),
        ("p99_9", us(h.value_at_quantile(0.999))),
        ("max", us(h.max())),
    ]
}

fn report(opts: &Opts, rtt: &Histogram<u64>) -> Result<(), String> {
    let hop = quantiles(rtt, 0.5);
    let mut table = String::new();
    table.push_str(&format!(
        "raw iceoryx2 ping-pong, 2 processes, {}-byte payload; one hop = round trip / 2\n",
        std::mem::size_of::<Payload>()
    ));
    table.push_str(&format!(
        "{:<8} {:>11}  {:>9} {:>9} {:>9} {:>9} {:>9}\n",
        "wait", "round trips", "p50 µs", "p90 µs", "p99 µs", "p99.9 µs", "max µs"
    ));
    table.push_str(&format!("{:<8} {:>11} ", opts.wait.name(), rtt.len()));
    for (_, v) in hop {
        table.push_str(&format!(" {v:>9.2}"));
    }
    table.push('\n');
    let _ = std::io::stdout().lock().write_all(table.as_bytes());

    if let Some(path) = &opts.json {
        let obj = |q: [(&'static str, f64); 5]| {
            serde_json::Value::Object(
                q.iter()
                    .map(|(k, v)| (k.to_string(), serde_json::json!(v)))
                    .collect(),
            )
        };
        let doc = serde_json::json!({
            "wait": opts.wait.name(),
            "round_trips": rtt.len(),
            "hop_us": obj(hop),
            "rtt_us": obj(quantiles(rtt, 1.0)),
        });
        let text = serde_json::to_string_pretty(&doc).map_err(|e| format!("json: {e}"))?;
        std::fs::write(path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(())
}
