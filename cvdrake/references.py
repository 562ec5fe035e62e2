"""References: the attitude exosystem (6.4), and position trajectories for the outer loop.

Attitude: `R_d' = R_d hat(Omega_d)`, `Omega_d' = u_d`.

`AttitudeReference` is a source system whose output ``reference`` (15) is
`[R_d row-major (9), Omega_d [rad/s] (3), u_d [rad/s^2] (3)]` at time t, for one of:

* `constant(R_d)`;
* `sinusoid(axis, amplitude, frequency, R0)`: `R_d = R0 exp(A sin(w t) hat(a))`;
* `flips(axis, rate, R0)`: `R_d = R0 exp(w t hat(a))`, constant-rate revolutions;
* `from_function(fn)`: any scalar-generic `fn(t) -> R_d` (written with numpy and
  `cvdrake.so3`/`cvdrake.scalar` functions); `Omega_d` and `u_d` come from exact second-order
  differentiation (`Jet`): `hat(Omega_d) = R_d^T R_d'`, `hat(u_d) = R_d'^T R_d' + R_d^T R_d''`.

Position: `PositionTrajectory` outputs ``trajectory`` (15) = the desired position and its
first four derivatives (the outer loop needs jerk and snap) for a `TrajectorySpec` of one of
`TRAJECTORY_KINDS`:

* `hover_at(point)`: a fixed point;
* `circle(radius, speed, center, phase, ramp_time, hold_time)`: a horizontal circle;
* `line(start, direction, speed, ramp_time, hold_time)`: a straight line;
* `figure_eight(size, speed, center, phase, ramp_time, hold_time)`: the lemniscate of
  Gerono `(a sin th, a sin th cos th)` in the horizontal plane, at `speed` on average;
* `trajectory_function(fn)`: any `fn(t)` returning the position and its first four
  derivatives (5 x 3), checked against finite differences of itself.

A moving kind holds its start point for `hold_time` s, then its parameter's rate rises from 0
over `ramp_time` s with a degree-7 smoothstep (first three derivatives zero at both ends, so
the snap stays bounded); a speed of 0 is a hover at the start point.
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass
from typing import Callable

import numpy as np
from pydrake.symbolic import if_then_else
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.layouts import Layout
from cvdrake.scalar import Jet, as_vector, cos, is_symbolic, sin, value_of
from cvdrake.so3 import check_rotation, exp, vee

__all__ = ["ReferenceSpec", "constant", "sinusoid", "flips", "from_function", "reference_at",
           "AttitudeReference", "AttitudeReference_", "REFERENCE", "REFERENCE_SIZE",
           "REFERENCE_KINDS", "TrajectorySpec", "TRAJECTORY_KINDS", "hover_at", "circle", "line",
           "figure_eight", "trajectory_function", "trajectory_at", "initial_heading",
           "trajectory_size", "PositionTrajectory", "PositionTrajectory_", "TRAJECTORY_SIZE",
           "trajectory_numbers", "with_numbers", "reference_numbers", "with_reference_numbers"]

REFERENCE = Layout([("R_d", 9), ("Omega_d", 3), ("u_d", 3)])
"""The attitude reference (15): R_d row-major, Omega_d [rad/s], u_d [rad/s^2] (6.4)."""
REFERENCE_SIZE = REFERENCE.size()
REFERENCE_KINDS = ("constant", "sinusoid", "flips", "function")


@dataclass(frozen=True)
class ReferenceSpec:
    """What an AttitudeReference generates: `kind` and its numbers (see the module doc)."""

    kind: str
    R0: np.ndarray
    axis: np.ndarray = None
    amplitude: float = 0.0
    frequency: float = 0.0
    rate: float = 0.0
    function: Callable = None

    def __post_init__(self):
        if self.kind not in REFERENCE_KINDS:
            raise ValueError(f"unknown attitude reference kind {self.kind!r}; known kinds: "
                             f"{', '.join(REFERENCE_KINDS)}")


def _unit(axis, name="axis"):
    a = np.asarray(axis, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
        raise ValueError(f"reference {name} must be a non-zero 3-vector, got {axis!r}")
    return a / np.linalg.norm(a)


def constant(R_d=np.eye(3)) -> ReferenceSpec:
    """R_d constant, Omega_d = u_d = 0."""
    return ReferenceSpec("constant", check_rotation(R_d, "R_d"))


def sinusoid(axis, amplitude: float, frequency: float, R0=np.eye(3)) -> ReferenceSpec:
    """`R_d(t) = R0 exp(amplitude sin(frequency t) hat(axis))` (amplitude in rad,
    frequency in rad/s)."""
    if not (np.isfinite(amplitude) and np.isfinite(frequency)):
        raise ValueError("sinusoid reference: amplitude and frequency must be finite")
    return ReferenceSpec("sinusoid", check_rotation(R0, "R0"), _unit(axis), float(amplitude),
                         float(frequency))


def flips(axis, rate: float, R0=np.eye(3)) -> ReferenceSpec:
    """`R_d(t) = R0 exp(rate t hat(axis))`: a revolution every 2 pi / rate seconds."""
    if not np.isfinite(rate):
        raise ValueError("flips reference: rate must be finite")
    return ReferenceSpec("flips", check_rotation(R0, "R0"), _unit(axis), rate=float(rate))


def from_function(fn: Callable) -> ReferenceSpec:
    """`R_d(t) = fn(t)`, any scalar-generic function of time returning a rotation."""
    if not callable(fn):
        raise ValueError("from_function reference: fn must be callable")
    check_rotation(np.asarray(value_of(fn(0.0))), "reference fn(0)")
    return ReferenceSpec("function", np.eye(3), function=fn)


# implements: (6.4)
def reference_at(spec: ReferenceSpec, t):
    """(R_d (3x3), Omega_d (3), u_d (3)) of `spec` at time t (scalar-generic)."""
    zero = 0.0 * t
    if spec.kind == "constant":
        return spec.R0 + zero, np.array([zero] * 3), np.array([zero] * 3)
    if spec.kind == "sinusoid":
        a, A, w = spec.axis, spec.amplitude, spec.frequency
        angle = A * sin(w * t)
        R = spec.R0 @ exp(a * angle)
        return R, a * (A * w * cos(w * t)), a * (-A * w * w * sin(w * t))
    if spec.kind == "flips":
        a, w = spec.axis, spec.rate
        return spec.R0 @ exp(a * (w * t)), a * w + zero, np.array([zero] * 3)
    if spec.kind == "function":
        jet = Jet.variable(t, 1.0 + zero)
        Rj = np.asarray(spec.function(jet), dtype=object)
        R = np.vectorize(lambda e: e.v if isinstance(e, Jet) else e, otypes=[object])(Rj)
        R1 = np.vectorize(lambda e: e.d1 if isinstance(e, Jet) else 0.0 * t, otypes=[object])(Rj)
        R2 = np.vectorize(lambda e: e.d2 if isinstance(e, Jet) else 0.0 * t, otypes=[object])(Rj)
        Omega = vee(R.T @ R1)
        u = vee(R1.T @ R1 + R.T @ R2)
        return R, Omega, u
    raise ValueError(f"unknown reference kind {spec.kind!r}")


def reference_numbers(spec: ReferenceSpec) -> np.ndarray:
    """An attitude reference's numbers as one vector (15): R0 row-major (9), axis (3; 0
    but for a sinusoid or flips), amplitude [rad], frequency [rad/s], rate [rad/s]
    (`with_reference_numbers` reads them back)."""
    axis = np.zeros(3) if spec.axis is None else np.asarray(spec.axis, float)
    return np.concatenate([np.asarray(spec.R0, float).reshape(9), axis,
                           [spec.amplitude, spec.frequency, spec.rate]])


def with_reference_numbers(spec: ReferenceSpec, numbers) -> ReferenceSpec:
    """`spec` with the numbers `numbers` (`reference_numbers`' layout, any scalar type);
    its kind and function are its structure."""
    n = list(numbers)
    return dataclasses.replace(
        spec, R0=np.array(n[0:9]).reshape(3, 3),
        axis=None if spec.axis is None else np.array(n[9:12]), amplitude=n[12],
        frequency=n[13], rate=n[14])


class _SpecSource:
    """What the two reference sources share (mixin for a LeafSystem_): a spec whose
    numbers are the numeric parameter 0 (none for a `function` spec) and one output port,
    its value at the Context's time from the spec with the Context's numbers."""

    def _declare_source(self, spec, spec_type, numbers, port: str, size: int):
        if not isinstance(spec, spec_type):
            raise ValueError(f"{type(self).__name__.split('_')[0]}: spec must be a "
                             f"{spec_type.__name__}")
        self.spec = spec
        self._numbers = None if spec.kind == "function" else \
            self.DeclareNumericParameter(BasicVector_[self._T](numbers(spec)))
        self.DeclareVectorOutputPort(port, size, self._calc,
                                     prerequisites_of_calc={self.time_ticket(),
                                                            self.all_parameters_ticket()})

    def _spec_now(self, context, with_numbers_of):
        """The spec with the Context's numbers (`with_numbers_of(spec, numbers)`)."""
        if self._numbers is None:
            return self.spec
        return with_numbers_of(self.spec,
                               context.get_numeric_parameter(self._numbers).CopyToVector())


@TemplateSystem.define("AttitudeReference_", scope=sys.modules[__name__])
def AttitudeReference_(T):
    class Impl(LeafSystem_[T], _SpecSource):
        """Source of the exosystem (6.4). Output port ``reference`` (15):
        [R_d row-major (9), Omega_d [rad/s] (3), u_d [rad/s^2] (3)]. No state. Numeric
        parameter 0: the reference's numbers (`reference_numbers`; a `function` reference
        has none), read from the Context, so a compiled loop takes them as data."""

        _T = T

        def _construct(self, spec: ReferenceSpec, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._declare_source(spec, ReferenceSpec, reference_numbers, "reference",
                                 REFERENCE_SIZE)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.spec, converter=converter)

        def _calc(self, context, output):
            spec = self._spec_now(context, with_reference_numbers)
            R, Omega, u = reference_at(spec, context.get_time())
            output.SetFromVector(np.concatenate([np.asarray(R).reshape(9),
                                                 as_vector(Omega, 3, "Omega_d"),
                                                 as_vector(u, 3, "u_d")]))

    return Impl


AttitudeReference = AttitudeReference_[None]


# --- position trajectories (the outer loop's reference) -----------------------------------

TRAJECTORY_SIZE = 15
TRAJECTORY_KINDS = ("hover", "circle", "line", "figure-eight", "function")


@dataclass(frozen=True)
class TrajectorySpec:
    """A position reference (module doc): `kind` (one of TRAJECTORY_KINDS); `center` [m]
    (the hover point, the line's start, the centre of the circle or the figure eight);
    `radius` [m] (circle), `size` [m] (figure eight: its half-width a), `direction` (unit
    3-vector, line); `speed` [m/s]; `phase` [rad] (start angle of the circle or figure
    eight); `ramp_time`, `hold_time` [s]; `function` (kind "function"). Build with the
    functions of the module doc, which check the numbers."""

    kind: str
    center: np.ndarray
    radius: float = 1.0
    speed: float = 0.0
    phase: float = 0.0
    ramp_time: float = 0.0
    hold_time: float = 0.0
    direction: np.ndarray = None
    size: float = 1.0
    function: Callable = None

    def __post_init__(self):
        if self.kind not in TRAJECTORY_KINDS:
            raise ValueError(f"unknown trajectory kind {self.kind!r}; known kinds: "
                             f"{', '.join(TRAJECTORY_KINDS)}")


def _point(value, name):
    p = as_vector(np.asarray(value, float), 3, name)
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return p


def _timing(kind, speed, ramp_time, hold_time, phase=0.0):
    for name, value in (("speed", speed), ("ramp_time", ramp_time), ("hold_time", hold_time)):
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{kind} trajectory: {name} must be a finite number >= 0, got "
                             f"{value}")
    if not np.isfinite(phase):
        raise ValueError(f"{kind} trajectory: phase must be finite, got {phase}")
    return float(speed), float(ramp_time), float(hold_time), float(phase)


