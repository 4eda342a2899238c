//! The launcher as observer of a run of processes: one subscriber per
//! topic, each tick's record assembled once its coils are in (one wake-up
//! per tick), the children and the supervisor's heartbeat watchdog checked
//! between waits, and every message handed to the recorder.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail};
use msgs::per_topic::{Holds, LoopMessage, Make, PerTopic, TopicMessage, VisitMut};
use msgs::{port, Coils, Health, Heartbeat, Port, Topic, PROCESSES};
use replay::background::IntoAny;
use runtime::crew::Crew;
use runtime::ipc::{self, Housekeeping, In, Ipc, IpcError, RunId, Wait};
use runtime::process::{Clock, HEARTBEAT_TIMEOUT};

use super::faults::Injections;
use crate::record::RunRecorder;
use crate::sim::TickRecord;

/// The message of tick `k` on `input`, once coils[k] is here: in lockstep it
/// must come (a node that died after publishing part of tick k is caught by
/// `hk` while waiting); in real time it may have been dropped (`Stopped`
/// then marks the tick incomplete).
fn fetch<T>(
    input: &mut In<T>,
    k: u64,
    clock: Clock,
    hk: &mut impl Housekeeping,
) -> Result<T, IpcError>
where
    T: runtime::ipc::Message + Copy + std::fmt::Debug + msgs::Stamped + 'static,
{
    match clock {
        Clock::Lockstep => input.recv_tick(k, &mut *hk),
        Clock::Realtime => input.take_tick(k)?.ok_or(IpcError::Stopped),
    }
}

/// A subscriber per topic.
struct Inputs;

impl Holds for Inputs {
    type Of<T: TopicMessage> = In<T>;
}

/// A message type the observer subscribes to on the loop's topics.
trait Tapped: LoopMessage + IntoAny {}
impl<T: LoopMessage + IntoAny> Tapped for T {}

/// The observer's subscribers, one per topic.
pub(super) struct Observer {
    /// The loop's topics.
    inputs: PerTopic<Inputs>,
    /// Real time: what each node step read (replay needs it).
    trace: In<msgs::Trace>,
    health: ipc::LossyIn<Health>,
    heartbeats: ipc::LossyIn<Heartbeat>,
}

/// Hand `r` every message `input` received since the last call, with the
/// publisher's stamp.
fn record_tap<T>(r: &mut RunRecorder, input: &mut In<T>, topic: Topic)
where
    T: runtime::ipc::Message + IntoAny + msgs::Stamped,
{
    input.drain_tap(|m, stamp| {
        let t = r.log_time_ns(m.tick());
        r.record(topic, 0, stamp.seq, t, stamp.sent_mono_ns, m);
    });
}

/// The loop's subscribers opened on a run, each buffering `buffered`.
struct Subscribe<'a> {
    ipc: &'a Ipc,
    buffered: usize,
}

impl<T: Tapped> Make<Inputs, T> for Subscribe<'_> {
    type Error = IpcError;
    fn make(&mut self, port: Port<T>) -> Result<In<T>, IpcError> {
        self.ipc.subscriber_with_buffer(port, self.buffered)
    }
}

/// Every loop subscriber keeps what it receives for the recorder.
struct EnableTap;

impl<T: Tapped> VisitMut<Inputs, T> for EnableTap {
    fn visit_mut(&mut self, _: Port<T>, input: &mut In<T>) {
        input.enable_tap();
    }
}

/// Every loop subscriber hands the recorder what it received.
struct RecordTap<'a>(&'a mut RunRecorder);

impl<T: Tapped> VisitMut<Inputs, T> for RecordTap<'_> {
    fn visit_mut(&mut self, port: Port<T>, input: &mut In<T>) {
        record_tap(self.0, input, port.topic);
    }
}

/// Every loop subscriber receives all it has left (tapped for the
/// recorder): at the end of a real-time run, what came after the last tick
/// observed, such as a supervision the allocator did not wait for.
struct DrainAll(Option<IpcError>);

impl<T: Tapped> VisitMut<Inputs, T> for DrainAll {
    fn visit_mut(&mut self, _: Port<T>, input: &mut In<T>) {
        loop {
            match input.try_recv() {
                Ok(Some(_)) => {}
                Ok(None) => break,
                Err(e) => {
                    self.0.get_or_insert(e);
                    break;
                }
            }
        }
    }
}

/// Tick k's message of every loop topic but the coils, which are in
/// already: the first failure is kept and the rest not read, as a `?` would.
struct FetchTick<'a, H> {
    rec: &'a mut TickRecord,
    k: u64,
    clock: Clock,
    hk: &'a mut H,
    failed: Option<IpcError>,
}

