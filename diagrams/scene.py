"""What a run looks like in space: the vehicles' poses over time and the references they
follow, read from a run's logged series (and config) by the scenario's `scene` function.

A `Scene` is plain data, drawn two ways: as a 3-D replay (`cvdrake.diagrams.replay`) and as
the figure `path3d.png` (`path3d_figure`). Frames: an aerial scene (`planar=False`) is in the
project's world frame, z down (positions [m], rotations R_WB of the body frame, b3 down for a
vehicle in hover); a planar scene (the car) is in the plane of (3.1): x, y [m] and the
heading about z up.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cvdrake.plants import RIGID_BODY_STATE
from cvdrake.references import REFERENCE

__all__ = ["Body", "Curve", "Scene", "rigid_body_body", "car_body", "curve_of_path",
           "trajectory_curve", "vehicle_kind", "inertia_box", "path3d_figure", "VEHICLE_KINDS"]

VEHICLE_KINDS = ("quadrotor", "satellite", "tailsitter", "underwater", "rigid-body", "car")


@dataclass
class Body:
    """One vehicle's motion: `kind` (one of VEHICLE_KINDS) and `label`; samples at times
    `t` (N,) [s]: `position` (N, 3) [m] and `rotation` (N, 3, 3) R_WB; `desired_rotation`
    (N, 3, 3) R_d when a controller commands one; `steering` (N,) [rad] for the car's front
    wheels; `failed_rotor` (1..4) stopped from `failed_from` [s] on; `pinned`: the position
    is not the point (an attitude-only run) and the body is drawn still at `display_offset`
    [m] (two bodies side by side); `size` [m]: a length scale for geometry (the quadrotor's
    arm, the car's wheelbase); `half_extents` [m]: the rigid body's box along b1, b2, b3."""

    kind: str
    label: str
    t: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    desired_rotation: np.ndarray | None = None
    steering: np.ndarray | None = None
    failed_rotor: int | None = None
    failed_from: float = 0.0
    pinned: bool = False
    display_offset: tuple = (0.0, 0.0, 0.0)
    size: float | None = None
    half_extents: tuple | None = None

    def __post_init__(self):
        if self.kind not in VEHICLE_KINDS:
            raise ValueError(f"Body {self.label!r}: kind {self.kind!r} is not one of "
                             f"{', '.join(VEHICLE_KINDS)}")
        n = len(self.t)
        for name in ("position", "rotation", "desired_rotation", "steering"):
            value = getattr(self, name)
            if value is not None and len(value) != n:
                raise ValueError(f"Body {self.label!r}: {name} has {len(value)} samples for "
                                 f"{n} times")

    def shown_position(self) -> np.ndarray:
        """(N, 3) where the body is drawn: its position, or its display offset if pinned."""
        if self.pinned:
            return np.tile(np.asarray(self.display_offset, float), (len(self.t), 1))
        return self.position


@dataclass
class Curve:
    """A reference drawn as a line: `points` (M, 3) [m] in the scene's frame and its `label`
    ("desired path", "reference trajectory"); with times `t` (M,) [s] a point also moves
    along it (a tracking reference: the desired position at each instant)."""

    label: str
    points: np.ndarray
    t: np.ndarray | None = None


@dataclass
class Scene:
    """A run in space: its bodies, its references, whether it is planar (see the module
    doc), its `title` (the runner gives the scenario's name) and a `caption` (what it
    shows, the thesis' figure it redraws)."""

    bodies: list
    references: list = field(default_factory=list)
    planar: bool = False
    title: str = ""
    caption: str = ""

    @property
    def heading(self) -> str:
        """The replay's heading: the title, then the caption where there is one."""
        return f"{self.title}: {self.caption}" if self.caption else self.title

    def near_references(self) -> list:
        """Each reference's points (M, 3) within the box of where the bodies are drawn,
        grown by max(1 m, half its size): the part of a long path the run comes near, with
        a NaN row wherever it leaves the box (no chord is drawn across a gap)."""
        shown = np.vstack([b.shown_position() for b in self.bodies])
        low, high = shown.min(axis=0), shown.max(axis=0)
        grow = max(1.0, 0.5 * float(np.max(high - low)))
        out = []
        for curve in self.references:
            inside = np.all((curve.points >= low - grow) & (curve.points <= high + grow), axis=1)
            pts = np.where(inside[:, None], curve.points, np.nan)
            keep = inside | np.concatenate([[False], inside[:-1]])  # one NaN after each piece
            out.append(pts[keep] if inside.any() else np.empty((0, 3)))
        return out


def vehicle_kind(vehicle: str) -> tuple[str, int | None]:
    """(drawn kind, failed rotor or None) of a registered vehicle block `vehicle`: its
    model's `drawing` (`cvdrake.vehicles.VehicleModel`; a shape this module does not know
    is drawn as a rigid body) and `failed_rotor`."""
    from cvdrake.vehicles.registry import vehicle_spec

    model = vehicle_spec(vehicle).build(None)
    kind = model.drawing if model.drawing in VEHICLE_KINDS else "rigid-body"
    return kind, model.failed_rotor


def rigid_body_body(series: dict, channel: str, kind: str, label: str, *,
                    reference: str | None = None, **options) -> Body:
    """A Body from a logged rigid-body state channel (columns R11..R33, Omega, x, y, z,
    v: `RIGID_BODY_STATE_NAMES`), with R_d from the first nine columns of `reference`
    (an attitude reference channel: Rd11..Rd33, ...) when given and logged."""
    state = series[channel]
    data = np.asarray(state.data, float)
    desired = None
    if reference is not None and reference in series:
        ref = series[reference]
        if len(ref.t) == len(state.t):
            desired = np.asarray(ref.data[:, REFERENCE["R_d"]], float).reshape(-1, 3, 3)
    return Body(kind=kind, label=label, t=np.asarray(state.t, float),
                position=data[:, RIGID_BODY_STATE["chi"]].copy(),
                rotation=data[:, RIGID_BODY_STATE["R"]].reshape(-1, 3, 3).copy(),
                desired_rotation=desired, **options)


def car_body(series: dict, channel: str, label: str, *, wheelbase: float,
             linkage_error: float = 0.0) -> Body:
    """A Body of the car from a logged car state channel (x1, x2 [m] rear axle, x3 heading,
    x4 steering [rad], ...): the front wheels drawn at x4 + `linkage_error` [rad], where they
    stand."""
    state = series[channel]
    x = np.asarray(state.data, float)
    c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
    rotation = np.zeros((len(x), 3, 3))
    rotation[:, 0, 0], rotation[:, 0, 1], rotation[:, 1, 0], rotation[:, 1, 1] = c, -s, s, c
    rotation[:, 2, 2] = 1.0
    position = np.column_stack([x[:, 0], x[:, 1], np.zeros(len(x))])
    return Body(kind="car", label=label, t=np.asarray(state.t, float), position=position,
                rotation=rotation, steering=x[:, 3] + linkage_error, size=wheelbase)


def inertia_box(J, largest: float = 0.3) -> tuple:
    """Half extents [m] along b1, b2, b3 of the uniform box with the proportions of the
    inertia J (a_i^2 ~ J_j + J_k - J_i), the largest `largest`."""
    d = np.diag(np.asarray(J, float))
    a = np.sqrt(np.maximum(d.sum() - 2 * d, 1e-12))
    return tuple(float(v) for v in largest * a / a.max())


def curve_of_path(path, label: str = "desired path", *, height: float | None = None,
                  count: int = 600) -> Curve:
    """A Curve of a `cvdrake.paths.Path`: its points, a planar path at `height` z [m]
    (0 for the car's plane)."""
    pts = np.asarray(path.points(count), float)
    if pts.shape[1] == 2:
        pts = np.column_stack([pts, np.full(len(pts), 0.0 if height is None else height)])
    return Curve(label=label, points=pts)


def trajectory_curve(series: dict, channel: str) -> Curve:
    """The logged reference trajectory (columns px, py, pz, ...) as a moving reference."""
    tr = series[channel]
    return Curve(label="reference trajectory", points=np.asarray(tr.block("px", "py", "pz")),
                 t=np.asarray(tr.t, float))


def _height(points: np.ndarray, planar: bool) -> np.ndarray:
    return points[:, 2] if planar else -points[:, 2]


def path3d_figure(scene: Scene):
    """The 3-D path figure (after Figures 4.1, 4.3, 5.1 and §7.3): each reference (the part
    the run comes near), each moving body's flown curve with its start dot, z as height,
    equal axes. Returns a Figure."""
    from cvdrake.diagrams.plotting import plt  # its backend (`select_backend`)

    fig = plt.figure(figsize=(8.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    everything = []
    near = scene.near_references()
    for curve, points, color in zip(scene.references, near, ("g", "c", "y")):
        if not len(points):
            continue
        h = _height(points, scene.planar)
        ax.plot(points[:, 0], points[:, 1], h, color, lw=2.2, ls="--", label=curve.label)
        everything.append(np.column_stack([points[:, :2], h])[~np.isnan(h)])
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, body in enumerate(b for b in scene.bodies if not b.pinned):
        p = body.position
        h = _height(p, scene.planar)
        color = "r" if k == 0 else colors[(k + 2) % len(colors)]
        ax.plot(p[:, 0], p[:, 1], h, color=color, lw=1.2, label=f"{body.label} (flown)")
        ax.scatter([p[0, 0]], [p[0, 1]], [h[0]], color=color, edgecolor="k", s=36, zorder=5,
                   label="start" if k == 0 else None)
        everything.append(np.column_stack([p[:, :2], h]))
    if everything:
        pts = np.vstack(everything)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        mid, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 0.05)
        for setter, m in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid):
            setter(m - half, m + half)
        ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("height [m]" if scene.planar else "height -z [m]")
    ax.set_title(scene.heading)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    return fig
