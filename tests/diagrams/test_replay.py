"""3-D replays and path figures: frames, the frame conversion, one run per scenario family
(the file, its frame count, its objects), `replay = false` and `cvdrake replay`."""

import base64
import json
import math
import re

import msgpack
import numpy as np
import pytest

from cvdrake import diagrams
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.replay import MAX_FPS, TO_MESHCAT, _pose, frame_times
from cvdrake.diagrams.runner import replay_run
from cvdrake.diagrams.scene import Body, Scene, inertia_box, vehicle_kind
from cvdrake.diagrams.simulation import SimulationError


def page_commands(path):
    """The Meshcat commands a replay page carries (msgpack in base64 data URLs)."""
    html = open(path, encoding="utf-8").read()
    blobs = re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)', html)
    return [msgpack.unpackb(base64.b64decode(b), raw=False, strict_map_key=False)
            for b in blobs]


def animation_tracks(path):
    """{object path: {track name: number of keyframes}} of the page's animation."""
    (animation,) = [c for c in page_commands(path) if c["type"] == "set_animation"]
    return {a["path"]: {t["name"]: len(t["keys"]) for t in a["clip"]["tracks"]}
            for a in animation["animations"]}


def expected_frames(duration, log_period):
    """Frames of a replay of an even log: every k-th sample, k the least with
    (1 / log_period) / k <= MAX_FPS."""
    samples = int(round(duration / log_period)) + 1
    stride = math.ceil((1.0 / log_period) / MAX_FPS - 1e-9)
    return (samples - 1) // stride + 1


def test_frame_times_decimate_to_at_most_60_per_second():
    t = np.linspace(0.0, 20.0, 2001)  # 100 Hz
    index, fps = frame_times(t)
    assert fps == pytest.approx(50.0) and len(index) == 1001
    assert np.array_equal(index, np.arange(0, 2001, 2))
    t = np.arange(0, 5001) * 1e-3  # 1 kHz: every 17th sample, 58.8 per second
    index, fps = frame_times(t)
    assert fps == pytest.approx(1000 / 17) and fps <= MAX_FPS
    assert len(index) == 5000 // 17 + 1 == expected_frames(5.0, 1e-3)
    t = np.arange(0, 101) * 0.05  # 20 Hz: every sample
    assert frame_times(t)[1] == pytest.approx(20.0) and len(frame_times(t)[0]) == 101
    uneven = np.array([0.0, 0.01, 0.02, 0.05, 0.06, 0.1])
    index, fps = frame_times(uneven)
    assert np.all(uneven[index] <= index * 0 + np.arange(len(index)) / fps + 1e-12)


def test_the_z_down_world_is_drawn_by_a_half_turn_about_x():
    assert np.allclose(TO_MESHCAT @ TO_MESHCAT, np.eye(3))
    assert np.linalg.det(TO_MESHCAT) == pytest.approx(1.0)  # a rotation: nothing mirrored
    # 1 m up (z = -1) in hover (R = I, b3 down) is drawn 1 m up with b3 pointing down
    X = _pose(np.eye(3), [2.0, 3.0, -1.0], planar=False)
    assert np.allclose(X.translation(), [2.0, -3.0, 1.0])
    assert np.allclose(X.rotation().matrix() @ [0, 0, 1], [0, 0, -1])
    # a body point p_B is drawn at C (R p_B + p): the same as the drawn pose applied to p_B
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    p_B, p = np.array([0.21, 0.0, -0.03]), np.array([1.0, 0.0, -2.0])
    X = _pose(R, p, planar=False)
    assert np.allclose(X.multiply(p_B), TO_MESHCAT @ (R @ p_B + p))
    # a planar pose is drawn as it is
    assert np.allclose(_pose(np.eye(3), [1.0, 2.0, 0.0], planar=True).translation(),
                       [1.0, 2.0, 0.0])


