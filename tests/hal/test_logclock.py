"""One clock for a log's channels (hal.logclock): each rule on the smallest case that shows it."""

from __future__ import annotations

from botlab.hal.logclock import FROM_TIMESTAMPS, KEPT, SHIFTED, align_sensors, plan_clocks

S = 1_000_000                      # us
T0 = 1_500_000_000 * S             # the logger's clock: a Unix time in us


def channel(n, rate_hz=10.0, offset_s=0.0, delay_s=0.01, start_s=0.0):
    """n messages at rate_hz: (event timestamp, utime) with the utime on a clock offset_s away and
    every message delivered delay_s after it was made."""
    out = []
    for i in range(n):
        made = T0 + int((start_s + i / rate_hz) * S)
        out.append((made + int(delay_s * S), made + int(offset_s * S)))
    return out


def test_channels_on_one_clock_are_kept_and_nothing_is_said():
    plan = plan_clocks({"LIDAR": channel(50), "ODOMETRY": channel(200, 50.0)})
    assert {c.action for c in plan.channels.values()} == {KEPT} and plan.warnings() == []
    assert plan.retime("LIDAR", T0 + 12345, T0 + 999) == T0 + 999


def test_a_channel_on_a_clock_days_away_is_shifted_onto_the_others_keeping_its_own_timing():
    days = 342.7 * 86400
    plan = plan_clocks({"LIDAR": channel(50), "ODOMETRY": channel(200, 50.0),
                        "TRUE_POSE": channel(100, 20.0, offset_s=days)})
    c = plan.channels["TRUE_POSE"]
    assert c.action == SHIFTED and abs(c.shift_us + days * S) < 0.02 * S
    ts, ut = channel(100, 20.0, offset_s=days)[7]
    assert abs(plan.retime("TRUE_POSE", ts, ut) - (T0 + int(0.35 * S))) < 0.02 * S   # its 8th sample, 0.35 s in
    [line] = plan.warnings()
    assert line.startswith("TRUE_POSE: its clock runs 342.7 days ahead of the other channels'")


def test_a_frozen_utime_is_re_timed_from_the_event_timestamps():
    frozen = [(ts, 7_364_124_136) for ts, _ in channel(30)]
    plan = plan_clocks({"LIDAR": channel(50), "MAEBOT_IMU": frozen})
    c = plan.channels["MAEBOT_IMU"]
    assert c.action == FROM_TIMESTAMPS and c.retimed == 30
    ts = frozen[10][0]
    assert abs(plan.retime("MAEBOT_IMU", ts, 7_364_124_136) - (T0 + S)) < 0.02 * S
    assert "frozen at 7364124136" in plan.warnings()[0]


def test_utimes_that_follow_no_clock_are_re_timed_from_the_event_timestamps():
    garbage = [(ts, (i * 7919) ** 2 * S) for i, (ts, _) in enumerate(channel(20))]    # within int64
    plan = plan_clocks({"LIDAR": channel(50), "SLAM_PARTICLES": garbage})
    assert plan.channels["SLAM_PARTICLES"].action == FROM_TIMESTAMPS
    assert "do not follow a clock" in plan.warnings()[0]


def test_one_flipped_bit_in_a_utime_is_re_timed_but_late_deliveries_are_believed():
    odo = channel(200, 50.0)
    flipped = list(odo)
    ts, ut = flipped[120]
    flipped[120] = (ts, ut ^ (1 << 40))                 # +12.7 days
    late = list(odo)
    for k in range(60, 80):                             # a burst delivered 2.5 s late: utimes are right
        late[k] = (late[k][0] + int(2.5 * S), late[k][1])
    plan = plan_clocks({"LIDAR": channel(50), "ODOMETRY": flipped, "MBOT_IMU": late})
    c = plan.channels["ODOMETRY"]
    assert c.action == KEPT and c.retimed == 1
    assert abs(plan.retime("ODOMETRY", ts, ut ^ (1 << 40), index=120) - ut) < 0.02 * S
    assert plan.retime("ODOMETRY", *odo[121], index=121) == odo[121][1]
    assert plan.channels["MBOT_IMU"].retimed == 0 and "MBOT_IMU" not in " ".join(plan.warnings())


def test_without_advancing_event_timestamps_utimes_are_used_as_they_are():
    stamped_zero = [(0, ut) for _, ut in channel(30)]
    plan = plan_clocks({"LIDAR": stamped_zero, "ODOMETRY": [(0, ut) for _, ut in channel(90, 30.0)]})
    assert not plan.usable and {c.action for c in plan.channels.values()} == {KEPT}
    assert plan.retime("LIDAR", 0, 42) == 42


def test_a_sensor_on_another_machines_clock_a_fraction_of_a_second_off_is_aligned_on_the_lidar():
    # the 2017 MBot: odometry from the BeagleBone 0.3 s behind the lidar's Raspberry Pi
    lidar, odo, imu = channel(50, delay_s=0.06), channel(200, 50.0, offset_s=-0.3, delay_s=0.06), channel(100, 25.0)
    plan = plan_clocks({"LIDAR": lidar, "ODOMETRY": odo, "MBOT_IMU": imu})
    assert plan.channels["ODOMETRY"].action == KEPT         # within the coarse tolerance
    align_sensors(plan, {"LIDAR": lidar, "ODOMETRY": odo, "MBOT_IMU": imu}, anchor="LIDAR")
    c = plan.channels["ODOMETRY"]
    assert c.action == SHIFTED and abs(c.shift_us - 0.3 * S) < 0.002 * S
    assert plan.channels["MBOT_IMU"].action == KEPT          # 0.05 s: a delivery delay, not a clock
    assert "0.300 s behind the clock of LIDAR" in " ".join(plan.warnings())
