//! # msgs — what the nodes say to each other
//!
//! Fixed-size `#[repr(C)]`, `Copy` message structs, one per topic of the process
//! graph in `../shared/DESIGN.md`, plus the topics (`Topic`, `port`) and schema versions. Every
//! message carries the tick it belongs to; lockstep consumers check it.
//!
//! What this crate must never hold: logic, heap types (`Vec`, `String`, boxed
//! values) or library matrix types (nalgebra/glam are not zero-copy safe). Arrays
//! of `f64` only; convert at the edges. Units are in every field's name or doc.
//!
//! 6-vectors are ordered [x, y, z, rx, ry, rz]: m (or m/s, m/s², N) for the first
//! three, rad (rad/s, rad/s², N·m) for the last three. 8-vectors are coils 1…8.

use serde::{Deserialize, Serialize};

/// The schema version as a literal, for the names that `concat!` builds
/// (the iceoryx2 type names): bump it here on any layout change.
macro_rules! schema_version {
    () => {
        2
    };
}

/// Schema version of every message in this crate. Bump on any layout change
/// (in `schema_version!`, which the iceoryx2 type names follow too).
pub const SCHEMA_VERSION: u32 = schema_version!();

mod topic;
pub use topic::{port, Port, Topic};
pub mod per_topic;

/// The processes of the process graph, in the order of [`Heartbeat::process`]
/// and of the bits of [`Health::silent_mask`].
pub const PROCESSES: [&str; 6] = [
    "plant",
    "estimator",
    "supervisor",
    "controller-abs",
    "controller-rel",
    "allocator",
];

/// Index of a process name in [`PROCESSES`].
pub fn process_index(name: &str) -> Option<usize> {
    PROCESSES.iter().position(|p| *p == name)
}

/// Implemented by every message: the tick it belongs to.
pub trait Stamped {
    fn tick(&self) -> u64;
}

