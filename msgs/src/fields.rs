//! The scalars of a message: the named walk (`Fields`, `FieldsMut`) that
//! digests, diffs and decoders go over, the inlined one (`Fields::values`)
//! that the recorder's encoder takes, and the digest and first difference
//! built on them. Never the raw bytes, whose padding is undefined.

use crate::{Coils, Estimate, Health, Heartbeat, Mode, Sensors, Supervision, Trace, Truth, Wrench};

/// One scalar of a message, as stored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    U64(u64),
    U32(u32),
    F64(f64),
    Mode(Mode),
}

impl Value {
    /// The stored bits: equal bits, equal value (NaN payloads and −0.0 included).
    pub fn bits(self) -> u64 {
        match self {
            Value::U64(v) => v,
            Value::U32(v) => v as u64,
            Value::F64(v) => v.to_bits(),
            Value::Mode(m) => m as u64,
        }
    }
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Value::U64(v) => write!(f, "{v}"),
            Value::U32(v) => write!(f, "{v}"),
            // `{:?}` is the shortest text that reads back to the same bits.
            Value::F64(v) => write!(f, "{v:?} (0x{:016x})", v.to_bits()),
            Value::Mode(m) => write!(f, "{m:?}"),
        }
    }
}

/// A run of scalars that lie one after the other: a whole array field, or
/// one scalar. The recorder's encoder writes an array in one go.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Run<'a> {
    F64s(&'a [f64]),
    U64s(&'a [u64]),
    One(Value),
}

/// A field, or an element of an array field, of a message.
pub trait Scalars {
    fn scalars(&self, name: &'static str, f: &mut dyn FnMut(&'static str, usize, Value));

    /// Every scalar's value, in the order of [`Scalars::scalars`], to a
    /// closure the compiler can inline (the recorder's encoder and the
    /// digests, once per message: a call through `dyn` per scalar cost the
    /// recorder more than the loop it records).
    #[inline(always)]
    fn values<F: FnMut(Value)>(&self, f: &mut F)
    where
        Self: Sized,
    {
        self.scalars("", &mut |_, _, v| f(v))
    }

    /// The scalars of [`Scalars::values`] as runs: an array is one run.
    #[inline(always)]
    fn runs<F: FnMut(Run<'_>)>(&self, f: &mut F)
    where
        Self: Sized,
    {
        self.values(&mut |v| f(Run::One(v)))
    }
}

impl Scalars for u64 {
    fn scalars(&self, name: &'static str, f: &mut dyn FnMut(&'static str, usize, Value)) {
        f(name, 0, Value::U64(*self))
    }
    #[inline(always)]
    fn values<F: FnMut(Value)>(&self, f: &mut F) {
        f(Value::U64(*self))
    }
}
impl Scalars for u32 {
    fn scalars(&self, name: &'static str, f: &mut dyn FnMut(&'static str, usize, Value)) {
        f(name, 0, Value::U32(*self))
    }
    #[inline(always)]
    fn values<F: FnMut(Value)>(&self, f: &mut F) {
        f(Value::U32(*self))
    }
}
impl Scalars for f64 {
    fn scalars(&self, name: &'static str, f: &mut dyn FnMut(&'static str, usize, Value)) {
        f(name, 0, Value::F64(*self))
    }
    #[inline(always)]
    fn values<F: FnMut(Value)>(&self, f: &mut F) {
        f(Value::F64(*self))
    }
}
impl Scalars for Mode {
    fn scalars(&self, name: &'static str, f: &mut dyn FnMut(&'static str, usize, Value)) {
        f(name, 0, Value::Mode(*self))
    }
    #[inline(always)]
    fn values<F: FnMut(Value)>(&self, f: &mut F) {
        f(Value::Mode(*self))
    }
}
impl<const N: usize> Scalars for [u64; N] {
    fn scalars(&self, name: &'static str, f: &mut dyn FnMut(&'static str, usize, Value)) {
        for (i, v) in self.iter().enumerate() {
            f(name, i, Value::U64(*v))
        }
    }
    #[inline(always)]
    fn values<F: FnMut(Value)>(&self, f: &mut F) {
        for v in self {
            f(Value::U64(*v))
        }
    }
    #[inline(always)]
    fn runs<F: FnMut(Run<'_>)>(&self, f: &mut F) {
        f(Run::U64s(self))
    }
}
impl<const N: usize> Scalars for [f64; N] {
    fn scalars(&self, name: &'static str, f: &mut dyn FnMut(&'static str, usize, Value)) {
        for (i, v) in self.iter().enumerate() {
            f(name, i, Value::F64(*v))
        }
    }
    #[inline(always)]
    fn values<F: FnMut(Value)>(&self, f: &mut F) {
        for v in self {
            f(Value::F64(*v))
        }
    }
    #[inline(always)]
    fn runs<F: FnMut(Run<'_>)>(&self, f: &mut F) {
        f(Run::F64s(self))
    }
}

