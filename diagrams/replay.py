"""3-D replays: a `Scene` as a self-contained Meshcat page (`replay.html`).

`replay_html(scene)` records the scene into Drake's Meshcat (an animation, played at real
time by Meshcat's player on opening, looping) and returns `Meshcat.StaticHtml()`: the
viewer's JavaScript and every object inline, nothing fetched when the page is opened.
`write_replay(scene, path)` writes it atomically and returns a `ReplayInfo`.

What is drawn: each vehicle as simple geometry of its kind (quadrotor arms and four rotors,
rotor 3 on +b1 in orange, a failed rotor in red from its failure on; satellite box with
panels and its b3 thruster; tailsitter wing, flaps and rotors; underwater hull, propeller,
rudder and stern planes; the car with its wheels, the front ones steered; the rigid body as
the box of its inertia's proportions), its body axes (b1 red, b2 green, b3 blue), the
desired attitude R_d as a faint frame at the vehicle, each reference (dashed in the figure,
a green line here) with the moving desired position of a tracking reference (green ball),
the flown trail (drawn as it is flown), the world frame of the project at the origin, and
the ground (below everything flown). A legend names the scene and colours, a clock shows
the flight's time, and where the flight is wide the vehicles are drawn larger
(`drawn_scale`, said in the legend) so that they stay visible.

Frames: Meshcat's world is z up. An aerial scene (z down) is drawn in Meshcat's frame
M = C W with C = diag(1, -1, -1) (a half turn about x): a point p_W is drawn at C p_W and a
body pose (R_WB, p_W) at (C R_WB, C p_W), the geometry given in body coordinates (b3 down).
A planar scene (the car) is drawn as it is: x, y in Meshcat's ground plane, heading about z.

Frames of the animation: at most `MAX_FPS` per second of flight, at the log's instants
(every k-th sample, k the smallest with rate / k <= MAX_FPS; the nearest earlier sample for
an uneven log).
"""

from __future__ import annotations

import html as html_text
import logging
import math
import os
from dataclasses import dataclass

import numpy as np

from cvdrake.diagrams.results import atomic_write
from cvdrake.diagrams.scene import Scene

__all__ = ["replay_html", "write_replay", "ReplayInfo", "drawn_scale", "frame_times",
           "MAX_FPS", "TO_MESHCAT", "vehicle_half_extent"]

MAX_FPS = 60.0
LOOPS = 1000
"""The replay plays this many times over after opening (Meshcat's player can pause it)."""
TO_MESHCAT = np.diag([1.0, -1.0, -1.0])
"""C: Meshcat's z-up frame from the project's z-down world frame (see the module doc)."""

_BODY_COLORS = [(0.15, 0.35, 0.85), (0.85, 0.35, 0.1), (0.55, 0.2, 0.7), (0.1, 0.6, 0.55),
                (0.75, 0.6, 0.1), (0.4, 0.4, 0.4)]
_FOV_DEG = 75.0  # Meshcat's default perspective camera


@dataclass
class ReplayInfo:
    """A written replay: its `path`, the number of animation `frames`, their rate `fps`
    [1/s], the replayed `duration` [s] and the file size `bytes`."""

    path: str
    frames: int
    fps: float
    duration: float
    bytes: int


def frame_times(t: np.ndarray) -> tuple[np.ndarray, float]:
    """(indices of the samples of `t` shown as frames, frames per second) for a log at
    times `t` [s] (see the module doc)."""
    t = np.asarray(t, float)
    if len(t) < 2:
        return np.zeros(len(t), dtype=int), MAX_FPS
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        raise ValueError("replay: the log's times do not increase")
    stride = max(1, math.ceil((1.0 / dt) / MAX_FPS - 1e-9))
    fps = round(1.0 / (stride * dt), 9)
    count = int(math.floor((t[-1] - t[0]) * fps + 1e-6)) + 1
    wanted = t[0] + np.arange(count) / fps
    index = np.searchsorted(t, wanted + 1e-9 * max(1.0, abs(t[-1])), side="right") - 1
    return np.clip(index, 0, len(t) - 1), fps