def test_scene_data_is_checked_and_kinds_follow_the_vehicle_registry():
    with pytest.raises(ValueError, match="kind 'blimp'"):
        Body("blimp", "b", np.zeros(2), np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1)))
    with pytest.raises(ValueError, match="rotation has 1 samples for 2 times"):
        Body("quadrotor", "q", np.zeros(2), np.zeros((2, 3)), np.eye(3)[None])
    assert vehicle_kind("quadrotor-3rotor") == ("quadrotor", 2)
    assert vehicle_kind("tailsitter") == ("tailsitter", None)
    a = inertia_box(np.diag([0.1, 0.2, 0.3]))  # the least inertia about the longest axis
    assert max(a) == pytest.approx(0.3) and a[0] > a[1] > a[2]


FAMILIES = [
    # (scenario, overrides, duration, vehicles, kinds, a reference in space?)
    ("attitude-stabilization", {}, 1.0, 1, {"satellite"}, False),
    ("attitude-exact-vs-printed", {}, 1.0, 2, {"satellite"}, False),
    ("free-body-flips", {}, 1.0, 1, {"rigid-body"}, False),
    ("vehicle-hover-quadrotor-3rotor", {}, 1.0, 1, {"quadrotor"}, False),
    ("cascade-tracking-circle", {"settle_time": 0.5}, 1.0, 1, {"quadrotor"}, True),
    ("cascade-compare-outer-loops", {"settle_time": 0.5}, 1.0, 2, {"quadrotor"}, True),
    ("cascade-tracking-tailsitter", {"settle_time": 0.5}, 1.0, 1, {"tailsitter"}, True),
    ("cascade-reposition-underwater", {"settle_time": 0.5}, 1.0, 1, {"underwater"}, True),
    ("car-circle", {}, 2.0, 1, {"car"}, True),
    ("car-six-runs", {}, 1.0, 6, {"car"}, True),
    ("cv-quadrotor-circle", {"settle_time": 0.5}, 1.0, 1, {"quadrotor"}, True),
    ("cv-spline-profiles", {"settle_time": 0.5}, 1.0, 1, {"rigid-body"}, True),
    ("fault-tolerant-path", {"settle_time": 0.5}, 1.0, 1, {"quadrotor"}, True),
]


def _run(name, overrides, duration, out):
    try:
        return diagrams.run(name, overrides, duration=duration, out=str(out))
    except SimulationError as err:  # a short run may end beyond a limit: still replayed
        return err.result


@pytest.mark.parametrize("name,overrides,duration,vehicles,kinds,in_space", FAMILIES,
                         ids=[f[0] for f in FAMILIES])
@pytest.mark.slow
def test_every_scenario_family_writes_a_replay_with_its_frames(tmp_path, name, overrides,
                                                               duration, vehicles, kinds,
                                                               in_space):
    result = _run(name, overrides, duration, tmp_path)
    page = tmp_path / "replay.html"
    assert "replay.html" in result.files and page.stat().st_size > 1e6
    frames = expected_frames(duration, result.config["log_period"])
    assert result.replay["frames"] == frames
    tracks = animation_tracks(page)
    drawn = sorted(p for p in tracks if re.fullmatch(r"/cvdrake/body\d+/vehicle", p))
    assert len(drawn) == vehicles
    for path in drawn:
        assert tracks[path][".position"] == frames and tracks[path][".quaternion"] == frames
    # every clip lasts the whole replay (Meshcat loops each clip on its own length)
    (animation,) = [c for c in page_commands(page) if c["type"] == "set_animation"]
    ends = {max(k["time"] for k in t["keys"]) for a in animation["animations"]
            for t in a["clip"]["tracks"]}
    assert ends == {frames - 1}
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["replay"] == result.replay
    if result.status == "ok":
        assert (tmp_path / "path3d.png").exists() == in_space
    objects = {c["path"] for c in page_commands(page) if c["type"] == "set_object"}
    parts = {"quadrotor": "rotor3", "satellite": "panel+", "tailsitter": "flap_left",
             "underwater": "rudder", "rigid-body": "box", "car": "front_left/wheel"}
    for kind in kinds:
        assert any(p.endswith(f"/vehicle/{parts[kind]}") for p in objects), kind


