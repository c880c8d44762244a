"""`botlab bench serial`: the Pico serial link, measured over a pseudo-terminal with the firmware
emulator (or over a real robot's port with `--port`: its wheels turn, put it on blocks).

    botlab bench serial [--samples 20] [--port P] [--json]

Figures:

* latency, per velocity command written (at a random phase of the firmware's 40 ms tick):
  `next_frame` — until the next telemetry frame arrives (any topic); `applied` — until
  MBOT_MOTOR_PWM shows the firmware applied the command (its duty changed); `wheels` — until
  MBOT_MOTOR_VEL shows the wheels respond (a start command: 10 % of the commanded wheel rate).
  Median, 95th percentile and worst, in milliseconds. The firmware only acts on a command at its
  next tick, so `applied` is bounded below by the tick phase (0-40 ms) and `wheels` by one more
  tick (the encoders measure over the tick that follows).
* decoding: the telemetry bytes captured from the port during the run, fed again and again to a
  fresh `StreamDecoder` in 64-byte chunks (one USB full-speed bulk packet) and in 4 KiB chunks;
  frames decoded per second of CPU (the decoding thread's CPU time, `time.thread_time`: what the
  decoder costs, however busy the machine; the wall time is reported beside it), against the
  firmware's highest rate (25 Hz x 7 topics = 175 frames/s for releases v1.0-v1.2; ~250 Hz x 7
  = 1750 frames/s for HEAD). The target (`decode_vs_head`): at least 10x HEAD's rate, in the
  slower of the two chunkings.
* live: frames per wall second and telemetry ticks per wall second actually decoded from the port.

Exit status 1 when a target is missed (`--target decode_vs_head=20` replaces the threshold).
"""

from __future__ import annotations

import random
import statistics
import threading
import time

from botlab.hal.profiles import MBOT_CLASSIC

from .targets import Target, judge, report, resolve, verdict

RELEASE_FRAMES_PER_S = 25 * 7          # v1.0-v1.2: 25 Hz x 7 topics
HEAD_FRAMES_PER_S = 250 * 7            # HEAD: at most 250 Hz x 7 topics
COMMAND_VX = 0.15                      # [m/s] the start command
TARGETS = (
    Target("decode_vs_head", 10.0, ">=", "x",
           "StreamDecoder frames per CPU second / HEAD firmware's 1750 frames/s, slower chunking"),
)


class _Host:
    """A minimal host on the port: a reader thread (decodes, stamps each message with its arrival,
    keeps the raw bytes) and a timesync thread at 5 Hz."""

    def __init__(self, port: str):
        import serial
        from botlab.hal.mbot.protocol import StreamDecoder
        self.serial = serial.Serial(port, 115200, timeout=0.02, write_timeout=0.5)
        self.decoder = StreamDecoder()
        self.raw = bytearray()
        self.messages: list[tuple[float, object]] = []
        self.cond = threading.Condition()
        self.stop = threading.Event()
        self.error: Exception | None = None
        self.write_lock = threading.Lock()
        self.threads = [threading.Thread(target=self._read, daemon=True),
                        threading.Thread(target=self._sync, daemon=True)]

    def start(self):
        for t in self.threads:
            t.start()
        return self

    def send(self, msg) -> float:
        from botlab.hal.mbot.protocol import encode_for_pico
        packet = encode_for_pico(msg)
        with self.write_lock:
            t = time.monotonic()
            self.serial.write(packet)        # one write per packet
        return t

    def _read(self):
        while not self.stop.is_set():
            try:
                data = self.serial.read(max(1, self.serial.in_waiting))
            except Exception as e:              # surfaced by wait_for
                with self.cond:
                    self.error = e
                    self.cond.notify_all()
                return
            if not data:
                continue
            t = time.monotonic()
            msgs = self.decoder.feed(data)
            with self.cond:
                self.raw += data
                self.messages.extend((t, m) for m in msgs)
                self.cond.notify_all()

    def _sync(self):
        from botlab.hal.mbot.topics import Timesync
        while True:
            self.send(Timesync(int(time.time() * 1e6)))
            if self.stop.wait(0.2):
                return

    def wait_for(self, predicate, since: int, timeout: float):
        """The first (arrival, message) at index >= since for which predicate holds, or None."""
        deadline = time.monotonic() + timeout
        with self.cond:
            i = since
            while True:
                while i < len(self.messages):
                    t, m = self.messages[i]
                    if predicate(t, m):
                        return self.messages[i]
                    i += 1
                left = deadline - time.monotonic()
                if left <= 0 or self.error is not None:
                    return None
                self.cond.wait(left)

    def close(self):
        from botlab.hal.mbot.topics import BodyVelocityCommand
        try:
            self.send(BodyVelocityCommand())
        except Exception:
            pass
        self.stop.set()
        for t in self.threads:
            t.join(timeout=1.0)
        self.serial.close()


