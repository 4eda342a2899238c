//! Reading a node's inputs: the message that starts a tick
//! ([`Process::recv_next`]), the others of the same tick
//! ([`Process::recv_also`]), and their subscribers opened from the node's
//! declared input ports ([`Subscribe`]).

use msgs::{Port, Stamped};
use node::ports::CatchUp;

use super::Process;
use crate::ipc::{In, Ipc, IpcError, Message};
use crate::ports::InputPorts;

impl Process {
    /// The message of tick `k` on `input` (lockstep: wait as long as it takes).
    #[inline]
    pub fn recv<T>(&mut self, input: &mut In<T>, k: u64) -> Result<T, IpcError>
    where
        T: Message + Copy + std::fmt::Debug + Stamped + 'static,
    {
        input.recv_tick(k, || self.housekeeping())
    }

    /// A second input of tick `k` (after `recv_next` gave the first): in
    /// lockstep exactly tick k; in real time tick k if it comes before tick
    /// k+1 begins, else the last one (a deadline miss, counted).
    pub fn recv_also<T>(&mut self, input: &mut In<T>, k: u64) -> Result<T, IpcError>
    where
        T: Message + Copy + std::fmt::Debug + Stamped + Default + 'static,
    {
        if !self.realtime() {
            return input.recv_tick(k, || self.housekeeping());
        }
        let deadline = self.tick_start_ns(k + 1);
        let had_one = input.has_last();
        let (m, on_time) = input.recv_by(k, deadline, || self.housekeeping())?;
        if !on_time {
            self.miss(k);
        }
        self.note_input(m.tick(), !on_time && !had_one, false);
        Ok(m)
    }

    /// The input that starts a node's tick. Lockstep: exactly tick `k`.
    /// Real time, by the node's [`CatchUp`]: the first message of tick `k`
    /// or later (`Backlog`: after a stall the node steps its backlog in
    /// order, each tick on its own messages, and publishes them for the
    /// nodes after it), or the newest, the older ones dropped (`Newest`:
    /// it acts on the present). Ticks it never has a message of are
    /// stepped by [`Process::catch_up`].
    pub fn recv_next<T>(
        &mut self,
        input: &mut In<T>,
        k: u64,
        catch_up: CatchUp,
    ) -> Result<T, IpcError>
    where
        T: Message + Copy + std::fmt::Debug + Stamped + 'static,
    {
        if self.realtime() {
            let hk = || self.housekeeping();
            let m = match catch_up {
                CatchUp::Backlog => input.recv_at_least(k, hk)?,
                CatchUp::Newest => input.recv_newest_at_least(k, hk)?,
            };
            self.note_input(m.tick(), false, true);
            Ok(m)
        } else {
            input.recv_tick(k, || self.housekeeping())
        }
    }
}

/// What a message needs to travel between processes.
pub trait Wire: Message + Copy + std::fmt::Debug + Stamped + Default + 'static {}
impl<T> Wire for T where T: Message + Copy + std::fmt::Debug + Stamped + Default + 'static {}

/// The subscribers of a tuple of input ports, and the reading of one tick's
/// messages from them in the declared order.
pub trait Subscribe: InputPorts {
    type Subs;
    /// The message type of the first port, the one a tick waits for.
    type First: Wire;
    /// A node's readers: each holds the run's backlog ([`Ipc::backlog_subscriber`]).
    fn open(&self, ipc: &Ipc) -> Result<Self::Subs, IpcError>;
    /// The message that starts a tick ([`Process::recv_next`]).
    fn recv_first(
        p: &mut Process,
        subs: &mut Self::Subs,
        k: u64,
        catch_up: CatchUp,
    ) -> Result<Self::First, IpcError>;
    /// The other inputs of tick `k` ([`Process::recv_also`]), in order.
    fn recv_rest(
        p: &mut Process,
        subs: &mut Self::Subs,
        first: Self::First,
        k: u64,
    ) -> Result<Self::Msgs, IpcError>;
}

macro_rules! subscribe {
    ($a:ident $(, $t:ident $i:tt)*) => {
        impl<$a: Wire $(, $t: Wire)*> Subscribe for (Port<$a>, $(Port<$t>,)*) {
            type Subs = (In<$a>, $(In<$t>,)*);
            type First = $a;
            fn open(&self, ipc: &Ipc) -> Result<Self::Subs, IpcError> {
                Ok((ipc.backlog_subscriber(self.0)?, $(ipc.backlog_subscriber(self.$i)?,)*))
            }
            fn recv_first(
                p: &mut Process,
                subs: &mut Self::Subs,
                k: u64,
                catch_up: CatchUp,
            ) -> Result<$a, IpcError> {
                p.recv_next(&mut subs.0, k, catch_up)
            }
            #[allow(unused_variables)]
            fn recv_rest(
                p: &mut Process,
                subs: &mut Self::Subs,
                first: $a,
                k: u64,
            ) -> Result<Self::Msgs, IpcError> {
                Ok((first, $(p.recv_also(&mut subs.$i, k)?,)*))
            }
        }
    };
}
subscribe!(A);
subscribe!(A, B 1);
subscribe!(A, B 1, C 2);
subscribe!(A, B 1, C 2, D 3);