def hover_at(point) -> TrajectorySpec:
    """Hold the position `point` [m] (z down)."""
    return TrajectorySpec("hover", _point(point, "hover point"))


def circle(radius: float, speed: float, center=(0.0, 0.0, -1.0), phase: float = 0.0,
           ramp_time: float = 0.0, hold_time: float = 0.0):
    """Horizontal circle of `radius` [m] about `center`, flown counter-clockwise (seen from
    above with z down: from x towards y) at `speed` [m/s] from the angle `phase` after
    `hold_time` [s] at the start point and a smooth start of `ramp_time` [s] (both 0: at
    full speed from t = 0). Speed 0: a hover at the start point."""
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"circle trajectory: radius must be > 0, got {radius}")
    speed, ramp_time, hold_time, phase = _timing("circle", speed, ramp_time, hold_time, phase)
    return TrajectorySpec("circle", _point(center, "circle center"), float(radius), speed,
                          phase, ramp_time, hold_time)


def line(start, direction, speed: float, ramp_time: float = 0.0, hold_time: float = 0.0):
    """From `start` [m] along `direction` (a non-zero 3-vector, normalised) at `speed`
    [m/s], after `hold_time` and a smooth start of `ramp_time` [s]."""
    d = np.asarray(direction, float)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-12:
        raise ValueError(f"line trajectory: direction must be a non-zero 3-vector, got "
                         f"{direction!r}")
    speed, ramp_time, hold_time, _ = _timing("line", speed, ramp_time, hold_time)
    return TrajectorySpec("line", _point(start, "line start"), speed=speed,
                          ramp_time=ramp_time, hold_time=hold_time,
                          direction=d / np.linalg.norm(d))


