//! The child processes of a run ([`Crew`]): each started with stdin and
//! stdout piped, its stdout lines gathered with the others' on one channel
//! ([`Crew::next_line`]), watched for an early end ([`Crew::check`]), and
//! stopped — a `stop` line on stdin (which also closes it), then SIGTERM,
//! then SIGKILL ([`Crew::stop_all`]) — and reaped. However the run ends
//! (success, error, Ctrl-C, a panic), dropping the crew stops whatever still
//! runs, removes what the run's dead processes left in iceoryx2 (and the
//! run's domain once every child has ended), and deletes the run's
//! directory (its spec files); [`Crew::close`] does the same and says what
//! went wrong.
//!
//! Used by the ping-pong baseline (`maglev-pingpong`) for its peer, and made
//! for the launcher's six node processes. Declare the crew before the run's
//! own iceoryx2 ports, so that it is dropped after them: the run's domain
//! may only go once no process of the run is left.
//!
//! What it must never do: leave a child running or unreaped, or remove
//! anything of another run.

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant};

use crate::ipc::{IpcError, RunId};

/// How long [`Crew::stop_all`] gives the children when the crew is dropped
/// or closed (unless [`Crew::with_grace`] says otherwise): half for `stop`,
/// half for SIGTERM.
pub const STOP_GRACE: Duration = Duration::from_millis(600);

/// What a member wrote on its stdout: its index in the crew and a line, or
/// `None` once its stdout has closed (it is ending).
pub type Line = (usize, Option<String>);

/// One child process of a run and what we hold of it.
#[derive(Debug)]
pub struct Member {
    pub name: String,
    pub child: Child,
    /// Its stdin, open until it is told to stop or killed (a node process
    /// stops when its stdin closes).
    pub stdin: Option<ChildStdin>,
    /// How it ended, once reaped.
    pub status: Option<ExitStatus>,
    /// The signal it took to end it, if a `stop` was not enough.
    pub forced: Option<Forced>,
}

/// The signal [`Crew::stop_all`] or [`Member::kill`] had to send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Forced {
    Terminated,
    Killed,
}

impl std::fmt::Display for Forced {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Forced::Terminated => "SIGTERM",
            Forced::Killed => "SIGKILL",
        })
    }
}

impl Member {
    /// Its exit status, if it has ended (reaping it then).
    pub fn exited(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            self.status = self.child.try_wait().ok().flatten();
        }
        self.status
    }

    /// Its exit status, if it ends within `timeout`.
    pub fn exited_within(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(s) = self.exited() {
                return Some(s);
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Write `line` and a newline on its stdin (nothing once that is closed).
    pub fn say(&mut self, line: &str) -> std::io::Result<()> {
        match &mut self.stdin {
            Some(s) => s
                .write_all(format!("{line}\n").as_bytes())
                .and_then(|_| s.flush()),
            None => Ok(()),
        }
    }

    /// End it now (it misbehaves): close its stdin, SIGKILL it if it still
    /// runs, reap it.
    pub fn kill(&mut self) {
        self.stdin = None;
        if self.exited().is_none() {
            let _ = self.child.kill();
            self.forced = Some(Forced::Killed);
            self.status = self.child.wait().ok();
        }
    }

    /// SIGTERM, if it still runs.
    fn terminate(&mut self) {
        if self.exited().is_none() {
            // SAFETY: kill(2) on a pid we spawned and have not reaped.
            unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM) };
            self.forced = Some(Forced::Terminated);
        }
    }
}

/// A member that ended, badly or (for [`Crew::check`] with `any`) at all.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("process {name} ended with {}", describe_status(*.status))]
pub struct Ended {
    pub name: String,
    pub status: ExitStatus,
}

/// What [`Crew::close`] could not clean up.
#[derive(Debug, thiserror::Error)]
pub enum CrewError {
    #[error("cleaning up run {run}: {source}")]
    Cleanup { run: RunId, source: IpcError },
    #[error("removing {}: {source}", dir.display())]
    RemoveDir {
        dir: PathBuf,
        source: std::io::Error,
    },
}

/// Describe an exit status: the code, or the signal by name.
pub fn describe_status(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    if let Some(code) = status.code() {
        return format!("exit status {code}");
    }
    match status.signal() {
        Some(sig) => {
            let name = match sig {
                libc::SIGKILL => " (SIGKILL)",
                libc::SIGTERM => " (SIGTERM)",
                libc::SIGINT => " (SIGINT)",
                libc::SIGSEGV => " (SIGSEGV)",
                libc::SIGABRT => " (SIGABRT)",
                libc::SIGBUS => " (SIGBUS)",
                _ => "",
            };
            format!("signal {sig}{name}")
        }
        None => format!("{status}"),
    }
}

