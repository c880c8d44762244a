"""Finding the MBot's devices and opening the Pico's serial port.

* `find_pico_port`: the Pico's binary protocol port, the udev link /dev/mbot_lcm, else the tty
  of USB 2e8a:000b whose interface number is 2 (never the debug console, interface 0);
* `find_lidar_port`: the RPLidar, /dev/rplidar, else the tty of its CP210x (10c4:ea60);
* `find_camera`: the first V4L2 camera;
* `choose_pico_port` / `open_pico_port`: the port to use (given, else found) and the port
  opened as the firmware needs it (115200 8N1 raw, DTR on, exclusive), or a `HalError` saying
  which and what to try.
"""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass
from pathlib import Path

import serial
from serial.tools import list_ports

from ...robot import HalError

PICO_VID, PICO_PID, PICO_BOOTSEL_PID = 0x2E8A, 0x000B, 0x0003
#: The binary protocol is CDC #1 = USB interfaces 2 (control) and 3 (data); 0/1 is the debug console.
PICO_DATA_INTERFACE = 2
LIDAR_VID, LIDAR_PID = 0x10C4, 0xEA60          # the CP210x on the RPLidar's USB adapter
PICO_UDEV_LINK, LIDAR_UDEV_LINK = "/dev/mbot_lcm", "/dev/rplidar"


@dataclass(frozen=True)
class PortChoice:
    """Where a device was found: `path` (None: not found), how it was found, and notes that
    explain a miss (a Pico in its bootloader, a Pico whose protocol interface is missing)."""

    path: str | None
    how: str
    notes: tuple[str, ...] = ()


def _interface_number(info) -> int | None:
    """The USB interface number of a pyserial ListPortInfo: from its location ("1-1.3:1.2" ->
    2), else from sysfs (bInterfaceNumber)."""
    location = getattr(info, "location", None) or ""
    if ":" in location:
        tail = location.rsplit(":", 1)[1].split(".")
        if len(tail) >= 2 and tail[-1].isdigit():
            return int(tail[-1])
    iface_path = getattr(info, "usb_interface_path", None)
    if iface_path:
        try:
            return int(Path(iface_path, "bInterfaceNumber").read_text().strip(), 16)
        except (OSError, ValueError):
            pass
    return None


def usb_ids(sysfs_root: str = "/sys/bus/usb/devices") -> set[tuple[int, int]]:
    """(vid, pid) of every USB device (from sysfs; empty where there is none)."""
    out = set()
    for d in glob.glob(os.path.join(sysfs_root, "*")):
        try:
            vid = int(Path(d, "idVendor").read_text().strip(), 16)
            pid = int(Path(d, "idProduct").read_text().strip(), 16)
        except (OSError, ValueError):
            continue
        out.add((vid, pid))
    return out


def find_pico_port(comports=None, exists=os.path.exists, usb=None) -> PortChoice:
    """The Pico's binary protocol port: the udev link /dev/mbot_lcm, else the tty of USB
    2e8a:000b whose interface number is 2 (never the debug console, interface 0). `comports`,
    `exists` and `usb` (a set of (vid, pid)) are injectable for tests."""
    if exists(PICO_UDEV_LINK):
        return PortChoice(PICO_UDEV_LINK, f"udev link {PICO_UDEV_LINK}")
    ports = list(list_ports.comports()) if comports is None else list(comports)
    picos = [p for p in ports if p.vid == PICO_VID and p.pid == PICO_PID]
    data = sorted((p for p in picos if _interface_number(p) == PICO_DATA_INTERFACE), key=lambda p: p.device)
    if data:
        return PortChoice(data[0].device, f"USB {PICO_VID:04x}:{PICO_PID:04x} interface {PICO_DATA_INTERFACE}")
    notes = []
    if picos:
        notes.append(f"a Pico is on USB ({', '.join(sorted(p.device for p in picos))}) but none of its ports is "
                     f"interface {PICO_DATA_INTERFACE} (the binary protocol): is the MBot firmware flashed? "
                     f"(interface 0 is the debug console, never the protocol)")
    ids = usb_ids() if usb is None else usb
    if (PICO_VID, PICO_BOOTSEL_PID) in ids:
        notes.append(f"a Pico is in its bootloader (USB {PICO_VID:04x}:{PICO_BOOTSEL_PID:04x}, BOOTSEL): flash the "
                     "MBot firmware or reboot it (mbot-upload-firmware run)")
    if not notes:
        notes.append(f"no {PICO_UDEV_LINK} and no USB {PICO_VID:04x}:{PICO_PID:04x}: is the Pico plugged in and "
                     "powered? (the MBot udev rules create /dev/mbot_lcm)")
    return PortChoice(None, "not found", tuple(notes))


