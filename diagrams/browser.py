"""Headless Chromium driven over the DevTools protocol (on a pipe: no port, no extra
package), to look at a replay page as a browser shows it.

`capture_replay(page, png)` opens `page` from `file://`, waits for the scene, pauses the
animation at a chosen instant, saves a screenshot and reports, per drawn vehicle, its box on
the screen (the projection of its 3-D bounding box by the viewer's camera) and how many of
the pixels there change when the vehicle is hidden, plus every request the page made.
`find_chromium()` names the browser or None. Chromium is started with no network use of its
own (no background networking, component updates or sync) and a fresh profile.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field

__all__ = ["find_chromium", "Chromium", "capture_replay", "Capture", "BrowserError",
           "CHROMIUM_NAMES"]

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


class BrowserError(RuntimeError):
    """The browser could not be started, closed its pipe, or did not show the scene."""


def find_chromium() -> str | None:
    """The path of a Chromium (the environment's CVDRAKE_CHROMIUM first), or None."""
    wanted = os.environ.get("CVDRAKE_CHROMIUM")
    if wanted:
        return wanted if os.path.isfile(wanted) and os.access(wanted, os.X_OK) else None
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


class Chromium:
    """A headless Chromium and its DevTools pipe (fd 3 in, fd 4 out, NUL-separated JSON).
    Use as a context manager; `send(method, params, session)` returns the result and keeps
    the events it saw meanwhile in `events`."""

    def __init__(self, executable: str | None = None, *, width: int = 1200, height: int = 800,
                 timeout: float = 60.0):
        executable = executable or find_chromium()
        if executable is None:
            raise BrowserError("no Chromium found (install Debian's package 'chromium' or set "
                               "CVDRAKE_CHROMIUM)")
        self.timeout = timeout
        self.profile = tempfile.mkdtemp(prefix="cvdrake-chromium-")
        to_browser, from_browser = os.pipe(), os.pipe()

        def wire():  # in the child: its fd 3 reads our writes, its fd 4 writes to us
            # copies above 4 first, so that neither lands on 3 or 4 before both are placed
            a, b = (fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 5)
                    for fd in (to_browser[0], from_browser[1]))
            os.dup2(a, 3)
            os.dup2(b, 4)
            for name in os.listdir("/proc/self/fd") if os.path.isdir("/proc/self/fd") else ():
                fd = int(name)  # an inheritable fd of the parent (a shell's, a library's)
                try:
                    if fd > 4 and not fcntl.fcntl(fd, fcntl.F_GETFD) & fcntl.FD_CLOEXEC:
                        os.close(fd)
                except OSError:
                    pass

        args = [executable, "--headless", "--no-sandbox", "--disable-gpu",
                "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-quic",
                "--no-first-run", "--no-default-browser-check",
                "--disable-background-networking", "--disable-component-update",
                "--disable-sync", "--disable-extensions", "--remote-debugging-pipe",
                f"--user-data-dir={self.profile}", f"--window-size={width},{height}",
                "about:blank"]
        # the child keeps its stdio and, put there by `wire`, fds 3 and 4: every other fd is
        # close-on-exec or closed by `wire`. Not pass_fds: that needs fds 3 and 4 open in this
        # process at fork time, and a font file matplotlib holds there may be collected just
        # before
        try:
            self.process = subprocess.Popen(args, preexec_fn=wire, close_fds=False,
                                            stdin=subprocess.DEVNULL,
                                            stdout=subprocess.DEVNULL,
                                            stderr=subprocess.DEVNULL)
        except OSError as err:
            for fd in (to_browser[1], from_browser[0]):
                os.close(fd)
            shutil.rmtree(self.profile, ignore_errors=True)
            raise BrowserError(f"cannot start {executable}: {err}") from None
        finally:
            os.close(to_browser[0])
            os.close(from_browser[1])
        self._out = os.fdopen(to_browser[1], "wb", buffering=0)
        self._in = os.fdopen(from_browser[0], "rb", buffering=0)
        self._buffer = b""
        self._id = 0
        self.events: list = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _message(self) -> dict:
        while b"\0" not in self._buffer:
            ready, _, _ = select.select([self._in], [], [], self.timeout)
            if not ready:
                raise BrowserError(f"Chromium did not answer in {self.timeout:g} s")
            chunk = self._in.read(1 << 16)
            if not chunk:
                raise BrowserError("Chromium closed its DevTools pipe")
            self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def send(self, method: str, params: dict | None = None, session: str | None = None):
        """Send one DevTools command (`method`, `params`, to the tab `session` or the
        browser) and return its result; BrowserError where the browser answers with an
        error."""
        self._id += 1
        message = {"id": self._id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        try:
            self._out.write(json.dumps(message).encode() + b"\0")
        except BrokenPipeError:
            raise BrowserError("Chromium closed its DevTools pipe") from None
        while True:
            reply = self._message()
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error'].get('message')}")
                return reply.get("result", {})
            self.events.append(reply)

    def evaluate(self, expression: str, session: str):
        """The value of a JavaScript expression in the page (promises awaited)."""
        result = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                                "awaitPromise": True}, session)
        if "exceptionDetails" in result:
            detail = result["exceptionDetails"]
            text = detail.get("exception", {}).get("description") or detail.get("text") or ""
            raise BrowserError(f"page script failed: {text.strip().splitlines()[0]}")
        return result["result"].get("value")

    def new_tab(self, width: int, height: int) -> str:
        """A new tab of `width` x `height` pixels (not a phone's layout) with its network,
        page and runtime events on; returns its session id for `send` and `evaluate`."""
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.send("Target.attachToTarget", {"targetId": target,
                                                      "flatten": True})["sessionId"]
        for domain in ("Network", "Page", "Runtime"):
            self.send(f"{domain}.enable", {}, session)
        self.send("Emulation.setDeviceMetricsOverride",
                  {"width": width, "height": height, "deviceScaleFactor": 1,
                   "mobile": False}, session)
        return session

    def close(self):
        """Close the browser (quietly where it is gone already) and remove its profile
        folder."""
        try:
            self.send("Browser.close")
        except (BrowserError, OSError, ValueError):
            pass
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        for fh in (self._out, self._in):
            try:
                fh.close()
            except OSError:
                pass
        shutil.rmtree(self.profile, ignore_errors=True)


