"""`botlab calibrate-camera`: checkerboard photos (rendered here with a known camera) in, a
calibration file that `botlab detect --intrinsics` reads out; bad input is one clear line."""

from __future__ import annotations

import json

import cv2
import numpy as np

from botlab.behaviors.cli import main
from botlab.plugins.vision import load_intrinsics

K_TRUE = np.array([[600.0, 0, 318.0], [0, 598.0, 242.0], [0, 0, 1]])


def board_photo(rng, cols=9, rows=6, square=0.03, px=20) -> np.ndarray:
    """A 640x480 grey photo of a (cols+1) x (rows+1)-square board seen by K_TRUE from a random pose."""
    tex = np.full(((rows + 3) * px, (cols + 3) * px), 255, np.uint8)
    for r in range(rows + 1):
        for c in range(cols + 1):
            if (r + c) % 2 == 0:
                tex[(r + 1) * px:(r + 2) * px, (c + 1) * px:(c + 2) * px] = 0
    rvec = np.array([rng.uniform(-0.45, 0.45), rng.uniform(-0.45, 0.45), rng.uniform(-0.3, 0.3)])
    R = cv2.Rodrigues(rvec)[0]
    t = np.array([rng.uniform(-0.04, 0.04), rng.uniform(-0.03, 0.03), rng.uniform(0.45, 0.6)])
    m = square / px                                                   # metres per texture pixel
    centre = np.array([tex.shape[1] / 2, tex.shape[0] / 2])
    S = np.array([[m, 0, -centre[0] * m], [0, m, -centre[1] * m], [0, 0, 1]])   # texture -> board plane
    H = K_TRUE @ np.column_stack([R[:, 0], R[:, 1], t]) @ S
    img = cv2.warpPerspective(tex, H, (640, 480), flags=cv2.INTER_AREA, borderValue=140)
    return cv2.GaussianBlur(img, (0, 0), 0.7)


def test_calibrate_camera_writes_a_file_that_detect_reads(tmp_path, capsys):
    rng = np.random.default_rng(5)
    names = []
    for i in range(10):
        name = tmp_path / f"board_{i}.png"
        cv2.imwrite(str(name), board_photo(rng))
        names.append(str(name))
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 640), 128, np.uint8))
    out = tmp_path / "camera.yaml"
    code = main(["calibrate-camera", *names, str(blank), "--board", "9x6", "--square", "0.03",
                 "--out", str(out), "--json"])
    result = json.loads(capsys.readouterr().out)
    assert code == 0 and result["images_used"] >= 8 and result["images_skipped"] == [str(blank)]
    intr = load_intrinsics(out)
    for got, want in [(intr.K[0, 0], 600.0), (intr.K[1, 1], 598.0), (intr.K[0, 2], 318.0), (intr.K[1, 2], 242.0)]:
        assert abs(got - want) / want < 0.02, intr.K
    assert result["rms_px"] < 0.5


def test_calibrate_camera_bad_input(tmp_path, capsys):
    assert main(["calibrate-camera", str(tmp_path / "none.png"), "--board", "9x6", "--square", "0.03"]) == 2
    assert "no such image file" in capsys.readouterr().err
    img = tmp_path / "a.png"
    cv2.imwrite(str(img), np.full((480, 640), 128, np.uint8))
    assert main(["calibrate-camera", str(img), "--board", "nine", "--square", "0.03"]) == 2
    assert "COLSxROWS" in capsys.readouterr().err
    assert main(["calibrate-camera", str(img), "--board", "9x6", "--square", "0.03",
                 "--out", str(tmp_path / "c.yaml")]) == 2
    assert "need at least" in capsys.readouterr().err