def figure_eight(size: float, speed: float, center=(0.0, 0.0, -1.0), phase: float = 0.0,
                 ramp_time: float = 0.0, hold_time: float = 0.0):
    """The lemniscate of Gerono `center + (a sin th, a sin th cos th, 0)`, a = `size` [m]
    (it spans 2a along x and a along y), at a constant rate of th giving the mean speed
    `speed` [m/s] over a lap, starting at th = `phase`."""
    if not (np.isfinite(size) and size > 0):
        raise ValueError(f"figure-eight trajectory: size must be > 0, got {size}")
    speed, ramp_time, hold_time, phase = _timing("figure-eight", speed, ramp_time, hold_time,
                                                 phase)
    return TrajectorySpec("figure-eight", _point(center, "figure-eight center"), speed=speed,
                          phase=phase, ramp_time=ramp_time, hold_time=hold_time,
                          size=float(size))


def trajectory_function(fn: Callable, *, check_times=(0.13, 0.71, 2.3)) -> TrajectorySpec:
    """A user trajectory: `fn(t)` -> the position [m] and its first four derivatives as a
    (5, 3) array (or 15 values, that order), scalar-generic in t if the diagram is to be
    converted. Checked at `check_times`: finite values of the right shape, and each
    derivative equal to the central difference of the one before (relative 1e-4)."""
    if not callable(fn):
        raise ValueError("trajectory_function: fn must be callable")

    def values(t):
        try:
            v = np.asarray(fn(t), dtype=float).reshape(-1)
        except (TypeError, ValueError) as err:
            raise ValueError(f"trajectory_function: fn({t}) must return 5 x 3 numbers "
                             f"({str(err).splitlines()[0] if str(err) else type(err).__name__})"
                             ) from None
        if v.shape != (TRAJECTORY_SIZE,) or not np.all(np.isfinite(v)):
            raise ValueError(f"trajectory_function: fn({t}) must return 5 x 3 finite numbers "
                             "(position, velocity, acceleration, jerk, snap)")
        return v.reshape(5, 3)

    values(0.0)
    h = 1e-4
    for t in check_times:
        here, d = values(t), (values(t + h) - values(t - h)) / (2 * h)
        for k, name in enumerate(("velocity", "acceleration", "jerk", "snap")):
            scale = 1.0 + np.max(np.abs(here[k + 1])) + np.max(np.abs(d[k]))
            if np.max(np.abs(d[k] - here[k + 1])) > 1e-4 * scale:
                raise ValueError(f"trajectory_function: the {name} fn({t})[{k + 1}] is not the "
                                 f"derivative of fn(t)[{k}] (finite differences differ by "
                                 f"{np.max(np.abs(d[k] - here[k + 1])):.3g})")
    return TrajectorySpec("function", values(0.0)[0], function=fn)