def vehicle_half_extent(kind: str, size: float | None = None) -> float:
    """A radius [m] that holds the drawn vehicle of `kind` (for the camera and tests)."""
    return {"quadrotor": (size or 0.21) + 0.1, "satellite": 0.6, "tailsitter": 0.32,
            "underwater": 0.45, "rigid-body": 0.45,
            "car": 0.3}[kind]


# ---------------------------------------------------------------- geometry per kind
def _triad(meshcat, path, length, opacity=1.0, radius=None):
    from pydrake.geometry import Cylinder, Rgba
    from pydrake.math import RigidTransform, RollPitchYaw

    radius = radius or length / 40.0
    for axis, rpy, offset, color in (
            ("x", (0, math.pi / 2, 0), (length / 2, 0, 0), (0.9, 0.1, 0.1)),
            ("y", (-math.pi / 2, 0, 0), (0, length / 2, 0), (0.1, 0.75, 0.1)),
            ("z", (0, 0, 0), (0, 0, length / 2), (0.1, 0.2, 0.95))):
        meshcat.SetObject(f"{path}/{axis}", Cylinder(radius, length), Rgba(*color, opacity))
        meshcat.SetTransform(f"{path}/{axis}", RigidTransform(RollPitchYaw(*rpy), offset))


def _part(meshcat, path, shape, rgba, xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)):
    from pydrake.geometry import Rgba
    from pydrake.math import RigidTransform, RollPitchYaw

    meshcat.SetObject(path, shape, Rgba(*rgba))
    meshcat.SetTransform(path, RigidTransform(RollPitchYaw(*rpy), list(xyz)))


def _quadrotor(meshcat, path, color, body):
    """Arms along b1 and b2 (arm l), rotors at (2.8)'s places: 1 at -l b1, 2 at +l b2,
    3 at +l b1 (front, orange), 4 at -l b2; drawn above the arms (-b3)."""
    from pydrake.geometry import Box, Cylinder

    l = body.size or 0.21
    _part(meshcat, f"{path}/hub", Box(0.09, 0.09, 0.05), (*color, 1.0))
    _part(meshcat, f"{path}/arm_b1", Box(2 * l, 0.018, 0.014), (0.2, 0.2, 0.22, 1.0))
    _part(meshcat, f"{path}/arm_b2", Box(0.018, 2 * l, 0.014), (0.2, 0.2, 0.22, 1.0))
    places = {1: (-l, 0.0), 2: (0.0, l), 3: (l, 0.0), 4: (0.0, -l)}
    for k, (x, y) in places.items():
        healthy = (1.0, 0.55, 0.1, 0.85) if k == 3 else (0.35, 0.35, 0.4, 0.7)
        _part(meshcat, f"{path}/rotor{k}", Cylinder(0.1, 0.008), healthy, (x, y, -0.03))
        if body.failed_rotor == k:
            _part(meshcat, f"{path}/rotor{k}_failed", Cylinder(0.1, 0.012),
                  (0.95, 0.05, 0.05, 1.0), (x, y, -0.03))
            _part(meshcat, f"{path}/rotor{k}_failed_cross", Box(0.2, 0.02, 0.02),
                  (0.1, 0.0, 0.0, 1.0), (x, y, -0.045), (0.0, 0.0, math.pi / 4))


def _satellite(meshcat, path, color, body):
    from pydrake.geometry import Box, Cylinder

    _part(meshcat, f"{path}/bus", Box(0.3, 0.3, 0.3), (0.85, 0.7, 0.25, 1.0))
    for side in (1, -1):
        _part(meshcat, f"{path}/panel{'+' if side > 0 else '-'}", Box(0.24, 0.55, 0.012),
              (*color, 1.0), (0.0, side * 0.45, 0.0))
    _part(meshcat, f"{path}/thruster", Cylinder(0.06, 0.12), (0.3, 0.3, 0.3, 1.0),
          (0.0, 0.0, 0.21))


