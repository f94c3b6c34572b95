"""scene_check: the recorded HTML's commands decoded without a browser, the pixel check,
and (with Chromium installed) the screenshot of a recorded run with the partner visible."""

import struct
import subprocess
import sys

import numpy as np
import pytest

from drake_phri.experiments import scene_check
from drake_phri.experiments.scene_check import (
    MARKER_RGB,
    MARKER_SIZE,
    marker_shown,
    partner_pixels,
    unpack_msgpack,
)


def test_msgpack_decoder_reads_what_meshcat_writes():
    # {"type": "set_transform", "n": [1.5, -3, 300, None, True], "b": bin(2)}
    data = (
        b"\x83\xa4type\xadset_transform\xa1n\x95\xcb" + struct.pack(">d", 1.5)
        + b"\xfd\xcd\x01\x2c\xc0\xc3\xa1b\xc4\x02\x01\x02"
    )
    assert unpack_msgpack(data) == {
        "type": "set_transform", "n": [1.5, -3, 300, None, True], "b": b"\x01\x02"
    }
    with pytest.raises(ValueError, match="trailing"):
        unpack_msgpack(data + b"\x00")


def test_msgpack_decoder_agrees_with_the_msgpack_package():
    msgpack = pytest.importorskip("msgpack", reason="msgpack not installed (optional)")
    value = {
        "type": "set_animation",
        "animations": [{"path": "/drake/partner/left_hand", "clip": {"fps": 32.0, "tracks": [
            {"name": ".position", "keys": [{"time": k, "value": [0.1 * k, -2.5, 1e3]}
                                           for k in range(300)]}]}}],
        "options": {"play": True, "loopMode": 2201, "neg": -70000, "big": 2**40, "s" * 40: ""},
        "text": "x" * 70000,
    }
    assert unpack_msgpack(msgpack.packb(value)) == value


def _scene(with_blob: bool) -> np.ndarray:
    image = np.full((200, 300, 3), 200, dtype=np.uint8)
    image[-MARKER_SIZE:, :MARKER_SIZE] = MARKER_RGB
    if with_blob:
        image[60:140, 200:240] = (40, 90, 200)  # a blue shirt right of the centre
    return image


def test_partner_pixels_find_the_figure_and_name_what_is_missing():
    found = partner_pixels(_scene(True), _scene(False))
    assert found.count == 80 * 40
    assert found.fraction_blue == pytest.approx(1.0)
    assert found.centroid == pytest.approx((219.5, 99.5))
    assert found.problems(min_count=1000) == []
    assert "pixels show the figure" in found.problems(min_count=5000)[0]
    nothing = partner_pixels(_scene(False), _scene(False))
    assert nothing.count == 0 and nothing.problems()
    grey = _scene(True)
    grey[60:140, 200:240] = (90, 90, 90)
    assert "blue" in partner_pixels(grey, _scene(False)).problems(min_count=1000)[0]
    left = np.flip(_scene(True), axis=1).copy()
    left[-MARKER_SIZE:, :MARKER_SIZE] = MARKER_RGB
    assert "right of the centre" in partner_pixels(left, _scene(False)).problems(1000)[0]


def test_marker_tells_whether_the_page_reached_the_frame():
    assert marker_shown(_scene(False))
    blank = _scene(False)
    blank[-MARKER_SIZE:, :MARKER_SIZE] = 200
    assert not marker_shown(blank)


@pytest.mark.skipif(
    scene_check.find_browser() is None,
    reason="no headless Chromium (apt-get install -y chromium-headless-shell)",
)
def test_screenshot_of_the_recorded_run_shows_the_partner(tmp_path):
    # As a user would: its own process (the run's Meshcat ends with it), then the PNGs.
    done = subprocess.run(
        [sys.executable, "-m", "drake_phri.experiments.scene_check", "--out", str(tmp_path),
         "--duration", "2"],
        capture_output=True, text=True, timeout=600,
    )
    assert done.returncode == 0, done.stdout + done.stderr[-3000:]
    assert "show the figure" in done.stdout
    shown = scene_check.read_png(tmp_path / "scene.png")
    hidden = scene_check.read_png(tmp_path / "scene_no_partner.png")
    assert marker_shown(shown) and marker_shown(hidden)
    pixels = partner_pixels(shown, hidden)
    assert pixels.problems() == []
    # Where the figure stands: its pixels reach from the head down to the legs.
    assert pixels.bbox[3] - pixels.bbox[1] > 0.3 * pixels.height