def find_lidar_port(comports=None, exists=os.path.exists) -> PortChoice:
    """The RPLidar's port: the udev link /dev/rplidar, else the tty of its CP210x (10c4:ea60)."""
    if exists(LIDAR_UDEV_LINK):
        return PortChoice(LIDAR_UDEV_LINK, f"udev link {LIDAR_UDEV_LINK}")
    ports = list(list_ports.comports()) if comports is None else list(comports)
    found = sorted((p for p in ports if p.vid == LIDAR_VID and p.pid == LIDAR_PID), key=lambda p: p.device)
    if found:
        return PortChoice(found[0].device, f"USB {LIDAR_VID:04x}:{LIDAR_PID:04x} (CP210x)")
    return PortChoice(None, "not found", (f"no {LIDAR_UDEV_LINK} and no USB {LIDAR_VID:04x}:{LIDAR_PID:04x} "
                                          "(the RPLidar's CP210x adapter): is the lidar plugged in?",))


def find_camera(exists=os.path.exists) -> PortChoice:
    """The first V4L2 camera: a USB camera's /dev/v4l/by-id/*-video-index0, else /dev/video0. (A
    Pi CSI camera is read through libcamera: use camera="libcamera".)"""
    by_id = sorted(glob.glob("/dev/v4l/by-id/*-video-index0"))
    if by_id:
        return PortChoice(by_id[0], "V4L2 by-id")
    if exists("/dev/video0"):
        return PortChoice("/dev/video0", "/dev/video0")
    return PortChoice(None, "not found", ("no V4L2 camera (/dev/video*); a Pi CSI camera needs camera=libcamera",))


def choose_pico_port(given) -> PortChoice:
    """The `port` option if given, else the port `find_pico_port` finds (HalError: none)."""
    if given:
        return PortChoice(str(given), "given")
    choice = find_pico_port()
    if choice.path is None:
        raise HalError("no MBot found: " + "; ".join(choice.notes) + " (or give the port: --port / port=)")
    return choice


def open_pico_port(port: str, baudrate: int) -> serial.Serial:
    """The Pico's protocol port opened raw, 8N1, DTR on, exclusive, its input flushed; a
    HalError when it does not exist or cannot be opened."""
    if not os.path.exists(port):
        hint = (" (the MBot udev rules make this link for USB 2e8a:000b interface 2; without them pass the "
                "ttyACM port)") if port == PICO_UDEV_LINK else ""
        raise HalError(f"the MBot port {port} does not exist: is the Pico plugged in?{hint}")
    ser = serial.Serial()
    ser.port = port
    ser.baudrate = baudrate
    ser.bytesize, ser.parity, ser.stopbits = serial.EIGHTBITS, serial.PARITY_NONE, serial.STOPBITS_ONE
    ser.xonxoff = ser.rtscts = ser.dsrdtr = False
    ser.timeout = 0.05
    ser.write_timeout = 0.5
    ser.exclusive = True
    ser.dtr = True          # the firmware reads and writes the port only while DTR is set (§1.3)
    try:
        ser.open()
    except (serial.SerialException, OSError, ValueError) as e:
        raise HalError(f"cannot open the MBot port {port}: {e} (is it in use, e.g. by "
                       "mbot-lcm-serial.service? `sudo systemctl stop mbot-lcm-serial`)") from None
    try:
        ser.reset_input_buffer()
    except (serial.SerialException, OSError):
        pass
    return ser
