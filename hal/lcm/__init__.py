"""LCM, in pure Python: the message types of every BotLab generation, their codec, and the
event logs `lcm-logger` writes. No `lcm` package is needed at run time: the log framing, the type
fingerprints and the message encoding are reimplemented from
`shared/reference/botlab_data_formats.md` (sections a, b) and cross-checked against the `lcm`
wheel in the tests.

    from botlab.hal.lcm import LogReader, LogWriter
    reader = LogReader("drive_square.log")
    for msg in reader:                      # decoded messages, in file order
        print(msg.channel, msg.utime, msg.to_hal())
    print(reader.summary())                 # counts per channel/type, time span, warnings

    with LogWriter("run.log") as log:       # lcm-logplayer / lcm-logfilter open it
        log.write("MBOT_ODOMETRY", Pose2D(20000, 0.1, 0.0, 0.0))
        log.write("MBOT_TIMESYNC", {"utime": 20000}, type="timestamp_t")

The seams: `types` (the LCM type language: declarations, fingerprints, encode/decode),
`catalogue` (the generations' types and channels, and how an event's type is resolved),
`convert` (decoded values to and from `hal.messages`, with each generation's conventions) and
`log` (the reader and writer of log files).
"""

from .catalogue import (
    CHANNELS, GENERATIONS, LCM_SOURCES, TYPES, TYPES_BY_FINGERPRINT, UNDECODABLE_FINGERPRINTS, decode,
    detect_generation, encode, get_type, resolve, type_names_for,
)
from .convert import CLOCKWISE_SCAN_TYPES, HAL_TYPES, from_hal, hal_class, to_hal
from .log import Event, LogReader, LogWarning, LogWriter, Message, read_log
from .types import DecodeError, EncodeError, Field, LcmError, StructType, parse_lcm

__all__ = ["CHANNELS", "CLOCKWISE_SCAN_TYPES", "DecodeError", "EncodeError", "Event", "Field", "GENERATIONS", "HAL_TYPES", "LCM_SOURCES",
           "LcmError", "LogReader", "LogWarning", "LogWriter", "Message", "StructType", "TYPES",
           "TYPES_BY_FINGERPRINT", "UNDECODABLE_FINGERPRINTS", "decode", "detect_generation", "encode",
           "from_hal", "get_type", "hal_class", "parse_lcm", "read_log", "resolve", "to_hal", "type_names_for"]
