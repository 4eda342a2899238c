//! How a message is written in a recording: CDR (little-endian, the
//! encoding ROS 2 uses) described by a `ros2msg` schema generated from the
//! message's own field walk (`msgs::Fields`).
//!
//! Why CDR and not JSON: CDR stores every `f64` as its 8 bytes, so a recorded
//! NaN keeps its payload and −0.0 its sign, and decoding is exact by
//! construction rather than by a float-printing algorithm; JSON has no NaN or
//! infinity at all, and a sensor can send both. CDR is also about 3× smaller
//! than JSON text and costs no float formatting in the recorder. Foxglove
//! decodes `ros2msg` + `cdr` without plugins, and so do the official readers
//! (Python: `mcap` with `mcap-ros2-support`).

use msgs::{
    Coils, Estimate, Fields, FieldsMut, Health, Heartbeat, Mode, Run, Sensors, Slot, Supervision,
    Trace, Truth, Value, Wrench,
};

/// The schema encoding, message encoding and package of every channel.
pub const SCHEMA_ENCODING: &str = "ros2msg";
pub const MESSAGE_ENCODING: &str = "cdr";
pub const PACKAGE: &str = "maglev_msgs";

/// CDR's encapsulation header: plain CDR, little-endian.
const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// A message type that can be recorded.
pub trait Recordable: Fields + FieldsMut + Default + Copy + std::fmt::Debug + 'static {
    /// The type's name in the schema (`maglev_msgs/msg/<TYPE>`).
    const TYPE: &'static str;
}