def _rate(spec):
    """The rate of the trajectory's parameter at full speed (1/s, or m/s for a line)."""
    if spec.kind == "circle":
        return spec.speed / spec.radius
    if spec.kind == "figure-eight":
        return spec.speed * 2.0 * np.pi / (spec.size * _GERONO_LAP)
    return spec.speed


def _parameter_derivatives(spec, t):
    """The trajectory's parameter and its first four time derivatives: held at `phase`,
    then ramped to its full rate (module doc). For Expression `t` the three phases are
    chosen by `if_then_else`."""
    w, T = _rate(spec), spec.ramp_time
    zero = 0.0 * t
    t = t - spec.hold_time
    held = (spec.phase + zero, zero, zero, zero, zero)
    cruise = (spec.phase + w * (t - 0.5 * T), w + zero, zero, zero, zero)
    if is_symbolic(t):
        out = cruise
        if not (isinstance(T, (int, float)) and T == 0):  # a ramp (`with_numbers`)
            out = tuple(if_then_else(t < T, r, c) for r, c in zip(_ramp(spec.phase, w, T, t), out))
        return tuple(if_then_else(t < 0, h, o) for h, o in zip(held, out))
    if value_of(t) < 0:
        return held
    if T > 0 and value_of(t) < T:
        return _ramp(spec.phase, w, T, t)
    return cruise


