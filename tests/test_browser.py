"""The Meshcat recording, played in headless Chromium, draws the arm where FK puts it.

The `report` run is recorded into a fresh Meshcat (rr_arm.replay.record_meshcat)
and its StaticHtml() page is opened in Debian's `chromium`, driven through the
DevTools protocol over a pipe (--remote-debugging-pipe: NUL-terminated JSON on
the browser's file descriptors 3 and 4). Two screenshots are taken: one as soon
as the recording plays, paused at the time the page reports, and one after the
recording has played to its end. Each must show the links' colours along the
links that forward kinematics puts there at that time, through the top-down
camera's pinhole projection, centred in the page.
"""

import base64
import fcntl
import json
import os
import select
import shutil
import signal
import subprocess
import time

import matplotlib.image
import numpy as np
import pytest

CHROMIUM = shutil.which("chromium")
WIDTH, HEIGHT = 1000, 800
# Each step in the browser, and the whole browser session, must finish within these (s);
# the session takes about 8 s here, 6 s of it the recording playing.
STEP_TIMEOUT = 20.0
SESSION_TIMEOUT = 30.0
# How far (px) a link's colour may be from where FK puts the link's centre line.
TOLERANCE_PX = 3
# Where along each link (fractions of its length) its colour is looked for: clear
# of the joints' grey spheres and the tip's red one.
FRACTIONS = np.linspace(0.15, 0.85, 8)

pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install chromium)"
)


class DevTools:
    """A headless Chromium and a DevTools-protocol session with its one page."""

    def __init__(self, *, user_data_dir, log, deadline):
        self.deadline = deadline
        self.log = log
        self.session = None
        self._next_id = 0
        self._buffer = b""
        self._events = []
        # Pipe ends numbered 10 and up, so that bash's redirections to the
        # browser's fds 3 (commands) and 4 (replies) overwrite neither.
        pipes = [os.pipe(), os.pipe()]
        ends = [fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10) for pair in pipes for fd in pair]
        for pair in pipes:
            os.close(pair[0])
            os.close(pair[1])
        to_browser_read, self._to_browser, self._from_browser, from_browser_write = ends
        command = [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--enable-unsafe-swiftshader",
            "--disable-gpu",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={user_data_dir}",
            f"--window-size={WIDTH},{HEIGHT}",
            "--remote-debugging-pipe",
            "about:blank",
        ]
        redirect = (
            f"3<&{to_browser_read} 4>&{from_browser_write} "
            f"{to_browser_read}<&- {from_browser_write}>&-"
        )
        try:
            with open(log, "wb") as log_file:
                self.process = subprocess.Popen(
                    ["bash", "-c", f'exec "$@" {redirect}', "bash", *command],
                    stdin=subprocess.DEVNULL,
                    stdout=log_file,
                    stderr=subprocess.STDOUT,
                    pass_fds=(to_browser_read, from_browser_write),
                    start_new_session=True,
                )
        except BaseException:
            os.close(self._to_browser)
            os.close(self._from_browser)
            raise
        finally:
            os.close(to_browser_read)
            os.close(from_browser_write)

    def close(self):
        try:
            if self.process.poll() is None:
                try:
                    self._send("Browser.close", session=False)
                    self.process.wait(timeout=5)
                except (OSError, RuntimeError, subprocess.TimeoutExpired):
                    pass
        finally:
            if self.process.poll() is None:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait(timeout=10)
            os.close(self._to_browser)
            os.close(self._from_browser)

    def _send(self, method, params=None, *, session=True):
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = self.session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        return self._next_id

    def _read_message(self, until):
        while b"\0" not in self._buffer:
            left = min(until, self.deadline) - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"chromium did not answer in time; see {self.log}")
            ready, _, _ = select.select([self._from_browser], [], [], left)
            if ready:
                chunk = os.read(self._from_browser, 1 << 20)
                if not chunk:
                    raise RuntimeError(
                        f"chromium exited (status {self.process.poll()}); see {self.log}"
                    )
                self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def call(self, method, params=None, *, session=True):
        """Sends a command and returns its result; events meanwhile are kept."""
        message_id = self._send(method, params, session=session)
        until = time.monotonic() + STEP_TIMEOUT
        while True:
            message = self._read_message(until)
            if message.get("id") == message_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message["result"]
            self._events.append(message)

    def evaluate(self, expression):
        """The value of a JavaScript expression in the page (promises awaited)."""
        result = self.call(
            "Runtime.evaluate",
            {"expression": expression, "returnByValue": True, "awaitPromise": True},
        )
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def wait_until(self, expression, what):
        """Polls a JavaScript expression until it is true; errors while the page loads retry."""
        until = time.monotonic() + STEP_TIMEOUT
        error = None
        while True:
            try:
                if self.evaluate(expression):
                    return
            except RuntimeError as exception:  # e.g. the old document's context went away
                error = exception
            if time.monotonic() > min(until, self.deadline):
                raise TimeoutError(f"the page did not {what} in time ({error}); see {self.log}")
            time.sleep(0.05)

    def open(self, url):
        """Opens a new WIDTH×HEIGHT page at ``url`` and waits until it has loaded."""
        target = self.call("Target.createTarget", {"url": "about:blank"}, session=False)
        self.session = self.call(
            "Target.attachToTarget",
            {"targetId": target["targetId"], "flatten": True},
            session=False,
        )["sessionId"]
        self.call(
            "Emulation.setDeviceMetricsOverride",
            {"width": WIDTH, "height": HEIGHT, "deviceScaleFactor": 1, "mobile": False},
        )
        self.call("Page.navigate", {"url": url})
        self.wait_until(
            f"location.href === {json.dumps(url)} && document.readyState === 'complete'",
            "load",
        )

    def screenshot(self, path):
        # Two animation frames, so that the canvas shows the scene as it is now.
        self.evaluate(
            "new Promise(done => requestAnimationFrame(() => requestAnimationFrame(done)))"
        )
        data = self.call("Page.captureScreenshot", {"format": "png"})["data"]
        path.write_bytes(base64.b64decode(data))
        image = matplotlib.image.imread(path)[:, :, :3]
        assert image.shape == (HEIGHT, WIDTH, 3), image.shape
        return image


