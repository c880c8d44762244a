"""sim2d.render: the legend lists what a picture draws and nothing else; waypoints are numbered
in visiting order, a spot visited again labelled once, labels never on top of each other."""

from __future__ import annotations

import numpy as np
import pytest

from botlab import sim2d
from botlab.sim2d.render import CHECKPOINT, COLLISION, EST, SCAN, TRUE, TopDown, draw_run


@pytest.fixture(scope="module")
def world():
    return sim2d.load_world("empty")


def footer_has(img, view, bgr) -> bool:
    footer = img[view.height - view.footer:]
    return bool(np.all(footer == np.array(bgr), axis=2).any())


LAYERS = {
    TRUE: {"true_path": np.array([[0.0, 0.0], [1.0, 0.0]])},
    EST: {"estimated_path": np.array([[0.0, 0.1], [1.0, 0.1]])},
    SCAN: {"scan_points": np.array([[1.9, 0.0], [1.9, 0.5]])},
    CHECKPOINT: {"waypoints": [(1.0, 1.0)]},
    COLLISION: {"collisions": [(1.0, -1.0, 3.5)]},
}


@pytest.mark.parametrize("colour", list(LAYERS), ids=["true", "estimate", "scan", "waypoints", "collisions"])
def test_the_legend_lists_a_layer_only_when_it_is_drawn(world, colour):
    view = TopDown(world, max_pixels=640)
    nothing = draw_run(view, robot_pose=(0.0, 0.0, 0.0), title="nothing but the robot")
    only = draw_run(view, robot_pose=(0.0, 0.0, 0.0), title="one layer", **LAYERS[colour])
    assert not footer_has(nothing, view, colour)
    assert footer_has(only, view, colour)
    everything = draw_run(view, **{k: v for layer in LAYERS.values() for k, v in layer.items()})
    assert all(footer_has(everything, view, c) for c in LAYERS)      # two lines of legend at 640 px


def test_waypoints_are_numbered_in_visiting_order_and_a_revisited_spot_labelled_once(world):
    view = TopDown(world)
    route = [(1.0, 0.0), (1.0, 1.0), (1.0, 0.005), (0.0, 1.0), (1.0, 1.0), (1.0, 0.06)]
    labels = view.waypoint_labels(route)
    assert [label.text for label in labels] == ["1,3", "2,5", "4", "6"]
    assert (labels[0].u, labels[0].v) == tuple(view.px([[1.0, 0.0]])[0])
    # "6" is 6 cm from "1,3": a spot of its own, whose label moves clear of the other's.
    boxes = [label.box for label in labels]
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]), (a, b)
    assert view.waypoint_labels([]) == []


def test_the_speed_run_route_labels_each_checkpoint_once():
    world = sim2d.load_world("drive_maze")
    labels = TopDown(world).waypoint_labels([(c.x, c.y) for c in world.checkpoints])
    assert [label.text for label in labels] == ["1,7", "2,6", "3,5", "4", "8"]