macro_rules! stamped {
    ($($t:ty),*) => {$(impl Stamped for $t { #[inline] fn tick(&self) -> u64 { self.tick } })*};
}

/// Raw sensor channels, published by the plant (or the hardware bridge) at tick k.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sensors {
    pub tick: u64,
    /// Three two-axis accelerometers on the base, channels (s1 tangential, s1 z,
    /// s2 tangential, s2 z, s3 tangential, s3 z) (m/s², specific force).
    pub base_accel_mps2: [f64; 6],
    /// Three two-axis accelerometers on the platform, same channel order (m/s²).
    pub platform_accel_mps2: [f64; 6],
    /// Four two-dimensional PSDs: (psd1 u, psd1 v, …, psd4 u, psd4 v) (m of spot motion).
    pub psd_m: [f64; 8],
    /// Each coil's measured current, coils 1–8 (A): what flows at the end of
    /// the last tick. 0 in recordings made before coils were measured.
    pub coil_current_a: [f64; 8],
    /// The tick of the coils command the amplifiers were driven by over the
    /// last tick: a DAQ's acknowledgement of the command it applied. Behind
    /// `tick` by the compute latency, and further when commands were lost or
    /// late (the amplifiers hold the last they had). [`NO_COMMAND`] before
    /// the first command (the start-up bias), and in recordings made before
    /// the field existed (their readers take the default).
    pub coils_tick: u64,
}

/// All zero, acknowledging no command.
impl Default for Sensors {
    fn default() -> Self {
        Sensors {
            tick: 0,
            base_accel_mps2: [0.0; 6],
            platform_accel_mps2: [0.0; 6],
            psd_m: [0.0; 8],
            coil_current_a: [0.0; 8],
            coils_tick: NO_COMMAND,
        }
    }
}

/// [`Sensors::coils_tick`] before any command has acted: the amplifiers
/// carry the start-up bias.
pub const NO_COMMAND: u64 = u64::MAX;

/// Ground truth from the simulator, for analysis and recording only. No node
/// other than the analysis may read it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Truth {
    pub tick: u64,
    /// Base pose (m, rad): origin position and Euler angles.
    pub base_pose: [f64; 6],
    /// Base acceleration: origin (m/s²) and angular, inertial frame (rad/s²).
    pub base_acc: [f64; 6],
    /// Platform absolute pose (m, rad) of the platform frame origin.
    pub platform_pose: [f64; 6],
    /// Platform absolute velocity: origin (m/s), angular, inertial frame (rad/s).
    pub platform_vel: [f64; 6],
    /// Platform absolute acceleration: origin (m/s²), angular, inertial (rad/s²).
    pub platform_acc: [f64; 6],
    /// Platform pose relative to the base (m, rad).
    pub rel_pose: [f64; 6],
    /// Actual coil currents at the end of the tick (A).
    pub coil_current_a: [f64; 8],
    /// Largest gap use over all coils and axes (1 = contact).
    pub max_gap_fraction: f64,
}

/// Output of the estimator at tick k.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub tick: u64,
    /// Relative pose X of the platform in the base frame (m, rad), from the PSDs.
    pub rel_pose: [f64; 6],
    /// Relative velocity Ẋ (m/s, rad/s), complementary PSD/accelerometer filter.
    pub rel_vel: [f64; 6],
    /// Platform absolute acceleration (m/s², rad/s²): what the absolute loop
    /// integrates. v1: its own accelerometers; v2: fused with the base
    /// accelerometers and the PSDs below the fusion corner (docs/estimator.md).
    pub platform_acc: [f64; 6],
    /// Base absolute acceleration (m/s², rad/s²), from its accelerometers;
    /// v2: zero once one of their channels is out (`rejected_channels` bits
    /// 0–5), the estimate staying valid on the platform's set and the PSDs.
    pub base_acc: [f64; 6],
    /// Band-limited absolute velocity of the platform (m/s, rad/s): the
    /// accelerometers integrated through a high-pass (no DC, bias-free).
    pub abs_vel: [f64; 6],
    /// Band-limited absolute displacement of the platform (m, rad), likewise.
    pub abs_disp: [f64; 6],
    /// Platform acceleration from its own six accelerometer channels alone
    /// (m/s², rad/s²): what `platform_acc` is with `estimator.kind = "v1"`.
    pub platform_acc_measured: [f64; 6],
    /// Estimated bias difference, platform minus base accelerometers, per DOF
    /// (m/s², rad/s²). In orbit only the difference is observable. 0 for v1.
    pub accel_bias_diff: [f64; 6],
    /// 1σ of the relative pose estimate from the filter's covariance (m, rad); 0 for v1.
    pub rel_pose_std: [f64; 6],
    /// 1σ of the relative velocity estimate (m/s, rad/s); 0 for v1.
    pub rel_vel_std: [f64; 6],
    /// Ground mode: estimated base tilt about x and y (rad); 0 in orbit and for v1.
    pub base_tilt_rad: [f64; 2],
    /// What the estimate can be trusted for ([`validity`]): 1 every part
    /// ([`validity::VALID`]); 2 the relative motion only, the accelerometers
    /// being out ([`validity::PSD_ONLY`]); 3 the relative pose predicted on
    /// the accelerometers, the PSDs being out ([`validity::ACCEL_ONLY`]); 0
    /// nothing ([`validity::INVALID`]). Recordings made before 2 and 3
    /// existed hold only 1 and 0, with these meanings.
    pub valid: u32,
    /// Bit mask of rejected input channels (bits 0–5 base accel, 6–11 platform
    /// accel, 12–19 PSD).
    pub rejected_channels: u32,
    /// The coils' measured currents the estimate was made with, passed on
    /// for the allocator's coil checks (A).
    pub coil_current_a: [f64; 8],
    /// [`Sensors::coils_tick`] of the sensors the estimate was made with:
    /// which command those currents answer ([`NO_COMMAND`] by default, as in
    /// recordings made before the field existed: nothing to check against).
    pub coils_tick: u64,
}

/// All zero and invalid, acknowledging no command.
impl Default for Estimate {
    fn default() -> Self {
        Estimate {
            tick: 0,
            rel_pose: [0.0; 6],
            rel_vel: [0.0; 6],
            platform_acc: [0.0; 6],
            base_acc: [0.0; 6],
            abs_vel: [0.0; 6],
            abs_disp: [0.0; 6],
            platform_acc_measured: [0.0; 6],
            accel_bias_diff: [0.0; 6],
            rel_pose_std: [0.0; 6],
            rel_vel_std: [0.0; 6],
            base_tilt_rad: [0.0; 2],
            valid: 0,
            rejected_channels: 0,
            coil_current_a: [0.0; 8],
            coils_tick: NO_COMMAND,
        }
    }
}