# Meshcat's animator (meshcat.js `viewer.animator`): it plays the recording's clip
# actions from when the page loads them; at the end it stops (`playing` false),
# leaves the scene at the last frame, sets `time` to the duration and rewinds the
# actions' own times to 0.
_LOADED = (
    "typeof viewer !== 'undefined' && viewer.animator.duration > 0"
    " && viewer.animator.actions.length > 0"
)
_PAUSE = """(() => {
  const animator = viewer.animator, playing = animator.playing;
  animator.pause();
  return [playing, Math.max(...animator.actions.map(action => action.time))];
})()"""


def _colour_classes(image):
    """Masks of the 2R's link colours (rr_arm.urdf), lit or in shade."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return {
        # link1 0.20 0.40 0.80
        "link1": (b > r + 0.25) & (b > g + 0.15),
        # link2 0.90 0.50 0.10
        "link2": (r > b + 0.35) & (g > b + 0.15) & (r > g + 0.15),
    }


def _pixels(points, view):
    """Where world points (k×3, m) appear in a WIDTH×HEIGHT screenshot (columns, rows).

    The top-down camera is a pinhole looking straight down at its target,
    with its vertical field of view over the screenshot's height: a point
    at depth D below the camera is (HEIGHT/2)/(D tan(fov/2)) pixels per
    metre from the screenshot's centre, +x to the right and +y up; rows
    grow downwards.
    """
    camera, camera_in_world, target = view
    depth = camera_in_world[2] - points[:, 2]
    scale = (HEIGHT / 2) / (depth * np.tan(np.radians(camera.fov) / 2))
    columns = WIDTH / 2 + (points[:, 0] - target[0]) * scale
    rows = HEIGHT / 2 - (points[:, 1] - target[1]) * scale
    return columns, rows


def _link_samples(kinematics, q, view):
    """Pixel samples along each link's centre line at the joint positions: {link: (cols, rows)}."""
    joints = kinematics.link_points(q)
    assert len(joints) == 3, joints  # base, elbow, tip of the 2R
    samples = {}
    for index, name in enumerate(("link1", "link2")):
        start, end = joints[index], joints[index + 1]
        points = start + FRACTIONS[:, None] * (end - start)
        samples[name] = _pixels(points, view)
    return samples


def _found(mask, columns, rows):
    """For each pixel sample, whether the mask holds within TOLERANCE_PX of it."""
    found = []
    for column, row in zip(columns, rows, strict=True):
        c, r = int(round(column)), int(round(row))
        window = mask[
            max(r - TOLERANCE_PX, 0) : r + TOLERANCE_PX + 1,
            max(c - TOLERANCE_PX, 0) : c + TOLERANCE_PX + 1,
        ]
        found.append(bool(window.any()))
    return np.array(found)


