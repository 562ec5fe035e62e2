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
first four derivatives (hover, or a horizontal circle at a given speed).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Callable

import numpy as np
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.scalar import Jet, as_vector, cos, sin, value_of
from cvdrake.so3 import check_rotation, exp, vee

__all__ = ["ReferenceSpec", "constant", "sinusoid", "flips", "from_function",
           "reference_at", "AttitudeReference", "AttitudeReference_", "REFERENCE_SIZE",
           "TrajectorySpec", "hover_at", "circle", "trajectory_at", "PositionTrajectory",
           "PositionTrajectory_", "TRAJECTORY_SIZE"]

REFERENCE_SIZE = 15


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


@TemplateSystem.define("AttitudeReference_", scope=sys.modules[__name__])
def AttitudeReference_(T):
    class Impl(LeafSystem_[T]):
        """Source of the exosystem (6.4). Output port ``reference`` (15):
        [R_d row-major (9), Omega_d [rad/s] (3), u_d [rad/s^2] (3)]. No state."""

        def _construct(self, spec: ReferenceSpec, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(spec, ReferenceSpec):
                raise ValueError("AttitudeReference: spec must be a ReferenceSpec")
            self.spec = spec
            self.DeclareVectorOutputPort("reference", REFERENCE_SIZE, self._calc,
                                         prerequisites_of_calc={self.time_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.spec, converter=converter)

        def _calc(self, context, output):
            R, Omega, u = reference_at(self.spec, context.get_time())
            output.SetFromVector(np.concatenate([np.asarray(R).reshape(9),
                                                 as_vector(Omega, 3, "Omega_d"),
                                                 as_vector(u, 3, "u_d")]))

    return Impl


AttitudeReference = AttitudeReference_[None]


# --- position trajectories (the outer loop's reference) -----------------------------------

TRAJECTORY_SIZE = 15


@dataclass(frozen=True)
class TrajectorySpec:
    """A position reference: `kind` "hover" (at `center`) or "circle" (radius `radius` [m]
    about `center` in the horizontal plane, at `speed` [m/s], starting at angle `phase`
    after holding the start point for `hold_time` [s]; the speed then rises from 0 over
    `ramp_time` [s] with a degree-7 smoothstep, whose first three derivatives vanish at both
    ends, so the snap stays bounded)."""

    kind: str
    center: np.ndarray
    radius: float = 1.0
    speed: float = 0.0
    phase: float = 0.0
    ramp_time: float = 0.0
    hold_time: float = 0.0


def hover_at(point) -> TrajectorySpec:
    """Hold the position `point` [m] (z down)."""
    return TrajectorySpec("hover", as_vector(np.asarray(point, float), 3, "hover point"))


def circle(radius: float, speed: float, center=(0.0, 0.0, -1.0), phase: float = 0.0,
           ramp_time: float = 0.0, hold_time: float = 0.0):
    """Horizontal circle of `radius` [m] about `center`, flown at `speed` [m/s] after
    `hold_time` [s] at the start point and a smooth start of `ramp_time` [s] (both 0: at
    full speed from t = 0)."""
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"circle trajectory: radius must be > 0, got {radius}")
    if not np.isfinite(speed):
        raise ValueError(f"circle trajectory: speed must be finite, got {speed}")
    if not (np.isfinite(ramp_time) and ramp_time >= 0):
        raise ValueError(f"circle trajectory: ramp_time must be >= 0, got {ramp_time}")
    if not (np.isfinite(hold_time) and hold_time >= 0):
        raise ValueError(f"circle trajectory: hold_time must be >= 0, got {hold_time}")
    return TrajectorySpec("circle", as_vector(np.asarray(center, float), 3, "circle center"),
                          float(radius), float(speed), float(phase), float(ramp_time),
                          float(hold_time))


def _angle_derivatives(spec, t):
    """theta and its first four derivatives along the (ramped) circle."""
    w, T = spec.speed / spec.radius, spec.ramp_time
    zero = 0.0 * t
    t = t - spec.hold_time
    if value_of(t) < 0:
        return (spec.phase + zero, zero, zero, zero, zero)
    if T > 0 and value_of(t) < T:
        x = t / T  # degree-7 smoothstep s(x) and its integral S(x)
        S = x ** 5 * (7.0 - 14.0 * x + 10.0 * x * x - 2.5 * x ** 3)
        s = x ** 4 * (35.0 - 84.0 * x + 70.0 * x * x - 20.0 * x ** 3)
        s1 = x ** 3 * (140.0 - 420.0 * x + 420.0 * x * x - 140.0 * x ** 3)
        s2 = x * x * (420.0 - 1680.0 * x + 2100.0 * x * x - 840.0 * x ** 3)
        s3 = x * (840.0 - 5040.0 * x + 8400.0 * x * x - 4200.0 * x ** 3)
        return (spec.phase + w * T * S, w * s, w * s1 / T, w * s2 / (T * T),
                w * s3 / (T * T * T))
    return (spec.phase + w * (t - 0.5 * T), w + zero, zero, zero, zero)


def trajectory_at(spec: TrajectorySpec, t):
    """The desired position and its first four time derivatives (15) at time t."""
    zero = 0.0 * t
    if spec.kind == "hover":
        return np.concatenate([spec.center + zero, np.array([zero] * 12)])
    th, t1, t2, t3, t4 = _angle_derivatives(spec, t)
    x, y = spec.radius * cos(th), spec.radius * sin(th)
    # z = r exp(i theta): the k-th derivative is P_k z, P_k complex in theta's derivatives
    factors = [(1.0 + zero, zero), (zero, t1), (-t1 * t1, t2),
               (-3.0 * t1 * t2, t3 - t1 * t1 * t1),
               (t1 * t1 * t1 * t1 - 4.0 * t1 * t3 - 3.0 * t2 * t2, t4 - 6.0 * t1 * t1 * t2)]
    out = []
    for k, (a, b) in enumerate(factors):
        base = spec.center if k == 0 else np.zeros(3)
        out.append(base + np.array([a * x - b * y, a * y + b * x, zero]))
    return np.concatenate(out)


@TemplateSystem.define("PositionTrajectory_", scope=sys.modules[__name__])
def PositionTrajectory_(T):
    class Impl(LeafSystem_[T]):
        """Source of a position reference. Output port ``trajectory`` (15):
        [chi_d [m], chi_d' [m/s], chi_d'' [m/s^2], chi_d''' [m/s^3], chi_d'''' [m/s^4]]."""

        def _construct(self, spec: TrajectorySpec, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(spec, TrajectorySpec):
                raise ValueError("PositionTrajectory: spec must be a TrajectorySpec")
            self.spec = spec
            self.DeclareVectorOutputPort("trajectory", TRAJECTORY_SIZE, self._calc,
                                         prerequisites_of_calc={self.time_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.spec, converter=converter)

        def _calc(self, context, output):
            output.SetFromVector(trajectory_at(self.spec, context.get_time()))

    return Impl


PositionTrajectory = PositionTrajectory_[None]