impl<T: Tapped, H: Housekeeping> VisitMut<Inputs, T> for FetchTick<'_, H> {
    fn visit_mut(&mut self, port: Port<T>, input: &mut In<T>) {
        if port.topic == Topic::Coils || self.failed.is_some() {
            return;
        }
        match fetch(input, self.k, self.clock, &mut *self.hk) {
            Ok(m) => *self.rec.get_mut(port) = m,
            Err(e) => self.failed = Some(e),
        }
    }
}

impl Observer {
    fn tap_all(&mut self) {
        self.inputs.each_mut(&mut EnableTap);
        self.trace.enable_tap();
    }

    /// Record what every subscriber received since the last call, and the
    /// heartbeats and health reports drained meanwhile (`k`: the newest tick).
    fn record(
        &mut self,
        r: &mut RunRecorder,
        beats: &mut Vec<(Heartbeat, ipc::Stamp)>,
        health: &mut Vec<(Health, ipc::Stamp)>,
        k: u64,
    ) {
        self.inputs.each_mut(&mut RecordTap(r));
        // Several publishers on one topic: each process's sequence apart.
        self.trace.drain_tap(|m, stamp| {
            let t = r.log_time_ns(m.tick);
            r.record(
                Topic::Trace,
                m.process as usize,
                stamp.seq,
                t,
                stamp.sent_mono_ns,
                m,
            );
        });
        for (b, stamp) in beats.drain(..) {
            // A heartbeat's logical time: how far its process has got.
            let t = r.log_time_ns(b.ticks_done);
            r.record(
                Topic::Heartbeat,
                b.process as usize,
                stamp.seq,
                t,
                stamp.sent_mono_ns,
                &b,
            );
        }
        for (h, stamp) in health.drain(..) {
            let t = r.log_time_ns(k);
            r.record(Topic::Health, 0, stamp.seq, t, stamp.sent_mono_ns, &h);
        }
    }
}

/// The observer's marker that a real-time run is over.
#[derive(Debug)]
struct RunEnded;

impl std::fmt::Display for RunEnded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the run ended")
    }
}

impl std::error::Error for RunEnded {}

/// What the observer keeps between waits: the newest heartbeat of each
/// process, and (when recording) the heartbeats and health reports drained
/// since the last tick.
struct Watch {
    clock: Clock,
    recording: bool,
    last_health: Instant,
    newest_beat: [Option<Heartbeat>; PROCESSES.len()],
    beats_seen: Vec<(Heartbeat, ipc::Stamp)>,
    health_seen: Vec<(Health, ipc::Stamp)>,
    /// Real time: when the plant was seen to have finished.
    plant_done: Option<Instant>,
    /// When each process was last heard of (its heartbeat), or the watch
    /// began; whether it said it finished.
    last_heard: [Instant; PROCESSES.len()],
    finished: [bool; PROCESSES.len()],
}

/// The launcher's own watch over every process's heartbeat (issue 12): the
/// supervisor's watchdog reports a silent process after
/// [`HEARTBEAT_TIMEOUT`], but nothing watched the supervisor itself, so a
/// frozen supervisor hung the whole run. Twice the supervisor's timeout, so
/// that its report, which names the process first, comes first.
pub const LAUNCHER_SILENCE: Duration = Duration::from_secs(2 * HEARTBEAT_TIMEOUT.as_secs());

impl Watch {
    /// Between two waits: Ctrl-C, a child that died, a silent process the
    /// supervisor's watchdog names; the heartbeats; in real time, the end of
    /// the run once the plant is done and the loop has gone quiet.
    fn between_waits(
        &mut self,
        crew: &mut Crew,
        health: &mut ipc::LossyIn<Health>,
        beats: &mut ipc::LossyIn<Heartbeat>,
    ) -> anyhow::Result<()> {
        if ipc::signalled() {
            bail!("interrupted");
        }
        crew.check(false)?;
        if self.last_health.elapsed() >= Duration::from_millis(50) {
            self.last_health = Instant::now();
            self.check_health(health)?;
        }
        self.drain_beats(beats)?;
        self.check_silence()?;
        if self.clock == Clock::Realtime && crew.members()[0].status.is_some() {
            let since = *self.plant_done.get_or_insert_with(Instant::now);
            if since.elapsed() > Duration::from_millis(300) {
                bail!(RunEnded);
            }
        }
        Ok(())
    }