def _stats(values: list[float]) -> dict:
    if not values:
        return {"n": 0}
    v = sorted(values)
    p95 = v[min(len(v) - 1, int(round(0.95 * (len(v) - 1))))]
    return {"n": len(v), "median": round(statistics.median(v), 2), "p95": round(p95, 2), "max": round(v[-1], 2),
            "min": round(v[0], 2)}


def measure_decoding(raw: bytes, target_bytes: int = 2_000_000) -> dict:
    """Frames per CPU second of StreamDecoder on `raw` repeated to about `target_bytes`, in 64 B
    and 4 KiB chunks (`cpu_s` is this thread's CPU time, `wall_s` the wall time beside it)."""
    from botlab.hal.mbot.protocol import StreamDecoder
    if not raw:
        return {}
    repeats = max(1, target_bytes // len(raw))
    stream = bytes(raw) * repeats
    out: dict = {"bytes": len(stream)}
    for label, chunk in (("usb_64B", 64), ("read_4KiB", 4096)):
        decoder = StreamDecoder()
        w0, c0 = time.perf_counter(), time.thread_time()
        frames = 0
        for i in range(0, len(stream), chunk):
            frames += len(decoder.feed(stream[i:i + chunk]))
        cpu = max(time.thread_time() - c0, 1e-9)
        wall = time.perf_counter() - w0
        out[label] = {"frames": frames, "cpu_s": round(cpu, 4), "wall_s": round(wall, 4),
                      "frames_per_s": round(frames / cpu), "frames_per_wall_s": round(frames / wall),
                      "mbytes_per_s": round(len(stream) / cpu / 1e6, 2)}
    worst = min(out["usb_64B"]["frames_per_s"], out["read_4KiB"]["frames_per_s"])
    out["firmware_frames_per_s"] = {"release_25Hz": RELEASE_FRAMES_PER_S, "head_250Hz": HEAD_FRAMES_PER_S}
    out["ratio_vs_release"] = round(worst / RELEASE_FRAMES_PER_S, 1)
    out["ratio_vs_head"] = round(worst / HEAD_FRAMES_PER_S, 1)
    return out


def run_bench_serial(port: str | None = None, samples: int = 20, seed: int = 0, targets: dict | None = None) -> dict:
    """Latencies, decoding and the live rates over `port` (default: an emulator); the judged targets."""
    from botlab.hal.mbot.topics import BodyVelocityCommand, Encoders, MotorPwm, MotorVelocity
    wanted = resolve(TARGETS, targets)
    emulator = None
    if port is None:
        from botlab.hal.emulator.pico import PicoEmulator
        emulator = PicoEmulator(world="empty", seed=seed).start()
        port = emulator.port
    rng = random.Random(seed)
    host = _Host(port).start()
    wall0 = time.monotonic()
    try:
        first = host.wait_for(lambda t, m: isinstance(m, Encoders), 0, 2.0)
        if first is None:
            raise RuntimeError(f"no telemetry from {port} within 2 s after timesync")
        # skip the first tick (garbage delta_time after the first sync)
        host.wait_for(lambda t, m: isinstance(m, Encoders) and m.utime != first[1].utime, 0, 1.0)
        host.send(BodyVelocityCommand())
        time.sleep(0.3)
        next_frame, applied, wheels = [], [], []
        wheel_rate = COMMAND_VX / MBOT_CLASSIC.wheel_radius      # [rad/s]
        for i in range(samples):
            vx = COMMAND_VX if i % 2 == 0 else 0.0
            time.sleep(rng.uniform(0.0, 0.04))              # a random phase of the 40 ms tick
            with host.cond:
                since = len(host.messages)
            t_send = host.send(BodyVelocityCommand(int(time.time() * 1e6), vx, 0.0, 0.0))
            nxt = host.wait_for(lambda t, m: t >= t_send, since, 0.5)
            if nxt is not None:
                next_frame.append((nxt[0] - t_send) * 1e3)
            if vx:
                done = host.wait_for(lambda t, m: t >= t_send and isinstance(m, MotorPwm) and abs(m.pwm[0]) > 0.01,
                                     since, 0.5)
            else:
                done = host.wait_for(lambda t, m: t >= t_send and isinstance(m, MotorPwm) and abs(m.pwm[0]) < 1e-6,
                                     since, 0.5)
            if done is not None:
                applied.append((done[0] - t_send) * 1e3)
            if vx:
                moved = host.wait_for(lambda t, m: t >= t_send and isinstance(m, MotorVelocity)
                                      and abs(m.velocity[0]) > 0.1 * wheel_rate, since, 0.5)
                if moved is not None:
                    wheels.append((moved[0] - t_send) * 1e3)
            time.sleep(0.12)                                  # let the wheels settle
        with host.cond:
            raw = bytes(host.raw)
            msgs = list(host.messages)
        span = msgs[-1][0] - msgs[0][0] if len(msgs) > 1 else 0.0
        ticks = sum(1 for _, m in msgs if isinstance(m, Encoders))
        live = {"seconds": round(span, 3), "frames": len(msgs), "ticks": ticks, "bytes": len(raw),
                "frames_per_s": round(len(msgs) / span, 1) if span else None,
                "telemetry_hz": round(ticks / span, 2) if span else None,
                "decoder": dict(vars(host.decoder.stats))}
    finally:
        host.close()
        if emulator is not None:
            emulator.close()
    decode = measure_decoding(raw)
    figures = {"decode_vs_head": decode.get("ratio_vs_head")}
    missed = judge(wanted, figures)
    return {"command": "bench serial", "port": "emulator" if emulator is not None else port, "samples": samples,
            "latency_ms": {"next_frame": _stats(next_frame), "applied": _stats(applied), "wheels": _stats(wheels)},
            "decode": decode, "live": live, "wall_time_s": round(time.monotonic() - wall0, 2),
            **report(wanted, figures, missed)}


def format_bench_serial(r: dict) -> str:
    lat, dec, live = r["latency_ms"], r["decode"], r["live"]

    def row(name, s):
        return (f"  {name:34s} median {s['median']:6.1f}  p95 {s['p95']:6.1f}  max {s['max']:6.1f} ms  (n={s['n']})"
                if s.get("n") else f"  {name:34s} no samples")

    lines = [f"serial link on {r['port']}: {r['samples']} velocity commands (latencies in wall time)",
             row("command -> next telemetry frame", lat["next_frame"]),
             row("command -> applied (MOTOR_PWM)", lat["applied"]),
             row("command -> wheels turn (MOTOR_VEL)", lat["wheels"]),
             f"  live: {live['frames_per_s']} frames, {live['telemetry_hz']} ticks per wall second decoded from the port"]
    if dec:
        lines.append(f"  StreamDecoder: {dec['usb_64B']['frames_per_s']:,} frames per CPU second in 64 B chunks, "
                     f"{dec['read_4KiB']['frames_per_s']:,} in 4 KiB chunks ({dec['bytes']:,} bytes) = "
                     f"{dec['ratio_vs_release']}x the firmware's 175 frames/s (25 Hz x 7), "
                     f"{dec['ratio_vs_head']}x HEAD's 1750")
    if "missed" in r:
        lines.append(verdict(resolve(TARGETS, r["targets"]), r["missed"]))
    return "\n".join(lines)


__all__ = ["format_bench_serial", "measure_decoding", "run_bench_serial"]