macro_rules! recordable {
    ($($t:ident),*) => {$(impl Recordable for $t { const TYPE: &'static str = stringify!($t); })*};
}
recordable!(
    Sensors,
    Truth,
    Estimate,
    Wrench,
    Supervision,
    Coils,
    Heartbeat,
    Health,
    Trace
);

/// The schema name of a type, as Foxglove and ROS 2 tools expect it.
pub fn schema_name<T: Recordable>() -> String {
    format!("{PACKAGE}/msg/{}", T::TYPE)
}

/// One field of a message layout: its name, scalar type and array length
/// (`None` for a scalar).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldLayout {
    pub name: &'static str,
    pub ros_type: &'static str,
    pub len: Option<usize>,
}

fn ros_type(v: Value) -> &'static str {
    match v {
        Value::U64(_) => "uint64",
        Value::U32(_) | Value::Mode(_) => "uint32",
        Value::F64(_) => "float64",
    }
}

/// The layout of a message type, from its field walk: consecutive scalars of
/// one name are one array field.
pub fn layout<T: Recordable>() -> Vec<FieldLayout> {
    let mut out: Vec<FieldLayout> = Vec::new();
    T::default().fields(&mut |name, index, v| match out.last_mut() {
        Some(last) if last.name == name && index > 0 => {
            last.len = Some(index + 1);
        }
        _ => out.push(FieldLayout {
            name,
            ros_type: ros_type(v),
            len: None,
        }),
    });
    out
}

/// The `ros2msg` schema text of a type. The supervisor's mode is a `uint32`
/// with one named constant per mode, so a reader sees the names.
pub fn ros2msg_schema<T: Recordable>() -> String {
    let mut text = format!(
        "# {PACKAGE}/{} (maglev message schema version {})\n",
        T::TYPE,
        msgs::SCHEMA_VERSION
    );
    let mut has_mode = false;
    T::default().fields(&mut |_, _, v| has_mode |= matches!(v, Value::Mode(_)));
    if has_mode {
        for m in Mode::ALL {
            text += &format!(
                "uint32 MODE_{}={}\n",
                format!("{m:?}").to_uppercase(),
                m as u32
            );
        }
    }
    for f in layout::<T>() {
        match f.len {
            Some(n) => text += &format!("{}[{n}] {}\n", f.ros_type, f.name),
            None => text += &format!("{} {}\n", f.ros_type, f.name),
        }
    }
    text
}

/// A recorded schema text this build reads: the same fields in the same
/// order, or the first of them (the comment line included, which names the schema version), and
/// named constants (`uint32 MODE_SAFE=4`) that this build's text also has. An
/// older build that knew fewer modes wrote a subset of ours; a message of it
/// decodes the same (its mode numbers keep their meaning), which is what lets
/// recordings made before SafeCentre and SafeHold (issue 12) replay. An
/// older build may also have had fewer fields at the end (the measured coil
/// currents came later): its messages decode with ours at their defaults.
/// Returns the recorded fields' count, or `None` when the layouts differ.
pub fn schema_compatible(recorded: &[u8], ours: &[u8]) -> Option<usize> {
    let (Ok(recorded), Ok(ours)) = (std::str::from_utf8(recorded), std::str::from_utf8(ours))
    else {
        return None;
    };
    let split = |t: &str| -> (Vec<String>, Vec<String>) {
        let (constants, fields): (Vec<&str>, Vec<&str>) = t.lines().partition(|l| l.contains('='));
        (
            fields.into_iter().map(str::to_owned).collect(),
            constants.into_iter().map(str::to_owned).collect(),
        )
    };
    let (rec_fields, rec_constants) = split(recorded);
    let (our_fields, our_constants) = split(ours);
    let prefix = rec_fields.len() <= our_fields.len()
        && rec_fields.iter().zip(&our_fields).all(|(a, b)| a == b);
    (prefix && rec_constants.iter().all(|c| our_constants.contains(c)))
        .then(|| rec_fields.iter().filter(|l| !l.starts_with('#')).count())
}

/// Bytes the largest message's CDR payload may take, header included (the
/// largest, Estimate, takes 516; a test checks every type fits).
const MAX_ENCODED: usize = 1024;

/// Append a message in CDR to `out` (cleared first). Never allocates once
/// `out` has grown to the largest message.
pub fn encode<T: Recordable>(msg: &T, out: &mut Vec<u8>) {
    out.clear();
    append(msg, out);
}

/// [`encode`] onto the end of `out` (the recorder's open chunk).
#[inline]
pub fn append<T: Recordable>(msg: &T, out: &mut Vec<u8>) {
    // The scalars go into a zeroed buffer on the stack at their aligned
    // offsets (the padding stays zero), then into `out` in one copy: a push
    // per scalar into the vector cost the recorder's thread more than
    // the loop it records.
    let mut buf = [0u8; MAX_ENCODED];
    buf[..CDR_LE.len()].copy_from_slice(&CDR_LE);
    let mut body = Cdr {
        buf: &mut buf[CDR_LE.len()..],
        len: 0,
    };
    msg.runs(&mut |r| match r {
        Run::F64s(xs) => body.put_all(xs, |x| x.to_bits().to_le_bytes()),
        Run::U64s(xs) => body.put_all(xs, |x| x.to_le_bytes()),
        Run::One(Value::U64(x)) => body.put(x.to_le_bytes()),
        Run::One(Value::F64(x)) => body.put(x.to_bits().to_le_bytes()),
        Run::One(Value::U32(x)) => body.put(x.to_le_bytes()),
        Run::One(Value::Mode(m)) => body.put((m as u32).to_le_bytes()),
    });
    let len = CDR_LE.len() + body.len;
    out.extend_from_slice(&buf[..len]);
}

/// A CDR body being written: what follows the encapsulation header.
struct Cdr<'a> {
    buf: &'a mut [u8],
    len: usize,
}

impl Cdr<'_> {
    /// CDR aligns each primitive to its size, counted from the body's start.
    #[inline(always)]
    fn put<const N: usize>(&mut self, bytes: [u8; N]) {
        // N is 4 or 8: rounding up is a mask.
        let at = (self.len + N - 1) & !(N - 1);
        self.buf[at..at + N].copy_from_slice(&bytes);
        self.len = at + N;
    }

    /// An array of 8-byte scalars: aligned once, then one bounds check for
    /// the whole run.
    #[inline(always)]
    fn put_all<T: Copy>(&mut self, xs: &[T], bytes: impl Fn(T) -> [u8; 8]) {
        let at = (self.len + 7) & !7;
        let end = at + 8 * xs.len();
        for (d, &x) in self.buf[at..end].chunks_exact_mut(8).zip(xs) {
            d.copy_from_slice(&bytes(x));
        }
        self.len = end;
    }
}

