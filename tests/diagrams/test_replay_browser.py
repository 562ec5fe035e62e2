"""The demo's replay in a real browser: `cvdrake run demo --out D` writes D/replay.html,
which headless Chromium opens from file:// with nothing fetched from elsewhere, and which
shows the quadrotor (the pixels in its projected box change when it is hidden; far from it
they do not). Skipped, with the reason, where no Chromium is installed."""

import urllib.parse

import pytest

from cvdrake.diagrams.browser import capture_replay, find_chromium
from cvdrake_cli import main

pytestmark = pytest.mark.skipif(
    find_chromium() is None,
    reason="no Chromium on this machine (Debian: apt-get install chromium; or set "
           "CVDRAKE_CHROMIUM): the replay's browser check needs one")


@pytest.mark.slow
def test_the_demo_replay_opens_offline_and_shows_the_quadrotor(tmp_path):
    out = tmp_path / "demo"
    assert main(["run", "demo", "--out", str(out), "--no-plots"]) == 0
    page = out / "replay.html"
    shot = capture_replay(str(page), str(tmp_path / "replay.png"), at=1.0)
    assert shot.time == pytest.approx(1.0)
    # nothing but the page itself and its inline data
    schemes = {urllib.parse.urlsplit(u).scheme for u in shot.requests}
    assert schemes <= {"file", "data", "blob"}, shot.requests
    assert {u for u in shot.requests if u.startswith("file:")} == {page.as_uri()}
    # the quadrotor is on the screen and drawn: a good share of its box changes when hidden
    (vehicle,) = shot.boxes
    x0, y0, x1, y1 = shot.boxes[vehicle]
    assert 0 <= x0 < x1 <= shot.width and 0 <= y0 < y1 <= shot.height
    assert (x1 - x0) * (y1 - y0) >= 100  # at least 10 x 10 pixels
    assert shot.changed[vehicle] >= 0.05
    assert (tmp_path / "replay.png").stat().st_size > 10_000


@pytest.mark.slow
def test_the_check_sees_a_vehicle_that_is_not_drawn(tmp_path):
    """The negative control: with the vehicle's materials made fully transparent, hiding it
    changes nothing in its box, so a page that did not draw it would fail the check above."""
    from cvdrake import diagrams

    out = tmp_path / "hover"
    diagrams.run("vehicle-hover-satellite", duration=1.0, out=str(out), plots=False)
    page = str(out / "replay.html")
    transparent = ("viewer.scene_tree.find(['cvdrake', 'body0', 'vehicle']).object.traverse("
                   "o => { if (o.material) { o.material.transparent = true; "
                   "o.material.opacity = 0; } }); viewer.set_dirty();")
    seen = capture_replay(page, str(tmp_path / "seen.png"), at=0.5)
    unseen = capture_replay(page, str(tmp_path / "unseen.png"), at=0.5, script=transparent)
    (vehicle,) = seen.boxes
    assert seen.time == pytest.approx(0.5) and unseen.time == pytest.approx(0.5)
    assert seen.changed[vehicle] >= 0.05
    assert unseen.changed[vehicle] < 0.01


@pytest.mark.slow
def test_a_wide_flight_draws_its_vehicle_large_and_shows_the_clock(tmp_path):
    """A 40 m flight: the camera frames all of it, so the quadrotor is drawn larger (said in
    the legend) and stays a visible shape of 40 pixels or more; the clock shows the flight's
    time."""
    import numpy as np

    from cvdrake.diagrams.replay import drawn_scale, write_replay
    from cvdrake.diagrams.scene import Body, Scene

    t = np.linspace(0.0, 2.0, 201)
    body = Body("quadrotor", "q", t, np.column_stack([20 * t, 0 * t, -1 + 0 * t]),
                np.tile(np.eye(3), (201, 1, 1)), failed_rotor=2, failed_from=0.5)
    scene = Scene([body], title="wide")
    scale = drawn_scale(scene)
    assert scale >= 2 and drawn_scale(Scene([Body("quadrotor", "q", t[:2], np.zeros((2, 3)),
                                                  np.tile(np.eye(3), (2, 1, 1)))])) == 1
    page = tmp_path / "replay.html"
    write_replay(scene, str(page))
    assert f"vehicles drawn {scale:g} x their size" in page.read_text()
    shot = capture_replay(str(page), str(tmp_path / "wide.png"), at=1.0)
    assert shot.clock == "t = 1.00 s"
    (vehicle,) = shot.boxes
    x0, y0, x1, y1 = shot.boxes[vehicle]
    assert (x1 - x0) >= 40 and shot.changed[vehicle] >= 0.05


@pytest.mark.slow
def test_the_browser_gets_its_pipe_and_no_fd_of_this_process(tmp_path):
    """Chromium starts with its DevTools pipe on fds 3 and 4, also where fd 4 is closed here
    (a collected font file), and holds none of this process's inheritable fds (a shell's)."""
    import os

    from cvdrake.diagrams.browser import Chromium

    marker = tmp_path / "held-by-the-parent"
    marker.write_text("")
    inheritable = os.open(marker, os.O_RDONLY)
    os.set_inheritable(inheritable, True)
    saved = os.dup(4) if os.path.exists("/proc/self/fd/4") else None
    try:
        if saved is not None:
            os.close(4)
        with Chromium() as chromium:
            assert chromium.evaluate("6 * 7", chromium.new_tab(100, 100)) == 42
            folder = f"/proc/{chromium.process.pid}/fd"
            held = {os.readlink(os.path.join(folder, fd)) for fd in os.listdir(folder)}
        assert str(marker) not in held
    finally:
        if saved is not None:
            os.dup2(saved, 4)
            os.close(saved)
        os.close(inheritable)