/// The children of one run. Dropping it stops whatever still runs and
/// removes what the run left behind, whatever way the run ended.
pub struct Crew {
    run: RunId,
    dir: Option<PathBuf>,
    members: Vec<Member>,
    grace: Duration,
    lines_tx: Sender<Line>,
    lines: Receiver<Line>,
    closed: bool,
}

impl Crew {
    /// The crew of run `run`, with no member yet.
    pub fn new(run: RunId) -> Crew {
        let (lines_tx, lines) = mpsc::channel();
        Crew {
            run,
            dir: None,
            members: Vec::new(),
            grace: STOP_GRACE,
            lines_tx,
            lines,
            closed: false,
        }
    }

    /// Remove `dir` (the run's directory: spec files, reports) at the end.
    pub fn with_dir(mut self, dir: PathBuf) -> Crew {
        self.dir = Some(dir);
        self
    }

    /// How long the children get to stop when the crew is closed or dropped.
    pub fn with_grace(mut self, grace: Duration) -> Crew {
        self.grace = grace;
        self
    }

    pub fn run(&self) -> &RunId {
        &self.run
    }

    /// Start `command` as member `name`, with stdin and stdout piped (stderr
    /// as `command` says), and a thread that sends its stdout lines to
    /// [`Crew::next_line`]. Returns its index.
    pub fn spawn(&mut self, name: &str, command: &mut Command) -> std::io::Result<usize> {
        let mut child = command
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()?;
        let index = self.members.len();
        let stdout = child.stdout.take();
        self.members.push(Member {
            name: name.to_string(),
            stdin: child.stdin.take(),
            child,
            status: None,
            forced: None,
        });
        let Some(stdout) = stdout else {
            return Ok(index);
        };
        let tx = self.lines_tx.clone();
        let reader = std::thread::Builder::new()
            .name(format!("{name}-stdout"))
            .spawn(move || {
                for line in BufReader::new(stdout).lines() {
                    match line {
                        Ok(l) => {
                            let _ = tx.send((index, Some(l)));
                        }
                        Err(_) => break,
                    }
                }
                let _ = tx.send((index, None));
            });
        if let Err(e) = reader {
            self.members[index].kill();
            return Err(e);
        }
        Ok(index)
    }

    pub fn members(&self) -> &[Member] {
        &self.members
    }

    pub fn members_mut(&mut self) -> &mut [Member] {
        &mut self.members
    }

    /// The next line any member wrote on its stdout, waiting at most
    /// `timeout` (`Timeout` then; never `Disconnected` while the crew lives).
    pub fn next_line(&self, timeout: Duration) -> Result<Line, RecvTimeoutError> {
        self.lines.recv_timeout(timeout)
    }

    /// The first member that ended badly, or (if `any`) ended at all.
    pub fn check(&mut self, any: bool) -> Result<(), Ended> {
        for m in &mut self.members {
            if let Some(status) = m.exited() {
                if !status.success() || any {
                    return Err(Ended {
                        name: m.name.clone(),
                        status,
                    });
                }
            }
        }
        Ok(())
    }

    /// Whether every member has ended (and been reaped).
    pub fn all_exited(&mut self) -> bool {
        self.members.iter_mut().all(|m| m.exited().is_some())
    }

    /// Stop every member still running: `stop` on stdin (closing it), then
    /// SIGTERM after `grace / 2`, then SIGKILL after as long again; reap
    /// them all. [`Member::forced`] says which took a signal.
    pub fn stop_all(&mut self, grace: Duration) {
        for m in &mut self.members {
            if let Some(mut s) = m.stdin.take() {
                let _ = s.write_all(b"stop\n");
            }
        }
        self.wait_all(grace / 2);
        self.members.iter_mut().for_each(Member::terminate);
        self.wait_all(grace / 2);
        self.members.iter_mut().for_each(Member::kill);
    }