/// Every scalar of a message, in field order, with its field name and index:
/// what digests, bit-for-bit comparisons and replay diffs walk over (never the
/// raw bytes, whose padding is undefined).
pub trait Fields {
    fn fields(&self, f: &mut dyn FnMut(&'static str, usize, Value));

    /// Every scalar's value in the order of [`Fields::fields`], without the
    /// names, through a closure the compiler inlines (see
    /// [`Scalars::values`]). A test checks that both walks agree.
    fn values<F: FnMut(Value)>(&self, f: &mut F)
    where
        Self: Sized;

    /// The same scalars as [`Fields::values`], an array field as one run.
    fn runs<F: FnMut(Run<'_>)>(&self, f: &mut F)
    where
        Self: Sized;
}

/// A place to write one scalar of a message (decoding a recording).
#[derive(Debug)]
pub enum Slot<'a> {
    U64(&'a mut u64),
    U32(&'a mut u32),
    F64(&'a mut f64),
    Mode(&'a mut Mode),
}

/// A field, or an element of an array field, to be written in place.
pub trait ScalarsMut {
    fn scalars_mut(&mut self, name: &'static str, f: &mut dyn FnMut(&'static str, usize, Slot<'_>));
}

impl ScalarsMut for u64 {
    fn scalars_mut(
        &mut self,
        name: &'static str,
        f: &mut dyn FnMut(&'static str, usize, Slot<'_>),
    ) {
        f(name, 0, Slot::U64(self))
    }
}
impl ScalarsMut for u32 {
    fn scalars_mut(
        &mut self,
        name: &'static str,
        f: &mut dyn FnMut(&'static str, usize, Slot<'_>),
    ) {
        f(name, 0, Slot::U32(self))
    }
}
impl ScalarsMut for f64 {
    fn scalars_mut(
        &mut self,
        name: &'static str,
        f: &mut dyn FnMut(&'static str, usize, Slot<'_>),
    ) {
        f(name, 0, Slot::F64(self))
    }
}
impl ScalarsMut for Mode {
    fn scalars_mut(
        &mut self,
        name: &'static str,
        f: &mut dyn FnMut(&'static str, usize, Slot<'_>),
    ) {
        f(name, 0, Slot::Mode(self))
    }
}
impl<const N: usize> ScalarsMut for [u64; N] {
    fn scalars_mut(
        &mut self,
        name: &'static str,
        f: &mut dyn FnMut(&'static str, usize, Slot<'_>),
    ) {
        for (i, v) in self.iter_mut().enumerate() {
            f(name, i, Slot::U64(v))
        }
    }
}
impl<const N: usize> ScalarsMut for [f64; N] {
    fn scalars_mut(
        &mut self,
        name: &'static str,
        f: &mut dyn FnMut(&'static str, usize, Slot<'_>),
    ) {
        for (i, v) in self.iter_mut().enumerate() {
            f(name, i, Slot::F64(v))
        }
    }
}

/// Every scalar of a message as a place to write, in the order of [`Fields`]:
/// what decoding a recorded message fills in.
pub trait FieldsMut {
    fn fields_mut(&mut self, f: &mut dyn FnMut(&'static str, usize, Slot<'_>));
}

macro_rules! fields {
    ($($t:ident { $($field:ident),* $(,)? })*) => {$(
        impl Fields for $t {
            fn fields(&self, f: &mut dyn FnMut(&'static str, usize, Value)) {
                $(Scalars::scalars(&self.$field, stringify!($field), f);)*
            }
            #[inline]
            fn values<F: FnMut(Value)>(&self, f: &mut F) {
                $(Scalars::values(&self.$field, f);)*
            }
            #[inline]
            fn runs<F: FnMut(Run<'_>)>(&self, f: &mut F) {
                $(Scalars::runs(&self.$field, f);)*
            }
        }
        impl FieldsMut for $t {
            fn fields_mut(&mut self, f: &mut dyn FnMut(&'static str, usize, Slot<'_>)) {
                $(ScalarsMut::scalars_mut(&mut self.$field, stringify!($field), f);)*
            }
        }
    )*};
}

fields! {
    Sensors { tick, base_accel_mps2, platform_accel_mps2, psd_m, coil_current_a, coils_tick }
    Truth {
        tick, base_pose, base_acc, platform_pose, platform_vel, platform_acc, rel_pose,
        coil_current_a, max_gap_fraction,
    }
    Estimate {
        tick, rel_pose, rel_vel, platform_acc, base_acc, abs_vel, abs_disp,
        platform_acc_measured, accel_bias_diff, rel_pose_std, rel_vel_std, base_tilt_rad,
        valid, rejected_channels, coil_current_a, coils_tick,
    }
    Wrench { tick, filtered, unfiltered, centring, sliding }
    Supervision { tick, mode, capture_weight, centring_weight, gap_fraction, max_gap_fraction, collision_ticks }
    Coils { tick, current_cmd_a, requested, achieved, saturation_scale, failed_coils }
    Heartbeat { process, finished, seq, ticks_done, deadline_misses, overflows }
    Health { silent_mask, longest_silence_ms, seq, deadline_misses }
    Trace { process, defaulted, tick, inputs, count }
}

/// `$f::<T>()` for every message type `T`, in the order of the topics'
/// types (what a test of every type runs over).
#[macro_export]
macro_rules! for_each_message_type {
    ($f:ident) => {
        $f::<$crate::Sensors>();
        $f::<$crate::Truth>();
        $f::<$crate::Estimate>();
        $f::<$crate::Wrench>();
        $f::<$crate::Supervision>();
        $f::<$crate::Coils>();
        $f::<$crate::Heartbeat>();
        $f::<$crate::Health>();
        $f::<$crate::Trace>();
    };
}

/// A message whose scalars all differ from their neighbours (the n-th is n
/// in its type; modes cycle): what tests of a walk or a codec need, since a
/// default message cannot tell two fields apart.
pub fn distinct_scalars<T: FieldsMut + Default>() -> T {
    let mut m = T::default();
    let mut n = 0u32;
    m.fields_mut(&mut |_, _, slot| {
        n += 1;
        match slot {
            Slot::U64(x) => *x = (u64::from(n) << 40) | 7,
            Slot::U32(x) => *x = n,
            Slot::F64(x) => *x = f64::from(n) * -1.5,
            Slot::Mode(x) => *x = Mode::ALL[n as usize % Mode::ALL.len()],
        }
    });
    m
}

/// A running 64-bit FNV-1a digest over messages' scalars.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Digest(pub u64);

impl Default for Digest {
    fn default() -> Self {
        Digest(0xcbf2_9ce4_8422_2325)
    }
}

impl Digest {
    pub fn add(&mut self, msg: &impl Fields) {
        let mut h = self.0;
        msg.values(&mut |v| Self::mix(&mut h, v));
        self.0 = h;
    }

    /// Add the message's first `fields` fields only: its digest as a build
    /// whose layout ended there took it (a fixture made before fields were
    /// appended keeps proving the older ones unchanged).
    pub fn add_prefix(&mut self, msg: &impl Fields, fields: usize) {
        let mut h = self.0;
        let mut field = 0usize;
        msg.fields(&mut |_, index, v| {
            if index == 0 {
                field += 1;
            }
            if field <= fields {
                Self::mix(&mut h, v);
            }
        });
        self.0 = h;
    }

    #[inline(always)]
    fn mix(h: &mut u64, v: Value) {
        for b in v.bits().to_le_bytes() {
            *h ^= b as u64;
            *h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

/// The first scalar where two messages differ: (field, index, a's, b's).
pub fn first_difference<T: Fields>(a: &T, b: &T) -> Option<(&'static str, usize, Value, Value)> {
    first_difference_in(a, b, usize::MAX)
}

/// [`first_difference`] in the first `fields` fields only (a recording of
/// an older layout has no others to compare).
pub fn first_difference_in<T: Fields>(
    a: &T,
    b: &T,
    fields: usize,
) -> Option<(&'static str, usize, Value, Value)> {
    let mut left = Vec::new();
    a.fields(&mut |n, i, v| left.push((n, i, v)));
    let mut k = 0;
    let mut field = 0usize;
    let mut found = None;
    b.fields(&mut |_, i, v| {
        if i == 0 {
            field += 1;
        }
        if found.is_none() && field <= fields {
            if let Some(&(n, i, va)) = left.get(k) {
                if va.bits() != v.bits() {
                    found = Some((n, i, va, v));
                }
            }
        }
        k += 1;
    });
    found
}
