"""The Pico serial protocol, byte for byte against reference/mbot_serial_protocol.md §2.4, and
the streaming decoder against damaged streams."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from botlab.hal.mbot.protocol import (
    HOST_TOPIC_IDS,
    TELEMETRY_ORDER,
    StreamDecoder,
    checksum,
    decode_packet,
    encode,
    encode_for_pico,
    encode_packet,
    length_checksum,
)
from botlab.hal.mbot.topics import (
    TOPICS,
    AnalogIn,
    BodyVelocityCommand,
    Encoders,
    EncodersReset,
    Imu,
    Message,
    MotorPwmCommand,
    MotorVelocityCommand,
    Odometry,
    OdometryReset,
    ProtocolError,
    Timesync,
    TopicId,
)

U = 1_700_000_000_000_000   # the doc's common utime [us]


def f32(x: float) -> float:
    """`x` rounded to float32, as it comes back off the wire."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def hexbytes(text: str) -> bytes:
    return bytes.fromhex(text.replace(" ", "").replace("\n", ""))


# (name, message, packet) for every vector of §2.4.
VECTORS = [
    ("V1 vel_cmd", BodyVelocityCommand(U, f32(0.2), 0.0, 0.5),
     "ff fe 14 00 eb d6 00 00 40 1e 18 24 0a 06 00 cd cc 4c 3e 00 00 00 00 00 00 00 3f 1d"),
    ("V2 timesync", Timesync(U), "ff fe 08 00 f7 c9 00 00 40 1e 18 24 0a 06 00 8c"),
    ("V3 encoders", Encoders(U + 40000, (1234, -1234, 0), (12, -12, 0), 40000),
     "ff fe 30 00 cf dd 00 40 dc 1e 18 24 0a 06 00 d2 04 00 00 00 00 00 00 2e fb ff ff ff ff ff ff"
     "00 00 00 00 00 00 00 00 0c 00 00 00 f4 ff ff ff 00 00 00 00 40 9c 00 00 ca"),
    ("motor_pwm_cmd", MotorPwmCommand(U, (0.5, -0.5, 0.0)),
     "ff fe 14 00 eb e6 00 00 40 1e 18 24 0a 06 00 00 00 00 3f 00 00 00 bf 00 00 00 00 71"),
    ("motor_vel_cmd", MotorVelocityCommand(U, (5.0, -5.0, 0.0)),
     "ff fe 14 00 eb e7 00 00 40 1e 18 24 0a 06 00 00 00 a0 40 00 00 a0 c0 00 00 00 00 2e"),
    ("vel_cmd stop", BodyVelocityCommand(U, 0.0, 0.0, 0.0),
     "ff fe 14 00 eb d6 00 00 40 1e 18 24 0a 06 00 00 00 00 00 00 00 00 00 00 00 00 00 7f"),
    ("odometry_reset", OdometryReset(), "ff fe 14 00 eb d3 00" + " 00" * 20 + " 2c"),
    ("encoders_reset", EncodersReset(), "ff fe 30 00 cf de 00" + " 00" * 48 + " 21"),
    ("odometry", Odometry(U, 1.0, -0.5, f32(1.5707964)),
     "ff fe 14 00 eb d2 00 00 40 1e 18 24 0a 06 00 00 00 80 3f 00 00 00 bf db 0f c9 3f 13"),
    ("analog_in", AnalogIn(U, (100, 200, 300, 2730), (f32(100 * 3 / 4096), f32(200 * 3 / 4096), f32(300 * 3 / 4096),
                                                        f32(5 * 3 / 4096 * 2730))),
     "ff fe 20 00 df df 00 00 40 1e 18 24 0a 06 00 64 00 c8 00 2c 01 aa 0a 00 00 96 3d 00 00 16 3e"
     "00 00 61 3e 00 f6 1f 41 4d"),
]
VECTOR_IDS = [name for name, _, _ in VECTORS]


