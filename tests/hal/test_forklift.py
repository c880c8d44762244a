"""Forklift configuration: named heights, mirrored servos, the linkage table, and limits that
are never passed."""

from __future__ import annotations

import math

import pytest

from botlab import hal
from botlab.hal.forklift import ForkliftConfig, ForkliftError, ServoConfig


def test_named_heights_and_stack_levels():
    cfg = ForkliftConfig()
    assert cfg.height_of("down") == 0.0 and cfg.height_of("carry") == 0.05
    assert cfg.height_of("stack_1") == pytest.approx(0.17) and cfg.height_of("stack_2") == pytest.approx(0.32)
    with pytest.raises(ForkliftError, match="'stack_3' 0.47 m is outside the fork's range 0..0.35 m"):
        cfg.height_of("stack_3")
    with pytest.raises(ForkliftError, match="no named fork height 'cary' \\(did you mean 'carry'\\?\\)"):
        cfg.height_of("cary")


def test_the_flipped_servo_turns_the_other_way_through_the_linkage_table():
    cfg = ForkliftConfig(linkage_angles=(0.0, 0.5, 1.2), linkage_heights=(0.0, 0.10, 0.35),
                         servos=(ServoConfig(direction=1, offset=0.1), ServoConfig(direction=-1, offset=-0.1)))
    left, right = cfg.servo_angles(0.05)
    assert left == pytest.approx(0.25 + 0.1) and right == pytest.approx(-0.25 - 0.1)
    assert cfg.height_at(cfg.linkage_angle(0.2)) == pytest.approx(0.2)


def test_bad_configuration_is_a_clear_error():
    with pytest.raises(ForkliftError, match="unknown key 'max_heigth' \\(did you mean 'max_height'\\?\\)"):
        ForkliftConfig.from_dict({"max_heigth": 0.3})
    with pytest.raises(ForkliftError, match="direction must be \\+1 or -1"):
        ForkliftConfig.from_dict({"servos": [{"direction": 2}]})
    with pytest.raises(ForkliftError, match="must rise"):
        ForkliftConfig(linkage_angles=(0.0, 1.0), linkage_heights=(0.3, 0.1))


def test_a_lift_above_the_range_is_refused_and_the_fork_never_passes_its_limits():
    with hal.connect("sim", world="empty", seed=1) as robot:
        with pytest.raises(hal.HalError, match="fork height 0.5 m is outside the fork's range 0..0.35 m"):
            robot.set_forklift(0.5)
        with pytest.raises(hal.HalError, match="outside the fork's range"):
            robot.set_forklift(math.nan)
        robot.set_forklift("up")
        peak = 0.0
        for _ in range(300):
            robot.step()
            peak = max(peak, robot.forklift().height)
        assert peak == pytest.approx(0.35) and peak <= 0.35
        rate = robot.forklift_config.max_rate
        robot.set_forklift("down")
        before = robot.forklift().height
        robot.step()
        assert before - robot.forklift().height == pytest.approx(rate * robot.info.period, rel=1e-6)
