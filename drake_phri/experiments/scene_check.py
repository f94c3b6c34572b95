"""The scene as a user sees it: a recorded simulate run opened in a headless browser.

  python -m drake_phri.experiments.scene_check --out out/scene   # or: make scene

records a short `simulate` run (run_simulation with record=..., the same HTML as
`drake-phri simulate --record`), opens the HTML in headless Chromium twice at the same
moment of its animation, once as recorded and once with the partner's figure hidden
(Meshcat property `visible` false on /drake/partner), takes a PNG screenshot of each and
checks the figure's pixels: enough of them differ, they lie where the partner stands
(right of the image centre, with the default camera of viewer.frame_scene) and many are
the figure's shirt blue. Prints what it found; exit 0 when the partner is visible, 1 when
not, 2 when no Chromium is installed (apt-get install -y chromium-headless-shell).

Also here, browser-free: `meshcat_commands` decodes the Meshcat commands a StaticHtml
page replays (msgpack in base64 data URLs; a small decoder, no msgpack package needed),
and `animation_tracks` the recorded animation's keyframes per path.
"""

from __future__ import annotations

import argparse
import base64
import re
import shutil
import struct
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

BROWSERS = ("chromium-headless-shell", "chromium", "chromium-browser", "google-chrome")
PARTNER_PREFIX = "/drake/partner"
MARKER_RGB = (255, 0, 255)  # the page draws this 6 x 6 px square once it shows the frame
MARKER_SIZE = 6
DEFAULT_SCENARIO = "diagrams/sim_equal_partner.yaml"


# --- the recorded HTML, without a browser -----------------------------------------------


def _unpack(data: bytes, i: int):
    """One msgpack value from data[i:]; returns (value, next index). The subset Meshcat
    writes: nil, bool, ints, floats, str, bin, arrays, maps; ext values (typed arrays) come
    back as (type, bytes)."""
    b = data[i]
    i += 1
    if b <= 0x7F:
        return b, i
    if b >= 0xE0:
        return b - 0x100, i
    if 0x80 <= b <= 0x8F:
        return _unpack_map(data, i, b & 0x0F)
    if 0x90 <= b <= 0x9F:
        return _unpack_array(data, i, b & 0x0F)
    if 0xA0 <= b <= 0xBF:
        n = b & 0x1F
        return data[i : i + n].decode(), i + n
    fixed = {
        0xCA: ">f", 0xCB: ">d", 0xCC: ">B", 0xCD: ">H", 0xCE: ">I", 0xCF: ">Q",
        0xD0: ">b", 0xD1: ">h", 0xD2: ">i", 0xD3: ">q",
    }
    if b in fixed:
        size = struct.calcsize(fixed[b])
        return struct.unpack_from(fixed[b], data, i)[0], i + size
    if b in (0xC0, 0xC2, 0xC3):
        return {0xC0: None, 0xC2: False, 0xC3: True}[b], i
    lengths = {0xC4: ">B", 0xC5: ">H", 0xC6: ">I", 0xD9: ">B", 0xDA: ">H", 0xDB: ">I",
               0xDC: ">H", 0xDD: ">I", 0xDE: ">H", 0xDF: ">I", 0xC7: ">B", 0xC8: ">H",
               0xC9: ">I"}
    if b in lengths:
        fmt = lengths[b]
        n = struct.unpack_from(fmt, data, i)[0]
        i += struct.calcsize(fmt)
        if b in (0xC4, 0xC5, 0xC6):
            return bytes(data[i : i + n]), i + n
        if b in (0xD9, 0xDA, 0xDB):
            return data[i : i + n].decode(), i + n
        if b in (0xDC, 0xDD):
            return _unpack_array(data, i, n)
        if b in (0xDE, 0xDF):
            return _unpack_map(data, i, n)
        return (data[i], bytes(data[i + 1 : i + 1 + n])), i + 1 + n  # ext 8/16/32
    if 0xD4 <= b <= 0xD8:  # fixext 1, 2, 4, 8, 16
        n = 1 << (b - 0xD4)
        return (data[i], bytes(data[i + 1 : i + 1 + n])), i + 1 + n
    raise ValueError(f"msgpack: unsupported type byte 0x{b:02x} at {i - 1}")


def _unpack_array(data: bytes, i: int, n: int):
    out = []
    for _ in range(n):
        value, i = _unpack(data, i)
        out.append(value)
    return out, i


def _unpack_map(data: bytes, i: int, n: int):
    out = {}
    for _ in range(n):
        key, i = _unpack(data, i)
        value, i = _unpack(data, i)
        out[key] = value
    return out, i


def unpack_msgpack(data: bytes):
    """The msgpack value in `data` (all of it)."""
    value, end = _unpack(data, 0)
    if end != len(data):
        raise ValueError(f"msgpack: {len(data) - end} trailing bytes")
    return value


def meshcat_commands(html: str) -> list[dict]:
    """The Meshcat commands a StaticHtml page replays, in order (decoded msgpack maps:
    "type" set_object, set_transform, set_property, set_animation, ...)."""
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [unpack_msgpack(base64.b64decode(blob)) for blob in blobs]