/// Why a payload could not be decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    #[error("not little-endian plain CDR (encapsulation {0:02x?})")]
    Encapsulation([u8; 4]),
    #[error("payload of {got} bytes, the schema needs {need}")]
    Length { got: usize, need: usize },
    #[error("field {field}: {value} is no supervisor mode")]
    Mode { field: &'static str, value: u32 },
}

/// Decode a message written by [`encode`]: exact bits, every field checked.
pub fn decode<T: Recordable>(bytes: &[u8]) -> Result<T, DecodeError> {
    decode_prefix(bytes, usize::MAX)
}

/// Decode a message whose schema has only the first `fields` fields of this
/// build's (an older build's, which had fewer): the rest keep the type's
/// default. `usize::MAX` (or the type's field count) is [`decode`].
pub fn decode_prefix<T: Recordable>(bytes: &[u8], fields: usize) -> Result<T, DecodeError> {
    let mut msg = T::default();
    let need = if fields == usize::MAX {
        encoded_len::<T>()
    } else {
        prefix_len::<T>(fields)
    };
    if bytes.len() < 4 {
        return Err(DecodeError::Length {
            got: bytes.len(),
            need,
        });
    }
    let head = [bytes[0], bytes[1], bytes[2], bytes[3]];
    if head != CDR_LE {
        return Err(DecodeError::Encapsulation(head));
    }
    let body = &bytes[4..];
    if bytes.len() != need {
        return Err(DecodeError::Length {
            got: bytes.len(),
            need,
        });
    }
    let mut at = 0usize;
    let mut err = None;
    let mut word = |size: usize| -> u64 {
        at = at.div_ceil(size) * size;
        let mut b = [0u8; 8];
        b[..size].copy_from_slice(&body[at..at + size]);
        at += size;
        u64::from_le_bytes(b)
    };
    let mut field = FieldCount::default();
    msg.fields_mut(&mut |name, _, slot| {
        if field.next(name) >= fields {
            return;
        }
        match slot {
            Slot::U64(x) => *x = word(8),
            Slot::F64(x) => *x = f64::from_bits(word(8)),
            Slot::U32(x) => *x = word(4) as u32,
            Slot::Mode(m) => {
                let n = word(4) as u32;
                match Mode::from_u32(n) {
                    Some(v) => *m = v,
                    None => {
                        err.get_or_insert(DecodeError::Mode {
                            field: name,
                            value: n,
                        });
                    }
                }
            }
        }
    });
    match err {
        Some(e) => Err(e),
        None => Ok(msg),
    }
}

/// Which field of a walk a scalar belongs to: the walk names every element
/// of an array with the array's name, one after the other.
#[derive(Default)]
struct FieldCount {
    last: Option<&'static str>,
    index: usize,
}

impl FieldCount {
    /// The field index (from 0) of the scalar named `name`.
    fn next(&mut self, name: &'static str) -> usize {
        match self.last {
            Some(l) if l == name => {}
            Some(_) => self.index += 1,
            None => {}
        }
        self.last = Some(name);
        self.index
    }
}

/// Bytes of the CDR payload of a type's first `fields` fields, header
/// included.
fn prefix_len<T: Recordable>(fields: usize) -> usize {
    let mut at = 0usize;
    let mut field = FieldCount::default();
    T::default().fields(&mut |name, _, v| {
        if field.next(name) >= fields {
            return;
        }
        let size = match v {
            Value::U32(_) | Value::Mode(_) => 4,
            _ => 8,
        };
        at = at.div_ceil(size) * size + size;
    });
    4 + at
}

/// The number of fields of a type, as its schema lists them.
pub fn field_count<T: Recordable>() -> usize {
    let mut field = FieldCount::default();
    let mut n = 0;
    T::default().fields(&mut |name, _, _| n = field.next(name) + 1);
    n
}