def _tailsitter(meshcat, path, color, body):
    """Wing spanning b1 (chord along b3, leading edge at -b3), rotors at +-l b1 pushing
    along -b3, flaps at the trailing edge in their slipstream."""
    from pydrake.geometry import Box, Cylinder

    _part(meshcat, f"{path}/wing", Box(0.5, 0.025, 0.2), (*color, 1.0))
    for name, x in (("right", 0.12), ("left", -0.12)):
        _part(meshcat, f"{path}/rotor_{name}", Cylinder(0.064, 0.008),
              (0.35, 0.35, 0.4, 0.75), (x, 0.0, -0.16))
        _part(meshcat, f"{path}/flap_{name}", Box(0.2, 0.02, 0.06), (0.9, 0.45, 0.1, 1.0),
              (x, 0.0, 0.13))


def _underwater(meshcat, path, color, body):
    """Hull along b3 (it moves toward -b3), propeller, rudder and stern planes at the
    stern (+b3)."""
    from pydrake.geometry import Box, Cylinder, Ellipsoid, Sphere

    _part(meshcat, f"{path}/hull", Ellipsoid(0.065, 0.065, 0.4), (*color, 1.0))
    _part(meshcat, f"{path}/nose", Sphere(0.03), (1.0, 0.85, 0.1, 1.0), (0.0, 0.0, -0.37))
    _part(meshcat, f"{path}/propeller", Cylinder(0.05, 0.01), (0.3, 0.3, 0.3, 1.0),
          (0.0, 0.0, 0.42))
    # the rudder turns the flow along b2 (tau_x): a plate in the b1-b3 plane; the stern
    # planes along b1 (tau_y): a plate in the b2-b3 plane
    _part(meshcat, f"{path}/rudder", Box(0.16, 0.005, 0.07), (0.9, 0.45, 0.1, 1.0),
          (0.0, 0.0, 0.32))
    _part(meshcat, f"{path}/stern_planes", Box(0.005, 0.16, 0.07), (0.9, 0.45, 0.1, 1.0),
          (0.0, 0.0, 0.32))


def _rigid_body(meshcat, path, color, body):
    from pydrake.geometry import Box

    a, b, c = body.half_extents or (0.3, 0.2, 0.1)
    _part(meshcat, f"{path}/box", Box(2 * a, 2 * b, 2 * c), (*color, 0.9))


def _car(meshcat, path, color, body):
    """Rear axle at the state's (x1, x2), heading x3 along the chassis; front wheels at the
    wheelbase, steered (the frames `front_left`/`front_right` turn each frame)."""
    from pydrake.geometry import Box, Cylinder

    l = body.size or 0.2
    _part(meshcat, f"{path}/chassis", Box(l + 0.1, 0.16, 0.05), (*color, 1.0),
          (l / 2, 0.0, 0.065))
    wheel = Cylinder(0.035, 0.025)
    for name, y in (("left", 0.095), ("right", -0.095)):
        _part(meshcat, f"{path}/rear_{name}", wheel, (0.1, 0.1, 0.1, 1.0), (0.0, y, 0.035),
              (math.pi / 2, 0.0, 0.0))
        _part(meshcat, f"{path}/front_{name}/wheel", wheel, (0.1, 0.1, 0.1, 1.0),
              rpy=(math.pi / 2, 0.0, 0.0))


_DRAW = {"quadrotor": _quadrotor, "satellite": _satellite, "tailsitter": _tailsitter,
         "underwater": _underwater, "rigid-body": _rigid_body, "car": _car}


# ---------------------------------------------------------------- the page
def _quiet_meshcat():
    """A Meshcat on a free loopback port (the page never connects to it), without its
    start-up log line."""
    from pydrake.geometry import Meshcat, MeshcatParams

    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(logging.WARNING)
    try:
        return Meshcat(MeshcatParams(host="localhost", port=0, show_stats_plot=False))
    finally:
        logger.setLevel(level)


def _to_meshcat(points: np.ndarray, planar: bool) -> np.ndarray:
    points = np.asarray(points, float)
    return points if planar else points @ TO_MESHCAT.T


def _pose(R, p, planar):
    from pydrake.math import RigidTransform, RotationMatrix

    R = np.asarray(R, float)
    if not planar:
        R, p = TO_MESHCAT @ R, TO_MESHCAT @ np.asarray(p, float)
    return RigidTransform(RotationMatrix(_orthonormal(R)), np.asarray(p, float))