def _ramp(phase, w, T, t):
    x = t / T  # degree-7 smoothstep s(x) and its integral S(x)
    S = x ** 5 * (7.0 - 14.0 * x + 10.0 * x * x - 2.5 * x ** 3)
    s = x ** 4 * (35.0 - 84.0 * x + 70.0 * x * x - 20.0 * x ** 3)
    s1 = x ** 3 * (140.0 - 420.0 * x + 420.0 * x * x - 140.0 * x ** 3)
    s2 = x * x * (420.0 - 1680.0 * x + 2100.0 * x * x - 840.0 * x ** 3)
    s3 = x * (840.0 - 5040.0 * x + 8400.0 * x * x - 4200.0 * x ** 3)
    return (phase + w * T * S, w * s, w * s1 / T, w * s2 / (T * T), w * s3 / (T * T * T))


def _curve_derivatives(spec, th):
    """The curve c(th) of a moving kind and its first four derivatives in th (5 vectors)."""
    zero = 0.0 * th
    out = []
    for k in range(5):
        if spec.kind == "circle":
            r = spec.radius
            c = np.array([r * cos(th + k * np.pi / 2), r * sin(th + k * np.pi / 2), zero])
        elif spec.kind == "figure-eight":
            a = spec.size  # (a sin th, (a/2) sin 2 th)
            c = np.array([a * sin(th + k * np.pi / 2),
                          0.5 * a * 2.0 ** k * sin(2.0 * th + k * np.pi / 2), zero])
        else:  # line
            c = spec.direction * th if k == 0 else spec.direction + zero if k == 1 else \
                np.array([zero] * 3)
        out.append(spec.center + c if k == 0 else c)
    return out


def trajectory_at(spec: TrajectorySpec, t):
    """The desired position and its first four time derivatives (15) at time t."""
    zero = 0.0 * t
    if spec.kind == "hover":
        return np.concatenate([spec.center + zero, np.array([zero] * 12)])
    if spec.kind == "function":
        return np.asarray(spec.function(t)).reshape(TRAJECTORY_SIZE)
    p, p1, p2, p3, p4 = _parameter_derivatives(spec, t)
    c0, c1, c2, c3, c4 = _curve_derivatives(spec, p)
    # Faa di Bruno: the derivatives of c(p(t)) up to the fourth
    return np.concatenate([
        c0,
        c1 * p1,
        c2 * (p1 * p1) + c1 * p2,
        c3 * (p1 * p1 * p1) + c2 * (3.0 * p1 * p2) + c1 * p3,
        c4 * (p1 * p1 * p1 * p1) + c3 * (6.0 * p1 * p1 * p2)
        + c2 * (3.0 * p2 * p2 + 4.0 * p1 * p3) + c1 * p4])


