"""Path following for the C_V class of vehicles (chapter 4): the Euler model (4.5) with the
thrust behind two integrators (the dynamic extension (4.12), giving (4.13)), the virtual
outputs (4.16) and the feedback (4.23) with the linear auxiliary laws (4.25)-(4.27), all
derived by the engine of `cvdrake.tfl` from the model and the path.

Extended state (14): (phi, theta, psi [rad] z-y-x, Omega [rad/s] body, chi [m] and chi'
[m/s] inertial, z down, x13 = zeta1 = u_t [N], x14 = zeta2 = u_t' [N/s]); inputs
w = (u_d = u_t'' [N/s^2], tau [N m]). Virtual outputs, the rows of D in this order:
alpha1, alpha2 (s o h: the path's implicit form at the position), pi1 (the arc length at
the closest point, or the path's closed form of it) and pi2 = psi: relative degree
{4, 4, 4, 2}, no internal dynamics.

Auxiliary laws, with positive gains (`v = ref^(r) - sum_i k_i (y^(i-1) - ref^(i-1))`, the
thesis' k_i < 0 with the opposite sign): (4.25) regulates the two xi chains to 0; (4.26)
makes eta1 follow a path reference (`speed_profile` with k1 = 0, `path_point`,
`acceleration_profile` with k1 = k2 = 0); (4.27) makes eta2 = psi follow a yaw reference
(`yaw_reference`). The law stops the run where it is singular: det D is proportional to
x13^2 cos(phi) / cos(theta) (ERRATA 22), so it vanishes with the thrust x13 or at roll
+-90 deg, and the z-y-x chart is singular at theta = +-90 deg (the law refuses pitch beyond
`PITCH_LIMIT_DEG`).
"""

from __future__ import annotations

import numpy as np

from cvdrake.params import RigidBodyParams
from cvdrake.paths import Path
from cvdrake.plants import EulerRigidBodyPlant
from cvdrake.scalar import cos, sin
from cvdrake.tfl import ControlAffineForm, TransverseFeedbackLinearization, VirtualOutput, extend
from cvdrake.tfl_law import UNBOUNDED, Reference, TFLController

__all__ = ["CV_GAINS", "CV_INTEGRAL_LIMIT", "PITCH_LIMIT_DEG", "cv_model", "cv_path_following",
           "on_path_state", "speed_profile", "path_point", "acceleration_profile", "yaw_reference",
           "check_pitch"]

# The thesis gives no gains. (s + 10)^4 on each xi chain: an acceleration error delta of the
# model (the 1 % mass error of §4.5 is delta = 0.01 g) enters where xi_12' = xi_13 + delta
# and leaves a steady path error k3 delta / k1 = 6 delta / 10^2 = 5.9 mm; (s + 4)^3 on the
# speed error (k1 = 0) and (s + 4)^2 on the yaw error.
CV_GAINS = {"transversal": (1e4, 4e3, 600.0, 40.0), "tangential": (0.0, 64.0, 48.0, 12.0),
            "yaw": (16.0, 8.0)}
# Integral action on the two transversal outputs (not in the thesis, off by default): v_j
# gains -zeta_j, zeta_j = k_I int alpha_j dt clipped at the bound below [m/s^4], which
# removes the steady error a model error leaves ((s + 10)^4 s + k_I: k_I = 1e4 adds a pole
# near -1 1/s).
CV_INTEGRAL_LIMIT = 1e3
EXTENSION = [2, 0, 0, 0]  # the thrust through two integrators, the torques direct
# The law refuses |theta| beyond this [deg]: near 90 deg the chart (4.2) is singular and the
# feedback's sec(theta) terms grow without bound.
PITCH_LIMIT_DEG = 85.0


# implements: (4.12) (4.13)
def cv_model(body: RigidBodyParams | None = None):
    """The extended Euler model (4.13): `EulerRigidBodyPlant(body)` behind the dynamic
    extension (4.12); input w (4), state (14) as in the module doc."""
    return extend(EulerRigidBodyPlant(body), EXTENSION, name="C_V vehicle (extended, 4.13)")


def on_path_state(path: Path, lam: float, body: RigidBodyParams | None = None,
                  speed: float = 0.0):
    """The extended state at `path`'s point `lam`: level, no rotation rate, moving along the
    tangent at `speed` [m/s], hovering thrust m g (zeta2 = 0)."""
    body = RigidBodyParams() if body is None else body
    c, c1, _ = path.sigma(lam)
    x = np.zeros(14)
    x[6:9], x[9:12], x[12] = c, speed * c1 / np.linalg.norm(c1), body.m * body.g
    return x


