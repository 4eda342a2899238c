//! Process faults on the processes transport (issue 12): the launcher
//! signals a node's OS process as a fault would stop it.
//!
//! - `process[NAME]:freeze@S..E`: SIGSTOP once the run has reached tick S
//!   (the observer has seen it), SIGCONT E − S seconds of *wall* time later;
//!   without an end, never.
//! - `process[NAME]:kill@S`: SIGKILL once the run has reached tick S.
//!
//! In lockstep nothing moves while a process is stopped (every tick waits
//! for every node), so a freeze shorter than the heartbeat timeouts changes
//! no bit of the run, and a longer one ends it naming the process (the
//! supervisor's watchdog, or the launcher's own watch for the supervisor).
//! A killed process ends the run at once: the launcher sees it die. In real
//! time the rest of the loop goes on meanwhile, as it would on hardware, and
//! the nodes after a frozen one catch up on its backlog (docs/runtime.md).
//! The tick a signal lands on is the scheduler's: the processes run ahead
//! of the observer by a few ticks at most. A freeze still on at the run's
//! last tick ends there.
//!
//! Lost messages (`message[TOPIC]`) are played in one thread only.
//!
//! What it must never do: signal a process that is not one of this run's
//! children, or one already reaped (its pid may have been reused).

use std::time::{Duration, Instant};

use anyhow::bail;
use plant::{FaultFile, FaultKind, FaultTarget};
use runtime::crew::Crew;

/// What is done to the process.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Action {
    /// SIGSTOP, then SIGCONT after this long (never if `None`).
    Freeze(Option<Duration>),
    Kill,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    Waiting,
    /// Stopped at this instant, to continue then.
    Stopped(Instant),
    Done,
}

#[derive(Debug, Clone)]
struct Injection {
    /// Index in the crew (the order of `msgs::PROCESSES`).
    member: usize,
    at_tick: u64,
    action: Action,
    state: State,
}

/// The process faults of a run, played by signals.
#[derive(Debug, Clone, Default)]
pub(crate) struct Injections {
    list: Vec<Injection>,
}

impl Injections {
    /// The process faults of `faults` at `rate_hz`; message faults are an
    /// error (they are played in one thread).
    pub(crate) fn new(faults: &[FaultFile], rate_hz: f64) -> anyhow::Result<Injections> {
        let tick_at = |t: f64| (t * rate_hz).round().max(0.0) as u64;
        let mut list = Vec::new();
        for f in faults {
            match FaultTarget::parse(&f.target) {
                Ok(FaultTarget::Process(member)) => {
                    let action = match f.kind {
                        FaultKind::Kill => Action::Kill,
                        _ => Action::Freeze(
                            f.end_s
                                .map(|e| Duration::from_secs_f64((e - f.start_s).max(0.0))),
                        ),
                    };
                    list.push(Injection {
                        member,
                        at_tick: tick_at(f.start_s),
                        action,
                        state: State::Waiting,
                    });
                }
                Ok(FaultTarget::Message(topic)) => bail!(
                    "fault {}: message faults are played in one thread, on ticks \
                     (--transport in-process)",
                    FaultTarget::Message(topic)
                ),
                _ => {}
            }
        }
        Ok(Injections { list })
    }

    /// Signal what is due now that the run has reached `tick`.
    pub(crate) fn act(&mut self, crew: &mut Crew, tick: u64) {
        let now = Instant::now();
        for inj in &mut self.list {
            let next = match (inj.state, inj.action) {
                (State::Waiting, _) if tick < inj.at_tick => continue,
                (State::Waiting, Action::Kill) => {
                    signal(crew, inj.member, libc::SIGKILL);
                    State::Done
                }
                (State::Waiting, Action::Freeze(_)) => {
                    signal(crew, inj.member, libc::SIGSTOP);
                    State::Stopped(now)
                }
                (State::Stopped(since), Action::Freeze(Some(d))) if now >= since + d => {
                    signal(crew, inj.member, libc::SIGCONT);
                    State::Done
                }
                _ => continue,
            };
            inj.state = next;
        }
    }

    /// Let every process still stopped go on (before the crew stops them).
    pub(crate) fn release(&mut self, crew: &mut Crew) {
        for inj in &mut self.list {
            if let State::Stopped(_) = inj.state {
                signal(crew, inj.member, libc::SIGCONT);
                inj.state = State::Done;
            }
        }
    }
}

/// `sig` to crew member `member`, unless it has ended (and may be reaped).
fn signal(crew: &mut Crew, member: usize, sig: libc::c_int) {
    let Some(m) = crew.members_mut().get_mut(member) else {
        return;
    };
    if m.exited().is_some() {
        return;
    }
    // SAFETY: kill(2) on the pid of a child we spawned and have not reaped
    // (`exited` is None: not waited for).
    unsafe { libc::kill(m.child.id() as libc::pid_t, sig) };
}
