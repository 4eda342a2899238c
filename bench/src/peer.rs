//! The peer: echo every ping as a pong until told to stop. It ends on a
//! `stop` line or when its stdin closes (the parent died, even by SIGKILL;
//! it then removes what the dead parent left behind), so it never outlives
//! the parent.

use std::io::{BufRead, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use runtime::ipc::{install_signal_handlers, signalled, RunId, Wait};

use crate::ports::{Halt, Ports};
use crate::{PING, PONG};

/// How long a peer whose parent died waits for the parent's node to show as
/// dead before it gives up removing the run's files.
const ORPHAN_CLEANUP: Duration = Duration::from_millis(500);

pub fn peer_main(run: &RunId, wait: Wait) -> Result<(), String> {
    install_signal_handlers();
    // Belt and braces: should the parent die, SIGTERM us (which we turn into a
    // clean stop) even if our stdin somehow stayed open.
    #[cfg(target_os = "linux")]
    // SAFETY: prctl(PR_SET_PDEATHSIG) only sets a flag of this process.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
    }
    let stop = Arc::new(AtomicBool::new(false));
    let told_to_stop = Arc::new(AtomicBool::new(false));
    {
        let (stop, told_to_stop) = (stop.clone(), told_to_stop.clone());
        std::thread::Builder::new()
            .name("stdin".into())
            .spawn(move || {
                for line in std::io::stdin().lock().lines() {
                    match line {
                        Ok(l) if l.trim() == "stop" => {
                            told_to_stop.store(true, Ordering::SeqCst);
                            break;
                        }
                        Ok(_) => {}
                        Err(_) => break,
                    }
                }
                // Told to stop, or the parent is gone.
                stop.store(true, Ordering::SeqCst);
            })
            .map_err(|e| format!("watching stdin: {e}"))?;
    }
    // Our node and ports are gone when this returns.
    let echoed = echo(run, wait, &stop);
    if !told_to_stop.load(Ordering::SeqCst) {
        clean_up_after_parent(run, &told_to_stop);
    }
    echoed
}

/// Open the ports, say `ready`, echo every ping until told to stop.
fn echo(run: &RunId, wait: Wait, stop: &AtomicBool) -> Result<(), String> {
    let ports = Ports::open(run, "pingpong-peer", wait, PONG, PING)?;
    {
        let mut out = std::io::stdout().lock();
        if writeln!(out, "ready").and_then(|_| out.flush()).is_err() {
            return Ok(()); // the parent is gone
        }
    }
    let housekeeping = || {
        if stop.load(Ordering::Relaxed) || signalled() {
            Err(Halt::Stop)
        } else {
            Ok(())
        }
    };
    loop {
        match ports.recv(housekeeping) {
            Ok(msg) => {
                ports.send(msg)?;
                if stop.load(Ordering::Relaxed) || signalled() {
                    return Ok(());
                }
            }
            Err(Halt::Stop) => return Ok(()),
            Err(Halt::Fail(e)) => return Err(e),
        }
    }
}

/// The parent died without cleaning up: once its node shows as dead and ours
/// is gone, remove what the run left (its files and the domain's counter).
fn clean_up_after_parent(run: &RunId, told_to_stop: &AtomicBool) {
    let deadline = Instant::now() + ORPHAN_CLEANUP;
    loop {
        // Removes the dead nodes' resources and counts those left.
        if matches!(run.clean_dead_nodes(), Ok(nodes) if nodes.alive == 0) {
            let _ = run.remove_domain();
            return;
        }
        // Alive means the parent is ending normally (it cleans up) or is
        // still dying.
        if told_to_stop.load(Ordering::SeqCst) || Instant::now() >= deadline {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}