def check_pitch(x, t=None):
    """ValueError where the pitch x[1] is beyond PITCH_LIMIT_DEG (the Euler chart's
    singularity at +-90 deg); its `bounds` say the same for a kernel (`TFLController`)."""
    theta = float(x[1])
    if not abs(theta) <= np.radians(PITCH_LIMIT_DEG):
        when = "" if t is None else f" at t = {t:.6g} s"
        raise ValueError(f"pitch theta = {np.degrees(theta):.4g} deg{when}: beyond "
                         f"{PITCH_LIMIT_DEG:g} deg, near the z-y-x chart's singularity at "
                         "+-90 deg, where the chapter-4 law is undefined")


check_pitch.bounds = {1: (-np.radians(PITCH_LIMIT_DEG), np.radians(PITCH_LIMIT_DEG))}


# implements: (4.16) (4.23) (4.25)-(4.27)
def cv_path_following(path: Path, *, body: RigidBodyParams | None = None, gains=None,
                      path_reference=None, yaw=None, period: float | None = None,
                      offset: float = 0.0, at=None, integral_gain: float = 0.0,
                      integral_limit: float = CV_INTEGRAL_LIMIT):
    """The chapter-4 controller for the space curve `path`: a `TFLController` with input
    ``state`` (14, the extended state) and output ``input`` (w, 4); its `.tfl` holds the
    derivation (relative degree, D, T). `body`: the controller's model (it may differ from
    the vehicle's); `gains`: {"transversal": 4, "tangential": 4, "yaw": 2} (CV_GAINS);
    `path_reference`: fn(t) -> 5 values for eta1 (default `speed_profile([(0, 1)])`);
    `yaw`: fn(t) -> 3 values for psi (default `yaw_reference(0)`); `period` [s] and
    `offset` as for TFLController; `at`: the design point (default: on the path at the
    middle of its domain, hovering, moving along it at 1 m/s); `integral_gain` k_I [1/s^5]
    (>= 0; 0: none) and `integral_limit` [m/s^4]: integral action on the transversal
    outputs alpha1, alpha2 (`CV_INTEGRAL_LIMIT`; a sampled law's only)."""
    body = RigidBodyParams() if body is None else body
    if path.dim != 3:
        raise ValueError(f"cv_path_following: the C_V vehicles need a space curve, got the "
                         f"planar {path.name}")
    gains = {**CV_GAINS, **(gains or {})}
    form = ControlAffineForm.from_system(cv_model(body), parameters=True)
    h, q = form.x[6:9], path.number_variables
    s = path.transversal_outputs(h, q)
    lam0 = 0.5 * (path.domain[0] + path.domain[1])
    tfl = TransverseFeedbackLinearization(
        form, h, [VirtualOutput("alpha1", s[0]), VirtualOutput("alpha2", s[1]),
                  VirtualOutput.of("pi1", path.tangential_output(h, q)),
                  VirtualOutput("pi2", form.x[2])],
        at=on_path_state(path, lam0, body, 1.0) if at is None else at,
        numbers=(q, path.numbers),
        singular_hint="x13 = 0 (no thrust) or phi = +-90 deg: det D is proportional to "
                      "x13^2 cos(phi) / cos(theta)")
    tfl.compile_kernel()
    length = path.arclength(path.domain[1]) if path.closed else None
    return TFLController(
        tfl, [gains["transversal"], gains["transversal"], gains["tangential"], gains["yaw"]],
        [None, None, path_reference or speed_profile([(0.0, 1.0)]),
         yaw or yaw_reference(0.0)],
        periods=[None, None, length, 2.0 * np.pi], period=period, offset=offset,
        guard=check_pitch, integral_gains=[integral_gain, integral_gain, 0.0, 0.0],
        integral_limits=[integral_limit, integral_limit, UNBOUNDED, UNBOUNDED])


def _segments(segments, name):
    pts = [(float(t), float(v)) for t, v in segments]
    if not pts or pts[0][0] != 0.0 or any(b[0] <= a[0] for a, b in zip(pts, pts[1:])) or \
            not np.all(np.isfinite(pts)):
        raise ValueError(f"{name}: need [(0, value), (t1, value), ...] with increasing "
                         f"finite times, got {segments!r}")
    return np.array(pts)