# --- the test vectors, both directions ------------------------------------------------------

@pytest.mark.parametrize("name, msg, packet", VECTORS, ids=VECTOR_IDS)
def test_vector_encodes_byte_for_byte(name, msg, packet):
    assert encode(msg).hex(" ") == hexbytes(packet).hex(" ")


@pytest.mark.parametrize("name, msg, packet", VECTORS, ids=VECTOR_IDS)
def test_vector_decodes_to_the_message(name, msg, packet):
    assert decode_packet(hexbytes(packet)) == msg


@pytest.mark.parametrize("name, msg, packet", VECTORS, ids=VECTOR_IDS)
def test_vector_through_the_stream_decoder_one_byte_at_a_time(name, msg, packet):
    decoder = StreamDecoder()
    out = [m for b in hexbytes(packet) for m in decoder.feed(bytes((b,)))]
    assert out == [msg]
    assert decoder.stats.frames_ok == 1 and decoder.stats.bytes_skipped == 0 and decoder.pending == 0


@pytest.mark.parametrize("name, msg, packet", VECTORS, ids=VECTOR_IDS)
def test_host_vectors_pass_the_host_encoder_and_telemetry_ones_do_not(name, msg, packet):
    if msg.TOPIC_ID in HOST_TOPIC_IDS:
        assert encode_for_pico(msg) == hexbytes(packet)
    else:
        with pytest.raises(ProtocolError, match="not for the Pico"):
            encode_for_pico(msg)


def test_v1_breakdown_checksums_as_the_doc_derives_them():
    packet = hexbytes(VECTORS[0][2])
    assert packet[4] == length_checksum(20) == 235 == 255 - (0x14 + 0x00)
    assert sum(packet[7:15]) == 170 and sum(packet[15:19]) == 547 and sum(packet[23:27]) == 63
    assert packet[-1] == checksum(packet[5:-1]) == 255 - ((214 + 170 + 547 + 63) % 256) == 0x1D
    assert length_checksum(8) == 0xF7 and length_checksum(48) == 0xCF and length_checksum(32) == 0xDF


def test_v3_trailing_checksum_is_compared_unsigned():
    """Q2: 0xCA >= 0x80 fails in the bridge built with signed char; we compare unsigned bytes."""
    packet = hexbytes(VECTORS[2][2])
    assert sum(packet[5:-1]) == 3893 and packet[-1] == 0xCA
    assert decode_packet(packet).ticks == (1234, -1234, 0)


def test_struct_formats_and_sizes_are_the_docs():
    formats = {Timesync: "<q", Odometry: "<qfff", BodyVelocityCommand: "<qfff", Encoders: "<q3q3ii",
               Imu: "<q3f3f3f3f4ff", MotorPwmCommand: "<q3f", AnalogIn: "<q4h4f",
               TOPICS[TopicId.MBOT_BALBOT_FEEDBACK]: "<q3i3ii3f4f"}
    for cls, fmt in formats.items():
        assert struct.calcsize(cls.STRUCT.format) == struct.calcsize(fmt), cls.__name__
        assert cls.STRUCT.format == fmt, cls.__name__
    sizes = {201: 8, 210: 20, 211: 20, 214: 20, 220: 76, 221: 48, 222: 48, 223: 32, 230: 20, 231: 20,
             232: 20, 233: 20, 234: 20, 236: 64}
    assert {int(t): cls.STRUCT.size for t, cls in TOPICS.items()} == sizes
    assert TopicId.MBOT_APRILTAG_ARRAY not in TOPICS     # variable length: never on the wire


def test_host_may_send_only_the_checklist_ids():
    assert sorted(int(t) for t in HOST_TOPIC_IDS) == [201, 211, 214, 222, 230, 231]
    assert [int(t) for t in TELEMETRY_ORDER] == [221, 210, 220, 234, 232, 223, 233]


