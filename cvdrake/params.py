"""Validated parameter sets (SI units unless a field says otherwise).

* `RigidBodyParams()` defaults to the thesis' rigid body of §4.5.
* `QuadrotorParams()` is a Pelican-like quadrotor in which hover is feasible under the pwm cap
  (ERRATA 17-18; the choices are stated in its docstring).
* `UnderwaterParams()`, `TailsitterParams()`: the vehicles of §2.3.3 and §2.3.4 with the
  constants the thesis does not give chosen and stated.
* `CarParams()` is the Chameleon R100 car-like robot of §3.3.1.

Bad values raise `ValueError` naming the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import max as smax
from pydrake.math import sqrt
from pydrake.symbolic import Expression
from pydrake.systems.framework import BasicVector_

__all__ = [
    "RigidBodyParams",
    "QuadrotorParams",
    "UnderwaterParams",
    "TailsitterParams",
    "CarParams",
    "KGF_IN_N",
    "VehicleNumbers",
    "declare_numbers",
    "numbers_in",
]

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


class VehicleNumbers:
    """The numbers of a vehicle's parameter set (its float fields, the body's aside: those
    are the rigid body's own) as one vector, the numeric parameter of the systems that use
    them (`cvdrake.vehicles.systems`, `cvdrake.actuators`), so one symbolic form serves
    every value."""

    @classmethod
    def number_names(cls) -> tuple:
        """The float fields, in `numbers`' order."""
        names = _NUMBER_NAMES.get(cls)
        if names is None:
            names = _NUMBER_NAMES[cls] = tuple(f.name for f in fields(cls)
                                               if f.type in ("float", float))
        return names

    def numbers(self) -> np.ndarray:
        """The float fields as a vector (`number_names`' order)."""
        return np.array([getattr(self, n) for n in self.number_names()], dtype=float)

    def _own_numbers(self) -> np.ndarray:
        """`numbers()`, computed once per set (read-only): what `numbers_in` compares a
        Context's values with at every evaluation."""
        own = self.__dict__.get("_numbers")
        if own is None:
            own = self.numbers()
            own.setflags(write=False)
            object.__setattr__(self, "_numbers", own)
        return own

    def with_numbers(self, values):
        """This set with its numbers replaced by `values` (`numbers`' layout, any scalar
        type: AutoDiffXd, Expression): a view for scalar-generic formulas, not validated
        (the float set it comes from was)."""
        names = self.number_names()
        if len(values) != len(names):
            raise ValueError(f"{type(self).__name__}.with_numbers: {len(names)} numbers "
                             f"({', '.join(names)}), got {len(values)}")
        view = object.__new__(type(self))
        for f in fields(self):
            object.__setattr__(view, f.name, getattr(self, f.name))
        for name, value in zip(names, values):
            object.__setattr__(view, name, value)
        return view


_NUMBER_NAMES: dict = {}  # VehicleNumbers subclass -> its `number_names`


def declare_numbers(system, T, params) -> int | None:
    """Declare the numbers of `params` (a VehicleNumbers set) as a numeric parameter of
    `system` (a LeafSystem_[T]): its index, None for a set without them."""
    if not isinstance(params, VehicleNumbers):
        return None
    return system.DeclareNumericParameter(BasicVector_[T](params.numbers()))


def numbers_in(context, index, params):
    """`params` with the numbers the `context` holds in its numeric parameter `index`
    (`declare_numbers`; None: `params` as it is): `params` itself while they are its own,
    a view (`with_numbers`) otherwise, of floats where they carry no variables or
    derivatives."""
    if index is None:
        return params
    vector = context.get_numeric_parameter(index)
    if isinstance(vector, BasicVector_[float]):  # a view: nothing copied per evaluation
        plain = values = vector.get_value()
    else:
        values = vector.CopyToVector()
        plain = _float_values(values)
    if plain is None:
        return params.with_numbers(values)
    return params if (plain == params._own_numbers()).all() else \
        params.with_numbers(np.array(plain, dtype=float))


def _float_values(values):
    """`values` (AutoDiffXd or Expression entries) as floats where none has a variable or
    a derivative, else None."""
    out = np.empty(len(values))
    for i, v in enumerate(values):
        if isinstance(v, Expression):
            if not v.GetVariables().empty():
                return None
            out[i] = v.Evaluate()
        elif isinstance(v, AutoDiffXd):
            if np.any(v.derivatives()):
                return None
            out[i] = v.value()
        else:
            out[i] = float(v)
    return out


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
        return {f.name: _as_plain(getattr(self, f.name)) for f in fields(self)}

    def scaled(self, mass: float = 1.0, inertia=(1.0, 1.0, 1.0)) -> "RigidBodyParams":
        """This body with the mass times `mass` and the inertia S J S, S = diag(sqrt(
        `inertia`)) (each axis of a diagonal J times its factor); drag and gravity kept: the
        model error of §4.5."""
        root = np.diag(np.sqrt(np.asarray(inertia, float)))
        return replace(self, m=self.m * mass, J=root @ np.asarray(self.J, float) @ root)


