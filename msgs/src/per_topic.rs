//! One thing per topic, the topics listed once: [`PerTopic`] holds one slot
//! per topic of the loop ([`Topic::LOOP`]), [`EveryTopic`] one per topic of
//! the process graph ([`Topic::ALL`]). What a slot holds is a family
//! ([`Holds`]): the message itself ([`Plain`], a tick's record), or in the
//! crates that need them a mailbox, the senders of a channel, a recorded
//! series, a publisher… So the transports, the recorder and the replay
//! find a topic's slot by its port ([`PerTopic::get`]) and walk every topic
//! with a visitor ([`PerTopic::each`]) instead of writing the topics out
//! again, each with its own chance to forget one or to mix up the two
//! wrench topics (one type, two topics: the port's topic decides).
//!
//! The visitors take the message type as a parameter of the trait, not of
//! the method, so that an implementation can ask for whatever its crate
//! needs of the type (a recorder's trait, iceoryx2's) in a blanket `impl<T:
//! …>`: the set of message types is closed, and the traits that gather
//! them ([`VisitLoop`] and the like) name each once, here. Everything is
//! static dispatch: on a hot path each visit inlines to the field access.

use std::convert::Infallible;
use std::fmt::Debug;

use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

use crate::{
    port, Coils, Estimate, Fields, FieldsMut, Health, Heartbeat, Port, Sensors, Stamped,
    Supervision, Topic, Trace, Truth, Wrench,
};

/// What a container holds for each topic: `Of<T>` for a topic whose
/// messages are `T`.
pub trait Holds {
    type Of<T: TopicMessage>;
}

/// The message itself: [`PerTopic<Plain>`] is one tick of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Plain;

impl Holds for Plain {
    type Of<T: TopicMessage> = T;
}

/// The type of a topic's messages, whose slot an [`EveryTopic`] finds by
/// the topic's port. Every one goes through iceoryx2 as is, so a family may
/// hold its publishers and subscribers, whose types require it.
pub trait TopicMessage:
    Copy + Default + Debug + PartialEq + Fields + FieldsMut + ZeroCopySend + Send + Sync + 'static
{
    fn every_slot<H: Holds>(all: &EveryTopic<H>, port: Port<Self>) -> &H::Of<Self>;
    fn every_slot_mut<H: Holds>(all: &mut EveryTopic<H>, port: Port<Self>) -> &mut H::Of<Self>;
}

/// The type of a loop topic's messages, whose slot a [`PerTopic`] finds by
/// the topic's port.
pub trait LoopMessage: TopicMessage + Stamped {
    fn slot<H: Holds>(p: &PerTopic<H>, port: Port<Self>) -> &H::Of<Self>;
    fn slot_mut<H: Holds>(p: &mut PerTopic<H>, port: Port<Self>) -> &mut H::Of<Self>;
}

/// One slot per topic of the loop, in the order of [`Topic::LOOP`]. The
/// field names are the topics' (`/` as `_`), so a record reads
/// `record.wrench_rel`.
pub struct PerTopic<H: Holds> {
    pub sensors: H::Of<Sensors>,
    /// The true state at tick k (the plant's output of the previous step).
    pub truth: H::Of<Truth>,
    pub estimate: H::Of<Estimate>,
    pub wrench_abs: H::Of<Wrench>,
    pub wrench_rel: H::Of<Wrench>,
    pub supervision: H::Of<Supervision>,
    pub coils: H::Of<Coils>,
}

/// One slot per topic of the process graph, in the order of [`Topic::ALL`]:
/// the loop's, then the liveness and trace topics. The loop's fields read
/// as this struct's own (`all.coils`) through `Deref`.
pub struct EveryTopic<H: Holds> {
    pub loop_topics: PerTopic<H>,
    pub heartbeat: H::Of<Heartbeat>,
    pub health: H::Of<Health>,
    /// Real time: every node step's inputs, all processes in one slot.
    pub trace: H::Of<Trace>,
}

/// Does something with one topic's slot.
pub trait Visit<H: Holds, T: TopicMessage> {
    fn visit(&mut self, port: Port<T>, slot: &H::Of<T>);
}

