"""The `mbot` backend: the real MBot Classic, its Pico over USB serial, its RPLidar, camera and
forklift servos, behind the Robot contract.

    hal.connect("mbot")                                   # ports found by USB id / udev link
    hal.connect("mbot", port="/dev/mbot_lcm", lidar_port="/dev/rplidar", camera=0,
                camera_options={"width": 640, "height": 480, "rotate": 180, "K": K, "dist": dist},
                servos={"type": "dynamixel", "port": "/dev/ttyAMA0", "ids": [1, 2], "model": "XL320"},
                log="runs/today/mbot.lcm")

What it does on the wire (reference/mbot_serial_protocol.md §4.8, the host checklist):

* opens the Pico's binary protocol port (USB 2e8a:000b interface 2, `/dev/mbot_lcm`) with
  pyserial, 115200 8N1 raw, DTR on (never 1200 baud: that reboots the Pico to its bootloader);
* a reader thread never stops draining the port and decodes with the resynchronizing
  `StreamDecoder`; the first telemetry tick (a garbage `delta_time` after the first sync) and
  anything before it is dropped;
* a zero command goes out first, then a timesync thread starts at once and sends MBOT_TIMESYNC
  (host epoch microseconds) at `timesync_rate` >= 2 Hz; only timesync feeds the firmware's 1 s
  watchdog;
* every packet is one `write()`, only the ids a host may send (`encode_for_pico`);
* `stop()` is an explicit zero command (commands latch in the firmware with no timeout);
  `close()` sends a zero command, then stops timesync, then closes the ports (safe twice).

Recording: with `log` (default "auto": `logs/mbot-YYYYmmdd-HHMMSS.lcm`; None to turn it off)
every packet in both directions goes to an LCM event log under the MBot channel names and types
(MBOT_ENCODERS, MBOT_ODOMETRY, MBOT_IMU, MBOT_VEL, MBOT_MOTOR_VEL, MBOT_MOTOR_PWM,
MBOT_ANALOG_IN, MBOT_TIMESYNC, MBOT_VEL_CMD, MBOT_MOTOR_PWM_CMD, MBOT_MOTOR_VEL_CMD,
MBOT_ODOMETRY_RESET, MBOT_ENCODERS_RESET) plus LIDAR, stamped with the host receive/send time,
as lcm-logger writes them; `botlab replay` and the `replay` backend read it.

The parts (the devices' own wire protocols are in `hal.mbot`, which the firmware emulator shares):

* `options`: `MbotOptions`, every option checked before anything opens (the list of options);
* `ports`: finding the Pico, the lidar and the camera; opening the Pico's port;
* `link`: `PicoLink`, the Pico's protocol on that port: the reader and timesync threads,
  telemetry decoded to `hal.messages`, the host's watchdog on telemetry silence; `HostTime`;
* `wire_log`: `WireLog`, the LCM recording of the wire;
* `forklift_loop`: the servo bus from the `servos` option and `ForkliftLoop`, the fork's thread;
* `robot`: `MbotRobot`, which composes them with the RPLidar and the camera, and `MbotLinkError`.
"""

from .forklift_loop import make_servo_bus
from .options import OPTIONS, SIM_OPTIONS
from .ports import PortChoice, find_camera, find_lidar_port, find_pico_port, usb_ids
from .robot import MbotLinkError, MbotRobot

__all__ = ["MbotLinkError", "MbotRobot", "OPTIONS", "PortChoice", "SIM_OPTIONS", "find_camera", "find_lidar_port",
           "find_pico_port", "make_servo_bus", "usb_ids"]