def _orthonormal(R):
    """The rotation nearest R (a logged R drifts by ~1e-12; Drake checks at 1e-10)."""
    u, _, vt = np.linalg.svd(R)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def _bounds(scene: Scene, *, framed: bool = False):
    """(low, high) corners [m] of what is drawn, in Meshcat's frame; `framed`: what the
    camera frames, the vehicles and the references near them (a long path is not shrunk to
    a line with the vehicle lost on it)."""
    shown = []
    for b in scene.bodies:
        p = _to_meshcat(b.shown_position(), scene.planar)
        r = vehicle_half_extent(b.kind, b.size)
        shown += [p - r, p + r]
    references = scene.near_references() if framed else [c.points for c in scene.references]
    pts = np.vstack(shown + [_to_meshcat(p, scene.planar) for p in references if len(p)])
    return np.nanmin(pts, axis=0), np.nanmax(pts, axis=0)


_SEEN_FRACTION = 1.0 / 12.0  # a vehicle drawn smaller than this part of the view is enlarged


def drawn_scale(scene: Scene) -> float:
    """How many times their size the vehicles are drawn: 1, or where the camera frames a
    flight so wide that the largest vehicle would be lost in it (smaller than
    `_SEEN_FRACTION` of the framed radius), the next of 2, 3, 5, 10, 20, ... that shows it
    at that part."""
    low, high = _bounds(scene, framed=True)
    radius = max(float(np.linalg.norm(high - low)) / 2, 0.5)
    largest = max(vehicle_half_extent(b.kind, b.size) for b in scene.bodies)
    need = _SEEN_FRACTION * radius / largest
    if need <= 1.5:
        return 1.0
    decade = 10.0 ** math.floor(math.log10(need))
    return next(decade * k for k in (1, 2, 3, 5, 10) if decade * k >= need)


def _clock(t0: float) -> str:
    """A display of the flight's time [s] while the replay plays (Meshcat's player keeps the
    clips' time; frame k is at t0 + k / fps, the flight's own pace)."""
    return ('<div id="cvdrake-clock" style="position:fixed;right:12px;bottom:10px;'
            'font:bold 16px monospace;background:rgba(255,255,255,0.85);padding:4px 8px;'
            'border-radius:4px">t = -.-- s</div>\n<script>function cvdrakeClock() {'
            ' const a = typeof viewer === "undefined" ? null : viewer.animator;'
            ' if (!a || !a.actions.length) return;'
            f' const t = {float(t0)!r} + Math.max(...a.actions.map(x => x.time));'
            ' document.getElementById("cvdrake-clock").textContent ='
            ' "t = " + t.toFixed(2) + " s"; }\nsetInterval(cvdrakeClock, 50);</script>')


def _legend(scene: Scene, note: str | None, scale: float = 1.0) -> str:
    rows = []
    for k, b in enumerate(scene.bodies):
        r, g, bl = (int(255 * c) for c in _BODY_COLORS[k % len(_BODY_COLORS)])
        extra = f", rotor {b.failed_rotor} failed" + (
            f" at {b.failed_from:g} s" if b.failed_from > 0 else "") if b.failed_rotor else ""
        rows.append(f'<div><span style="background:rgb({r},{g},{bl})">&nbsp;&nbsp;&nbsp;'
                    f'</span> {html_text.escape(b.label)} ({b.kind}{extra})</div>')
    if scene.references:
        rows.append('<div><span style="background:#1fa21f">&nbsp;&nbsp;&nbsp;</span> '
                    + html_text.escape(", ".join(c.label for c in scene.references))
                    + "</div>")
    keys = ["body axes b1 red, b2 green, b3 blue"]
    if any(b.desired_rotation is not None for b in scene.bodies):
        keys.append("faint: the desired attitude R_d")
    if any(not b.pinned for b in scene.bodies):
        keys.append("thin line: the flown trail")
    else:
        keys.append("drawn in place: the attitude is the point")
    rows.append(f"<div>{'; '.join(keys)}</div>")
    if scale > 1.0:
        rows.append(f"<div>vehicles drawn {scale:g} x their size, to be seen over the "
                    "flight</div>")
    if not scene.planar:
        rows.append("<div>drawn z up: height is -z of the project's z-down frame</div>")
    if note:
        rows.append(f"<div><b>{html_text.escape(note)}</b></div>")
    return ('<div id="cvdrake-legend" style="position:fixed;left:8px;bottom:8px;'
            'background:rgba(255,255,255,0.85);padding:6px 9px;font:12px sans-serif;'
            'border-radius:4px;max-width:46vw">'
            f'<div style="font-weight:bold">{html_text.escape(scene.heading)}</div>'
            + "".join(rows) + "</div>")


