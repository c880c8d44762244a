"""The MBot Pico's framed binary serial protocol (reference/mbot_serial_protocol.md §2).

A packet is a rosserial-style frame around one packed struct (`hal.mbot.topics`)::

    0xFF  0xFE  len_lo len_hi  len_checksum  topic_lo topic_hi  payload[N]  data_checksum

with checksum(bytes) = 255 - (sum(bytes) mod 256); the length checksum covers bytes 2-3, the
data checksum bytes 5 .. 7+N-1 (topic id and payload). Total length N + 8.

Quirks the code respects:

* Q1: the upstream encoder writes the low bytes as `value % 255`, identical to little-endian
  only below 255. We write plain 16-bit little-endian and refuse N >= 255 or topic >= 255,
  which no real packet uses (N is 8-76, topics 201-236).
* Q2: checksums are compared as unsigned bytes (Python's bytes are).
* Q3: the firmware walks its topic registry with no NULL checks, so a host must only send ids
  it registered: `encode_for_pico` refuses every id outside `HOST_TOPIC_IDS`.
* Q4: a header passing its 1-byte checksum by accident stalls the Pico's listener until N+1
  more bytes arrive, so a host writes each whole packet with one `write()`; `encode_for_pico`
  returns that packet.

Reading uses `StreamDecoder`, the resynchronizing parser of §2.3: feed it bytes in any
chunking, it returns the decoded messages and counts what it had to throw away.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .topics import TOPICS, Message, ProtocolError, TopicId

SYNC_FLAG = 0xFF
VERSION_FLAG = 0xFE
HEADER_SIZE = 7                 # sync, version, length (2), length checksum, topic (2)
FRAME_OVERHEAD = HEADER_SIZE + 1
#: Largest payload and topic id that the upstream `% 255` encoder writes correctly (Q1).
MAX_PAYLOAD = 254
MAX_TOPIC_ID = 254

#: The ids a host may send to the Pico (§4.8 checklist): timesync, odometry reset, body velocity,
#: encoder reset, motor PWM and motor velocity commands.
HOST_TOPIC_IDS: tuple[TopicId, ...] = (
    TopicId.MBOT_TIMESYNC, TopicId.MBOT_ODOMETRY_RESET, TopicId.MBOT_VEL_CMD,
    TopicId.MBOT_ENCODERS_RESET, TopicId.MBOT_MOTOR_PWM_CMD, TopicId.MBOT_MOTOR_VEL_CMD,
)

#: Topics the Classic firmware publishes each control tick while comms are OK, in this order
#: (v1.2.0 and HEAD; v1.0.0/v1.1.0 omit MBOT_ANALOG_IN).
TELEMETRY_ORDER: tuple[TopicId, ...] = (
    TopicId.MBOT_ENCODERS, TopicId.MBOT_ODOMETRY, TopicId.MBOT_IMU, TopicId.MBOT_VEL,
    TopicId.MBOT_MOTOR_VEL, TopicId.MBOT_ANALOG_IN, TopicId.MBOT_MOTOR_PWM,
)


def checksum(data: bytes | bytearray | memoryview) -> int:
    """255 - (sum of the bytes mod 256), as the firmware computes both checksums."""
    return 255 - (sum(data) % 256)


def length_checksum(length: int) -> int:
    """The header's checksum of a payload length (over its two little-endian bytes)."""
    return 255 - (((length & 0xFF) + (length >> 8)) % 256)


def encode_packet(topic_id: int, payload: bytes) -> bytes:
    """One whole packet carrying `payload` on `topic_id` (N + 8 bytes).

    Raises ProtocolError for a payload longer than 254 bytes or a topic id above 254, which the
    upstream encoder would corrupt (Q1). Any id is framed; use `encode_for_pico` for bytes a
    host sends to the Pico.
    """
    n = len(payload)
    if n > MAX_PAYLOAD:
        raise ProtocolError(f"payload of {n} bytes: the protocol carries at most {MAX_PAYLOAD} (quirk Q1)")
    if not 0 <= topic_id <= MAX_TOPIC_ID:
        raise ProtocolError(f"topic id {topic_id}: must be in 0..{MAX_TOPIC_ID} (quirk Q1)")
    body = bytes((topic_id, 0)) + bytes(payload)
    return bytes((SYNC_FLAG, VERSION_FLAG, n, 0, length_checksum(n))) + body + bytes((checksum(body),))


