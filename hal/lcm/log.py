"""LCM event logs as `lcm-logger` writes them: `LogReader` (never stops on bad input; every
skip a counted warning) and `LogWriter` (files lcm-logplayer and lcm-logfilter open).

Reader robustness (see `LogReader.warning_counts`): a bad sync word resyncs at the next
`ED A1 DA 01` (skipped bytes are counted); an implausible header (channel length outside 1..999,
negative payload length, a channel name that is not printable text, or an event running past the
end of the file while a valid event follows) is treated the same way; so is an event not followed
by a sync word while another event starts inside the span it claims (a damaged length,
`bad_length`); a truncated last event is dropped; an unknown fingerprint (on any channel), a
fingerprint that is not a type the channel carries, and a payload that does not decode (short,
trailing bytes, negative array size, bad string) each skip that one event. `LCM_SELF_TEST`
events (lcm's loopback check) are not messages and are passed over.
"""

from __future__ import annotations

import difflib
import logging
import mmap
import struct
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Iterable, Iterator

from .catalogue import (
    CHANNELS, GENERATIONS, TYPES_BY_FINGERPRINT, detect_generation, get_type, resolve,
    type_names_for,
)
from .convert import from_hal, to_hal
from .types import DecodeError, EncodeError, LcmError, StructType

log = logging.getLogger(__name__)

SYNC = 0xEDA1DA01
#: What lcm publishes on LCM_SELF_TEST when a process opens it (not a typed message).
LCM_SELF_TEST = b"lcm self test"
SYNC_BYTES = b"\xed\xa1\xda\x01"
_HEADER = struct.Struct(">Iqqii")          # sync, event number, timestamp, channel len, data len
HEADER_SIZE = _HEADER.size                 # 28
MAX_CHANNEL_LENGTH = 999

# =========================================================================================
# Reading logs
# =========================================================================================

@dataclass(frozen=True)
class Event:
    """One record of a log: event number, logger timestamp [us], channel, raw payload, and the
    byte offset where the record starts."""

    number: int
    timestamp: int
    channel: str
    data: bytes
    offset: int = 0

    @property
    def fingerprint(self) -> int | None:
        return struct.unpack_from(">Q", self.data)[0] if len(self.data) >= 8 else None


@dataclass(frozen=True, eq=False)
class Message:
    """A decoded event. `utime` is the message's own utime (the time to replay and evaluate
    by), or the event timestamp when the type has none (`utime_from_event`)."""

    event: Event
    type: StructType
    value: dict
    utime: int
    utime_from_event: bool = False

    @property
    def channel(self) -> str:
        return self.event.channel

    @property
    def number(self) -> int:
        return self.event.number

    @property
    def timestamp(self) -> int:
        return self.event.timestamp

    def to_hal(self):
        """The hal.messages dataclass for this message, or None when there is none."""
        return to_hal(self.type, self.value)


@dataclass(frozen=True)
class LogWarning:
    kind: str           # resync, bad_header, bad_length, truncated, short_payload, unknown_channel,
                        # unknown_fingerprint, wrong_type, decode_error
    offset: int
    message: str
    channel: str | None = None

    def __str__(self) -> str:
        return f"byte {self.offset}: {self.message}"