    fn check_health(&mut self, health: &mut ipc::LossyIn<Health>) -> anyhow::Result<()> {
        let mut silent = 0u32;
        let mut longest = 0u32;
        let recording = self.recording;
        let seen = &mut self.health_seen;
        health.drain_stamped(|h, stamp| {
            silent = h.silent_mask;
            longest = h.longest_silence_ms;
            if recording {
                seen.push((h, stamp));
            }
        })?;
        if silent != 0 {
            let names: Vec<&str> = PROCESSES
                .iter()
                .enumerate()
                .filter(|(i, _)| silent & (1 << i) != 0)
                .map(|(_, n)| *n)
                .collect();
            bail!(
                "the supervisor reports no heartbeat from {} for {:.1} s",
                names.join(", "),
                longest as f64 / 1000.0
            );
        }
        Ok(())
    }

    /// A process not heard of for [`LAUNCHER_SILENCE`] that has not
    /// finished ends the run, whichever it is.
    fn check_silence(&self) -> anyhow::Result<()> {
        let silent = (0..PROCESSES.len())
            .filter(|&i| !self.finished[i])
            .map(|i| (i, self.last_heard[i].elapsed()))
            .filter(|&(_, quiet)| quiet > LAUNCHER_SILENCE)
            .max_by_key(|&(_, quiet)| quiet);
        if let Some((i, quiet)) = silent {
            bail!(
                "no heartbeat from {} for {:.1} s (the launcher's watch): frozen or stalled",
                PROCESSES[i],
                quiet.as_secs_f64()
            );
        }
        Ok(())
    }

    fn drain_beats(&mut self, beats: &mut ipc::LossyIn<Heartbeat>) -> Result<(), IpcError> {
        let recording = self.recording;
        let now = Instant::now();
        let (newest, seen) = (&mut self.newest_beat, &mut self.beats_seen);
        let (heard, finished) = (&mut self.last_heard, &mut self.finished);
        beats.drain_stamped(|b, stamp| {
            if let Some(slot) = newest.get_mut(b.process as usize) {
                *slot = Some(b);
                heard[b.process as usize] = now;
                finished[b.process as usize] |= b.finished != 0;
            }
            if recording {
                seen.push((b, stamp));
            }
        })
    }
}

/// What the observer saw of a run: per process its deadline misses, the
/// plant's overflows, the ticks that came incomplete.
pub(super) struct Observed {
    pub deadline_misses: Vec<(&'static str, u64)>,
    pub overflows: u64,
    pub incomplete_ticks: u64,
}

impl Observer {
    /// The observer's subscribers on run `run`; it always blocks, whatever
    /// the nodes do: it is not in the loop.
    pub(super) fn open(run: &RunId, rate_hz: f64, recording: bool) -> Result<Observer, IpcError> {
        let stop = Arc::new(AtomicBool::new(false));
        let mut ipc = Ipc::new(run, "launcher", Wait::Block, stop)?;
        ipc.set_rate(rate_hz);
        // At least a node's backlog: what a node publishes catching up
        // after a stall comes in a burst, and the recorder keeps it all.
        let buffered = ipc.max_buffer();
        let mut obs = Observer {
            inputs: PerTopic::try_make(&mut Subscribe {
                ipc: &ipc,
                buffered,
            })?,
            trace: ipc.subscriber_with_buffer(port::TRACE, buffered)?,
            health: ipc.lossy_subscriber(port::HEALTH)?,
            heartbeats: ipc.lossy_subscriber(port::HEARTBEAT)?,
        };
        if recording {
            obs.tap_all();
        }
        Ok(obs)
    }

    /// Tick k's messages other than the coils; `None` in real time when one
    /// was dropped on its way.
    fn tick_record(
        &mut self,
        k: u64,
        coils: Coils,
        clock: Clock,
        hk: &mut impl Housekeeping,
    ) -> Result<TickRecord, IpcError> {
        let mut rec = TickRecord {
            coils,
            ..TickRecord::default()
        };
        let mut each = FetchTick {
            rec: &mut rec,
            k,
            clock,
            hk,
            failed: None,
        };
        self.inputs.each_mut(&mut each);
        match each.failed {
            Some(e) => Err(e),
            None => Ok(rec),
        }
    }