def _piecewise(times, pieces, t):
    """pieces(k, t) on [times[k], times[k + 1]) (the first piece also before times[0]): for
    a float t the values, for a symbolic t (or symbolic `times`) formulas (`if_then_else`
    over the pieces, so a kernel generated from them switches where the float version
    does)."""
    if isinstance(t, (int, float, np.floating, np.integer)) and \
            all(isinstance(v, (float, np.floating)) for v in times):
        k = max(int(np.searchsorted(np.asarray(times, float), t, side="right")) - 1, 0)
        return np.array(pieces(k, t), dtype=float)
    from pydrake.symbolic import if_then_else

    value = list(pieces(0, t))
    for k in range(1, len(times)):
        later = t >= times[k]
        value = [if_then_else(later, new, old) for new, old in zip(pieces(k, t), value)]
    return np.array(value, dtype=object)


def _speed_pieces(count):
    """`Reference.of` of `speed_profile` with `count` segments: numbers (t_0..t_{n-1},
    v_0..v_{n-1}, start)."""
    def of(t, numbers):
        times, speeds, start = numbers[:count], numbers[count:2 * count], numbers[2 * count]
        positions = [start]
        for k in range(count - 1):
            positions.append(positions[-1] + (times[k + 1] - times[k]) * speeds[k])

        def piece(k, tt):
            return (positions[k] + speeds[k] * (tt - times[k]), speeds[k] + 0.0 * tt,
                    0.0 * tt, 0.0 * tt, 0.0 * tt)

        return _piecewise(times, piece, t)
    return of


def speed_profile(segments, start=0.0):
    """Reference for eta1 (order 4) at piecewise-constant speeds: `segments` =
    [(0, v0), (t1, v1), ...] [s, m/s], v_k from t_k on; the position is `start` plus the
    integral of the speed (used only with k1 > 0), the higher derivatives 0 (the steps are
    not smoothed). §4.5: [(0, 1), (20, 0), (40, -1)]. A `Reference` (its numbers: the
    times, the speeds, `start`)."""
    pts = _segments(segments, "speed_profile")
    return Reference(_speed_pieces(len(pts)), [*pts[:, 0], *pts[:, 1], start])


def _acceleration_pieces(count):
    """`Reference.of` of `acceleration_profile` with `count` segments: numbers (t_0..,
    a_0.., start, speed)."""
    def of(t, numbers):
        times, accels = numbers[:count], numbers[count:2 * count]
        speeds, positions = [numbers[2 * count + 1]], [numbers[2 * count]]
        for k in range(count - 1):
            dt = times[k + 1] - times[k]
            positions.append(positions[-1] + speeds[-1] * dt + 0.5 * accels[k] * dt ** 2)
            speeds.append(speeds[-1] + dt * accels[k])

        def piece(k, tt):
            d = tt - times[k]
            return (positions[k] + speeds[k] * d + 0.5 * accels[k] * d * d,
                    speeds[k] + accels[k] * d, accels[k] + 0.0 * tt, 0.0 * tt, 0.0 * tt)

        return _piecewise(times, piece, t)
    return of


def acceleration_profile(segments, start=0.0, speed=0.0):
    """Reference for eta1 at piecewise-constant accelerations `segments` = [(0, a0), (t1,
    a1), ...] [s, m/s^2] (with k1 = k2 = 0), from `start` [m] at `speed` [m/s]. A
    `Reference` (its numbers: the times, the accelerations, `start`, `speed`)."""
    pts = _segments(segments, "acceleration_profile")
    return Reference(_acceleration_pieces(len(pts)), [*pts[:, 0], *pts[:, 1], start, speed])


def _point(t, numbers):
    return [numbers[0], 0.0, 0.0, 0.0, 0.0]


def path_point(value):
    """Reference for eta1: stop at the arc length `value` [m] (point stabilisation, k1 >
    0); a `Reference` (its number: `value`)."""
    return Reference(_point, [float(value)])


def _constant_yaw(t, numbers):
    return [numbers[0], 0.0, 0.0]


def _sine_yaw(t, numbers):
    a, w = numbers[0], numbers[1]
    return [a * sin(w * t), a * w * cos(w * t), -a * w * w * sin(w * t)]


def yaw_reference(kind=0.0, amplitude=1.0, frequency=1.0):
    """Reference for eta2 = psi (order 2): a constant angle `kind` [rad], "sine" (amplitude
    [rad] sin(frequency [rad/s] t), §4.5 uses sin t), each a `Reference` (its numbers: the
    angle; amplitude and frequency), or any fn(t) -> (psi, psi', psi'')."""
    if callable(kind):
        return kind
    if kind == "sine":
        return Reference(_sine_yaw, [float(amplitude), float(frequency)])
    return Reference(_constant_yaw, [float(kind)])
