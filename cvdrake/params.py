"""Validated parameter sets (SI units unless a field says otherwise).

* `RigidBodyParams()` defaults to the thesis' rigid body of §4.5.
* `QuadrotorParams()` is a Pelican-like quadrotor in which hover is feasible under the pwm cap
  (ERRATA 17-18; the choices are stated in its docstring).
* `CarParams()` is the Chameleon R100 car-like robot of §3.3.1.

Bad values raise `ValueError` naming the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

__all__ = ["RigidBodyParams", "QuadrotorParams", "CarParams", "KGF_IN_N"]

KGF_IN_N = 9.80665  # one kilogram-force in newtons


def _positive(obj, name: str):
    v = getattr(obj, name)
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v <= 0:
        raise ValueError(f"{type(obj).__name__}.{name} must be a positive finite number, got {v!r}")
    object.__setattr__(obj, name, float(v))


def _non_negative(obj, name: str):
    v = getattr(obj, name)
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v < 0:
        raise ValueError(
            f"{type(obj).__name__}.{name} must be a non-negative finite number, got {v!r}"
        )
    object.__setattr__(obj, name, float(v))


def _inertia(obj, name: str):
    try:
        J = np.array(getattr(obj, name), dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{type(obj).__name__}.{name} must be a 3x3 matrix of numbers") from None
    if J.shape == (3,):
        J = np.diag(J)
    if J.shape != (3, 3):
        raise ValueError(
            f"{type(obj).__name__}.{name} must be 3x3 (or its diagonal), got shape {J.shape}"
        )
    if not np.all(np.isfinite(J)):
        raise ValueError(f"{type(obj).__name__}.{name} has non-finite entries")
    if not np.allclose(J, J.T, rtol=0, atol=1e-12 * max(1.0, np.abs(J).max())):
        raise ValueError(f"{type(obj).__name__}.{name} must be symmetric")
    eig = np.linalg.eigvalsh(J)
    if eig[0] <= 0:
        raise ValueError(
            f"{type(obj).__name__}.{name} must be positive definite (eigenvalues {eig})"
        )
    if eig[0] + eig[1] < eig[2] * (1 - 1e-9):
        raise ValueError(
            f"{type(obj).__name__}.{name} is not a physical inertia: principal moments {eig} "
            "violate the triangle inequality J1 + J2 >= J3"
        )
    J.setflags(write=False)
    object.__setattr__(obj, name, J)


@dataclass(frozen=True)
class RigidBodyParams:
    """Mass `m` (kg), inertia `J` (kg m^2, body frame, symmetric positive definite; a
    3-vector is its diagonal), gravity `g` (m/s^2), linear drag `k_t` (N s/m) and
    rotational drag `k_r` (N m s/rad) as in (5.2). Defaults: the rigid body of §4.5."""

    m: float = 4.493
    J: np.ndarray = field(default_factory=lambda: np.diag([0.177, 0.177, 0.344]))
    g: float = 9.8
    k_t: float = 0.0
    k_r: float = 0.0

    def __post_init__(self):
        _positive(self, "m")
        _inertia(self, "J")
        _positive(self, "g")
        _non_negative(self, "k_t")
        _non_negative(self, "k_r")

    def as_dict(self) -> dict:
        """Plain-Python form (for configs and JSON)."""
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}


@dataclass(frozen=True)
class QuadrotorParams:
    """A Pelican-like quadrotor, rotors in the plus layout of (2.8).

    Choices the thesis leaves open or gets inconsistent (ERRATA 17-18), stated here:

    * the pwm map (2.9) `f = a + b pwm^2` is read in kilogram-force (the scale experiment
      of §2.3.2 weighs), so one rotor gives 0.825 kgf = 8.09 N at the cap of 160;
    * the vehicle is lighter than the 4.493 kg of §4.5: `m = 1.65 kg`, the Pelican's
      take-off mass without payload, so hover needs 0.41 kgf per rotor (pwm ~109 of 160,
      half of the capped thrust; thrust-to-weight 2.0);
    * inertia `diag(0.0347, 0.0347, 0.0605)` kg m^2: Pelican-class roll/pitch inertia, and
      a yaw inertia below Jx + Jy as a flat mass distribution requires;
    * arm length `l = 0.21 m` (651 mm frame with 10-inch propellers) and drag/thrust
      ratio `d = 0.016 m` (yaw torque per newton of rotor thrust, typical of 10-inch props);
    * first-order motor time constant 0.02 s (§2.3.2 calls the motors "fast enough").
    """

    body: RigidBodyParams = field(
        default_factory=lambda: RigidBodyParams(
            m=1.65, J=np.diag([0.0347, 0.0347, 0.0605]), g=9.8
        )
    )
    l: float = 0.21
    d: float = 0.016
    pwm_offset_kgf: float = 0.053
    pwm_gain_kgf: float = 3.0153e-5
    pwm_max: float = 200.0
    pwm_cap: float = 160.0
    motor_time_constant: float = 0.02

    def __post_init__(self):
        if not isinstance(self.body, RigidBodyParams):
            raise ValueError("QuadrotorParams.body must be a RigidBodyParams")
        for name in ("l", "d", "pwm_offset_kgf", "pwm_gain_kgf", "pwm_max", "pwm_cap"):
            _positive(self, name)
        _non_negative(self, "motor_time_constant")
        if self.pwm_cap > self.pwm_max:
            raise ValueError(
                f"QuadrotorParams.pwm_cap ({self.pwm_cap}) exceeds pwm_max ({self.pwm_max})"
            )
        hover = self.hover_rotor_force()
        if hover >= self.max_rotor_force():
            raise ValueError(
                f"QuadrotorParams: hover needs {hover:.3f} N per rotor but the pwm cap "
                f"{self.pwm_cap} gives only {self.max_rotor_force():.3f} N"
            )

    def rotor_force(self, pwm: float) -> float:
        """Rotor force (N) of (2.9) at a pwm value."""
        return KGF_IN_N * (self.pwm_offset_kgf + self.pwm_gain_kgf * pwm * pwm)

    def max_rotor_force(self) -> float:
        """Largest rotor force (N), at the pwm cap."""
        return self.rotor_force(self.pwm_cap)

    def hover_rotor_force(self) -> float:
        """Force per rotor (N) that holds the vehicle in hover."""
        return self.body.m * self.body.g / 4.0

    def hover_pwm(self) -> float:
        """pwm value per rotor for hover."""
        f_kgf = self.hover_rotor_force() / KGF_IN_N
        return math.sqrt((f_kgf - self.pwm_offset_kgf) / self.pwm_gain_kgf)


@dataclass(frozen=True)
class CarParams:
    """The Chameleon R100 car-like robot (§3.3.1): wheelbase `l` (m) and steering limit
    (deg). The thesis gives the 30 cm chassis but not the wheelbase: 0.2 m is chosen."""

    l: float = 0.2
    max_steering_deg: float = 27.0

    def __post_init__(self):
        _positive(self, "l")
        _positive(self, "max_steering_deg")
        if self.max_steering_deg >= 90:
            raise ValueError(
                f"CarParams.max_steering_deg must be below 90, got {self.max_steering_deg}"
            )


def _plain(v):
    return v.tolist() if isinstance(v, np.ndarray) else v
