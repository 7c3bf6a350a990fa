"""3-D replays (quad_drake.replay): a flown mission's replay.html is self-contained and renders.

The browser test opens the page in headless Chromium through the DevTools protocol (over a pipe,
so no port and no extra package): it reads the scene from the page's three.js viewer at two
animation times and takes a screenshot. Outside CI it skips when no browser is installed; with
``CI`` set (``.ci/run`` sets it, after installing Debian's chromium) a missing browser fails.
"""

from __future__ import annotations

import base64
import contextlib
import fcntl
import io
import json
import os
import re
import select
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from quad_drake.flight import fly
from quad_drake.missions import Building, Mineshaft, Sphere
from quad_drake.missions import load as load_mission
from quad_drake.planning.constraints import SphereObstacle
from quad_drake.replay import write_replay

BROWSERS = ("chromium", "chromium-browser", "google-chrome")
# Headless WebGL without a GPU: ANGLE on SwiftShader (plain --use-gl=swiftshader gives a blank page).
# --no-sandbox: Chromium's sandbox refuses to run as root (CI containers).
BROWSER_FLAGS = ("--headless=new", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox",
                 "--window-size=800,600", "--hide-scrollbars", "--no-first-run", "--no-default-browser-check",
                 "--disable-extensions", "--mute-audio")
VIEWPORT = (800, 600)
"""The page's size in CSS pixels, set through the protocol (headless=new's window keeps room for a
toolbar, so --window-size alone gives a shorter page)."""
SHIFT_M = 0.8
"""The fake re-plan: the flown plan moved east."""
REPLAN_S = 5.0
TOWER_S = 6.0
"""A building detected mid-flight."""
GOAL_MOVES_S = 10.0
EARLY_S, LATE_S = 2.0, 12.0
"""The animation times the browser test inspects: before and after every change."""


@pytest.fixture(scope="module")
def flight():
    mission = load_mission("ii-a")
    _, log = fly(mission, model="control")
    return mission, log


@pytest.fixture(scope="module")
def replay(flight, tmp_path_factory):
    mission, log = flight
    out = tmp_path_factory.mktemp("replay") / "replay.html"
    goal = np.array(mission.goal.position)
    replanned = log["x_ref"].copy()
    replanned[:, 1] += SHIFT_M
    obstacles = [(o, o.appears_at_s, None) for o in mission.obstacles]
    obstacles.append((Building("tower", (4.5, -2.5), (0.5, 0.5)), TOWER_S, None))
    start = time.perf_counter()
    path = write_replay(out, log.t, log["x"], obstacles,
                        goals=[(goal, 0.0, GOAL_MOVES_S), (goal + [0.0, 1.0, -1.0], GOAL_MOVES_S, None)],
                        references=[("plan", log.t, log["x_ref"], 0.0), ("re-plan", log.t, replanned, REPLAN_S)],
                        events=[(REPLAN_S, "re-plan")], title="ii-a <replay>")
    return path, time.perf_counter() - start, goal


def test_the_replay_is_one_self_contained_page(replay):
    path, seconds, _ = replay
    page = path.read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>")
    assert "<title>ii-a &lt;replay&gt;</title>" in page
    assert 'id="quad-drake-legend"' in page and "event 5.00 s: re-plan" in page
    # Everything is inline: no <script src>, and the markup outside the scripts loads nothing (the
    # browser test also watches the page's requests). The scripts' own URLs are links and the
    # WebXR controller models, used only in VR.
    markup = re.sub(r"<script\b[^>]*>.*?</script>", "<script></script>", page, flags=re.DOTALL | re.IGNORECASE)
    assert page.count("<script") == markup.count("<script")
    assert not re.search(r"\b(src|href)\s*=", markup, re.IGNORECASE), "the page refers to another file"
    assert not re.search(r"""fetch\(\s*["'](https?:)?//""", page), "a script fetches from the network"
    assert not list(path.parent.glob(".*.tmp")), "the atomic write left a temporary file"
    assert seconds < 5.0, f"write_replay took {seconds:.2f} s for a 15 s flight"


