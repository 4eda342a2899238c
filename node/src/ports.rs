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

    /// The node's input from one message of each input port, in read order.
    fn assemble(msgs: <Self::Inputs as InputPorts>::Msgs) -> Self::Input;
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