/// Bytes of a type's CDR payload, header included.
pub fn encoded_len<T: Recordable>() -> usize {
    let mut out = Vec::new();
    encode(&T::default(), &mut out);
    out.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<T: Recordable>(msg: T) {
        let mut buf = Vec::new();
        encode(&msg, &mut buf);
        assert_eq!(buf.len(), encoded_len::<T>());
        let back: T = decode(&buf).unwrap();
        assert_eq!(msgs::first_difference(&msg, &back), None, "{}", T::TYPE);
    }

    /// A message of an older layout with fewer fields at the end decodes
    /// with ours, the missing ones at their defaults; a length that is
    /// neither is refused.
    #[test]
    fn an_older_shorter_layout_decodes_onto_ours() {
        let mut s = msgs::distinct_scalars::<Sensors>();
        let mut full = Vec::new();
        encode(&s, &mut full);
        let fields = field_count::<Sensors>();
        assert_eq!(fields, 6);
        // Before the coils were measured: four fields.
        let older = &full[..prefix_len::<Sensors>(fields - 2)];
        assert_eq!(older.len(), full.len() - 64 - 8);
        let back: Sensors = decode_prefix(older, fields - 2).unwrap();
        s.coil_current_a = [0.0; 8];
        s.coils_tick = msgs::NO_COMMAND;
        assert_eq!(msgs::first_difference(&s, &back), None);
        assert!(decode_prefix::<Sensors>(&full, fields - 2).is_err());
        assert!(decode::<Sensors>(older).is_err());
        assert_eq!(prefix_len::<Sensors>(fields), encoded_len::<Sensors>());
    }

    #[test]
    fn every_bit_survives_including_nan_payloads_and_signed_zero() {
        let mut s = Sensors {
            tick: u64::MAX,
            ..Default::default()
        };
        s.base_accel_mps2[0] = f64::from_bits(0x7ff8_dead_beef_0001);
        s.base_accel_mps2[1] = -0.0;
        s.platform_accel_mps2[2] = f64::INFINITY;
        s.psd_m[7] = f64::MIN_POSITIVE / 3.0;
        round_trip(s);
        let sup = Supervision {
            tick: 7,
            mode: Mode::Capture,
            capture_weight: 0.25,
            ..Default::default()
        };
        round_trip(sup);
        let e = Estimate {
            valid: 1,
            rejected_channels: 0xfffff,
            ..Default::default()
        };
        round_trip(e);
        round_trip(Truth::default());
        round_trip(Wrench::default());
        round_trip(Coils::default());
        round_trip(Heartbeat {
            process: 3,
            finished: 1,
            seq: 9,
            ticks_done: 100,
            deadline_misses: 2,
            overflows: 1,
        });
        round_trip(Health::default());
    }

    /// The CDR layout follows the alignment rules: Supervision has 4 bytes of
    /// padding after `mode` (then two weights), Estimate packs two u32s
    /// before its eight coil currents (no padding: they end 8-aligned), then
    /// the u64 `coils_tick`.
    #[test]
    fn alignment_follows_cdr() {
        assert_eq!(
            encoded_len::<Supervision>(),
            4 + 8 + 4 + 4 + 8 + 8 + 64 + 8 + 8
        );
        assert_eq!(
            encoded_len::<Estimate>(),
            4 + 8 + 62 * 8 + 4 + 4 + 8 * 8 + 8
        );
        assert_eq!(encoded_len::<Heartbeat>(), 4 + 4 + 4 + 8 * 4);
    }

    /// The encoder's bytes are those of the plain rule, scalar by scalar
    /// through the named walk: each value little-endian, aligned to its size
    /// after the header with zeros. Recordings made before the encoder was
    /// made faster hold these bytes.
    #[test]
    fn bytes_are_the_plain_cdr_of_every_scalar() {
        fn reference<T: Recordable>(msg: &T) -> Vec<u8> {
            let mut out = CDR_LE.to_vec();
            msg.fields(&mut |_, _, v| {
                let bytes = v.bits().to_le_bytes();
                let size = match v {
                    Value::U32(_) | Value::Mode(_) => 4,
                    Value::U64(_) | Value::F64(_) => 8,
                };
                while !(out.len() - 4).is_multiple_of(size) {
                    out.push(0);
                }
                out.extend_from_slice(&bytes[..size]);
            });
            out
        }
        fn check<T: Recordable>() {
            let msg: T = msgs::distinct_scalars();
            let mut buf = vec![0xaa; 3];
            encode(&msg, &mut buf);
            assert_eq!(buf, reference(&msg), "{}", T::TYPE);
        }
        msgs::for_each_message_type!(check);
    }

    #[test]
    fn every_type_fits_the_encoders_buffer() {
        fn fits<T: Recordable>() {
            let len = encoded_len::<T>();
            assert!(len <= MAX_ENCODED, "{}: {len} bytes", T::TYPE);
        }
        msgs::for_each_message_type!(fits);
    }

    #[test]
    fn bad_payloads_are_errors_not_panics() {
        let mut buf = Vec::new();
        encode(&Supervision::default(), &mut buf);
        assert!(matches!(
            decode::<Supervision>(&buf[..10]),
            Err(DecodeError::Length { .. })
        ));
        assert!(matches!(
            decode::<Supervision>(&buf[..2]),
            Err(DecodeError::Length { .. })
        ));
        assert!(matches!(
            decode::<Coils>(&buf),
            Err(DecodeError::Length { .. })
        ));
        let mut big_endian = buf.clone();
        big_endian[1] = 0;
        assert!(matches!(
            decode::<Supervision>(&big_endian),
            Err(DecodeError::Encapsulation(_))
        ));
        let mut bad_mode = buf.clone();
        bad_mode[4 + 8] = 99;
        assert_eq!(
            decode::<Supervision>(&bad_mode),
            Err(DecodeError::Mode {
                field: "mode",
                value: 99
            })
        );
    }

    #[test]
    fn schema_text_names_arrays_and_modes() {
        let s = ros2msg_schema::<Supervision>();
        assert!(s.contains("uint32 MODE_CAPTURE=3\n"), "{s}");
        assert!(s.contains("uint32 mode\n"));
        assert!(s.contains("float64[8] gap_fraction\n"));
        assert!(s.contains("uint64 collision_ticks\n"));
        let w = ros2msg_schema::<Wrench>();
        assert!(w.contains("float64[6] filtered\n"), "{w}");
        assert_eq!(schema_name::<Coils>(), "maglev_msgs/msg/Coils");
    }

    #[test]
    fn an_older_schema_with_fewer_modes_or_fields_is_read_and_nothing_else() {
        let ours = "# v2\nuint32 MODE_IDLE=0\nuint32 MODE_SAFE=4\nuint32 MODE_SAFECENTRE=5\nuint64 tick\nuint32 mode\n";
        let older = "# v2\nuint32 MODE_IDLE=0\nuint32 MODE_SAFE=4\nuint64 tick\nuint32 mode\n";
        assert_eq!(
            schema_compatible(older.as_bytes(), ours.as_bytes()),
            Some(2)
        );
        assert_eq!(schema_compatible(ours.as_bytes(), ours.as_bytes()), Some(2));
        // Fewer fields at the end: read, the rest at their defaults.
        let shorter = "# v2\nuint32 MODE_IDLE=0\nuint64 tick\n";
        assert_eq!(
            schema_compatible(shorter.as_bytes(), ours.as_bytes()),
            Some(1)
        );
        let longer = format!("{ours}float64 extra\n");
        assert_eq!(schema_compatible(longer.as_bytes(), ours.as_bytes()), None);
        // A mode we do not know, a mode renumbered, a field changed: refused.
        let newer = format!("{ours}uint32 MODE_OTHER=9\n");
        assert_eq!(schema_compatible(newer.as_bytes(), ours.as_bytes()), None);
        let renumbered = older.replace("MODE_SAFE=4", "MODE_SAFE=3");
        assert_eq!(
            schema_compatible(renumbered.as_bytes(), ours.as_bytes()),
            None
        );
        let field = older.replace("uint32 mode", "uint64 mode");
        assert_eq!(schema_compatible(field.as_bytes(), ours.as_bytes()), None);
        let version = older.replace("# v2", "# v3");
        assert_eq!(schema_compatible(version.as_bytes(), ours.as_bytes()), None);
        assert_eq!(schema_compatible(&[0xff, 0xfe], ours.as_bytes()), None);
    }
}