def replay_html(scene: Scene, *, note: str | None = None) -> tuple[str, int, float]:
    """(the page's HTML, number of frames, frames per second) of `scene`; `note` (one line,
    say a run's status) is shown in the legend."""
    from pydrake.geometry import Box, Rgba, Sphere
    from pydrake.math import RigidTransform, RollPitchYaw

    if not scene.bodies:
        raise ValueError("replay: the scene has no body to draw")
    clock = max(scene.bodies, key=lambda b: len(b.t)).t
    shown, fps = frame_times(clock)
    times = clock[shown]
    planar = scene.planar
    low, high = _bounds(scene)
    ground = 0.0 if planar else min(0.0, float(low[2]) - 0.05)
    meshcat = _quiet_meshcat()
    meshcat.SetProperty("/Axes", "visible", False)
    meshcat.SetTransform("/Grid", RigidTransform([0.0, 0.0, ground + 0.001]))
    span = float(np.max(high[:2] - low[:2])) + 2.0
    centre = (low + high) / 2
    _part(meshcat, "/cvdrake/ground", Box(span, span, 0.002), (0.86, 0.88, 0.84, 1.0),
          (centre[0], centre[1], ground - 0.001))
    world = "/cvdrake/world_frame"
    _triad(meshcat, world, 0.3, radius=0.006)
    if not planar:
        meshcat.SetTransform(world, RigidTransform(RollPitchYaw(math.pi, 0.0, 0.0),
                                                   [0.0, 0.0, 0.0]))
    for i, curve in enumerate(scene.references):
        pts = _to_meshcat(curve.points, planar)
        meshcat.SetLine(f"/cvdrake/reference{i}", pts.T, 3.0, Rgba(0.12, 0.64, 0.12, 1.0))
        if curve.t is not None:
            meshcat.SetObject(f"/cvdrake/reference{i}_now", Sphere(0.03),
                              Rgba(0.12, 0.64, 0.12, 0.9))
    trails = []
    for k, body in enumerate(scene.bodies):
        color = _BODY_COLORS[k % len(_BODY_COLORS)]
        root = f"/cvdrake/body{k}"
        _DRAW[body.kind](meshcat, f"{root}/vehicle", color, body)
        r = vehicle_half_extent(body.kind, body.size)
        _triad(meshcat, f"{root}/vehicle/axes", 0.9 * r, radius=0.008)
        if body.desired_rotation is not None:
            _triad(meshcat, f"{root}/desired", 1.2 * r, opacity=0.3, radius=0.012)
        if not body.pinned:
            trails.append(_add_trail(meshcat, f"{root}/trail", body, color, planar))
    _record(meshcat, scene, times, fps, trails)
    scale = drawn_scale(scene)
    for k, body in enumerate(scene.bodies):  # the animation moves them, never resizes them
        for part in ("vehicle", "desired") if body.desired_rotation is not None else ("vehicle",):
            if scale > 1.0:
                meshcat.SetProperty(f"/cvdrake/body{k}/{part}", "scale", [scale] * 3)
    page = meshcat.StaticHtml()
    extras = _legend(scene, note, scale) + "\n" + _clock(float(times[0]))
    return page.replace("</body>", extras + "\n</body>", 1), len(times), fps


def _add_trail(meshcat, path, body, color, planar, pieces=150):
    """The flown trail as `pieces` line pieces over the run, each shown once flown:
    [(piece path, time [s] from which it is shown)]."""
    from pydrake.geometry import Rgba

    p = _to_meshcat(body.position, planar)
    edges = np.unique(np.linspace(0, len(p) - 1, pieces + 1).round().astype(int))
    out = []
    for j, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        piece = f"{path}/{j}"
        meshcat.SetLine(piece, p[a:b + 1].T, 1.5, Rgba(*color, 0.8))
        out.append((piece, float(body.t[b])))
    return out