/// Output of a sliding-mode controller at tick k: the wrench request of eq. (39)
/// or (42), force (N, inertial frame) and moment about the centre of mass
/// (N·m, inertial frame).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrench {
    pub tick: u64,
    /// The wrench after this loop's blending filter (band-pass for the absolute
    /// loop, low-pass for the relative loop): what the allocator sums in Isolate.
    pub filtered: [f64; 6],
    /// For the absolute loop, eq. (39) whole: its command with the cable terms
    /// not high-passed (diagnosis). For the relative loop, eq. (42) with the
    /// capture gains, used when the supervisor captures.
    pub unfiltered: [f64; 6],
    /// This loop's share of the centring blend: the same law through the
    /// centring crossover pair (higher than the isolation crossover), which
    /// the allocator weighs against `filtered` by `Supervision::centring_weight`.
    pub centring: [f64; 6],
    /// Sliding variable s per DOF (m or rad), for diagnosis.
    pub sliding: [f64; 6],
}

/// Supervisor modes.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Mode {
    /// No control (passive platform, `--control off`).
    #[default]
    Idle = 0,
    /// Start-up: centre the platform with the capture law before isolating.
    Levitate = 1,
    /// Normal operation: blended absolute and relative loops.
    Isolate = 2,
    /// Hard gap limit crossed: capture law only, isolation second.
    Capture = 3,
    /// Safe with the coils off: nothing left to fly on (no estimate, or the
    /// coils themselves cannot be trusted).
    Safe = 4,
    /// Safe on the PSDs: the accelerometers are out, the capture law centres
    /// the platform on the relative pose alone (no isolation).
    SafeCentre = 5,
    /// Safe on the accelerometers: the PSD pose is out, the capture law holds
    /// the platform on the pose predicted from the last one, for
    /// `supervisor.hold_s` at most.
    SafeHold = 6,
}

/// The values of [`Estimate::valid`].
pub mod validity {
    /// Nothing in the estimate can be flown on.
    pub const INVALID: u32 = 0;
    /// Every part of the estimate holds.
    pub const VALID: u32 = 1;
    /// The relative pose and velocity hold, from the PSDs alone; the
    /// absolute motion does not (accelerometer channels out).
    pub const PSD_ONLY: u32 = 2;
    /// The relative pose is a prediction on the accelerometers from the last
    /// PSD pose (too few PSD channels left); it drifts.
    pub const ACCEL_ONLY: u32 = 3;
}

/// Output of the supervisor at tick k.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Supervision {
    pub tick: u64,
    pub mode: Mode,
    /// Weight (0–1) of the capture law against the mix of the blends: 1 in
    /// Levitate and Capture, where it acts alone; in Isolate it falls from 1 to
    /// 0 over `supervisor.levitate_release_s` after Levitate, then stays 0.
    pub capture_weight: f64,
    /// Isolate only: weight (0–1) of the centring blend (both loops through the
    /// higher centring crossover, `Wrench::centring`) against the isolation
    /// blend. Scheduled on the gap use of the drift and rate-limited, so that
    /// clearance is managed continuously and never by a jump (docs/control.md).
    pub centring_weight: f64,
    /// Gap use at every coil (largest axis |displacement| / clearance).
    pub gap_fraction: [f64; 8],
    pub max_gap_fraction: f64,
    /// Ticks so far with a gap fraction ≥ 1 (estimated from the sensors).
    pub collision_ticks: u64,
}

/// Output of the allocator at tick k: applied by the plant during [k, k+1).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Coils {
    pub tick: u64,
    /// Commanded coil currents (A), within the current limit.
    pub current_cmd_a: [f64; 8],
    /// Requested wrench (N, N·m) the allocator was asked for, bias excluded.
    pub requested: [f64; 6],
    /// Wrench the commanded currents produce at the estimated attitude, bias excluded.
    pub achieved: [f64; 6],
    /// Factor (0–1] the dynamic part was scaled by to respect the current limit.
    pub saturation_scale: f64,
    /// Bit a: coil a + 1 is flown around, configured as failed or found
    /// faulty from its measured current; its amplifier's inhibit line is
    /// set, so the coil carries nothing whatever the amplifier does.
    pub failed_coils: u64,
}