/// Does something to one topic's slot.
pub trait VisitMut<H: Holds, T: TopicMessage> {
    fn visit_mut(&mut self, port: Port<T>, slot: &mut H::Of<T>);
}

/// Makes one topic's slot (or says why it cannot).
pub trait Make<H: Holds, T: TopicMessage> {
    type Error;
    fn make(&mut self, port: Port<T>) -> Result<H::Of<T>, Self::Error>;
}

/// A trait over every message type of a list, each named once here; any
/// `impl<T: …> $one<H, T>` (with the same `Error` for a [`Make`]) that
/// covers them all implements it.
macro_rules! over_types {
    ($(#[$doc:meta])* $all:ident<H> = $one:ident $(+ $sup:ident)? [$($t:ty),*]) => {
        $(#[$doc])*
        pub trait $all<H: Holds>: $($sup<H> +)? $($one<H, $t> +)* {}
        impl<H: Holds, V> $all<H> for V where V: $($sup<H> +)? $($one<H, $t> +)* {}
    };
    ($(#[$doc:meta])* $all:ident<H, E> = $one:ident $(+ $sup:ident)? [$($t:ty),*]) => {
        $(#[$doc])*
        pub trait $all<H: Holds, E>: $($sup<H, E> +)? $($one<H, $t, Error = E> +)* {}
        impl<H: Holds, E, V> $all<H, E> for V
        where V: $($sup<H, E> +)? $($one<H, $t, Error = E> +)* {}
    };
}

over_types!(
    /// A visitor of every loop topic.
    VisitLoop<H> = Visit [Sensors, Truth, Estimate, Wrench, Supervision, Coils]
);
over_types!(
    /// A visitor that may change every loop topic's slot.
    VisitLoopMut<H> = VisitMut [Sensors, Truth, Estimate, Wrench, Supervision, Coils]
);
over_types!(
    /// A maker of every loop topic's slot, failing with `E`.
    MakeLoop<H, E> = Make [Sensors, Truth, Estimate, Wrench, Supervision, Coils]
);
over_types!(
    /// A visitor of every topic.
    VisitEvery<H> = Visit + VisitLoop [Heartbeat, Health, Trace]
);
over_types!(
    /// A visitor that may change every topic's slot.
    VisitEveryMut<H> = VisitMut + VisitLoopMut [Heartbeat, Health, Trace]
);
over_types!(
    /// A maker of every topic's slot, failing with `E`.
    MakeEvery<H, E> = Make + MakeLoop [Heartbeat, Health, Trace]
);

/// The value of a [`Make`] that cannot fail.
#[inline]
fn infallible<T>(r: Result<T, Infallible>) -> T {
    match r {
        Ok(v) => v,
        Err(never) => match never {},
    }
}

/// `get` and `get_mut`: the slot of a port's topic, where its message type
/// says it is.
macro_rules! by_port {
    ($bound:ident, $slot:ident, $slot_mut:ident) => {
        /// The slot of `port`'s topic.
        #[inline]
        pub fn get<T: $bound>(&self, port: Port<T>) -> &H::Of<T> {
            T::$slot(self, port)
        }

        #[inline]
        pub fn get_mut<T: $bound>(&mut self, port: Port<T>) -> &mut H::Of<T> {
            T::$slot_mut(self, port)
        }
    };
}

impl<H: Holds> PerTopic<H> {
    by_port!(LoopMessage, slot, slot_mut);

    /// Every slot made by `m`, in the order of [`Topic::LOOP`]; the first
    /// failure stops it.
    #[inline]
    pub fn try_make<E, M: MakeLoop<H, E>>(m: &mut M) -> Result<Self, E> {
        Ok(PerTopic {
            sensors: Make::<H, Sensors>::make(m, port::SENSORS)?,
            truth: Make::<H, Truth>::make(m, port::TRUTH)?,
            estimate: Make::<H, Estimate>::make(m, port::ESTIMATE)?,
            wrench_abs: Make::<H, Wrench>::make(m, port::WRENCH_ABS)?,
            wrench_rel: Make::<H, Wrench>::make(m, port::WRENCH_REL)?,
            supervision: Make::<H, Supervision>::make(m, port::SUPERVISION)?,
            coils: Make::<H, Coils>::make(m, port::COILS)?,
        })
    }

    /// Every slot made by `m`, which cannot fail.
    #[inline]
    pub fn make<M: MakeLoop<H, Infallible>>(m: &mut M) -> Self {
        infallible(Self::try_make(m))
    }

    /// `v` visits every slot, in the order of [`Topic::LOOP`].
    #[inline]
    pub fn each<V: VisitLoop<H>>(&self, v: &mut V) {
        Visit::<H, Sensors>::visit(v, port::SENSORS, &self.sensors);
        Visit::<H, Truth>::visit(v, port::TRUTH, &self.truth);
        Visit::<H, Estimate>::visit(v, port::ESTIMATE, &self.estimate);
        Visit::<H, Wrench>::visit(v, port::WRENCH_ABS, &self.wrench_abs);
        Visit::<H, Wrench>::visit(v, port::WRENCH_REL, &self.wrench_rel);
        Visit::<H, Supervision>::visit(v, port::SUPERVISION, &self.supervision);
        Visit::<H, Coils>::visit(v, port::COILS, &self.coils);
    }

    /// `v` visits every slot, in the order of [`Topic::LOOP`], and may
    /// change it.
    #[inline]
    pub fn each_mut<V: VisitLoopMut<H>>(&mut self, v: &mut V) {
        VisitMut::<H, Sensors>::visit_mut(v, port::SENSORS, &mut self.sensors);
        VisitMut::<H, Truth>::visit_mut(v, port::TRUTH, &mut self.truth);
        VisitMut::<H, Estimate>::visit_mut(v, port::ESTIMATE, &mut self.estimate);
        VisitMut::<H, Wrench>::visit_mut(v, port::WRENCH_ABS, &mut self.wrench_abs);
        VisitMut::<H, Wrench>::visit_mut(v, port::WRENCH_REL, &mut self.wrench_rel);
        VisitMut::<H, Supervision>::visit_mut(v, port::SUPERVISION, &mut self.supervision);
        VisitMut::<H, Coils>::visit_mut(v, port::COILS, &mut self.coils);
    }
}

impl<H: Holds> EveryTopic<H> {
    by_port!(TopicMessage, every_slot, every_slot_mut);

    /// Every slot made by `m`, in the order of [`Topic::ALL`]; the first
    /// failure stops it.
    pub fn try_make<E, M: MakeEvery<H, E>>(m: &mut M) -> Result<Self, E> {
        Ok(EveryTopic {
            loop_topics: PerTopic::try_make(m)?,
            heartbeat: Make::<H, Heartbeat>::make(m, port::HEARTBEAT)?,
            health: Make::<H, Health>::make(m, port::HEALTH)?,
            trace: Make::<H, Trace>::make(m, port::TRACE)?,
        })
    }

    /// Every slot made by `m`, which cannot fail.
    pub fn make<M: MakeEvery<H, Infallible>>(m: &mut M) -> Self {
        infallible(Self::try_make(m))
    }

    /// `v` visits every slot, in the order of [`Topic::ALL`].
    pub fn each<V: VisitEvery<H>>(&self, v: &mut V) {
        self.loop_topics.each(v);
        Visit::<H, Heartbeat>::visit(v, port::HEARTBEAT, &self.heartbeat);
        Visit::<H, Health>::visit(v, port::HEALTH, &self.health);
        Visit::<H, Trace>::visit(v, port::TRACE, &self.trace);
    }

    /// `v` visits every slot, in the order of [`Topic::ALL`], and may
    /// change it.
    pub fn each_mut<V: VisitEveryMut<H>>(&mut self, v: &mut V) {
        self.loop_topics.each_mut(v);
        VisitMut::<H, Heartbeat>::visit_mut(v, port::HEARTBEAT, &mut self.heartbeat);
        VisitMut::<H, Health>::visit_mut(v, port::HEALTH, &mut self.health);
        VisitMut::<H, Trace>::visit_mut(v, port::TRACE, &mut self.trace);
    }

    /// `v` visits the slot of `topic` alone (a message read back by its
    /// topic), without looking at the others.
    pub fn visit_topic<V: VisitEvery<H>>(&self, topic: Topic, v: &mut V) {
        let l = &self.loop_topics;
        match topic {
            Topic::Sensors => Visit::<H, Sensors>::visit(v, port::SENSORS, &l.sensors),
            Topic::Truth => Visit::<H, Truth>::visit(v, port::TRUTH, &l.truth),
            Topic::Estimate => Visit::<H, Estimate>::visit(v, port::ESTIMATE, &l.estimate),
            Topic::WrenchAbs => Visit::<H, Wrench>::visit(v, port::WRENCH_ABS, &l.wrench_abs),
            Topic::WrenchRel => Visit::<H, Wrench>::visit(v, port::WRENCH_REL, &l.wrench_rel),
            Topic::Supervision => {
                Visit::<H, Supervision>::visit(v, port::SUPERVISION, &l.supervision)
            }
            Topic::Coils => Visit::<H, Coils>::visit(v, port::COILS, &l.coils),
            Topic::Heartbeat => Visit::<H, Heartbeat>::visit(v, port::HEARTBEAT, &self.heartbeat),
            Topic::Health => Visit::<H, Health>::visit(v, port::HEALTH, &self.health),
            Topic::Trace => Visit::<H, Trace>::visit(v, port::TRACE, &self.trace),
        }
    }

    /// [`Self::visit_topic`], to change the slot.
    pub fn visit_topic_mut<V: VisitEveryMut<H>>(&mut self, topic: Topic, v: &mut V) {
        let l = &mut self.loop_topics;
        match topic {
            Topic::Sensors => VisitMut::<H, Sensors>::visit_mut(v, port::SENSORS, &mut l.sensors),
            Topic::Truth => VisitMut::<H, Truth>::visit_mut(v, port::TRUTH, &mut l.truth),
            Topic::Estimate => {
                VisitMut::<H, Estimate>::visit_mut(v, port::ESTIMATE, &mut l.estimate)
            }
            Topic::WrenchAbs => {
                VisitMut::<H, Wrench>::visit_mut(v, port::WRENCH_ABS, &mut l.wrench_abs)
            }
            Topic::WrenchRel => {
                VisitMut::<H, Wrench>::visit_mut(v, port::WRENCH_REL, &mut l.wrench_rel)
            }
            Topic::Supervision => {
                VisitMut::<H, Supervision>::visit_mut(v, port::SUPERVISION, &mut l.supervision)
            }
            Topic::Coils => VisitMut::<H, Coils>::visit_mut(v, port::COILS, &mut l.coils),
            Topic::Heartbeat => {
                VisitMut::<H, Heartbeat>::visit_mut(v, port::HEARTBEAT, &mut self.heartbeat)
            }
            Topic::Health => VisitMut::<H, Health>::visit_mut(v, port::HEALTH, &mut self.health),
            Topic::Trace => VisitMut::<H, Trace>::visit_mut(v, port::TRACE, &mut self.trace),
        }
    }
}

impl<H: Holds> std::ops::Deref for EveryTopic<H> {
    type Target = PerTopic<H>;
    fn deref(&self) -> &PerTopic<H> {
        &self.loop_topics
    }
}

impl<H: Holds> std::ops::DerefMut for EveryTopic<H> {
    fn deref_mut(&mut self) -> &mut PerTopic<H> {
        &mut self.loop_topics
    }
}

/// Types with one field each in a container: the port has nothing to add.
macro_rules! field_slots {
    ($tr:ident for $c:ident: $slot:ident, $slot_mut:ident; $($t:ident => $field:ident),*) => {$(
        impl $tr for $t {
            #[inline]
            fn $slot<H: Holds>(p: &$c<H>, _: Port<$t>) -> &H::Of<$t> {
                &p.$field
            }
            #[inline]
            fn $slot_mut<H: Holds>(p: &mut $c<H>, _: Port<$t>) -> &mut H::Of<$t> {
                &mut p.$field
            }
        }
    )*};
}

// The loop types: one field each, but the wrench's two, which the port's
// topic tells apart.
field_slots!(LoopMessage for PerTopic: slot, slot_mut;
    Sensors => sensors,
    Truth => truth,
    Estimate => estimate,
    Supervision => supervision,
    Coils => coils
);

impl LoopMessage for Wrench {
    #[inline]
    fn slot<H: Holds>(p: &PerTopic<H>, port: Port<Wrench>) -> &H::Of<Wrench> {
        match port.topic {
            Topic::WrenchRel => &p.wrench_rel,
            _ => &p.wrench_abs,
        }
    }
    #[inline]
    fn slot_mut<H: Holds>(p: &mut PerTopic<H>, port: Port<Wrench>) -> &mut H::Of<Wrench> {
        match port.topic {
            Topic::WrenchRel => &mut p.wrench_rel,
            _ => &mut p.wrench_abs,
        }
    }
}

/// The loop's types in every topic: where their [`LoopMessage`] slot is.
macro_rules! in_the_loop {
    ($($t:ident),*) => {$(
        impl TopicMessage for $t {
            #[inline]
            fn every_slot<H: Holds>(all: &EveryTopic<H>, port: Port<$t>) -> &H::Of<$t> {
                LoopMessage::slot(&all.loop_topics, port)
            }
            #[inline]
            fn every_slot_mut<H: Holds>(all: &mut EveryTopic<H>, port: Port<$t>) -> &mut H::Of<$t> {
                LoopMessage::slot_mut(&mut all.loop_topics, port)
            }
        }
    )*};
}
in_the_loop!(Sensors, Truth, Estimate, Wrench, Supervision, Coils);
field_slots!(TopicMessage for EveryTopic: every_slot, every_slot_mut;
    Heartbeat => heartbeat,
    Health => health,
    Trace => trace
);

/// Clone, Copy, Debug, PartialEq and Default wherever every slot has them
/// (a derive would ask them of the family instead).
macro_rules! slot_impls {
    ($name:ident { $($field:ident: $ty:ty),* }) => {
        impl<H: Holds> Clone for $name<H> where $($ty: Clone),* {
            #[inline]
            fn clone(&self) -> Self {
                $name { $($field: self.$field.clone()),* }
            }
        }
        impl<H: Holds> Copy for $name<H> where $($ty: Copy),* {}
        impl<H: Holds> Debug for $name<H> where $($ty: Debug),* {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.debug_struct(stringify!($name))$(.field(stringify!($field), &self.$field))*.finish()
            }
        }
        impl<H: Holds> PartialEq for $name<H> where $($ty: PartialEq),* {
            fn eq(&self, other: &Self) -> bool {
                true $(&& self.$field == other.$field)*
            }
        }
        impl<H: Holds> Default for $name<H> where $($ty: Default),* {
            fn default() -> Self {
                $name { $($field: Default::default()),* }
            }
        }
    };
}
slot_impls!(PerTopic {
    sensors: H::Of<Sensors>,
    truth: H::Of<Truth>,
    estimate: H::Of<Estimate>,
    wrench_abs: H::Of<Wrench>,
    wrench_rel: H::Of<Wrench>,
    supervision: H::Of<Supervision>,
    coils: H::Of<Coils>
});
slot_impls!(EveryTopic {
    loop_topics: PerTopic<H>,
    heartbeat: H::Of<Heartbeat>,
    health: H::Of<Health>,
    trace: H::Of<Trace>
});

#[cfg(test)]
mod tests {
    use super::*;

    /// A slot that says which topic it was made for.
    struct Topics;
    impl Holds for Topics {
        type Of<T: TopicMessage> = Topic;
    }

    struct ByPort;
    impl<T: TopicMessage> Make<Topics, T> for ByPort {
        type Error = Infallible;
        fn make(&mut self, port: Port<T>) -> Result<Topic, Infallible> {
            Ok(port.topic)
        }
    }

    /// Each visit: the port's topic, the type's name, the slot's address
    /// and what the slot holds.
    #[derive(Default)]
    struct Seen(Vec<(Topic, &'static str, usize, Topic)>);
    impl<T: TopicMessage> Visit<Topics, T> for Seen {
        fn visit(&mut self, port: Port<T>, slot: &Topic) {
            let full = std::any::type_name::<T>();
            let name = full.rsplit("::").next().unwrap_or(full);
            self.0
                .push((port.topic, name, slot as *const Topic as usize, *slot));
        }
    }

    fn address<T>(slot: &T) -> usize {
        slot as *const T as usize
    }

    /// The containers and `Topic::ALL`/`Topic::LOOP` agree: every topic is
    /// visited once, in order, with its type, at the slot its port finds
    /// and that was made for it.
    #[test]
    fn every_topic_is_visited_once_in_order_at_its_own_slot() {
        let all = EveryTopic::<Topics>::make(&mut ByPort);
        let mut seen = Seen::default();
        all.each(&mut seen);
        let topics: Vec<Topic> = seen.0.iter().map(|s| s.0).collect();
        assert_eq!(topics, Topic::ALL);
        for &(topic, name, at, made_for) in &seen.0 {
            assert_eq!(name, topic.type_name(), "{topic}");
            assert_eq!(made_for, topic);
            let mut one = Seen::default();
            all.visit_topic(topic, &mut one);
            assert_eq!(one.0, [(topic, name, at, made_for)]);
        }
        let at: Vec<usize> = seen.0.iter().map(|s| s.2).collect();
        assert_eq!(
            at,
            [
                address(all.get(port::SENSORS)),
                address(all.get(port::TRUTH)),
                address(all.get(port::ESTIMATE)),
                address(all.get(port::WRENCH_ABS)),
                address(all.get(port::WRENCH_REL)),
                address(all.get(port::SUPERVISION)),
                address(all.get(port::COILS)),
                address(all.get(port::HEARTBEAT)),
                address(all.get(port::HEALTH)),
                address(all.get(port::TRACE)),
            ]
        );
        let mut looped = Seen::default();
        all.loop_topics.each(&mut looped);
        assert_eq!(looped.0, seen.0[..Topic::LOOP.len()]);
        let loop_topics: Vec<Topic> = looped.0.iter().map(|s| s.0).collect();
        assert_eq!(loop_topics, Topic::LOOP);
    }

    /// One type, two topics: each wrench port has its own field, through
    /// `get`, `get_mut` and the visitors alike.
    #[test]
    fn the_two_wrench_topics_never_share_a_slot() {
        let mut r = PerTopic::<Plain>::default();
        r.get_mut(port::WRENCH_ABS).tick = 1;
        r.get_mut(port::WRENCH_REL).tick = 2;
        assert_eq!((r.wrench_abs.tick, r.wrench_rel.tick), (1, 2));
        assert_eq!(r.get(port::WRENCH_ABS).tick, 1);
        assert_eq!(r.get(port::WRENCH_REL).tick, 2);
        assert_ne!(
            address(r.get(port::WRENCH_ABS)),
            address(r.get(port::WRENCH_REL))
        );

        struct Ticks(Vec<(Topic, u64)>);
        impl<T: LoopMessage> VisitMut<Plain, T> for Ticks {
            fn visit_mut(&mut self, port: Port<T>, msg: &mut T) {
                self.0.push((port.topic, msg.tick()));
            }
        }
        let mut ticks = Ticks(Vec::new());
        r.each_mut(&mut ticks);
        assert_eq!(
            ticks.0[3..5],
            [(Topic::WrenchAbs, 1), (Topic::WrenchRel, 2)]
        );
    }

    /// A tick's record is its seven messages and nothing more: it is copied
    /// every tick.
    #[test]
    fn a_record_of_plain_messages_is_exactly_the_loop_messages() {
        use std::mem::size_of;
        let messages = size_of::<Sensors>()
            + size_of::<Truth>()
            + size_of::<Estimate>()
            + 2 * size_of::<Wrench>()
            + size_of::<Supervision>()
            + size_of::<Coils>();
        assert_eq!(size_of::<PerTopic<Plain>>(), messages);
        let a = PerTopic::<Plain>::default();
        let mut b = a;
        assert_eq!(a, b);
        b.coils.saturation_scale = 1.0;
        assert_ne!(a, b);
        assert!(format!("{b:?}").starts_with("PerTopic { sensors: Sensors {"));
    }
}