def test_a_failed_rotor_is_drawn_red_from_its_failure_on(tmp_path):
    result = _run("vehicle-hover-quadrotor-3rotor", {}, 1.0, tmp_path)
    (animation,) = [c for c in page_commands(tmp_path / "replay.html")
                    if c["type"] == "set_animation"]
    tracks = {(a["path"], t["name"]): t["keys"] for a in animation["animations"]
              for t in a["clip"]["tracks"]}
    failed = tracks[("/cvdrake/body0/vehicle/rotor2_failed", ".visible")]
    healthy = tracks[("/cvdrake/body0/vehicle/rotor2", ".visible")]
    assert all(k["value"] for k in failed) and not any(k["value"] for k in healthy)
    assert ("/cvdrake/body0/vehicle/rotor1", ".visible") not in tracks
    assert result.replay["frames"] == 51


def test_a_rotor_failing_mid_run_turns_red_at_its_frame_and_the_trail_grows():
    t = np.linspace(0.0, 1.0, 101)
    body = Body("quadrotor", "q", t, np.column_stack([t, 0 * t, -1 + 0 * t]),
                np.tile(np.eye(3), (101, 1, 1)), failed_rotor=2, failed_from=0.5)
    from cvdrake.diagrams.replay import replay_html

    page, frames, fps = replay_html(Scene([body]))
    assert (frames, fps) == (51, pytest.approx(50.0))
    import tempfile

    with tempfile.NamedTemporaryFile("w", suffix=".html", delete=False) as fh:
        fh.write(page)
    (animation,) = [c for c in page_commands(fh.name) if c["type"] == "set_animation"]
    tracks = {(a["path"], t["name"]): t["keys"] for a in animation["animations"]
              for t in a["clip"]["tracks"]}
    healthy = tracks[("/cvdrake/body0/vehicle/rotor2", ".visible")]
    failed = tracks[("/cvdrake/body0/vehicle/rotor2_failed", ".visible")]
    assert [k["time"] for k in healthy if not k["value"]][0] == 25  # t = 0.5 s at 50 fps
    assert [k["time"] for k in failed if k["value"]][0] == 25
    assert all(k["value"] for k in healthy if k["time"] < 25)
    # each trail piece: hidden from frame 0, shown from the frame it is flown, to the end
    pieces = sorted((p for p, _ in tracks if "/trail/" in p),
                    key=lambda p: int(p.rsplit("/", 1)[1]))
    firsts = [min(k["time"] for k in tracks[(p, ".visible")] if k["value"]) for p in pieces]
    assert firsts == sorted(firsts) and firsts[-1] == 50
    assert all(tracks[(p, ".visible")][-1]["value"] for p in pieces)


def test_near_references_cut_a_long_path_without_a_chord():
    t = np.linspace(0.0, 1.0, 11)
    body = Body("quadrotor", "q", t, np.zeros((11, 3)), np.tile(np.eye(3), (11, 1, 1)))
    x = np.linspace(-10.0, 10.0, 201)
    curve = np.column_stack([x, np.sin(x), 0 * x])  # leaves the box on both sides
    (near,) = Scene([body], [type("C", (), {"points": curve})()]).near_references()
    finite = near[~np.isnan(near[:, 0])]
    assert np.all(np.abs(finite[:, 0]) <= 1.0 + 1e-12) and len(finite) == 21
    u = np.cos(np.linspace(0, 2 * np.pi, 200)) * 5.0  # a path in and out twice: two pieces
    (twice,) = Scene([body], [type("C", (), {"points": np.column_stack(
        [u, 0 * u, 0 * u])})()]).near_references()
    gaps = np.isnan(twice[:, 0])
    assert gaps.sum() == 2 and not gaps[0] and gaps[-1]  # two pieces, each ended by NaN