class LogReader:
    """Read an LCM event log: `events()` (framing only), `messages()` (decoded), `summary()`.

    `channels`: extra or replacement channel -> type entries, e.g. {"MY_POSE": "pose2D_t"}.
    A channel in neither table is decoded by its fingerprint alone (`by_fingerprint` names them).
    `generation`: the message generation the log was written in (see `resolve`; None: the
    channel table's first type that fits, newest generation first).
    Counters (`warnings`, `warning_counts`, `skipped_bytes`) describe the latest pass; each call
    of events()/messages() starts a new pass. Nothing raises on bad data; see the module doc.
    """

    #: warnings beyond this many per kind are counted, not stored nor logged
    KEEP_WARNINGS = 50

    def __init__(self, path, channels: dict[str, "str | Iterable[str]"] | None = None,
                 generation: str | None = None):
        self.path = Path(path)
        if generation is not None and generation not in GENERATIONS:
            hint = difflib.get_close_matches(str(generation), GENERATIONS, n=1)
            raise LcmError(f"unknown message generation '{generation}'"
                           + (f" (did you mean '{hint[0]}'?)" if hint else f"; generations: {', '.join(GENERATIONS)}"))
        self.generation = generation
        self.channels = dict(CHANNELS)
        for ch, types in (channels or {}).items():
            names = (types,) if isinstance(types, (str, StructType)) else tuple(types)
            self.channels[ch] = tuple(get_type(n).qualified_name for n in names)
        self._reset()

    def _reset(self) -> None:
        self.warnings: list[LogWarning] = []
        self.warning_counts: Counter = Counter()
        self.by_fingerprint: set[str] = set()
        self.self_tests = 0
        self.skipped_bytes = 0
        self.size = 0

    def _warn(self, kind: str, offset: int, message: str, channel: str | None = None) -> None:
        self.warning_counts[kind] += 1
        if self.warning_counts[kind] <= self.KEEP_WARNINGS:
            w = LogWarning(kind, offset, message, channel)
            self.warnings.append(w)
            log.warning("%s: %s", self.path.name, w)

    @property
    def warning_total(self) -> int:
        return sum(self.warning_counts.values())

    # --- framing --------------------------------------------------------------------------
    def events(self) -> Iterator[Event]:
        """Every well-framed event in file order."""
        self._reset()
        with open(self.path, "rb") as fh:
            size = self.size = fh.seek(0, 2)
            if size == 0:
                return
            with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as buf:
                yield from self._frame(buf, size)

    def _plausible(self, buf, pos: int, size: int) -> tuple | None:
        """(number, timestamp, channel, data start, end) if a full, sane event starts at pos."""
        if size - pos < HEADER_SIZE or buf[pos:pos + 4] != SYNC_BYTES:
            return None
        _, num, ts, clen, dlen = _HEADER.unpack_from(buf, pos)
        if not 0 < clen <= MAX_CHANNEL_LENGTH or dlen < 0:
            return None
        start = pos + HEADER_SIZE
        end = start + clen + dlen
        if end > size:
            return None
        try:
            channel = bytes(buf[start:start + clen]).decode("utf-8")
        except UnicodeDecodeError:
            return None
        if not channel.isprintable():
            return None
        return num, ts, channel, start + clen, end

    def _next_sync(self, buf, start: int, size: int) -> int:
        """Offset of the next plausible event at or after start, or -1."""
        pos = start
        while True:
            pos = buf.find(SYNC_BYTES, pos)
            if pos < 0:
                return -1
            if self._plausible(buf, pos, size) is not None:
                return pos
            pos += 1

    def _skip_to(self, buf, pos: int, size: int, kind: str, why: str) -> int:
        nxt = self._next_sync(buf, pos + 1, size)
        skipped = (nxt if nxt >= 0 else size) - pos
        self.skipped_bytes += skipped
        where = f"resynced at byte {nxt}" if nxt >= 0 else "no event follows"
        self._warn(kind, pos, f"{why}: skipped {skipped} bytes, {where}")
        return nxt

    def _frame(self, buf, size: int) -> Iterator[Event]:
        pos = 0
        while pos < size:
            remaining = size - pos
            if remaining < HEADER_SIZE:
                if buf[pos:pos + min(4, remaining)] == SYNC_BYTES[:min(4, remaining)]:
                    self._warn("truncated", pos, f"the last event is cut off in its header ({remaining} bytes)")
                else:
                    self._warn("resync", pos, f"{remaining} stray bytes at the end of the log")
                self.skipped_bytes += remaining
                return
            if buf[pos:pos + 4] != SYNC_BYTES:
                pos = self._skip_to(buf, pos, size, "resync", "no sync word")
                if pos < 0:
                    return
                continue
            ok = self._plausible(buf, pos, size)
            if ok is None:
                _, num, ts, clen, dlen = _HEADER.unpack_from(buf, pos)
                sane = 0 < clen <= MAX_CHANNEL_LENGTH and dlen >= 0
                if sane and pos + HEADER_SIZE + clen + dlen > size and self._next_sync(buf, pos + 1, size) < 0:
                    have = size - pos
                    self._warn("truncated", pos, f"the last event (number {num}) is cut off: {have} of "
                                                 f"{HEADER_SIZE + clen + dlen} bytes")
                    self.skipped_bytes += have
                    return
                pos = self._skip_to(buf, pos, size, "bad_header",
                                    f"implausible event header (channel length {clen}, payload length {dlen})")
                if pos < 0:
                    return
                continue
            num, ts, channel, dstart, end = ok
            if end + 4 <= size and buf[end:end + 4] != SYNC_BYTES:
                # No sync word where this event says it ends: when another event starts inside
                # the span it claims, its length is damaged (a flipped bit would swallow the
                # events behind it); resync there instead of trusting it.
                nxt = self._next_sync(buf, pos + 1, size)
                if 0 <= nxt < end:
                    self.skipped_bytes += nxt - pos
                    self._warn("bad_length", pos, f"event {num} on {channel} claims {end - pos} bytes but the "
                                                  f"next event starts {nxt - pos} bytes in: skipped to it")
                    pos = nxt
                    continue
            yield Event(num, ts, channel, bytes(buf[dstart:end]), pos)
            pos = end

    # --- decoding -------------------------------------------------------------------------
    def messages(self, channels: Iterable[str] | None = None) -> Iterator[Message]:
        """Decoded messages in file order; `channels` limits decoding to those channels (other
        events are passed over silently)."""
        wanted = None if channels is None else set(channels)
        self.channel_events: Counter = Counter()
        self.channel_types: dict[str, set[str]] = {}
        self.channel_fingerprints: dict[str, set[int]] = {}
        for ev in self.events():
            self.channel_events[ev.channel] += 1
            if wanted is not None and ev.channel not in wanted:
                continue
            msg = self._decode_event(ev)
            if msg is not None:
                yield msg

    __iter__ = messages

    def _decode_event(self, ev: Event) -> Message | None:
        if ev.channel == "LCM_SELF_TEST" and ev.data == LCM_SELF_TEST:
            self.self_tests += 1            # lcm's own loopback check when a process starts: no message
            return None
        fp = ev.fingerprint
        if fp is None:
            self._warn("short_payload", ev.offset, f"event {ev.number} on {ev.channel}: payload of "
                                                   f"{len(ev.data)} bytes has no fingerprint", ev.channel)
            return None
        known = type_names_for(fp)
        self.channel_types.setdefault(ev.channel, set()).update(known or [f"unknown {fp:016x}"])
        self.channel_fingerprints.setdefault(ev.channel, set()).add(fp)
        expected = self.channels.get(ev.channel)
        if expected is None and not TYPES_BY_FINGERPRINT.get(fp):
            what = " = ".join(known) if known else "an unknown type"
            self._warn("unknown_channel", ev.offset, f"event {ev.number}: unknown channel '{ev.channel}' "
                                                     f"(fingerprint {fp:016x}, {what}); skipped", ev.channel)
            return None
        # A channel nobody documented (OPTITRACK_CHANNEL, a team's own names) is decoded by
        # its fingerprint alone.
        t = resolve(ev.channel, fp, self.channels, self.generation)
        if expected is None:
            self.by_fingerprint.add(ev.channel)
        if t is None:
            if known:
                self._warn("wrong_type", ev.offset, f"event {ev.number} on {ev.channel} carries "
                                                    f"{' = '.join(known)}, expected {' or '.join(expected)}; "  # type: ignore[arg-type]  # None only for a channel resolved by its fingerprint
                                                    f"skipped", ev.channel)
            else:
                self._warn("unknown_fingerprint", ev.offset, f"event {ev.number} on {ev.channel}: unknown "
                                                             f"fingerprint {fp:016x}; skipped", ev.channel)
            return None
        try:
            value = t.decode(ev.data)
        except DecodeError as e:
            self._warn("decode_error", ev.offset, f"event {ev.number} on {ev.channel}: {e}; skipped", ev.channel)
            return None
        ut = value.get("utime") if t.has_utime else None
        if isinstance(ut, int) and ut > 0:
            return Message(ev, t, value, ut)
        return Message(ev, t, value, ev.timestamp, utime_from_event=True)

    # --- summary --------------------------------------------------------------------------
    def summary(self) -> dict:
        """One full pass: counts per channel and type, time spans, warnings."""
        per: dict[str, dict] = {}
        types: Counter = Counter()
        first_ts = last_ts = None
        first_ut = last_ut = None
        decoded = 0
        for msg in self.messages():
            decoded += 1
            types[msg.type.qualified_name] += 1
            c = per.setdefault(msg.channel, {"decoded": 0, "type": msg.type.qualified_name,
                                             "first_utime": msg.utime, "last_utime": msg.utime})
            c["decoded"] += 1
            c["first_utime"] = min(c["first_utime"], msg.utime)
            c["last_utime"] = max(c["last_utime"], msg.utime)
            first_ut = msg.utime if first_ut is None else min(first_ut, msg.utime)
            last_ut = msg.utime if last_ut is None else max(last_ut, msg.utime)
            first_ts = msg.timestamp if first_ts is None else min(first_ts, msg.timestamp)
            last_ts = msg.timestamp if last_ts is None else max(last_ts, msg.timestamp)
        channels = {}
        for ch in sorted(self.channel_events):
            c = per.get(ch, {"decoded": 0, "type": None})
            entry = {"events": self.channel_events[ch], "decoded": c["decoded"], "type": c["type"],
                     "fingerprint_types": sorted(self.channel_types.get(ch, ()))}
            if c["decoded"]:
                span = (c["last_utime"] - c["first_utime"]) / 1e6
                entry.update(first_utime=c["first_utime"], last_utime=c["last_utime"], span_s=round(span, 6),
                             rate_hz=round((c["decoded"] - 1) / span, 3) if span > 0 else None)
            channels[ch] = entry
        return {
            "path": str(self.path),
            "bytes": self.size,
            "events": sum(self.channel_events.values()),
            "decoded": decoded,
            "channels": channels,
            "types": dict(sorted(types.items())),
            "generation": self.generation or detect_generation(self.channel_fingerprints),
            "by_fingerprint": sorted(self.by_fingerprint),
            "first_utime": first_ut,
            "last_utime": last_ut,
            "duration_s": round((last_ut - first_ut) / 1e6, 6) if decoded else 0.0,  # type: ignore[operator]  # set once a message is decoded
            "first_timestamp": first_ts,
            "last_timestamp": last_ts,
            "warnings": dict(sorted(self.warning_counts.items())),
            "warning_count": self.warning_total,
            "skipped_bytes": self.skipped_bytes,
            "warning_messages": [str(w) for w in self.warnings[:20]],
        }