def test_a_long_flight_is_written_quickly(tmp_path):
    """25 s logged at 1 kHz, every kind of obstacle: frames are sampled, not every log row."""
    t = np.linspace(0.0, 25.0, 25001)
    x = np.zeros((t.size, 12))
    x[:, 0], x[:, 2], x[:, 8] = 0.4 * t, -np.sin(t / 5), t / 10
    obstacles = [(SphereObstacle((3.0, 0.0, 0.0), 1.0, name="ball"), 0.0, None),
                 (Building("block", (5.0, 2.0), (1.0, 1.0)), 3.0, None),
                 (Mineshaft("shaft", (10.0, 0.0, 0.0)), 0.0, 20.0),
                 (Sphere("ball", (7.0, 0.0, -1.0), 0.5), 0.0, None)]  # a repeated name gets a suffix
    start = time.perf_counter()
    path = write_replay(tmp_path / "r.html", t, x, obstacles, [((10.0, 0.0, 5.0), 0.0, None)],
                        [("a", t, x, 0.0), ("b", t, x + 0.5, 10.0)], [(3.0, "block appears")])
    seconds = time.perf_counter() - start
    assert path.stat().st_size > 100_000
    assert seconds < 5.0, f"write_replay took {seconds:.2f} s for a 25 s flight (target < 2 s)"


def test_bad_input_is_refused(tmp_path):
    t = np.linspace(0.0, 1.0, 11)
    with pytest.raises(ValueError, match=r"x \(N, 12\)"):
        write_replay(tmp_path / "r.html", t, np.zeros((11, 9)), [], [])
    with pytest.raises(TypeError, match="cannot draw obstacle"):
        write_replay(tmp_path / "r.html", t, np.zeros((11, 12)), [(object(), 0.0, None)], [])
    assert not (tmp_path / "r.html").exists()


# --- the browser ------------------------------------------------------------------------------


def find_browser() -> str | None:
    for name in BROWSERS:
        found = shutil.which(name)
        if found:
            return found
    return None


def require_browser() -> str:
    """The browser's path; without one, skip, or fail when ``CI`` is set."""
    found = find_browser()
    if found is None:
        message = f"no headless browser ({', '.join(BROWSERS)}) on PATH"
        if os.environ.get("CI"):
            pytest.fail(f"{message}; CI must run the browser test (.ci/run installs Debian's chromium)")
        pytest.skip(message)
    return found


@pytest.fixture(scope="module")
def browser():
    return require_browser()


def test_ci_never_skips_the_browser_test(monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.setenv("CI", "1")
    with pytest.raises(pytest.fail.Exception, match="CI must run the browser test"):
        require_browser()
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception):
        require_browser()


def _above_4(fd: int) -> int:
    moved = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10)
    os.close(fd)
    return moved