def test_replay_false_writes_none_and_cvdrake_replay_writes_it_again(tmp_path):
    result = diagrams.run("free-body-flips", {"replay": False}, duration=2.0,
                          out=str(tmp_path))
    assert result.replay is None and not (tmp_path / "replay.html").exists()
    info = replay_run(str(tmp_path))
    assert info["frames"] == expected_frames(2.0, result.config["log_period"])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "replay.html" in summary["files"] and summary["replay"] == info
    # the next run into the directory removes it with the rest of the old result
    diagrams.run("free-body-flips", {"replay": False}, duration=2.0, out=str(tmp_path))
    assert not (tmp_path / "replay.html").exists()


def test_a_multi_run_scenario_stopped_early_keeps_its_result(tmp_path):
    with pytest.raises(SimulationError) as info:
        diagrams.run("attitude-exact-vs-printed", out=str(tmp_path), max_wall=0.05)
    result = info.value.result
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == result.status == "stopped"
    assert summary["replay"] is None or summary["replay"]["frames"] >= 1


def test_cvdrake_replay_refuses_a_directory_without_a_run(tmp_path):
    with pytest.raises(ConfigError, match="no summary.json"):
        replay_run(str(tmp_path))
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(ConfigError, match="is not a run summary"):
        replay_run(str(tmp_path))


def test_a_stopped_run_is_replayed_up_to_its_stop_with_its_status(tmp_path):
    with pytest.raises(SimulationError) as info:  # stopped by its wall-clock budget
        diagrams.run("free-body-flips", out=str(tmp_path), max_wall=0.05)
    result = info.value.result
    assert result.status == "stopped" and "replay.html" in result.files
    assert result.series["state"].t[-1] < 30.0
    html = (tmp_path / "replay.html").read_text()
    assert f"status: {result.status}" in html
    assert result.replay["frames"] == frame_times(result.series["state"].t)[0].size


def test_path3d_figure_shows_the_reference_and_the_flown_curve(tmp_path):
    from cvdrake.diagrams.scene import Curve, path3d_figure

    t = np.linspace(0, 1, 11)
    p = np.column_stack([t, t, -1 - t])
    body = Body("quadrotor", "q", t, p, np.tile(np.eye(3), (11, 1, 1)))
    fig = path3d_figure(Scene([body], [Curve("desired path", p + 0.1)], title="T"))
    ax = fig.axes[0]
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert set(lines) == {"desired path", "q (flown)"}
    x, y, z = lines["q (flown)"].get_data_3d()
    assert np.allclose(z, 1 + t)  # height = -z
    assert np.allclose(ax.get_box_aspect(), ax.get_box_aspect()[0])  # equal axes


def test_a_wide_flight_is_drawn_with_larger_vehicles_and_a_clock(tmp_path):
    from cvdrake.diagrams.replay import drawn_scale, write_replay

    t = np.linspace(0.0, 2.0, 201)
    wide = Scene([Body("quadrotor", "q", t, np.column_stack([20 * t, 0 * t, -1 + 0 * t]),
                       np.tile(np.eye(3), (201, 1, 1)))])
    near = Scene([Body("quadrotor", "q", t, np.column_stack([0.5 * t, 0 * t, -1 + 0 * t]),
                       np.tile(np.eye(3), (201, 1, 1)))])
    assert drawn_scale(near) == 1.0 and drawn_scale(wide) in (2.0, 3.0, 5.0, 10.0)
    for scene, name in ((wide, "wide.html"), (near, "near.html")):
        write_replay(scene, str(tmp_path / name))
    scaled = [c for c in page_commands(tmp_path / "wide.html")
              if c["type"] == "set_property" and c["property"] == "scale"]
    assert [(c["path"], c["value"]) for c in scaled] == [
        ("/cvdrake/body0/vehicle", [drawn_scale(wide)] * 3)]
    assert not [c for c in page_commands(tmp_path / "near.html")
                if c["type"] == "set_property" and c["property"] == "scale"]
    assert 'id="cvdrake-clock"' in (tmp_path / "near.html").read_text()