    /// Observe every tick of the run, handing each whole tick's record to
    /// `observe` and every message to `recorder`; then wait for the
    /// children to end.
    pub(super) fn observe_run(
        &mut self,
        crew: &mut Crew,
        ticks: u64,
        clock: Clock,
        mut recorder: Option<&mut RunRecorder>,
        injections: &mut Injections,
        mut observe: impl FnMut(&TickRecord),
    ) -> anyhow::Result<Observed> {
        let mut watch = Watch {
            clock,
            recording: recorder.is_some(),
            last_health: Instant::now(),
            newest_beat: [None; PROCESSES.len()],
            beats_seen: Vec::new(),
            health_seen: Vec::new(),
            plant_done: None,
            last_heard: [Instant::now(); PROCESSES.len()],
            finished: [false; PROCESSES.len()],
        };
        let mut incomplete_ticks = 0u64;
        let mut k = 0u64;
        while k < ticks {
            injections.act(crew, k);
            let mut failure: Option<anyhow::Error> = None;
            let (coils_in, health, beats) = (
                &mut self.inputs.coils,
                &mut self.health,
                &mut self.heartbeats,
            );
            let wait_tick = || {
                injections.act(crew, k);
                watch.between_waits(crew, health, beats).map_err(|e| {
                    failure = Some(e);
                    IpcError::Stopped
                })
            };
            // coils[k] is the last message of tick k: wait for it first and the
            // others are there already (one wake-up per tick, not seven).
            let waited = match clock {
                Clock::Lockstep => coils_in.recv_tick(k, wait_tick),
                Clock::Realtime => coils_in.recv_at_least(k, wait_tick),
            };
            let coils = match waited {
                Ok(c) => c,
                Err(e) => match failure.take() {
                    Some(f) if f.is::<RunEnded>() => break,
                    Some(f) => return Err(f),
                    None => return Err(anyhow!(e)),
                },
            };
            // Real time: ticks whose coils never came (the loop skipped them).
            incomplete_ticks += coils.tick - k;
            k = coils.tick;
            let mut died: Option<anyhow::Error> = None;
            let mut alive = || {
                let checked = match ipc::signalled() {
                    true => Err(anyhow!("interrupted")),
                    false => crew.check(false).map_err(anyhow::Error::from),
                };
                checked.map_err(|e| {
                    died = Some(e);
                    IpcError::Stopped
                })
            };
            let rec = self.tick_record(k, coils, clock, &mut alive);
            if let Some(e) = died {
                return Err(e);
            }
            // Traces are read whether recorded or not: a full reader would make
            // the nodes count overflows.
            while self.trace.try_recv()?.is_some() {}
            if let Some(r) = recorder.as_deref_mut() {
                self.record(r, &mut watch.beats_seen, &mut watch.health_seen, k);
            }
            match rec {
                Ok(r) => observe(&r),
                Err(IpcError::Stopped) => incomplete_ticks += 1,
                Err(e) => return Err(anyhow!(e)),
            }
            k += 1;
        }
        // A freeze still on at the last tick ends with it.
        injections.release(crew);
        self.wind_down(crew, &mut watch, ticks, recorder)?;
        Ok(Observed {
            deadline_misses: PROCESSES
                .iter()
                .zip(&watch.newest_beat)
                .map(|(n, b)| (*n, b.map(|b| b.deadline_misses).unwrap_or(0)))
                .collect(),
            overflows: watch
                .newest_beat
                .iter()
                .flatten()
                .map(|b| b.overflows)
                .sum(),
            incomplete_ticks,
        })
    }

    /// Every tick observed: the children end on their own (in real time, a
    /// node still waiting for a tick the plant dropped is told to stop); what
    /// came after the last tick observed (real time: late messages) is
    /// recorded.
    fn wind_down(
        &mut self,
        crew: &mut Crew,
        watch: &mut Watch,
        ticks: u64,
        recorder: Option<&mut RunRecorder>,
    ) -> anyhow::Result<()> {
        let grace = match watch.clock {
            Clock::Lockstep => Duration::from_secs(5),
            Clock::Realtime => Duration::from_secs(1),
        };
        let deadline = Instant::now() + grace;
        while !crew.all_exited() {
            if Instant::now() > deadline {
                if watch.clock == Clock::Lockstep {
                    bail!("the processes did not end within 5 s of the last tick");
                }
                crew.stop_all(Duration::from_millis(600));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        crew.check(false)?;
        watch.drain_beats(&mut self.heartbeats)?;
        while self.trace.try_recv()?.is_some() {}
        let mut drain = DrainAll(None);
        self.inputs.each_mut(&mut drain);
        if let Some(e) = drain.0 {
            return Err(e.into());
        }
        if let Some(r) = recorder {
            self.record(
                r,
                &mut watch.beats_seen,
                &mut watch.health_seen,
                ticks.saturating_sub(1),
            );
        }
        Ok(())
    }
}