class DevTools:
    """The Chrome DevTools protocol over ``--remote-debugging-pipe`` (fd 3 in, fd 4 out, NUL-framed)."""

    def __init__(self, browser: str, profile: Path, timeout_s: float = 120.0):
        self.deadline = time.monotonic() + timeout_s
        # Both ends the browser keeps are moved above fd 4, so bash's "3<&N 4>&M" cannot clobber them.
        to_browser_r, self._to_browser = map(_above_4, os.pipe())
        self._from_browser, from_browser_w = map(_above_4, os.pipe())
        args = [browser, *BROWSER_FLAGS, f"--user-data-dir={profile}", "--remote-debugging-pipe", "about:blank"]
        self.process = subprocess.Popen(
            ["bash", "-c", f'exec "$0" "$@" 3<&{to_browser_r} 4>&{from_browser_w}', *args],
            pass_fds=(to_browser_r, from_browser_w), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buffer, self._next_id, self.events, self.session = b"", 0, [], None

    def close(self):
        with contextlib.suppress(Exception):  # closing is best effort; the process is ended below
            self.call("Browser.close")
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        os.close(self._to_browser)
        os.close(self._from_browser)

    def _read(self) -> dict:
        while b"\0" not in self._buffer:
            left = self.deadline - time.monotonic()
            if left <= 0 or not select.select([self._from_browser], [], [], left)[0]:
                raise TimeoutError("the browser did not answer in time")
            chunk = os.read(self._from_browser, 1 << 20)
            if not chunk:
                raise RuntimeError(f"the browser exited (code {self.process.poll()})")
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def call(self, method: str, **params):
        self._next_id += 1
        request = {"id": self._next_id, "method": method, "params": params}
        if self.session and not method.startswith(("Target.", "Browser.")):
            request["sessionId"] = self.session
        os.write(self._to_browser, json.dumps(request).encode() + b"\0")
        while True:
            message = self._read()
            if message.get("id") == self._next_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})
            self.events.append(message)

    def wait_for(self, event: str):
        while True:
            for k, message in enumerate(self.events):
                if message.get("method") == event:
                    return self.events.pop(k)
            self.events.append(self._read())

    def open(self, url: str):
        """Attach to the first page, load ``url`` and wait for its load event."""
        page = next(t for t in self.call("Target.getTargets")["targetInfos"] if t["type"] == "page")
        self.session = self.call("Target.attachToTarget", targetId=page["targetId"], flatten=True)["sessionId"]
        self.call("Page.enable")
        self.call("Network.enable")
        self.call("Emulation.setDeviceMetricsOverride", width=VIEWPORT[0], height=VIEWPORT[1],
                  deviceScaleFactor=1, mobile=False)
        self.call("Page.navigate", url=url)
        self.wait_for("Page.loadEventFired")

    def requested(self) -> list[str]:
        """URLs the page has asked for so far."""
        return [m["params"]["request"]["url"][:80] for m in self.events
                if m.get("method") == "Network.requestWillBeSent"]

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", expression=expression, awaitPromise=True, returnByValue=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"page script failed: {result['exceptionDetails']}")
        return result["result"].get("value")


# Pause the replay's animation, seek it to each time and read every scene node under /quad_drake:
# its visibility (its own and its parents') and its pose relative to its parent.
SCENE_PROBE = """
(async () => {
  for (let k = 0; k < 200 && !(window.viewer && viewer.animator.actions.length); k++)
    await new Promise(r => setTimeout(r, 50));
  if (!window.viewer) return {error: "no meshcat viewer"};
  const a = viewer.animator;
  if (!a.actions.length) return {error: "no animation"};
  a.pause();
  const walk = (node, path, shown, out) => {
    for (const [name, child] of Object.entries(node.children)) {
      const o = child.object, p = path + "/" + name, visible = shown && o.visible;
      out[p] = {visible, position: o.position.toArray(), quaternion: o.quaternion.toArray()};
      walk(child, p, visible, out);
    }
    return out;
  };
  const snapshots = [];
  for (const t of TIMES) { a.seek(t); snapshots.push(walk(viewer.scene_tree, "", true, {})); }
  viewer.render();
  const gl = viewer.renderer.getContext();
  return {duration: a.duration, snapshots, webgl: gl ? gl.getParameter(gl.VERSION) : null,
          triangles: viewer.renderer.info.render.triangles};
})()
"""

NEXT_FRAMES = "new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => r(true))))"


@pytest.fixture(scope="module")
def browser_view(browser, replay, tmp_path_factory):
    """``(scene, screenshot PNG bytes, requested URLs)`` of the replay in headless Chromium, shown at LATE_S."""
    path, _, _ = replay
    tools = DevTools(browser, tmp_path_factory.mktemp("chromium-profile"))
    try:
        tools.open(path.resolve().as_uri())
        scene = tools.evaluate(SCENE_PROBE.replace("TIMES", json.dumps([EARLY_S, LATE_S])))
        tools.evaluate(NEXT_FRAMES)  # the last seek (LATE_S) drawn
        png = base64.b64decode(tools.call("Page.captureScreenshot", format="png")["data"])
        requested = tools.requested()
    finally:
        tools.close()
    (path.parent / "screenshot.png").write_bytes(png)  # kept beside the page, for a look when it fails
    return scene, png, requested