@dataclass
class Track:
    """One animated property of one path: keyframe times (s) and values (one row each)."""

    times: np.ndarray  # (n,) s
    values: np.ndarray  # (n, 3) positions (m) or (n, 4) quaternions [x, y, z, w]


def animation_tracks(html: str) -> dict[str, dict[str, Track]]:
    """path -> {".position": Track, ".quaternion": Track} of the page's recorded
    animation (its set_animation command; keyframe times = frame / fps)."""
    animations = [c for c in meshcat_commands(html) if c.get("type") == "set_animation"]
    if len(animations) != 1:
        raise ValueError(f"expected one set_animation command, found {len(animations)}")
    out: dict[str, dict[str, Track]] = {}
    for animation in animations[0]["animations"]:
        clip = animation["clip"]
        fps = float(clip["fps"])
        tracks = {}
        for track in clip["tracks"]:
            keys = track["keys"]
            times = np.array([float(k["time"]) / fps for k in keys])
            values = np.array([np.asarray(k["value"], dtype=float) for k in keys])
            tracks[track["name"]] = Track(times, values)
        out[animation["path"]] = tracks
    return out


def object_paths(html: str) -> set[str]:
    """The paths of the page's set_object commands."""
    return {c["path"] for c in meshcat_commands(html) if c.get("type") == "set_object"}


# --- a headless browser -----------------------------------------------------------------


def find_browser() -> str | None:
    """The first of BROWSERS on PATH, or None."""
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


def _page_at(html: str, time: float, hide: tuple[str, ...]) -> str:
    """The page with a script that waits for the animation to load, pauses it at `time`
    s, hides the Meshcat paths `hide`, and once that frame is drawn shows the marker."""
    hidden = [[part for part in path.split("/") if part] for path in hide]
    size = MARKER_SIZE
    script = f"""
<script>
(function () {{
  function ready() {{
    var a = viewer.animator;
    if (!a || a.actions.length === 0) {{ setTimeout(ready, 20); return; }}
    a.pause();
    a.seek({time!r});
    {hidden!r}.forEach(function (p) {{ viewer.set_property(p, "visible", false); }});
    viewer.set_dirty();
    requestAnimationFrame(function () {{ requestAnimationFrame(function () {{
      var m = document.createElement("div");
      m.style.cssText = "position:fixed;left:0;bottom:0;width:{size}px;height:{size}px;" +
        "background:rgb{MARKER_RGB};z-index:9999";
      document.body.appendChild(m);
    }}); }});
  }}
  ready();
}})();
</script>
"""
    end = html.rfind("</body>")
    if end < 0:
        raise ValueError("not a Meshcat StaticHtml page (no </body>)")
    return html[:end] + script + html[end:]


def read_png(path: Path) -> np.ndarray:
    """(h, w, 3) uint8 RGB."""
    from PIL import Image

    with Image.open(path) as image:
        return np.array(image.convert("RGB"))


def marker_shown(image: np.ndarray) -> bool:
    """Whether the page reached the requested frame (its marker square is there)."""
    corner = image[-MARKER_SIZE + 1 :, : MARKER_SIZE - 1].reshape(-1, 3).astype(int)
    return bool(np.all(np.abs(corner - MARKER_RGB) <= 8))


def screenshot(
    html_path: Path,
    png_path: Path,
    time: float,
    hide: tuple[str, ...] = (),
    browser: str | None = None,
    size: tuple[int, int] = (1000, 700),
    budgets_ms: tuple[int, ...] = (4000, 15000, 60000),
) -> np.ndarray:
    """A headless-browser screenshot (PNG at png_path) of the recorded page at `time` s
    of its animation, with the paths `hide` hidden; returns the image (h, w, 3).

    The browser runs on virtual time: the page's script waits for the animation, pauses
    it at `time` and shows a marker once that frame is drawn. A screenshot without the
    marker (the page was not there yet) is retaken with the next, larger budget of
    virtual time; RuntimeError when none reaches it."""
    browser = browser or find_browser()
    if browser is None:
        raise RuntimeError("no headless browser: apt-get install -y chromium-headless-shell")
    page = _page_at(Path(html_path).read_text(), time, hide)
    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="drake_phri_scene_") as tmp:
        page_path = Path(tmp) / "page.html"
        page_path.write_text(page)
        for budget in budgets_ms:
            png_path.unlink(missing_ok=True)
            command = [
                browser, "--headless", "--no-sandbox", "--disable-gpu-sandbox",
                "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                "--hide-scrollbars", "--mute-audio", "--no-first-run",
                f"--user-data-dir={tmp}/profile", f"--window-size={size[0]},{size[1]}",
                f"--virtual-time-budget={budget}", f"--screenshot={png_path}",
                page_path.as_uri(),
            ]
            subprocess.run(command, capture_output=True, timeout=300, check=False)
            if png_path.exists():
                image = read_png(png_path)
                if marker_shown(image):
                    return image
    raise RuntimeError(f"{browser} did not show {html_path} at t = {time} s")


