"""The shared distance transform: exact, and the same bits wherever the arrays lie in memory."""

import numpy as np
from scipy import ndimage

from botlab.plugins.mapping.distance import distance_cells, distance_to_zero


def _grid(size: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    src = np.ones((size, size), np.uint8)
    src[rng.random((size, size)) < 0.01] = 0
    return src


def test_same_bits_at_every_buffer_offset():
    # cv2.distanceTransform alone gives one-ulp differences between some of these offsets
    # (the cause of two runs of one seed drifting apart in SLAM).
    src = _grid(101)
    outs = set()
    for off in range(32):
        buf = np.zeros(src.size + 32, np.uint8)
        view = buf[off:off + src.size].reshape(src.shape)
        view[:] = src
        outs.add(distance_to_zero(view).tobytes())
    assert len(outs) == 1


def test_exact_euclidean_distance():
    src = _grid(301, seed=2)
    exact = ndimage.distance_transform_edt(src).astype(np.float32)
    assert np.array_equal(distance_to_zero(src), exact)
    assert np.array_equal(distance_cells(src == 0), exact)


def test_far_distances_stay_exact():
    src = np.ones((3, 1600), np.uint8)
    src[0, 0] = 0                           # distances up to ~1600 cells: past the rounding's safe range
    assert np.array_equal(distance_to_zero(src), ndimage.distance_transform_edt(src).astype(np.float32))


def test_no_targets_is_infinite():
    assert np.isinf(distance_cells(np.zeros((4, 5), bool))).all()


def test_a_mostly_target_grid_gives_the_whole_grid_transform():
    # distance_cells computes only around the non-target cells; the result must be the same.
    rng = np.random.default_rng(3)
    targets = np.ones((200, 300), bool)
    targets[40:90, 120:260] = rng.random((50, 140)) < 0.9          # a known pocket with holes
    targets[0:5, 0:3] = False                                    # and one at the corner
    exact = ndimage.distance_transform_edt(~targets).astype(np.float32)
    assert np.array_equal(distance_cells(targets), exact)
    assert np.array_equal(distance_cells(np.ones((4, 4), bool)), np.zeros((4, 4), np.float32))
