//! Process faults in the one-thread loop (`process[NAME]:freeze|kill`),
//! played as the processes transport lives them in real time, but on ticks,
//! so that a run with one is the same bits every time (issue 12: a frozen
//! estimator's real-time verdict belonged to the scheduler).
//!
//! - A stopped process neither steps nor publishes.
//! - A node whose first input (the one its process waits for,
//!   `runtime::Ports::INPUTS`) was not published this tick waits too: it
//!   publishes nothing either.
//! - Any other input that was not published is read as the last one that
//!   was (`Process::recv_also`: a deadline miss).
//! - A node that can step again first steps the ticks it missed, oldest
//!   first, on their own messages where the backlog holds them (its inputs'
//!   buffers in real time: `Process::recv_next` reads in order), and
//!   publishes what it made of them for the nodes after it, which catch up
//!   on those in turn; a tick whose first input is not in the backlog is
//!   stepped on the last inputs (`Node::step_missed`, as
//!   `Process::catch_up`). Then the present.
//! - The plant acts on the last coils published; the tick's record holds,
//!   for a topic nobody published, the last message of it (its stamp says
//!   how old).
//! - A process stopped for longer than the heartbeat timeout ends the run,
//!   as the watchdog and the launcher end a processes run.
//! - A lost message (`message[TOPIC]:lost`) is made but never delivered:
//!   for its readers, and in the backlog, the topic is silent that tick.

use std::collections::VecDeque;

use super::{Bus, FromBus, TickRecord, STAGES};
use msgs::per_topic::{LoopMessage, Make, Plain};
use msgs::{Port, Topic};
use plant::{FaultFile, FaultKind, FaultTarget};
use runtime::ports::InputPorts;
use runtime::{CatchUp, DeliveryError, LockstepClock, Node, Ports, Tick};

/// A node's last input and the first tick it has not stepped.
pub(super) struct Held<N: Node> {
    input: Option<N::Input>,
    next: u64,
}

impl<N: Node> Default for Held<N> {
    fn default() -> Self {
        Held {
            input: None,
            next: 0,
        }
    }
}

/// The one-thread loop's process faults and what they leave behind.
pub(super) struct Stalls {
    /// Per stage (the order of `STAGES`): the ticks `[start, end)` its
    /// process is stopped (`end` = `u64::MAX`: killed).
    stops: [Vec<(u64, u64)>; STAGES.len()],
    /// Per `message[TOPIC]:lost` fault: the topic and the ticks `[start,
    /// end)` whose messages of it never arrive.
    pub(super) lost: Vec<(Topic, u64, u64)>,
    /// Ticks of silence after which the run ends.
    timeout_ticks: u64,
    /// The topics nobody published this tick.
    pub(super) silent: Vec<Topic>,
    /// The last tick's record.
    pub(super) last: Option<TickRecord>,
    /// The records of the last ticks, oldest first, with the topics that
    /// were published on each (bit `Topic as u32`): what a node catching up
    /// reads. As deep as a real-time subscriber's buffer
    /// (`runtime::ipc::backlog_depth`).
    pub(super) backlog: VecDeque<(TickRecord, u32)>,
    /// The tick of `backlog`'s first record.
    pub(super) backlog_start: u64,
    backlog_depth: usize,
    /// Per process of `msgs::PROCESSES`, its deadline misses as a real-time
    /// run counts them: a node's ticks not stepped when due and its inputs
    /// read held; the plant's ticks on held coils.
    pub(super) misses: [u64; msgs::PROCESSES.len()],
    pub(super) estimator: Held<estimator::Estimator>,
    pub(super) supervisor: Held<supervisor::Supervisor>,
    pub(super) controller_abs: Held<controller_abs::ControllerAbs>,
    pub(super) controller_rel: Held<controller_rel::ControllerRel>,
    pub(super) allocator: Held<allocator::Allocator>,
}

/// Seconds of silence after which a process is taken for dead: the
/// watchdog's (`runtime::process::HEARTBEAT_TIMEOUT`).
fn timeout_s() -> f64 {
    runtime::process::HEARTBEAT_TIMEOUT.as_secs_f64()
}

