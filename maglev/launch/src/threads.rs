//! The threads transport: each of the six nodes in its own thread, every topic
//! a bounded crossbeam channel per reader, lockstep by the data flow itself —
//! a node computes tick k once it has received every input of tick k, and
//! checks that each carries k. The same nodes as `sim::ClosedLoop` (built by
//! `sim::Nodes::new`), so the same bits on every tick (test
//! `threads_give_the_same_bits_as_one_thread`). Each loop node is wired by its
//! declared ports (`runtime::Ports`): a channel per (topic, reader), made as
//! the reader subscribes.

use std::convert::Infallible;

use crossbeam_channel::{bounded, Receiver, Sender};
use msgs::per_topic::{Holds, LoopMessage, Make, PerTopic, Plain, TopicMessage};
use msgs::{port, Port, Stamped};
use runtime::ports::InputPorts;
use runtime::{Node, Ports, Tick};

use crate::config::Loaded;
use crate::sim::{Nodes, RunOptions, TickRecord};

/// Messages a node may queue ahead of its slowest reader. Lockstep needs 1;
/// a little slack lets the threads overlap without ever dropping anything
/// (a full channel blocks the sender).
const DEPTH: usize = 4;

fn recv<T: Stamped>(rx: &Receiver<T>, topic: &'static str, k: u64) -> anyhow::Result<T> {
    let m = rx
        .recv()
        .map_err(|_| anyhow::anyhow!("topic {topic}: its publisher stopped before tick {k}"))?;
    if m.tick() != k {
        anyhow::bail!("topic {topic}: expected tick {k}, got tick {}", m.tick());
    }
    Ok(m)
}

fn send<T>(tx: &Sender<T>, m: T, topic: &'static str) -> anyhow::Result<()> {
    tx.send(m)
        .map_err(|_| anyhow::anyhow!("topic {topic}: its reader stopped"))
}

/// The senders of a topic's channels, one per reader.
struct Senders;

impl Holds for Senders {
    type Of<T: TopicMessage> = Vec<Sender<T>>;
}

/// A reader's end of a topic's channel.
struct Receivers;

impl Holds for Receivers {
    type Of<T: TopicMessage> = Receiver<T>;
}

/// Every topic's channels: one per reader, each made when the reader
/// subscribes; the writer then takes the senders of all of them.
type Wires = PerTopic<Senders>;

/// A new reader of `port`.
fn subscribe<T: LoopMessage>(w: &mut Wires, port: Port<T>) -> Receiver<T> {
    let (tx, rx) = bounded(DEPTH);
    w.get_mut(port).push(tx);
    rx
}

/// The senders to every reader of `port`, for its writer.
fn writer<T: LoopMessage>(w: &mut Wires, port: Port<T>) -> Writer<T> {
    Writer {
        topic: port.name(),
        txs: std::mem::take(w.get_mut(port)),
    }
}

/// The observer subscribing to every topic.
struct SubscribeAll<'a>(&'a mut Wires);

impl<T: LoopMessage> Make<Receivers, T> for SubscribeAll<'_> {
    type Error = Infallible;
    fn make(&mut self, port: Port<T>) -> Result<Receiver<T>, Infallible> {
        Ok(subscribe(self.0, port))
    }
}

/// Tick k's message of every topic, received by the observer.
struct RecvTick<'a> {
    rxs: &'a PerTopic<Receivers>,
    k: u64,
}

impl<T: LoopMessage> Make<Plain, T> for RecvTick<'_> {
    type Error = anyhow::Error;
    fn make(&mut self, port: Port<T>) -> anyhow::Result<T> {
        recv(self.rxs.get(port), port.name(), self.k)
    }
}

/// The channels from one topic's writer to each of its readers.
struct Writer<T> {
    topic: &'static str,
    txs: Vec<Sender<T>>,
}

impl<T: Copy> Writer<T> {
    fn send(&self, m: T) -> anyhow::Result<()> {
        self.txs.iter().try_for_each(|tx| send(tx, m, self.topic))
    }
}

/// A node's input channels, one per declared port, and the reading of
/// tick k's messages from them.
trait Channels: InputPorts {
    type Rxs: Send;
    fn subscribe(&self, w: &mut Wires) -> Self::Rxs;
    fn recv(&self, rxs: &Self::Rxs, k: u64) -> anyhow::Result<Self::Msgs>;
}

macro_rules! channels {
    ($($t:ident $i:tt),+) => {
        impl<$($t: LoopMessage),+> Channels for ($(Port<$t>,)+) {
            type Rxs = ($(Receiver<$t>,)+);
            fn subscribe(&self, w: &mut Wires) -> Self::Rxs {
                ($(subscribe(w, self.$i),)+)
            }
            fn recv(&self, rxs: &Self::Rxs, k: u64) -> anyhow::Result<Self::Msgs> {
                Ok(($(recv(&rxs.$i, self.$i.name(), k)?,)+))
            }
        }
    };
}
channels!(A 0);
channels!(A 0, B 1);
channels!(A 0, B 1, C 2);
channels!(A 0, B 1, C 2, D 3);