@dataclass(frozen=True)
class QuadrotorParams(VehicleNumbers):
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
    * first-order motor time constant 0.02 s (§2.3.2 calls the motors "fast enough");
    * motor speed proportional to pwm, 4.2 rad/s per pwm unit (about 8000 rpm at 200), so
      (2.9) reads `f = a + b (omega / 4.2)^2` in terms of the hall-sensor speed `omega`;
    * `reversible=True`: bidirectional ESCs with symmetric propellers, the rotors running
      both ways: pwm in [-cap, cap] and `f = c pwm |pwm|` with `c = f(cap) / cap^2` (a
      rotor through zero speed gives no force, so (2.9)'s offset goes; the same force at
      the cap). The fault-tolerant law of chapter 5 needs it (`cvdrake.controllers.
      fault_tolerant`).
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
    motor_speed_per_pwm: float = 4.2
    reversible: bool = False

    def __post_init__(self):
        if not isinstance(self.body, RigidBodyParams):
            raise ValueError("QuadrotorParams.body must be a RigidBodyParams")
        for name in ("l", "d", "pwm_offset_kgf", "pwm_gain_kgf", "pwm_max", "pwm_cap",
                     "motor_speed_per_pwm"):
            _positive(self, name)
        _non_negative(self, "motor_time_constant")
        if not isinstance(self.reversible, (bool, np.bool_)):
            raise ValueError(f"QuadrotorParams.reversible must be true or false, got "
                             f"{self.reversible!r}")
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

    @property
    def pwm_floor(self) -> float:
        """The smallest pwm command: 0, or -pwm_cap for reversible rotors."""
        return -self.pwm_cap if self.reversible else 0.0

    def _reversible_gain_kgf(self) -> float:
        return (self.pwm_offset_kgf + self.pwm_gain_kgf * self.pwm_cap ** 2) / self.pwm_cap ** 2

    # implements: (2.9) -- read in kgf, ERRATA 17
    def rotor_force(self, pwm):
        """Rotor force (N) of (2.9) at a pwm value (scalar-generic); reversible rotors:
        c pwm |pwm| (class doc)."""
        if self.reversible:
            return KGF_IN_N * self._reversible_gain_kgf() * pwm * abs(pwm)
        return KGF_IN_N * (self.pwm_offset_kgf + self.pwm_gain_kgf * pwm * pwm)

    # implements: (2.9) -- its inverse
    def pwm_for_force(self, force):
        """Inverse of (2.9): the pwm value giving `force` (N), scalar-generic; forces below
        `rotor_force(0)` map to (almost) 0 (clipped inside the square root). Reversible
        rotors: the signed inverse of c pwm |pwm|."""
        if self.reversible:
            c = KGF_IN_N * self._reversible_gain_kgf()
            return sqrt(smax(force / c, 1e-24)) - sqrt(smax(-force / c, 1e-24))
        q = (force / KGF_IN_N - self.pwm_offset_kgf) / self.pwm_gain_kgf
        return sqrt(smax(q, 1e-12))

    def min_rotor_force(self) -> float:
        """Smallest force (N) of a running rotor: at pwm 0 (at -cap when reversible)."""
        return self.rotor_force(self.pwm_floor)

    def max_rotor_force(self) -> float:
        """Largest rotor force (N), at the pwm cap."""
        return self.rotor_force(self.pwm_cap)

    def hover_rotor_force(self) -> float:
        """Force per rotor (N) that holds the vehicle in hover."""
        return self.body.m * self.body.g / 4.0

    def hover_pwm(self) -> float:
        """pwm value per rotor for hover."""
        return float(self.pwm_for_force(self.hover_rotor_force()))