impl Stalls {
    /// The process faults of `faults` at `rate_hz`; `None` if there are none
    /// (the loop then runs its plain path).
    pub(super) fn new(faults: &[FaultFile], rate_hz: f64) -> Option<Stalls> {
        let mut stops: [Vec<(u64, u64)>; STAGES.len()] = Default::default();
        let mut lost = Vec::new();
        let tick_at = |t: f64| (t * rate_hz).round().max(0.0) as u64;
        for f in faults {
            let p = match FaultTarget::parse(&f.target) {
                Ok(FaultTarget::Process(p)) => p,
                Ok(FaultTarget::Message(topic)) => {
                    let end = f.end_s.map_or(u64::MAX, tick_at);
                    lost.push((topic, tick_at(f.start_s), end));
                    continue;
                }
                _ => continue,
            };
            let name = msgs::PROCESSES[p];
            let Some(stage) = STAGES.iter().position(|s| s.name() == name) else {
                continue;
            };
            let end = match f.kind {
                FaultKind::Kill => u64::MAX,
                _ => f.end_s.map_or(u64::MAX, tick_at),
            };
            stops[stage].push((tick_at(f.start_s), end));
        }
        if stops.iter().all(Vec::is_empty) && lost.is_empty() {
            return None;
        }
        let timeout_ticks = (timeout_s() * rate_hz).round() as u64;
        let backlog_depth = runtime::ipc::backlog_depth(rate_hz);
        Some(Stalls {
            stops,
            lost,
            timeout_ticks,
            silent: Vec::with_capacity(STAGES.len() + 2),
            last: None,
            backlog: VecDeque::with_capacity(backlog_depth),
            backlog_start: 0,
            backlog_depth,
            misses: [0; msgs::PROCESSES.len()],
            estimator: Held::default(),
            supervisor: Held::default(),
            controller_abs: Held::default(),
            controller_rel: Held::default(),
            allocator: Held::default(),
        })
    }

    /// Whether each stage's process is stopped at tick `k`; an error once
    /// one has been silent past the heartbeat timeout.
    pub(super) fn stopped_at(&self, k: u64) -> Result<[bool; STAGES.len()], DeliveryError> {
        let mut stopped = [false; STAGES.len()];
        for (i, s) in stopped.iter_mut().enumerate() {
            *s = self.stopped(i, k)?;
        }
        Ok(stopped)
    }

    /// Keep tick `k`'s record (`silent`: the topics nobody published) for
    /// the nodes that will catch up on it.
    pub(super) fn keep(&mut self, k: u64, record: TickRecord) {
        let published = !self.silent.iter().fold(0u32, |m, t| m | bit(*t));
        if self.backlog.len() == self.backlog_depth {
            self.backlog.pop_front();
        }
        self.backlog.push_back((record, published));
        self.backlog_start = k + 1 - self.backlog.len() as u64;
        self.last = Some(record);
    }

    fn stopped(&self, stage: usize, k: u64) -> Result<bool, DeliveryError> {
        for &(start, end) in &self.stops[stage] {
            if (start..end).contains(&k) {
                if k - start > self.timeout_ticks {
                    return Err(DeliveryError::Silent {
                        process: STAGES[stage].name(),
                        since: start,
                        tick: k,
                    });
                }
                return Ok(true);
            }
        }
        Ok(false)
    }
}

/// Whether `topic`'s message of tick `k` is lost (`Stalls::lost`).
pub(super) fn is_lost(lost: &[(Topic, u64, u64)], topic: Topic, k: u64) -> bool {
    lost.iter()
        .any(|&(t, start, end)| t == topic && (start..end).contains(&k))
}

/// A topic's bit in a backlog record's mask of published topics.
fn bit(t: Topic) -> u32 {
    1 << t as u32
}

/// The records of the last ticks that a node catching up reads and adds to.
pub(super) struct Backlog<'a> {
    pub(super) records: &'a mut VecDeque<(TickRecord, u32)>,
    /// The tick of the first record.
    pub(super) start: u64,
}

impl Backlog<'_> {
    /// Tick `j`'s record and its mask of published topics, if still kept.
    fn at(&mut self, j: u64) -> Option<&mut (TickRecord, u32)> {
        let i = j.checked_sub(self.start)?;
        self.records.get_mut(usize::try_from(i).ok()?)
    }
}