/// A node of the loop on its thread: wired by its declared ports.
struct NodeThread<N: Ports>
where
    N::Inputs: Channels,
{
    node: N,
    inputs: <N::Inputs as Channels>::Rxs,
    output: Writer<N::Output>,
}

impl<N> NodeThread<N>
where
    N: Ports + Send,
    N::Inputs: Channels,
    N::Output: LoopMessage,
{
    fn wire(node: N, w: &mut Wires) -> Self {
        NodeThread {
            node,
            inputs: N::INPUTS.subscribe(w),
            output: Writer {
                topic: N::OUTPUT.name(),
                txs: Vec::new(),
            },
        }
    }

    /// Once every reader has subscribed: the senders of its output.
    fn connect(&mut self, w: &mut Wires) {
        self.output = writer(w, N::OUTPUT);
    }

    fn run(mut self, ticks: u64, tick: impl Fn(u64) -> Tick) -> anyhow::Result<()> {
        for k in 0..ticks {
            let input = N::assemble(N::INPUTS.recv(&self.inputs, k)?);
            self.output.send(self.node.step(tick(k), &input))?;
        }
        Ok(())
    }
}

/// Run every tick with one thread per node, handing each tick's record to
/// `observe` on the calling thread.
pub fn run_threads(
    cfg: &Loaded,
    opts: RunOptions,
    mut observe: impl FnMut(&TickRecord),
) -> anyhow::Result<()> {
    let Nodes {
        clock,
        mut plant,
        estimator,
        controller_abs,
        controller_rel,
        supervisor,
        allocator,
    } = Nodes::new(cfg, opts)?;
    let ticks = clock.ticks;
    let tick = move |k: u64| -> Tick { clock.tick(k) };

    let mut w = Wires::default();
    let mut est_n = NodeThread::wire(estimator, &mut w);
    let mut sup_n = NodeThread::wire(supervisor, &mut w);
    let mut abs_n = NodeThread::wire(controller_abs, &mut w);
    let mut rel_n = NodeThread::wire(controller_rel, &mut w);
    let mut all_n = NodeThread::wire(allocator, &mut w);
    let coils_rx = subscribe(&mut w, port::COILS);
    // The observer reads every topic too.
    let observer_rxs = PerTopic::<Receivers>::make(&mut SubscribeAll(&mut w));
    est_n.connect(&mut w);
    sup_n.connect(&mut w);
    abs_n.connect(&mut w);
    rel_n.connect(&mut w);
    all_n.connect(&mut w);
    let sensors = writer(&mut w, port::SENSORS);
    let truth = writer(&mut w, port::TRUTH);

    std::thread::scope(|s| -> anyhow::Result<()> {
        let plant_t = s.spawn(move || -> anyhow::Result<()> {
            let first = plant.initial_output();
            sensors.send(first.sensors)?;
            truth.send(first.truth)?;
            for k in 0..ticks {
                let coils = recv(&coils_rx, "coils", k)?;
                let out = plant.step(tick(k), &coils);
                if k + 1 < ticks {
                    sensors.send(out.sensors)?;
                    truth.send(out.truth)?;
                }
            }
            Ok(())
        });
        let est_t = s.spawn(move || est_n.run(ticks, tick));
        let sup_t = s.spawn(move || sup_n.run(ticks, tick));
        let abs_t = s.spawn(move || abs_n.run(ticks, tick));
        let rel_t = s.spawn(move || rel_n.run(ticks, tick));
        let all_t = s.spawn(move || all_n.run(ticks, tick));
        // The observer, on this thread: one record per tick, in tick order.
        let mut observed = Ok(());
        for k in 0..ticks {
            let rec = TickRecord::try_make(&mut RecvTick {
                rxs: &observer_rxs,
                k,
            });
            match rec {
                Ok(r) => observe(&r),
                Err(e) => {
                    observed = Err(e);
                    break;
                }
            }
        }
        // Stop reading so a node blocked on a full channel sees it closed.
        drop(observer_rxs);
        let mut first_error = observed.err();
        for (name, h) in [
            ("plant", plant_t),
            ("estimator", est_t),
            ("supervisor", sup_t),
            ("controller-abs", abs_t),
            ("controller-rel", rel_t),
            ("allocator", all_t),
        ] {
            let r = h
                .join()
                .map_err(|_| anyhow::anyhow!("thread {name} panicked"))
                .and_then(|r| r.map_err(|e| e.context(format!("thread {name}"))));
            if let (Err(e), None) = (r, &first_error) {
                first_error = Some(e);
            }
        }
        match first_error {
            Some(e) => Err(e),
            None => Ok(()),
        }
    })
}