def _assert_arm_drawn(image, kinematics, q, view, when):
    masks = _colour_classes(image)
    for name, (columns, rows) in _link_samples(kinematics, q, view).items():
        assert np.all((columns >= 0) & (columns < WIDTH) & (rows >= 0) & (rows < HEIGHT)), (
            f"{when}: {name} lies outside the {WIDTH}×{HEIGHT} screenshot"
        )
        found = _found(masks[name], columns, rows)
        assert found.all(), (
            f"{when}: no {name} colour within {TOLERANCE_PX} px of FK at θ = {np.round(q, 3)}; "
            f"missing at pixels {np.round(np.c_[columns, rows][~found]).astype(int).tolist()}"
        )


def _distance_to_segments(points, joints):
    """Each point's distance (m) to the polyline through joints, in x–y."""
    distances = []
    for p in points[:, :2]:
        best = np.inf
        for a, b in zip(joints[:-1, :2], joints[1:, :2], strict=True):
            s = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
            best = min(best, float(np.linalg.norm(p - (a + s * (b - a)))))
        distances.append(best)
    return np.array(distances)


def test_static_html_draws_the_arm_where_fk_puts_it(tmp_path):
    from pydrake.geometry import StartMeshcat

    import rr_arm
    from rr_arm.replay import record_meshcat, top_down_camera

    design = rr_arm.make_design(rr_arm.load_scenario(name="report"))
    result = rr_arm.simulate_design(design)
    arm_config = design.simulated_arm.config
    kinematics = design.simulated_kinematics
    meshcat = StartMeshcat()
    record_meshcat(result, meshcat=meshcat, arm_config=arm_config)
    view = top_down_camera(result, arm_config=arm_config)
    page = tmp_path / "replay.html"
    page.write_text(meshcat.StaticHtml())

    browser = DevTools(
        user_data_dir=tmp_path / "chromium-profile",
        log=tmp_path / "chromium.log",
        deadline=time.monotonic() + SESSION_TIMEOUT,
    )
    try:
        browser.open(page.as_uri())
        browser.wait_until(_LOADED, "load the recording")
        duration = browser.evaluate("viewer.animator.duration")
        # Early: pause the playback where it is and read its time.
        was_playing, early_time = browser.evaluate(_PAUSE)
        early = browser.screenshot(tmp_path / "early.png")
        # Late: play on to the end, where Meshcat stops and the arm stays put.
        browser.evaluate("viewer.animator.play(), true")
        browser.wait_until("!viewer.animator.playing", "play the recording to its end")
        end_time = browser.evaluate("viewer.animator.time")
        late = browser.screenshot(tmp_path / "late.png")
    finally:
        browser.close()

    assert was_playing, "the recording was not playing when the page had loaded it"
    assert duration == pytest.approx(result.time[-1], abs=0.05)
    assert end_time == pytest.approx(duration, abs=1e-6)
    assert early_time < 3.0, f"the first screenshot came late, at t = {early_time:.2f} s"
    early_q = np.array(
        [np.interp(early_time, result.time, column) for column in result.joint_positions.T]
    )
    final_q = result.joint_positions[-1]
    _assert_arm_drawn(early, kinematics, early_q, view, f"t = {early_time:.2f} s")
    _assert_arm_drawn(late, kinematics, final_q, view, "after the recording")

    # The picture changed: where the early arm was, and the final one is not,
    # the late screenshot no longer shows the link's colour.
    late_masks = _colour_classes(late)
    final_joints = kinematics.link_points(final_q)
    early_joints = kinematics.link_points(early_q)
    for name, start, end in (
        ("link1", early_joints[0], early_joints[1]),
        ("link2", early_joints[1], early_joints[2]),
    ):
        points = start + FRACTIONS[:, None] * (end - start)
        clear = _distance_to_segments(points, final_joints) > 0.05
        assert clear.sum() >= 3, f"{name} moved too little to tell the two pictures apart"
        still_there = _found(late_masks[name], *_pixels(points[clear], view))
        assert not still_there.any(), f"{name} is still drawn where it was at t = {early_time:.2f}"
    changed = (np.abs(early - late).max(axis=2) > 0.1).sum()
    assert changed > 1000, f"only {changed} pixels differ between the two screenshots"