/// What every node of one tick with process faults shares.
pub(super) struct StallTick<'a> {
    pub(super) bus: &'a mut Bus,
    pub(super) clock: &'a LockstepClock,
    pub(super) tick: Tick,
    /// The topics nobody published this tick, so far.
    pub(super) silent: &'a mut Vec<Topic>,
    pub(super) last: Option<&'a TickRecord>,
    pub(super) backlog: Backlog<'a>,
    /// `Stalls::lost`.
    pub(super) lost: &'a [(Topic, u64, u64)],
}

impl StallTick<'_> {
    /// Step one node by the module's rules: `stopped` whether its own
    /// process is; `misses` its count of deadline misses.
    pub(super) fn step<N>(
        &mut self,
        node: &mut N,
        held: &mut Held<N>,
        stopped: bool,
        misses: &mut u64,
    ) -> Result<(), DeliveryError>
    where
        N: Ports,
        N::Inputs: FromBus,
        N::Output: LoopMessage,
    {
        let k = self.tick.index;
        if stopped || self.silent.contains(&N::INPUTS.first_topic()) {
            self.silent.push(N::OUTPUT.topic);
            *misses += 1;
            return Ok(());
        }
        if N::INPUTS.topics().iter().any(|t| self.silent.contains(t)) {
            *misses += 1;
        }
        for j in held.next..k {
            self.catch_up(node, held, j);
        }
        let input = N::assemble(N::INPUTS.peek_or_last(self.bus, k, self.silent, self.last)?);
        let out = node.step(self.tick, &input);
        if is_lost(self.lost, N::OUTPUT.topic, k) {
            // Made, never delivered: for every reader as if not published.
            self.silent.push(N::OUTPUT.topic);
        } else {
            self.bus.get_mut(N::OUTPUT).publish(out)?;
        }
        held.input = Some(input);
        held.next = k + 1;
        Ok(())
    }
}

impl StallTick<'_> {
    /// Step missed tick `j`: on its own messages if the backlog has the one
    /// the node waits for (what it makes of them goes into the backlog for
    /// the nodes after it), else on the last inputs.
    fn catch_up<N>(&mut self, node: &mut N, held: &mut Held<N>, j: u64)
    where
        N: Ports,
        N::Inputs: FromBus,
        N::Output: LoopMessage,
    {
        let tick = self.clock.tick(j);
        let backlog = match N::CATCH_UP {
            CatchUp::Backlog => self.backlog.at(j),
            CatchUp::Newest => None,
        };
        match backlog {
            Some((record, published)) if *published & bit(N::INPUTS.first_topic()) != 0 => {
                let input = N::assemble(N::INPUTS.read_record(record));
                *record.get_mut(N::OUTPUT) = node.step(tick, &input);
                *published |= bit(N::OUTPUT.topic);
                held.input = Some(input);
            }
            _ => {
                if let Some(input) = &held.input {
                    node.step_missed(tick, input);
                }
            }
        }
    }
}

/// Tick k's record taken off the bus, a silent topic's slot from the last
/// record (a default message before there was one).
pub(super) struct TakeTickOrLast<'a> {
    pub(super) bus: &'a mut Bus,
    pub(super) k: u64,
    pub(super) silent: &'a [Topic],
    pub(super) last: Option<&'a TickRecord>,
}

impl<T: LoopMessage + Default> Make<Plain, T> for TakeTickOrLast<'_> {
    type Error = DeliveryError;
    #[inline]
    fn make(&mut self, port: Port<T>) -> Result<T, DeliveryError> {
        if self.silent.contains(&port.topic) {
            return Ok(self.last.map(|l| *l.get(port)).unwrap_or_default());
        }
        self.bus.get_mut(port).take(self.k)
    }
}

/// The last message of a silent topic, else this tick's.
#[inline]
pub(super) fn or_last<T: LoopMessage + Default>(
    bus: &Bus,
    port: Port<T>,
    k: u64,
    silent: &[Topic],
    last: Option<&TickRecord>,
) -> Result<T, DeliveryError> {
    if silent.contains(&port.topic) {
        return Ok(last.map(|l| *l.get(port)).unwrap_or_default());
    }
    bus.get(port).peek(k)
}