@pytest.mark.parametrize("topic_id", sorted(set(TOPICS) - set(HOST_TOPIC_IDS)))
def test_host_encoder_refuses_every_other_registered_topic(topic_id):
    with pytest.raises(ProtocolError, match=f"topic {topic_id}"):
        encode_for_pico(TOPICS[topic_id]())


@pytest.mark.parametrize("msg, match", [
    (BodyVelocityCommand(0, math.nan, 0.0, 0.0), "finite"),
    (MotorVelocityCommand(0, (math.inf, 0.0, 0.0)), "finite"),
    (MotorPwmCommand(0, (1.01, 0.0, 0.0)), r"\[-1, 1\]"),
    (EncodersReset(0, (2**31, 0, 0)), "int32"),
])
def test_host_encoder_refuses_values_the_firmware_mishandles(msg, match):
    with pytest.raises(ProtocolError, match=match):
        encode_for_pico(msg)


def test_q1_lengths_and_topics_above_254_are_refused():
    """The upstream encoder writes `value % 255`: 255 would go out as 00 00."""
    assert len(encode_packet(254, bytes(254))) == 262
    with pytest.raises(ProtocolError, match="Q1"):
        encode_packet(201, bytes(255))
    with pytest.raises(ProtocolError, match="Q1"):
        encode_packet(255, b"")


def test_pack_refuses_values_the_struct_cannot_hold():
    with pytest.raises(ProtocolError, match="needs 3 values"):
        MotorPwmCommand(0, (0.1, 0.2)).pack()
    with pytest.raises(ProtocolError, match="cannot be packed"):
        Encoders(0, (0, 0, 0), (2**31, 0, 0), 0).pack()
    with pytest.raises(ProtocolError, match="cannot be packed"):
        Odometry(0, 1e39, 0.0, 0.0).pack()      # beyond float32


@pytest.mark.parametrize("damage, match", [
    (lambda p: p[:7], "at least 8"),
    (lambda p: b"\xff\xff" + p[2:], "sync/version"),
    (lambda p: p[:4] + b"\x00" + p[5:], "length checksum"),
    (lambda p: p + b"\x00", "length says"),
    (lambda p: p[:-1] + bytes((p[-1] ^ 1,)), "data checksum"),
])
def test_decode_packet_names_the_failed_check(damage, match):
    with pytest.raises(ProtocolError, match=match):
        decode_packet(damage(hexbytes(VECTORS[1][2])))


def test_decode_packet_refuses_unknown_topics_and_wrong_sizes():
    with pytest.raises(ProtocolError, match="unknown topic id 235"):
        decode_packet(encode_packet(235, bytes(4)))
    with pytest.raises(ProtocolError, match="payload is 8 bytes, got 4"):
        decode_packet(encode_packet(201, bytes(4)))


# --- the streaming decoder -------------------------------------------------------------------

def test_all_vectors_recovered_after_garbage_with_a_stray_sync_byte():
    """§2.3's claim: the vectors, prefixed with garbage that includes 0xFF, all come back."""
    garbage = bytes.fromhex("00 13 ff 42 ff ff fe 14 00 00 7a ff")
    stream = garbage + b"".join(hexbytes(p) for _, _, p in VECTORS)
    decoder = StreamDecoder()
    assert decoder.feed(stream) == [msg for _, msg, _ in VECTORS]
    assert decoder.stats.bytes_skipped == len(garbage)
    assert decoder.stats.bad_header == 1          # ff fe 14 00 00: length checksum 00 != eb


