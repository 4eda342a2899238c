"""Read a maglev MCAP recording with the official Python readers only.

This is the proof that a recording is readable outside this workspace: the
PyPI `mcap` reader finds every message and `mcap-ros2-support`'s ROS 2
decoder turns each CDR payload into fields using nothing but the `ros2msg`
schema stored in the file. Per channel it prints the message count and a
digest equal to `msgs::Digest` (64-bit FNV-1a over every scalar, in the
schema's field order, each as 8 little-endian bytes: unsigned integers
zero-extended, float64 as its IEEE bits), so the Rust side can check that
every bit came through, NaN payloads and -0.0 included.

A file cut short (a recorder killed mid-run) is read as far as it goes and
reported with "truncated": true. Damage anywhere else (a chunk failing its
CRC, a payload that does not fit its schema, a channel that is not
ros2msg + cdr) is an error.

    usage: python3 read_recording.py RECORDING.mcap

Prints one JSON object on stdout:
    {"channels": {"/coils": {"count": N, "digest": "0x<16 hex>"}, ...},
     "messages": total, "truncated": bool,
     "metadata": {name: {key: value}}, "attachments": [names]}
A finished file lists every channel of its summary, even one with no
messages; a truncated file lists the channels it has messages of.
Exit status 0, or 2 with a one-line error on stderr for a file that is not a
readable recording.
"""

import json
import re
import struct
import sys

from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"

FNV_OFFSET = 0xCBF29CE484222325
FNV_PRIME = 0x100000001B3
MASK64 = (1 << 64) - 1

# The scalar types a maglev message is made of, and how each becomes the 8
# bytes msgs::Digest hashes (Value::bits() as little-endian).
PACKERS = {
    "float64": lambda v: struct.pack("<d", v),
    "uint64": lambda v: v.to_bytes(8, "little"),
    "uint32": lambda v: v.to_bytes(8, "little"),
}
PYTHON_TYPES = {"float64": float, "uint64": int, "uint32": int}

FIELD_LINE = re.compile(r"^(\w+)(?:\[(\d+)\])?\s+(\w+)$")
CONSTANT_LINE = re.compile(r"^\w+\s+\w+\s*=")


class BadRecording(Exception):
    pass


def schema_fields(schema):
    """The fields of a schema text in their order: (name, type, array length
    or None). Only the types a digest has a rule for are accepted, so a schema
    this script does not understand is an error rather than a wrong digest."""
    fields = []
    for raw in schema.data.decode("utf-8").splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line or CONSTANT_LINE.match(line):
            continue
        m = FIELD_LINE.match(line)
        if m is None or m.group(1) not in PACKERS:
            raise BadRecording(f"schema {schema.name}: unsupported line {raw!r}")
        length = int(m.group(2)) if m.group(2) is not None else None
        fields.append((m.group(3), m.group(1), length))
    if not fields:
        raise BadRecording(f"schema {schema.name} has no fields")
    return fields


class Channel:
    def __init__(self, channel, schema):
        if channel.message_encoding != MESSAGE_ENCODING:
            raise BadRecording(
                f"channel {channel.topic}: message encoding "
                f"{channel.message_encoding!r}, not {MESSAGE_ENCODING!r}"
            )
        if schema is None or schema.encoding != SCHEMA_ENCODING:
            got = "none" if schema is None else repr(schema.encoding)
            raise BadRecording(
                f"channel {channel.topic}: schema encoding {got}, not {SCHEMA_ENCODING!r}"
            )
        self.topic = channel.topic
        self.schema_id = schema.id
        self.fields = schema_fields(schema)
        self.count = 0
        self.digest = FNV_OFFSET

    def add(self, decoded):
        # The decoder builds its message class from the same schema text; if
        # its fields differ from ours, one of the two parsed it wrongly.
        slots = list(type(decoded).__slots__)
        if slots != [f[0] for f in self.fields]:
            raise BadRecording(
                f"channel {self.topic}: decoder fields {slots} differ from the schema's"
            )
        h = self.digest
        for name, ros_type, length in self.fields:
            value = getattr(decoded, name)
            values = [value] if length is None else value
            if length is not None and len(values) != length:
                raise BadRecording(
                    f"channel {self.topic}: {name} has {len(values)} elements, not {length}"
                )
            pack = PACKERS[ros_type]
            want = PYTHON_TYPES[ros_type]
            for v in values:
                if type(v) is not want:
                    raise BadRecording(
                        f"channel {self.topic}: {name} decoded as {type(v).__name__}"
                    )
                for b in pack(v):
                    h = ((h ^ b) * FNV_PRIME) & MASK64
        self.digest = h
        self.count += 1