@dataclass
class Capture:
    """What `capture_replay` saw: the screenshot `png` (path), its `width` x `height`
    [pixels], the instant `time` [s] shown, per vehicle (Meshcat path) its screen `boxes`
    (x0, y0, x1, y1 in pixels, clipped to the screen) and `changed` (the fraction of the
    box's pixels that differ once the vehicle is hidden), every URL the page `requests`ed
    and the text of its `clock` (None on a page without one). `time` is the longest
    clip's (every clip lasts the whole replay)."""

    png: str
    width: int
    height: int
    time: float
    boxes: dict = field(default_factory=dict)
    changed: dict = field(default_factory=dict)
    requests: list = field(default_factory=list)
    clock: str | None = None


_PROJECT = """
(() => {
  const THREE = MeshCat.THREE, out = {};
  viewer.camera.updateMatrixWorld(); viewer.scene.updateMatrixWorld(true);
  for (const path of %s) {
    const node = viewer.scene_tree.find(path.split('/').filter(s => s)).object;
    const box = new THREE.Box3().setFromObject(node);
    let x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
    for (const x of [box.min.x, box.max.x]) for (const y of [box.min.y, box.max.y])
      for (const z of [box.min.z, box.max.z]) {
        const v = new THREE.Vector3(x, y, z).project(viewer.camera);
        const px = (v.x + 1) / 2 * innerWidth, py = (1 - v.y) / 2 * innerHeight;
        x0 = Math.min(x0, px); x1 = Math.max(x1, px); y0 = Math.min(y0, py); y1 = Math.max(y1, py);
      }
    out[path] = [x0, y0, x1, y1];
  }
  return out;
})()
"""


def _vehicle_paths(chromium, session) -> list:
    return chromium.evaluate(
        "(() => { const root = viewer.scene_tree.find(['cvdrake']); const out = [];"
        " for (const [name, node] of Object.entries(root.children))"
        "   if (name.startsWith('body') && node.children['vehicle'])"
        "     out.push('/cvdrake/' + name + '/vehicle');"
        " return out; })()", session)