/// Published by every process about every 100 ms of wall time, whether or not
/// it is making progress, so a hung process (not only a dead one) is seen.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Heartbeat {
    /// Index in [`PROCESSES`].
    pub process: u32,
    /// 1 once the process has finished its last tick.
    pub finished: u32,
    /// Heartbeats sent so far by this process.
    pub seq: u64,
    /// Ticks completed so far.
    pub ticks_done: u64,
    /// Real-time clock only: ticks whose inputs were not all there by the deadline.
    pub deadline_misses: u64,
    /// Messages this process could not deliver because a reader's buffer was full
    /// (real-time clock only; in lockstep a full buffer blocks, never drops).
    pub overflows: u64,
}

/// The supervisor process's watchdog: which processes have been silent for
/// longer than the heartbeat timeout.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Health {
    /// Bit i set: process [`PROCESSES`]\[i\] has not sent a heartbeat within the timeout.
    pub silent_mask: u32,
    /// The longest silence among them (ms).
    pub longest_silence_ms: u32,
    /// Health reports sent so far.
    pub seq: u64,
    /// Deadline misses of every process, added up from their latest
    /// heartbeats (real time; 0 in lockstep).
    pub deadline_misses: u64,
}

/// Real time only: what one published step of a node read. In lockstep a
/// node's inputs of tick k are the messages of tick k; in real time a node
/// acts on its newest input and falls back on the last it had, so replay
/// needs to be told. Ticks the node skipped are stepped on the inputs of its
/// previous traced step (`runtime::process::Process::catch_up`) and are not
/// traced.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Trace {
    /// Index in [`PROCESSES`].
    pub process: u32,
    /// Bit i set: input i was no message at all (none had come yet: the
    /// type's default was used).
    pub defaulted: u32,
    /// The step's tick (its output's tick).
    pub tick: u64,
    /// The tick of each input used, in the order the node reads them
    /// (`u64::MAX` for the plant's currents before the loop's first answer).
    pub inputs: [u64; 4],
    /// How many of `inputs` are used.
    pub count: u64,
}

/// Trace input tick of the plant's currents before any coils came.
pub const INITIAL_COILS_TICK: u64 = u64::MAX;

stamped!(Sensors, Truth, Estimate, Wrench, Supervision, Coils, Trace);

impl Mode {
    /// Every mode, in the order of their numbers.
    pub const ALL: [Mode; 7] = [
        Mode::Idle,
        Mode::Levitate,
        Mode::Isolate,
        Mode::Capture,
        Mode::Safe,
        Mode::SafeCentre,
        Mode::SafeHold,
    ];

    /// One of the three forms of Safe.
    pub fn is_safe(self) -> bool {
        matches!(self, Mode::Safe | Mode::SafeCentre | Mode::SafeHold)
    }

    /// The mode of a number, `None` for a number no mode has.
    pub fn from_u32(n: u32) -> Option<Mode> {
        Mode::ALL.get(n as usize).copied()
    }
}

mod fields;
pub use fields::{
    distinct_scalars, first_difference, first_difference_in, Digest, Fields, FieldsMut, Run,
    Scalars, ScalarsMut, Slot, Value,
};

#[cfg(test)]
mod tests {
    use super::*;

    fn scalar_bytes(m: &impl Fields) -> usize {
        let mut n = 0;
        m.fields(&mut |_, _, v| {
            n += match v {
                Value::U32(_) | Value::Mode(_) => 4,
                _ => 8,
            }
        });
        n
    }

    /// The named walk and the inlined one give the same values in the same
    /// order, for every message type, on a message with every scalar distinct.
    #[test]
    fn values_walk_the_fields_in_their_order() {
        fn check<T: Fields + FieldsMut + Default>() {
            let m: T = distinct_scalars();
            let mut named = Vec::new();
            m.fields(&mut |_, _, v| named.push(v.bits()));
            let mut plain = Vec::new();
            m.values(&mut |v| plain.push(v.bits()));
            assert_eq!(named, plain, "{}", std::any::type_name::<T>());
            let mut runs = Vec::new();
            m.runs(&mut |r| match r {
                Run::F64s(s) => runs.extend(s.iter().map(|x| x.to_bits())),
                Run::U64s(s) => runs.extend_from_slice(s),
                Run::One(v) => runs.push(v.bits()),
            });
            assert_eq!(named, runs, "{}", std::any::type_name::<T>());
            let mut unique = named.clone();
            unique.sort_unstable();
            unique.dedup();
            assert!(
                unique.len() > named.len() / 2,
                "the test's message is not varied"
            );
        }
        crate::for_each_message_type!(check);
    }