class Refuse(McapDecoderFactory):
    """Asked only after the ROS 2 decoder declined a channel: names why,
    where the library would say only that it found no decoder."""

    def decoder_for(self, message_encoding, schema):
        got = "no schema" if schema is None else f"schema encoding {schema.encoding!r}"
        raise BadRecording(
            f"message encoding {message_encoding!r} with {got}: "
            f"not {MESSAGE_ENCODING!r} with {SCHEMA_ENCODING!r}"
        )


def decoders():
    return [DecoderFactory(), Refuse()]


class Stream:
    """A file seen as a non-seekable stream that notes whether a read ever
    ran past its end. The library fails in several ways on a cut record
    (end of file, a short struct, a chunk that will not decompress); having
    run out of bytes is what tells a cut from damage in the middle."""

    def __init__(self, path):
        self._f = open(path, "rb")
        self.hit_end = False

    def read(self, n=-1):
        data = self._f.read(n)
        if n is not None and n >= 0 and len(data) < n:
            self.hit_end = True
        return data

    def seekable(self):
        return False

    def close(self):
        self._f.close()


def read_linearly(path, visit):
    """Run `visit(reader)` on a fresh streaming reader; returns whether the
    file ended before the records did."""
    stream = Stream(path)
    try:
        visit(make_reader(stream, validate_crcs=True, decoder_factories=decoders()))
        return False
    except BadRecording:
        raise
    except Exception:
        if stream.hit_end:
            return True
        raise
    finally:
        stream.close()


class Recording:
    """What the passes over a file have found so far."""

    def __init__(self):
        self.channels = {}
        self.metadata = {}
        self.attachments = []

    def add_channel(self, channel, schema):
        self.channels[channel.id] = Channel(channel, schema)

    def messages(self, reader):
        # A message's position in the file is the order it was recorded in,
        # and the digest is order-sensitive: log-time order would reorder
        # messages of equal time (heartbeats of several processes in a tick).
        for schema, channel, _, decoded in reader.iter_decoded_messages(log_time_order=False):
            ch = self.channels.get(channel.id)
            if ch is None:
                self.add_channel(channel, schema)
                ch = self.channels[channel.id]
            elif ch.schema_id != schema.id:
                raise BadRecording(f"channel {channel.topic} changed schema")
            ch.add(decoded)

    def read_metadata(self, reader):
        for m in reader.iter_metadata():
            self.metadata[m.name] = dict(m.metadata)

    def read_attachments(self, reader):
        for a in reader.iter_attachments():
            self.attachments.append(a.name)

    def check_counts(self, summary):
        """The summary's own counts: every message it says is there was read."""
        if summary.statistics is None:
            return
        counts = summary.statistics.channel_message_counts
        for cid, ch in self.channels.items():
            if counts.get(cid, 0) != ch.count:
                raise BadRecording(
                    f"channel {ch.topic}: read {ch.count} messages, "
                    f"the summary counts {counts.get(cid, 0)}"
                )

    def report(self, truncated):
        by_topic = {}
        for ch in self.channels.values():
            if ch.topic in by_topic:
                raise BadRecording(f"two channels on topic {ch.topic}")
            by_topic[ch.topic] = {"count": ch.count, "digest": f"0x{ch.digest:016x}"}
        return {
            "channels": dict(sorted(by_topic.items())),
            "messages": sum(c["count"] for c in by_topic.values()),
            "truncated": truncated,
            "metadata": self.metadata,
            "attachments": self.attachments,
        }


def read(path):
    rec = Recording()
    with open(path, "rb") as f:
        try:
            reader = make_reader(f, validate_crcs=True, decoder_factories=decoders())
        except (EndOfFile, struct.error) as e:
            raise BadRecording("not an MCAP file (shorter than its magic)") from e
        except Exception as e:
            raise BadRecording(f"not an MCAP file ({e})") from e
        try:
            summary = reader.get_summary()
        except Exception:
            # No footer to find the summary by: a file cut short, which only
            # a front-to-back pass can read.
            pass
        else:
            if summary is not None:
                for channel in summary.channels.values():
                    rec.add_channel(channel, summary.schemas.get(channel.schema_id))
            rec.messages(reader)
            rec.read_metadata(reader)
            rec.read_attachments(reader)
            if summary is not None:
                rec.check_counts(summary)
            return rec.report(truncated=False)
    truncated = read_linearly(path, rec.messages)
    read_linearly(path, rec.read_metadata)
    read_linearly(path, rec.read_attachments)
    return rec.report(truncated)


def main(argv):
    if len(argv) != 2:
        print("usage: read_recording.py RECORDING.mcap", file=sys.stderr)
        return 2
    path = argv[1]
    try:
        out = read(path)
    except Exception as e:
        text = " ".join(str(e).split()) or type(e).__name__
        print(f"read_recording: {path}: {text}", file=sys.stderr)
        return 2
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