def initial_heading(spec: TrajectorySpec, default=(0.0, -1.0, 0.0)):
    """The heading vector v_d = u x e3 (module doc of `cvdrake.controllers.position`) for u
    the first horizontal direction of travel of `spec`; `default` where the trajectory never
    moves horizontally (a hover, a speed of 0, a vertical line): a heading is only defined
    by a horizontal velocity."""
    if spec.kind == "function":
        velocities = [trajectory_at(spec, t)[3:5] for t in np.linspace(0.0, 10.0, 1001)]
    elif spec.kind == "hover" or spec.speed == 0:
        velocities = []
    else:
        velocities = [_curve_derivatives(spec, spec.phase)[1][:2]]
    for v in velocities:
        n = float(np.hypot(v[0], v[1]))
        if n > 1e-9:
            return np.array([v[1] / n, -v[0] / n, 0.0])
    return np.asarray(default, float)


def trajectory_size(spec: TrajectorySpec, duration: float | None = None) -> float:
    """A length scale [m] of the trajectory (for divergence bounds): the radius, the size
    of the figure eight, the distance a line covers in `duration` (at least 1 m), 1 m for a
    hover, the largest distance from the start over `duration` s for a function."""
    if spec.kind == "circle":
        return spec.radius
    if spec.kind == "figure-eight":
        return spec.size
    if spec.kind == "line":
        return max(1.0, spec.speed * (duration or 0.0))
    if spec.kind == "function" and duration:
        p0 = trajectory_at(spec, 0.0)[:3]
        return max(1.0, max(float(np.linalg.norm(trajectory_at(spec, t)[:3] - p0))
                            for t in np.linspace(0.0, duration, 201)))
    return 1.0


def _gerono_lap():
    """Length of one lap of (sin th, sin th cos th), th in [0, 2 pi] (Gauss-Legendre)."""
    nodes, weights = np.polynomial.legendre.leggauss(64)
    total = 0.0
    for k in range(16):
        a, b = 2 * np.pi * k / 16, 2 * np.pi * (k + 1) / 16
        th = 0.5 * (a + b) + 0.5 * (b - a) * nodes
        total += 0.5 * (b - a) * np.sum(weights * np.hypot(np.cos(th), np.cos(2 * th)))
    return float(total)


_GERONO_LAP = _gerono_lap()


def trajectory_numbers(spec: TrajectorySpec) -> np.ndarray:
    """A trajectory's numbers as one vector (12): center [m] (3), radius [m], speed
    [m/s], phase [rad], ramp_time [s], hold_time [s], direction (3; 0 but for a line),
    size [m] (`with_numbers` reads them back)."""
    direction = np.zeros(3) if spec.direction is None else np.asarray(spec.direction, float)
    return np.concatenate([np.asarray(spec.center, float),
                           [spec.radius, spec.speed, spec.phase, spec.ramp_time,
                            spec.hold_time], direction, [spec.size]])


def with_numbers(spec: TrajectorySpec, numbers) -> TrajectorySpec:
    """`spec` with the numbers `numbers` (`trajectory_numbers`' layout, any scalar type).
    Its kind, its function and whether it ramps (ramp_time 0 or not) are its structure:
    they stay `spec`'s."""
    n = list(numbers)
    return dataclasses.replace(
        spec, center=np.array(n[0:3]), radius=n[3], speed=n[4], phase=n[5],
        ramp_time=n[6] if spec.ramp_time > 0 else 0.0, hold_time=n[7],
        direction=None if spec.direction is None else np.array(n[8:11]), size=n[11])


@TemplateSystem.define("PositionTrajectory_", scope=sys.modules[__name__])
def PositionTrajectory_(T):
    class Impl(LeafSystem_[T], _SpecSource):
        """Source of a position reference. Output port ``trajectory`` (15): [chi_d [m],
        its first four time derivatives [m/s, m/s^2, m/s^3, m/s^4]]. Numeric parameter
        0: the trajectory's numbers (`trajectory_numbers`; a `function` trajectory has
        none), read from the Context, so a compiled loop takes them as data."""

        _T = T

        def _construct(self, spec: TrajectorySpec, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._declare_source(spec, TrajectorySpec, trajectory_numbers, "trajectory",
                                 TRAJECTORY_SIZE)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.spec, converter=converter)

        def _calc(self, context, output):
            spec = self._spec_now(context, with_numbers)
            output.SetFromVector(trajectory_at(spec, context.get_time()))

    return Impl


PositionTrajectory = PositionTrajectory_[None]