def encode(msg: Message) -> bytes:
    """The whole packet of a topic message (either direction)."""
    return encode_packet(msg.TOPIC_ID, msg.pack())


def host_may_send(topic_id: int) -> bool:
    """Whether a host may send `topic_id` to the Pico (it is in `HOST_TOPIC_IDS`)."""
    return topic_id in HOST_TOPIC_IDS


def encode_for_pico(msg: Message) -> bytes:
    """The packet of a host -> Pico message, to be written with one `write()` (Q4).

    Refuses (ProtocolError) a topic outside `HOST_TOPIC_IDS` (an unregistered id crashes the
    firmware, Q3, and telemetry ids have no business going the other way), non-finite floats,
    duties outside [-1, 1] (the driver saturates, then overflows, §4.4) and encoder counts
    outside int32 (the firmware truncates them).
    """
    topic = msg.TOPIC_ID
    if not host_may_send(topic):
        allowed = ", ".join(f"{int(t)} {t.name}" for t in HOST_TOPIC_IDS)
        raise ProtocolError(f"{type(msg).__name__} (topic {int(topic)}) is not for the Pico; a host sends only {allowed}")
    for name, code, _ in msg.LAYOUT:
        if code != "f":
            continue
        value = getattr(msg, name)
        if not all(math.isfinite(v) for v in (value if isinstance(value, tuple) else (value,))):
            raise ProtocolError(f"{type(msg).__name__}.{name} = {value}: must be finite")
    if topic == TopicId.MBOT_MOTOR_PWM_CMD and any(abs(d) > 1.0 for d in msg.pwm):  # type: ignore[attr-defined]  # the topic's message class has it
        raise ProtocolError(f"MotorPwmCommand.pwm = {msg.pwm}: duties must be in [-1, 1] (clamp before sending)")  # type: ignore[attr-defined]  # the topic's message class has it
    if topic == TopicId.MBOT_ENCODERS_RESET and any(not -2**31 <= t < 2**31 for t in msg.ticks):  # type: ignore[attr-defined]  # the topic's message class has it
        raise ProtocolError(f"EncodersReset.ticks = {msg.ticks}: the counters are int32")  # type: ignore[attr-defined]  # the topic's message class has it
    return encode(msg)


def decode_payload(topic_id: int, payload: bytes) -> Message:
    """The message of a known topic from its payload bytes (ProtocolError otherwise)."""
    cls = TOPICS.get(topic_id)
    if cls is None:
        raise ProtocolError(f"unknown topic id {topic_id}")
    return cls.unpack(payload)


def decode_packet(packet: bytes) -> Message:
    """The message in exactly one whole packet; ProtocolError names the first check that fails."""
    packet = bytes(packet)
    if len(packet) < FRAME_OVERHEAD:
        raise ProtocolError(f"a packet is at least {FRAME_OVERHEAD} bytes, got {len(packet)}")
    if packet[0] != SYNC_FLAG or packet[1] != VERSION_FLAG:
        raise ProtocolError(f"bad sync/version bytes {packet[:2].hex(' ')} (want ff fe)")
    n = packet[2] | packet[3] << 8
    if packet[4] != length_checksum(n):
        raise ProtocolError(f"length checksum {packet[4]:#04x} does not match length {n} ({length_checksum(n):#04x})")
    if len(packet) != n + FRAME_OVERHEAD:
        raise ProtocolError(f"length says {n + FRAME_OVERHEAD} bytes, the packet has {len(packet)}")
    if packet[-1] != checksum(packet[5:-1]):
        raise ProtocolError(f"data checksum {packet[-1]:#04x} does not match ({checksum(packet[5:-1]):#04x})")
    return decode_payload(packet[5] | packet[6] << 8, packet[HEADER_SIZE:-1])