def _record(meshcat, scene, times, fps, trails):
    """Record every frame at its instant (frame k at time k / fps from the first sample)."""
    meshcat.SetCameraPose(*_camera(scene))
    meshcat.StartRecording(fps, False)
    appear = [(piece, int(np.searchsorted(times, shown_from - 1e-9)))
              for pieces in trails for piece, shown_from in pieces]
    for k, t in enumerate(times):
        at = (k + 0.25) / fps  # inside frame k whether Meshcat rounds or floors
        _place_all(meshcat, scene, float(t), at)
        for piece, first in appear:  # a clip loops on its own length: key the last frame
            if k in (0, first, len(times) - 1):
                meshcat.SetProperty(piece, "visible", bool(k >= first), at)
    meshcat.StopRecording()
    animation = meshcat.get_mutable_recording()
    animation.set_autoplay(True)
    animation.set_loop_mode(animation.LoopMode.kLoopRepeat)
    animation.set_repetitions(LOOPS)
    meshcat.PublishRecording()
    _place_all(meshcat, scene, float(times[0]), None)  # the scene before playing: frame 0


def _sample(t_body, t):
    return min(int(np.searchsorted(t_body, t + 1e-9 * max(1.0, abs(t)), side="right")) - 1,
               len(t_body) - 1)


def _place_all(meshcat, scene, t, at):
    from pydrake.math import RigidTransform, RollPitchYaw

    def put(path, X):
        if at is None:
            meshcat.SetTransform(path, X)
        else:
            meshcat.SetTransform(path, X, at)

    planar = scene.planar
    for i, curve in enumerate(scene.references):
        if curve.t is not None:
            j = max(_sample(curve.t, t), 0)
            put(f"/cvdrake/reference{i}_now",
                RigidTransform(_to_meshcat(curve.points[j:j + 1], planar)[0]))
    for k, body in enumerate(scene.bodies):
        j = max(_sample(body.t, t), 0)
        root = f"/cvdrake/body{k}"
        p = body.shown_position()[j]
        put(f"{root}/vehicle", _pose(body.rotation[j], p, planar))
        if body.desired_rotation is not None:
            put(f"{root}/desired", _pose(body.desired_rotation[j], p, planar))
        if body.steering is not None:
            l = body.size or 0.2
            for name, y in (("left", 0.095), ("right", -0.095)):
                put(f"{root}/vehicle/front_{name}",
                    RigidTransform(RollPitchYaw(0.0, 0.0, float(body.steering[j])),
                                   [l, y, 0.035]))
        if body.failed_rotor and at is not None:
            failed = bool(body.t[j] >= body.failed_from)
            k_r = body.failed_rotor
            meshcat.SetProperty(f"{root}/vehicle/rotor{k_r}", "visible", not failed, at)
            for part in ("failed", "failed_cross"):
                meshcat.SetProperty(f"{root}/vehicle/rotor{k_r}_{part}", "visible", failed, at)


def _camera(scene: Scene):
    """(camera position, target) in Meshcat's frame: the middle of what is drawn, seen from
    the south-west and above, far enough for all of it to fit in the default 75 deg view."""
    low, high = _bounds(scene, framed=True)
    target = (low + high) / 2
    radius = max(float(np.linalg.norm(high - low)) / 2, 0.5)
    distance = 1.05 * radius / math.sin(math.radians(_FOV_DEG) / 2)
    direction = np.array([-0.55, -0.75, 0.45]) if not scene.planar else \
        np.array([-0.35, -0.6, 0.75])
    direction /= np.linalg.norm(direction)
    return target + distance * direction, target


def write_replay(scene: Scene, path: str, *, note: str | None = None) -> ReplayInfo:
    """Write `scene`'s replay page to `path` atomically (see the module doc)."""
    page, frames, fps = replay_html(scene, note=note)

    def write(tmp):
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(page)

    atomic_write(path, write)
    return ReplayInfo(path=path, frames=frames, fps=fps, duration=(frames - 1) / fps,
                      bytes=os.path.getsize(path))