    /// Wait until every member has ended or `timeout` has passed.
    fn wait_all(&mut self, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline && !self.all_exited() {
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Stop every member (within the crew's grace), remove what the run's
    /// dead processes left in iceoryx2 and, once every member has ended,
    /// the run's domain; remove the run's directory. The first failure.
    pub fn close(mut self) -> Result<(), CrewError> {
        self.tidy()
    }

    fn tidy(&mut self) -> Result<(), CrewError> {
        self.closed = true;
        self.stop_all(self.grace);
        let cleanup = |source| CrewError::Cleanup {
            run: self.run.clone(),
            source,
        };
        let mut outcome = self.run.remove_stale_resources().map(|_| ());
        if self.members.iter().all(|m| m.status.is_some()) {
            outcome = outcome.and(self.run.remove_domain());
        }
        let cleaned = outcome.map_err(cleanup);
        let removed = match &self.dir {
            Some(dir) if dir.exists() => {
                std::fs::remove_dir_all(dir).map_err(|source| CrewError::RemoveDir {
                    dir: dir.clone(),
                    source,
                })
            }
            _ => Ok(()),
        };
        cleaned.and(removed)
    }
}

impl Drop for Crew {
    fn drop(&mut self) {
        if !self.closed {
            let _ = self.tidy();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sh(script: &str) -> Command {
        let mut c = Command::new("sh");
        c.args(["-c", script]);
        c
    }

    /// The next line any member wrote.
    fn line(crew: &Crew) -> Line {
        crew.next_line(Duration::from_secs(60))
            .expect("a line within a minute")
    }

    #[test]
    fn a_member_that_reads_stdin_stops_when_asked() {
        let mut crew = Crew::new(RunId::fresh());
        let i = crew.spawn("echo", &mut sh("echo ready; cat")).unwrap();
        assert_eq!(line(&crew), (i, Some("ready".to_string())));
        crew.members_mut()[i].say("hello").unwrap();
        assert_eq!(line(&crew), (i, Some("hello".to_string())));
        assert!(crew.check(false).is_ok());
        crew.stop_all(Duration::from_secs(120));
        let m = &crew.members()[i];
        assert_eq!(m.forced, None);
        assert!(m.status.is_some_and(|s| s.success()));
        // `cat` echoed the `stop` line, then its stdin closed.
        assert_eq!(line(&crew), (i, Some("stop".to_string())));
        assert_eq!(line(&crew), (i, None));
        assert!(crew.check(true).is_err());
    }

    #[test]
    fn a_member_deaf_to_stop_is_terminated_then_killed() {
        let mut crew = Crew::new(RunId::fresh());
        let deaf = crew
            .spawn("deaf", &mut sh("echo up; exec sleep 600"))
            .unwrap();
        let stubborn = crew
            .spawn("stubborn", &mut sh("trap '' TERM; echo up; exec sleep 600"))
            .unwrap();
        // Both are past their set-up (the trap is in place) once they said `up`.
        let mut up = [false; 2];
        while !up.iter().all(|u| *u) {
            if let (i, Some(l)) = line(&crew) {
                up[i] |= l == "up";
            }
        }
        crew.stop_all(Duration::from_millis(200));
        let (deaf, stubborn) = (&crew.members()[deaf], &crew.members()[stubborn]);
        assert_eq!(deaf.forced, Some(Forced::Terminated));
        assert_eq!(
            deaf.status.map(describe_status).as_deref(),
            Some("signal 15 (SIGTERM)")
        );
        assert_eq!(stubborn.forced, Some(Forced::Killed));
        assert_eq!(
            stubborn.status.map(describe_status).as_deref(),
            Some("signal 9 (SIGKILL)")
        );
    }

    #[test]
    fn check_names_the_member_that_failed() {
        let mut crew = Crew::new(RunId::fresh());
        let i = crew.spawn("failing", &mut sh("exit 3")).unwrap();
        assert_eq!(line(&crew), (i, None));
        crew.members_mut()[i].exited_within(Duration::from_secs(60));
        let e = crew.check(false).unwrap_err();
        assert_eq!(e.to_string(), "process failing ended with exit status 3");
    }

    #[test]
    fn dropping_the_crew_ends_its_members_and_removes_its_directory() {
        let dir = std::env::temp_dir().join(format!("runtime-crew-test-{}", RunId::fresh()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("spec.json"), "{}").unwrap();
        let pid;
        {
            let mut crew = Crew::new(RunId::fresh())
                .with_dir(dir.clone())
                .with_grace(Duration::from_millis(100));
            let i = crew.spawn("sleeper", &mut sh("exec sleep 600")).unwrap();
            pid = crew.members()[i].child.id();
        }
        assert!(!dir.exists());
        // SAFETY: signal 0 only asks whether the process exists.
        let alive = unsafe { libc::kill(pid as libc::pid_t, 0) } == 0;
        assert!(!alive, "the member outlived its crew");
    }

    #[test]
    fn close_reports_a_clean_end() {
        let mut crew = Crew::new(RunId::fresh());
        crew.spawn("quick", &mut sh("true")).unwrap();
        assert!(crew.close().is_ok());
    }
}