@dataclass
class DecoderStats:
    """What a `StreamDecoder` has seen. Every byte fed ends up in a decoded frame, in
    `bytes_skipped`, or still pending in the decoder.

    frames_ok: packets decoded into messages.
    bad_header: `ff fe` pairs whose length checksum failed (or N > 254, or topic >= 256).
    bad_checksum: headers that passed but whose data checksum failed (damaged or false frames).
    unknown_topic: frames with good checksums on an id we have no struct for (e.g. 235).
    wrong_size: frames with good checksums on a known id but not that struct's size.
    bytes_skipped: bytes dropped while hunting for the next frame.
    """

    frames_ok: int = 0
    bad_header: int = 0
    bad_checksum: int = 0
    unknown_topic: int = 0
    wrong_size: int = 0
    bytes_skipped: int = 0


class StreamDecoder:
    """Streaming, resynchronizing packet parser (§2.3): `feed(bytes) -> [messages]`.

    Looks for `ff fe`, checks the header (length checksum, N <= 254, topic < 256), waits for
    the whole frame, checks the data checksum, and decodes it if the topic is known and N is
    its struct's size. On any failure it drops **one** byte and searches again, so a false or
    damaged frame never swallows the good frames that follow it; only a decoded frame is
    consumed whole. The result is the same however the bytes are chunked.

    Residual risk, inherent in 1-byte checksums: a damaged or false frame whose checksums both
    pass by chance (about 1 in 256 for a damaged frame with an intact header) is decoded.
    """

    _SYNC = bytes((SYNC_FLAG, VERSION_FLAG))

    def __init__(self):
        self._buf = bytearray()
        self.stats = DecoderStats()

    @property
    def pending(self) -> int:
        """Bytes held back: the start of a frame not yet complete (at most 262)."""
        return len(self._buf)

    def reset(self) -> None:
        """Forget pending bytes (after reopening a port); the counts are kept."""
        self._buf.clear()

    def feed(self, data: bytes) -> list[Message]:
        """Add `data` and return the messages of every frame completed by it, in order."""
        buf = self._buf
        buf += data
        stats = self.stats
        out: list[Message] = []
        pos, n = 0, len(buf)
        while True:
            i = buf.find(self._SYNC, pos)
            if i < 0:
                # Keep a trailing 0xFF: it may be the first half of the next sync pair.
                keep = n - 1 if n > pos and buf[n - 1] == SYNC_FLAG else n
                stats.bytes_skipped += keep - pos
                pos = keep
                break
            stats.bytes_skipped += i - pos
            pos = i
            if n - pos < HEADER_SIZE:
                break
            length = buf[pos + 2] | buf[pos + 3] << 8
            if buf[pos + 4] != length_checksum(length) or length > MAX_PAYLOAD or buf[pos + 6] != 0:
                stats.bad_header += 1
                stats.bytes_skipped += 1
                pos += 1
                continue
            end = pos + HEADER_SIZE + length + 1
            if n < end:
                break
            if buf[end - 1] != checksum(buf[pos + 5:end - 1]):
                stats.bad_checksum += 1
                stats.bytes_skipped += 1
                pos += 1
                continue
            cls = TOPICS.get(buf[pos + 5])
            if cls is None or length != cls.STRUCT.size:
                if cls is None:
                    stats.unknown_topic += 1
                else:
                    stats.wrong_size += 1
                stats.bytes_skipped += 1
                pos += 1
                continue
            out.append(cls.unpack(bytes(buf[pos + HEADER_SIZE:end - 1])))
            stats.frames_ok += 1
            pos = end
        del buf[:pos]
        return out


__all__ = [
    "FRAME_OVERHEAD", "HEADER_SIZE", "HOST_TOPIC_IDS", "MAX_PAYLOAD", "MAX_TOPIC_ID", "SYNC_FLAG",
    "TELEMETRY_ORDER", "VERSION_FLAG", "DecoderStats", "Message", "ProtocolError", "StreamDecoder", "TOPICS",
    "TopicId", "checksum", "decode_packet", "decode_payload", "encode", "encode_for_pico", "encode_packet",
    "host_may_send", "length_checksum",
]