# =========================================================================================
# Writing logs
# =========================================================================================

class LogWriter:
    """Write an LCM event log, as lcm-logger does: events numbered 0, 1, 2, ... and stamped
    with a receive time [us] (here, by default, `timestamp_offset` + the message's utime, kept
    non-decreasing; pass `timestamp=` to set it).

    `write(channel, message)` takes a hal.messages dataclass (type from `HAL_TYPES`, or `type=`),
    a dict with `type=`, or an already encoded payload (bytes).
    """

    def __init__(self, path, timestamp_offset: int = 0, overwrite: bool = True):
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise LcmError(f"{self.path} exists (pass overwrite=True to replace it)")
        self.timestamp_offset = int(timestamp_offset)
        self._fh: BinaryIO | None = open(self.path, "wb")
        self.events_written = 0
        self.last_timestamp = self.timestamp_offset
        self.counts: Counter = Counter()

    def write_event(self, channel: str, data: bytes, timestamp: int) -> int:
        """Append one raw event; returns its event number."""
        if self._fh is None:
            raise LcmError(f"{self.path}: the log is closed")
        raw = channel.encode("utf-8")
        if not 0 < len(raw) <= MAX_CHANNEL_LENGTH:
            raise LcmError(f"channel name of {len(raw)} bytes")
        num = self.events_written
        self._fh.write(_HEADER.pack(SYNC, num, int(timestamp), len(raw), len(data)) + raw + bytes(data))
        self.events_written += 1
        self.last_timestamp = max(self.last_timestamp, int(timestamp))
        self.counts[channel] += 1
        return num

    def write(self, channel: str, message, type: "str | StructType | None" = None,
              timestamp: int | None = None) -> int:
        if isinstance(message, (bytes, bytearray, memoryview)):
            data = bytes(message)
            utime = None
        elif isinstance(message, dict):
            if type is None:
                found = CHANNELS.get(channel)
                if not found:
                    raise EncodeError(f"write({channel!r}, dict): pass type= (the channel is not a known one)")
                type = found[0]
            t = get_type(type)
            data = t.encode(message)
            utime = message.get("utime") if t.has_utime else None
        else:
            t, value = from_hal(message, type)
            data = t.encode(value)
            utime = value.get("utime")
        if timestamp is None:
            ts = self.timestamp_offset + int(utime) if utime is not None else self.last_timestamp
            timestamp = max(ts, self.last_timestamp)
        return self.write_event(channel, data, timestamp)

    def flush(self) -> None:
        if self._fh is not None:
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    @property
    def closed(self) -> bool:
        return self._fh is None

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_log(path, channels: Iterable[str] | None = None) -> list[Message]:
    """Every decoded message of a log, in file order (convenience for small logs)."""
    return list(LogReader(path).messages(channels))