@dataclass(frozen=True)
class UnderwaterParams(VehicleNumbers):
    """An underwater vehicle (§2.3.3) with its long axis along b3 (thrust `u_t`, propeller
    at the tail) and a rudder (`tau_x`) and stern plane (`tau_y`); no yaw torque (ERRATA 20).

    Fin torque: `tau = 1/2 x rho c_L S delta v^2` with the effective speed over the fin
    `v^2 = v_axial^2 + 2 u_t / (rho A_prop)` (free stream along b3 plus the propeller
    slipstream of momentum theory, the model the tailsitter's flaps use in (2.11)).
    Chosen constants (SandShark-class, the thesis gives none): m = 5 kg, J = diag(0.15, 0.15,
    0.009) kg m^2, rho = 1025 kg/m^3, c_L = 3 /rad, x_R = x_S = 0.3 m, S_R = S_S = 0.004 m^2,
    A_prop = 0.005 m^2, fins limited to +-25 deg. Buoyancy is not modelled (as in the
    thesis): hover means thrust equal to weight.
    """

    body: RigidBodyParams = field(
        default_factory=lambda: RigidBodyParams(m=5.0, J=np.diag([0.15, 0.15, 0.009]), g=9.8)
    )
    rho: float = 1025.0
    lift_slope: float = 3.0
    rudder_arm: float = 0.3
    rudder_area: float = 0.004
    stern_arm: float = 0.3
    stern_area: float = 0.004
    prop_disk_area: float = 0.005
    max_fin_deg: float = 25.0
    max_thrust: float = 150.0

    def __post_init__(self):
        if not isinstance(self.body, RigidBodyParams):
            raise ValueError("UnderwaterParams.body must be a RigidBodyParams")
        for name in ("rho", "lift_slope", "rudder_arm", "rudder_area", "stern_arm",
                     "stern_area", "prop_disk_area", "max_fin_deg", "max_thrust"):
            _positive(self, name)
        if self.max_fin_deg >= 90:
            raise ValueError(f"UnderwaterParams.max_fin_deg must be below 90, got "
                             f"{self.max_fin_deg}")


@dataclass(frozen=True)
class TailsitterParams(VehicleNumbers):
    """A flying-wing tailsitter (§2.3.4): two rotors (forces f_r, f_l along b3) and two
    flaps in their slipstream (angles delta_r, delta_l), model (2.10)-(2.14) with ERRATA 10.

    Chosen constants (the thesis cites [60] for them and gives none): m = 0.5 kg,
    J = diag(0.003, 0.0015, 0.004) kg m^2, air density 1.225 kg/m^3, propeller disk area
    0.0127 m^2 (5-inch props), rotor lever arm l = 0.12 m, torque-to-thrust ratio
    kappa = 0.01 m, wing constants k_x = 0, k_y = -2e-4, k_z = 5e-5 and flap constants
    p_x = 3e-4, p_z = 1.5e-4 N m s^2/m^2 (per rad for p), flaps limited to +-30 deg, rotor
    forces to [0, 5] N.
    """

    body: RigidBodyParams = field(
        default_factory=lambda: RigidBodyParams(m=0.5, J=np.diag([0.003, 0.0015, 0.004]),
                                                g=9.8)
    )
    rho: float = 1.225
    prop_disk_area: float = 0.0127
    l: float = 0.12
    kappa: float = 0.01
    k_x: float = 0.0
    k_y: float = -2e-4
    k_z: float = 5e-5
    p_x: float = 3e-4
    p_z: float = 1.5e-4
    max_flap_deg: float = 30.0
    max_rotor_force: float = 5.0

    def __post_init__(self):
        if not isinstance(self.body, RigidBodyParams):
            raise ValueError("TailsitterParams.body must be a RigidBodyParams")
        for name in ("rho", "prop_disk_area", "l", "kappa", "p_x", "p_z", "max_flap_deg",
                     "max_rotor_force"):
            _positive(self, name)
        for name in ("k_x", "k_y", "k_z"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"TailsitterParams.{name} must be a finite number, got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.max_flap_deg >= 90:
            raise ValueError(f"TailsitterParams.max_flap_deg must be below 90, got "
                             f"{self.max_flap_deg}")
        if abs(self.k_y * self.slipstream_gain() - self.l) < 1e-9:
            raise ValueError("TailsitterParams: k_y * 2/(rho A) equals l, so differential "
                             "thrust produces no pitch torque")
        if 2 * self.max_rotor_force <= self.body.m * self.body.g:
            raise ValueError("TailsitterParams: the two rotors cannot carry the weight")

    def slipstream_gain(self) -> float:
        """`2 / (rho A)`: squared slipstream speed per newton of rotor force ((m/s)^2/N)."""
        return 2.0 / (self.rho * self.prop_disk_area)


@dataclass(frozen=True)
class CarParams(VehicleNumbers):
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


def _as_plain(v):
    return v.tolist() if isinstance(v, np.ndarray) else v