def _screenshot(chromium, session) -> bytes:
    chromium.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))",
                      session)
    shot = chromium.send("Page.captureScreenshot", {"format": "png"}, session)
    return base64.b64decode(shot["data"])


def capture_replay(page: str, png: str, *, at: float | None = None, width: int = 1200,
                   height: int = 800, script: str | None = None,
                   executable: str | None = None, timeout: float = 60.0) -> Capture:
    """Open replay page `page` from file:// in headless Chromium, wait until its vehicles
    are in the scene, pause at `at` seconds of the replay (default: where it plays after
    one second), run the JavaScript `script` if given (say, to move the camera), write the
    screenshot to `png` and return a `Capture`. BrowserError if the browser fails or the
    scene does not appear within `timeout` seconds."""
    import numpy as np

    from cvdrake.diagrams.results import atomic_write

    url = "file://" + os.path.abspath(page)
    with Chromium(executable, width=width, height=height, timeout=timeout) as chromium:
        session = chromium.new_tab(width, height)
        chromium.send("Page.navigate", {"url": url}, session)
        deadline = time.monotonic() + timeout
        paths = []
        while not paths:
            try:
                ready = chromium.evaluate("typeof viewer !== 'undefined' && "
                                          "viewer.animator.actions.length > 0", session)
                paths = _vehicle_paths(chromium, session) if ready else []
            except BrowserError:
                paths = []
            if not paths:
                if time.monotonic() > deadline:
                    raise BrowserError(f"the replay's scene did not appear in {timeout:g} s")
                time.sleep(0.1)
        if at is None:
            time.sleep(1.0)
        shown = chromium.evaluate(
            "(() => { const a = viewer.animator; a.pause();"
            + ("" if at is None else f" a.seek({float(at)});")
            + " viewer.set_dirty(); return Math.max(0, ...a.actions.map(x => x.time)); })()",
            session)
        if script:
            chromium.evaluate(f"(() => {{ {script} }})()", session)
        clock = chromium.evaluate(  # the page's clock, brought to the paused instant
            "(() => { if (typeof cvdrakeClock === 'function') cvdrakeClock();"
            " const c = document.getElementById('cvdrake-clock');"
            " return c ? c.textContent : null; })()", session)
        first = _screenshot(chromium, session)
        boxes = chromium.evaluate(_PROJECT % json.dumps(paths), session)
        changed = {}
        image = _pixels(first)
        for path in paths:
            chromium.evaluate(f"(() => {{ viewer.scene_tree.find({json.dumps(path.split('/')[1:])})"
                              f".object.visible = false; viewer.set_dirty(); }})()", session)
            hidden = _pixels(_screenshot(chromium, session))
            chromium.evaluate(f"(() => {{ viewer.scene_tree.find({json.dumps(path.split('/')[1:])})"
                              f".object.visible = true; viewer.set_dirty(); }})()", session)
            x0, y0, x1, y1 = _clip(boxes[path], width, height)
            boxes[path] = (x0, y0, x1, y1)
            if x1 > x0 and y1 > y0:
                diff = np.any(image[y0:y1, x0:x1] != hidden[y0:y1, x0:x1], axis=-1)
                changed[path] = float(diff.mean())
            else:
                changed[path] = 0.0
        requests = [e["params"]["request"]["url"] for e in chromium.events
                    if e.get("method") == "Network.requestWillBeSent"]

    def write(tmp):
        with open(tmp, "wb") as fh:
            fh.write(first)

    atomic_write(png, write)
    return Capture(png=png, width=width, height=height, time=float(shown or 0.0),
                   boxes=boxes, changed=changed, requests=requests, clock=clock)


def _clip(box, width, height):
    x0, y0, x1, y1 = box
    return (max(0, int(x0)), max(0, int(y0)), min(width, int(x1) + 1), min(height, int(y1) + 1))


def _pixels(png: bytes):
    """The RGB(A) pixels of a PNG as an (h, w, c) array (matplotlib reads PNG)."""
    import io

    import matplotlib.image as mpimg

    return mpimg.imread(io.BytesIO(png), format="png")