def _node(snapshot, path):
    assert path in snapshot, f"{path} is not in the scene: {sorted(p for p in snapshot if 'quad_drake' in p)}"
    return snapshot[path]


def test_the_scene_is_built_and_animated_in_the_browser(browser_view, flight, replay):
    scene, _, requested = browser_view
    _, log = flight
    _, _, goal = replay
    assert "error" not in scene, scene
    outside = [u for u in requested if not u.startswith(("file:", "data:", "blob:"))]
    assert not outside, f"the page loaded {outside}"
    assert scene["webgl"] and scene["triangles"] > 100, "WebGL drew nothing"
    assert scene["duration"] == pytest.approx(log.t[-1] - log.t[0], abs=0.1)
    early, late = scene["snapshots"]  # at EARLY_S, LATE_S
    root = "/quad_drake"
    # The fixed NED -> z-up flip: a rotation of pi about x (three.js quaternion order x, y, z, w).
    assert np.allclose(np.abs(_node(early, root)["quaternion"]), [1, 0, 0, 0], atol=1e-6)
    for snapshot, t in ((early, EARLY_S), (late, LATE_S)):
        flown = [np.interp(t, log.t, log["x"][:, i]) for i in range(3)]
        assert np.allclose(_node(snapshot, f"{root}/vehicle")["position"], flown, atol=2e-3)
        for part in ("body", "rotor1", "rotor4"):
            assert _node(snapshot, f"{root}/vehicle/{part}")["visible"]
        assert _node(snapshot, f"{root}/path")["visible"]
        assert _node(snapshot, f"{root}/obstacles/sphere")["visible"]
    expected = {  # name: (visible at EARLY_S, visible at LATE_S)
        "references/0/active": (True, False), "references/0/superseded": (False, True),
        "references/1/active": (False, True), "references/1/superseded": (False, False),
        "obstacles/tower": (False, True), "events/0-re-plan": (False, True),
    }
    for name, shown in expected.items():
        for snapshot, t, visible in ((early, EARLY_S, shown[0]), (late, LATE_S, shown[1])):
            assert _node(snapshot, f"{root}/{name}")["visible"] is visible, f"{name} at {t} s"
    assert np.allclose(_node(early, f"{root}/goal")["position"], goal)
    assert np.allclose(_node(late, f"{root}/goal")["position"], goal + [0.0, 1.0, -1.0])


def test_the_replay_is_rendered_not_blank(browser_view):
    """The screenshot's middle (2/3 of each side) has many colours and many coloured (saturated)
    pixels. Measured on this page: ~5900 colours, ~11 % coloured; Meshcat's empty scene (grey
    background and grid): ~300 colours, 0.1 %; a page whose WebGL failed: 1 colour."""
    from matplotlib.image import imread

    _, png, _ = browser_view
    rgb = imread(io.BytesIO(png), format="png")[..., :3]
    assert rgb.shape[:2] == VIEWPORT[::-1]
    h, w = rgb.shape[:2]
    middle = rgb[h // 6 : 5 * h // 6, w // 6 : 5 * w // 6]
    colours = len(np.unique((middle * 255).round().astype(np.uint8).reshape(-1, 3), axis=0))
    coloured = float(np.mean(middle.max(axis=-1) - middle.min(axis=-1) > 0.3))
    assert colours > 1500, f"only {colours} distinct colours in the middle of the screenshot"
    assert coloured > 0.03, f"only {coloured:.2%} of the middle is coloured (the sphere is red, the tower purple)"
