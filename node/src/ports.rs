//! What a node reads and writes, declared once in the node's crate
//! ([`Ports`]): its input ports in the order its process reads them, how its
//! input is assembled from their messages, and its output port. The node
//! processes are one generic loop over that declaration
//! (`runtime::process::run_node`), and the one-thread and threads transports
//! find their mailboxes and channels by it.

use msgs::{Port, Stamped, Topic};

use crate::Node;

/// A node's ports. `Inputs` is a tuple of [`Port`]s in the order the node's
/// process reads them: the first is the one it waits for (the last of them
/// to be published in a tick, so that the others are there already), and
/// the order is the order of the input ticks in its real-time trace.
pub trait Ports: Node {
    type Inputs: InputPorts;
    /// The input ports, in read order.
    const INPUTS: Self::Inputs;
    /// The port its output goes to.
    const OUTPUT: Port<Self::Output>;
    /// How its process steps the ticks it missed, once it can step again.
    const CATCH_UP: CatchUp = CatchUp::Backlog;

    /// The node's input from one message of each input port, in read order.
    fn assemble(msgs: <Self::Inputs as InputPorts>::Msgs) -> Self::Input;
}

/// How a node steps the ticks it missed while its process, or one it waits
/// for, was stopped (real time; the one-thread loop's process faults).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CatchUp {
    /// Every missed tick in order, on its own messages where its readers'
    /// buffers still hold them, publishing each output for the nodes after
    /// it (which catch up on those in turn): its filters end as if it had
    /// never stopped. A tick no longer held is stepped by
    /// [`Node::step_missed`] on the last inputs.
    Backlog,
    /// Straight to the newest input, the ticks between stepped by
    /// [`Node::step_missed`]: a node whose output acts on the plant, which
    /// does not wait — a command for a tick gone by would never act, and
    /// its state must not take it for one that did (the allocator's coil
    /// check).
    Newest,
}

/// A tuple of input ports.
pub trait InputPorts: Copy {
    /// One message of each, in the same order.
    type Msgs;
    /// The topics, in read order.
    fn topics(&self) -> Vec<Topic>;
}

/// The messages a node's input is made of.
pub trait Msg: Copy + Stamped + Default + std::fmt::Debug + 'static {}
impl<T: Copy + Stamped + Default + std::fmt::Debug + 'static> Msg for T {}

macro_rules! input_ports {
    ($($t:ident $i:tt),+) => {
        impl<$($t: Msg),+> InputPorts for ($(Port<$t>,)+) {
            type Msgs = ($($t,)+);
            fn topics(&self) -> Vec<Topic> {
                vec![$(self.$i.topic),+]
            }
        }
    };
}
input_ports!(A 0);
input_ports!(A 0, B 1);
input_ports!(A 0, B 1, C 2);
input_ports!(A 0, B 1, C 2, D 3);