    /// A field left out of `fields!` would escape every digest and diff.
    #[test]
    fn fields_cover_every_byte_but_padding() {
        use std::mem::size_of;
        assert_eq!(scalar_bytes(&Sensors::default()), size_of::<Sensors>());
        assert_eq!(scalar_bytes(&Truth::default()), size_of::<Truth>());
        assert_eq!(scalar_bytes(&Estimate::default()), size_of::<Estimate>());
        assert_eq!(scalar_bytes(&Wrench::default()), size_of::<Wrench>());
        // `mode` (4 bytes) is followed by 4 bytes of padding before an f64.
        assert_eq!(
            scalar_bytes(&Supervision::default()) + 4,
            size_of::<Supervision>()
        );
        assert_eq!(scalar_bytes(&Coils::default()), size_of::<Coils>());
        assert_eq!(scalar_bytes(&Heartbeat::default()), size_of::<Heartbeat>());
        assert_eq!(scalar_bytes(&Health::default()), size_of::<Health>());
        assert_eq!(scalar_bytes(&Trace::default()), size_of::<Trace>());
    }

    #[test]
    fn modes_round_trip_through_their_numbers() {
        for m in Mode::ALL {
            assert_eq!(Mode::from_u32(m as u32), Some(m));
        }
        assert_eq!(Mode::from_u32(7), None);
    }

    /// `fields_mut` walks the same scalars, in the same order, as `fields`.
    #[test]
    fn fields_mut_mirrors_fields() {
        let mut t = Truth::default();
        let mut n = 0u64;
        t.fields_mut(&mut |_, _, slot| {
            n += 1;
            match slot {
                Slot::F64(v) => *v = n as f64,
                Slot::U64(v) => *v = n,
                Slot::U32(v) => *v = n as u32,
                Slot::Mode(_) => {}
            }
        });
        let mut k = 0u64;
        t.fields(&mut |_, _, v| {
            k += 1;
            match v {
                Value::F64(x) => assert_eq!(x, k as f64),
                Value::U64(x) => assert_eq!(x, k),
                _ => unreachable!(),
            }
        });
        assert_eq!(k, n);
        assert_eq!(t.tick, 1);
        assert_eq!(t.max_gap_fraction, n as f64);
    }

    #[test]
    fn digests_and_differences_see_every_bit() {
        let a = Coils::default();
        let mut b = a;
        b.achieved[4] = -0.0;
        let (mut da, mut db) = (Digest::default(), Digest::default());
        da.add(&a);
        db.add(&b);
        assert_ne!(da, db);
        let (field, index, _, vb) = first_difference(&a, &b).unwrap();
        assert_eq!((field, index), ("achieved", 4));
        assert_eq!(vb.bits(), (-0.0f64).to_bits());
        assert_eq!(first_difference(&a, &a), None);
    }
}

/// Every message goes through iceoryx2's shared memory as is.
///
/// SAFETY: each type is `#[repr(C)]` (or `#[repr(u32)]` for `Mode`), `Copy`,
/// and made only of integers, `f64`s, fixed arrays of them and `Mode`; no
/// pointer, no heap, no lifetime. The type names carry the schema version so a
/// process built against another layout cannot open the same service.
mod zero_copy {
    use super::*;
    use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

    macro_rules! zero_copy_send {
        ($($t:ident),*) => {$(
            unsafe impl ZeroCopySend for $t {
                unsafe fn type_name() -> &'static str {
                    concat!("maglev::msgs::", stringify!($t), "/v", schema_version!())
                }
            }
        )*};
    }
    zero_copy_send!(
        Sensors,
        Truth,
        Estimate,
        Wrench,
        Mode,
        Supervision,
        Coils,
        Heartbeat,
        Health,
        Trace
    );

    /// Processes built from different layouts must not open each other's
    /// services: the type names carry the schema version.
    #[test]
    fn iceoryx2_type_names_follow_the_schema_version() {
        let suffix = format!("/v{SCHEMA_VERSION}");
        // SAFETY: `type_name` only returns a static string.
        let names = unsafe {
            [
                <Sensors as ZeroCopySend>::type_name(),
                <Mode as ZeroCopySend>::type_name(),
                <Trace as ZeroCopySend>::type_name(),
            ]
        };
        for name in names {
            assert!(name.ends_with(&suffix), "{name}");
        }
        assert_eq!(names[0], format!("maglev::msgs::Sensors{suffix}"));
    }
}