# --- the check --------------------------------------------------------------------------


@dataclass
class PartnerPixels:
    """The pixels where the screenshot with the figure differs from the one without."""

    count: int
    fraction_blue: float  # of those, the share with the shirt's blue hue
    centroid: tuple[float, float]  # (x, y) in pixels
    bbox: tuple[int, int, int, int]  # x0, y0, x1, y1
    width: int
    height: int

    def problems(self, min_count: int = 1500, min_blue: float = 0.2) -> list[str]:
        """Why these pixels do not show the partner (empty: they do)."""
        found = []
        if self.count < min_count:
            found.append(f"only {self.count} pixels show the figure (need >= {min_count})")
            return found
        if self.fraction_blue < min_blue:
            found.append(f"{self.fraction_blue:.0%} of the figure's pixels are its shirt's "
                         f"blue (need >= {min_blue:.0%})")
        if not self.centroid[0] > self.width / 2:
            found.append(f"the figure is at x = {self.centroid[0]:.0f} px, not right of the "
                         f"centre ({self.width / 2:.0f}) where the partner stands")
        return found

    def summary(self) -> str:
        x0, y0, x1, y1 = self.bbox
        return (f"{self.count} pixels ({self.count / (self.width * self.height):.1%} of the "
                f"image) show the figure, in x {x0}-{x1}, y {y0}-{y1} px, "
                f"{self.fraction_blue:.0%} of them shirt blue")


def partner_pixels(with_figure: np.ndarray, without: np.ndarray) -> PartnerPixels:
    """Compares two screenshots of the same frame (marker corner left out)."""
    if with_figure.shape != without.shape:
        raise ValueError(f"screenshot sizes differ: {with_figure.shape} vs {without.shape}")
    a = with_figure.astype(int)
    changed = np.abs(a - without.astype(int)).sum(axis=2) > 30
    changed[-MARKER_SIZE:, :MARKER_SIZE] = False
    h, w = changed.shape
    ys, xs = np.nonzero(changed)
    if len(xs) == 0:
        return PartnerPixels(0, 0.0, (0.0, 0.0), (0, 0, 0, 0), w, h)
    rgb = a[changed]
    blue = (rgb[:, 2] > rgb[:, 0] + 40) & (rgb[:, 2] > rgb[:, 1] + 15)
    return PartnerPixels(
        count=len(xs),
        fraction_blue=float(blue.mean()),
        centroid=(float(xs.mean()), float(ys.mean())),
        bbox=(int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())),
        width=w,
        height=h,
    )


def record_scene(html_path: Path, duration: float = 4.0, scenario: str = DEFAULT_SCENARIO):
    """A short recorded `simulate` run (PD, goal 0.3 -> 0.7 at duration / 2): the HTML at
    html_path; returns run_simulation's result. Its Meshcat stays up until this process
    ends (pydrake keeps a diagram with Python systems alive, drake issue #22515): run it
    in a process of its own, as main() does."""
    from drake_phri.experiments.simulate import run_simulation
    from drake_phri.station.scenario import load_scenario

    return run_simulation(
        load_scenario(scenario), "pd", duration, record=html_path,
        goal_steps=[[0.0, 0.3], [duration / 2, 0.7]],
    )


def check_scene(
    out_dir: Path, duration: float = 4.0, time: float | None = None, browser: str | None = None
) -> tuple[PartnerPixels, list[str]]:
    """Records a run into out_dir/scene.html and screenshots it at `time` s (default:
    3/4 of the run) with the figure (scene.png) and without (scene_no_partner.png);
    returns the partner's pixels and the problems found (empty: the partner is visible)."""
    out_dir = Path(out_dir)
    html = out_dir / "scene.html"
    record_scene(html, duration)
    t = 0.75 * duration if time is None else time
    shown = screenshot(html, out_dir / "scene.png", t, browser=browser)
    hidden = screenshot(
        html, out_dir / "scene_no_partner.png", t, hide=(PARTNER_PREFIX,), browser=browser
    )
    pixels = partner_pixels(shown, hidden)
    return pixels, pixels.problems()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/scene", help="folder for scene.html and the PNGs")
    parser.add_argument("--duration", type=float, default=4.0, help="simulated seconds")
    parser.add_argument("--time", type=float, default=None,
                        help="moment of the animation to show (s; default 3/4 of the run)")
    args = parser.parse_args(argv)
    browser = find_browser()
    if browser is None:
        print("scene_check: no headless browser found (" + ", ".join(BROWSERS) + "); "
              "apt-get install -y chromium-headless-shell", file=sys.stderr)
        return 2
    pixels, problems = check_scene(Path(args.out), args.duration, args.time, browser)
    print(f"scene_check: {pixels.summary()}")
    for problem in problems:
        print(f"scene_check: FAIL: {problem}")
    print(f"wrote {Path(args.out) / 'scene.html'}, {Path(args.out) / 'scene.png'}, "
          f"{Path(args.out) / 'scene_no_partner.png'}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