def test_each_kind_of_damage_counts_as_the_doc_rules_say():
    v = {name: hexbytes(p) for name, _, p in VECTORS}
    flipped = bytearray(v["V1 vel_cmd"])
    flipped[10] ^= 0x01                          # a payload bit: header good, data checksum bad
    unknown = encode_packet(235, b"\x01\x02\x03\x04")
    short_timesync = encode_packet(201, b"\x01\x02\x03\x04")
    bad_header = b"\xff\xfe\x14\x00\x00\xd6\x00"
    stream = (b"\x00\x13\xff\x42" + v["V2 timesync"] + bytes(flipped) + v["V3 encoders"][:20]
              + v["odometry"] + unknown + v["vel_cmd stop"] + short_timesync + bad_header + v["analog_in"])
    decoder = StreamDecoder()
    out = decoder.feed(stream)
    assert [type(m).__name__ for m in out] == ["Timesync", "Odometry", "BodyVelocityCommand", "AnalogIn"]
    s = decoder.stats
    assert (s.frames_ok, s.bad_checksum, s.bad_header, s.unknown_topic, s.wrong_size) == (4, 2, 1, 1, 1)
    assert s.bytes_skipped == 4 + 28 + 20 + len(unknown) + len(short_timesync) + len(bad_header)
    assert decoder.pending == 0


def test_a_partial_frame_waits_for_the_rest():
    packet = hexbytes(VECTORS[2][2])
    decoder = StreamDecoder()
    assert decoder.feed(packet[:30]) == []
    assert decoder.pending == 30
    assert decoder.feed(packet[30:]) == [VECTORS[2][1]]


def _random_message(rng: np.random.Generator) -> Message:
    cls = TOPICS[int(rng.choice(sorted(TOPICS)))]
    values = {}
    for name, code, count in cls.LAYOUT:
        if code == "f":
            drawn = [f32(x) for x in rng.normal(0.0, 3.0, count)]
        else:
            bound = {"q": 2**40, "i": 2**31 - 1, "h": 2**15 - 1}[code]
            drawn = [int(x) for x in rng.integers(-bound, bound, count)]
        values[name] = drawn[0] if count == 1 else tuple(drawn)
    return cls(**values)


def _damaged_stream(seed: int, segments: int = 400):
    """A stream of valid frames with garbage, truncated frames and single flipped bits between
    them. Returns (stream, intact messages, {kind: count}). Ends with > 262 intact bytes so no
    frame is left waiting behind a damaged header."""
    rng = np.random.default_rng(seed)
    parts, intact = [], []
    kinds = {"garbage": 0, "truncated_header_intact": 0, "truncated_short": 0,
             "flip_sync": 0, "flip_header": 0, "flip_body": 0}
    for _ in range(segments):
        roll = rng.random()
        packet = encode(_random_message(rng))
        if roll < 0.6:
            parts.append(packet)
            intact.append(decode_packet(packet))
        elif roll < 0.7:
            junk = bytearray(rng.integers(0, 256, int(rng.integers(1, 40)), dtype=np.uint8).tobytes())
            # Make garbage look like frames now and then: a stray 0xFF, a sync pair, a whole
            # valid header of a known topic whose body is junk.
            at = int(rng.integers(0, len(junk) + 1))
            trick = [b"\xff", b"\xff\xfe", packet[:7]][int(rng.integers(0, 3))]
            junk[at:at] = trick
            parts.append(bytes(junk))
            kinds["garbage"] += 1
        elif roll < 0.8:
            cut = int(rng.integers(1, len(packet)))
            parts.append(packet[:cut])
            kinds["truncated_header_intact" if cut >= 7 else "truncated_short"] += 1
        else:
            bit = int(rng.integers(0, 8 * len(packet)))
            damaged = bytearray(packet)
            damaged[bit // 8] ^= 1 << (bit % 8)
            parts.append(bytes(damaged))
            byte = bit // 8
            kinds["flip_sync" if byte < 2 else "flip_header" if byte in (2, 3, 4, 6) else "flip_body"] += 1
    tail = [encode(Imu(utime=i, gyro=(0.1 * i, 0.0, 0.0))) for i in range(4)]
    parts += tail
    intact += [decode_packet(p) for p in tail]
    return b"".join(parts), intact, kinds


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_damage_between_frames_loses_only_the_damaged_frames(seed):
    stream, intact, kinds = _damaged_stream(seed)
    decoder = StreamDecoder()
    out = decoder.feed(stream)
    s = decoder.stats
    assert out == intact
    assert s.frames_ok == len(intact)
    # Every byte is in a decoded frame or was skipped; nothing is left waiting.
    assert decoder.pending == 0
    assert s.bytes_skipped == len(stream) - sum(len(encode(m)) for m in intact)
    # A damaged frame with an intact header fails its data checksum; a flipped length,
    # length checksum or topic high byte fails the header.
    assert s.bad_checksum >= kinds["flip_body"] + kinds["truncated_header_intact"]
    assert s.bad_header >= kinds["flip_header"]
    assert s.unknown_topic == s.wrong_size == 0   # both checksums passing on junk: not in these seeds
    assert sum(kinds.values()) > 100          # the stream really was damaged


@pytest.mark.parametrize("seed", [1, 2])
def test_chunked_feeding_gives_the_same_result(seed):
    stream, intact, _ = _damaged_stream(seed, segments=150)
    whole = StreamDecoder()
    expected = whole.feed(stream)
    bytewise = StreamDecoder()
    assert [m for b in stream for m in bytewise.feed(bytes((b,)))] == expected == intact
    rng = np.random.default_rng(seed)
    chunked, out, i = StreamDecoder(), [], 0
    while i < len(stream):
        n = int(rng.integers(1, 300))
        out += chunked.feed(stream[i:i + n])
        i += n
    assert out == expected
    assert bytewise.stats == chunked.stats == whole.stats


# --- properties ------------------------------------------------------------------------------

_CODE = {
    "q": st.integers(-2**63, 2**63 - 1),
    "i": st.integers(-2**31, 2**31 - 1),
    "h": st.integers(-2**15, 2**15 - 1),
    "f": st.floats(width=32, allow_nan=False),
}


def _message_strategy(cls: type[Message]) -> st.SearchStrategy:
    kwargs = {name: _CODE[code] if count == 1 else st.tuples(*[_CODE[code]] * count)
              for name, code, count in cls.LAYOUT}
    return st.builds(cls, **kwargs)


messages = st.one_of([_message_strategy(cls) for _, cls in sorted(TOPICS.items())])


@pytest.mark.parametrize("topic_id", sorted(TOPICS))
@given(data=st.data())
@settings(max_examples=60, deadline=None)
def test_every_topic_round_trips(topic_id, data):
    msg = data.draw(_message_strategy(TOPICS[topic_id]))
    packet = encode(msg)
    assert len(packet) == TOPICS[topic_id].STRUCT.size + 8
    assert decode_packet(packet) == msg
    assert StreamDecoder().feed(packet) == [msg]


@given(msgs=st.lists(messages, max_size=12), junk=st.lists(st.binary(max_size=30), max_size=12),
       cuts=st.lists(st.integers(0, 2000), max_size=20))
@settings(max_examples=150, deadline=None)
def test_decoding_is_independent_of_chunking(msgs, junk, cuts):
    parts = []
    for i, msg in enumerate(msgs):
        parts.append(encode(msg))
        if i < len(junk):
            parts.append(junk[i])
    stream = b"".join(parts)
    whole = StreamDecoder()
    expected = whole.feed(stream)
    chunked, out, last = StreamDecoder(), [], 0
    for cut in sorted(set(c for c in cuts if c < len(stream))) + [len(stream)]:
        out += chunked.feed(stream[last:cut])
        last = cut
    assert out == expected
    assert chunked.stats == whole.stats and chunked.pending == whole.pending


@given(st.binary(max_size=600))
@settings(max_examples=200, deadline=None)
def test_arbitrary_bytes_never_raise_and_every_byte_is_accounted_for(data):
    decoder = StreamDecoder()
    out = decoder.feed(data)
    assert decoder.stats.bytes_skipped + sum(len(encode(m)) for m in out) + decoder.pending == len(data)
    assert decoder.pending <= 262
