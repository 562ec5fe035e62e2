"""The vehicles of the class C_V (§2.3): input maps M_i: U_i -> U_RB and allocations.

Each vehicle model is a plain object with scalar-generic methods (float, AutoDiffXd,
Expression):

* `map(u, x)`: vehicle inputs `u` -> U_RB = (u_t, tau) for the rigid body, given the rigid
  body state `x` (18) for the vehicles whose map depends on the airspeed or water speed;
* `allocate(u_rb, x)`: the inverse, U_RB -> `u` (exact where U_RB is reachable, no clipping);
* `clip(u)`: `u` held inside the actuator limits `lower`, `upper`;
* `allocation(u_rb, x)`: float only, the clipped inputs with the U_RB they really produce
  and a list of what was infeasible (an `AllocationResult`), so nothing is hidden;
* `with_params(params)`: the same model on another parameter set, whose numbers may be of
  any scalar type (`cvdrake.params.VehicleNumbers.with_numbers`): the systems built on a
  model take its numbers from their Context.

Which U_RB each vehicle reaches (stated per class and tested):
satellite and quadrotor all of R^4 (inside the actuator limits); the quadrotor with a failed
rotor a 3-dimensional subspace; the underwater vehicle `tau_z = 0` only; the tailsitter all of
R^4 while both rotors push (f > 0) and the flaps stay inside their limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import max as smax
from pydrake.math import min as smin

from cvdrake.params import QuadrotorParams, RigidBodyParams, TailsitterParams, UnderwaterParams
from cvdrake.plants.rigid_body import RIGID_BODY_STATE
from cvdrake.scalar import as_vector, value_of
from cvdrake.vehicles.registry import VehicleSpec, register_vehicle

__all__ = [
    "AllocationResult",
    "VehicleModel",
    "Satellite",
    "Quadrotor",
    "FailedRotorQuadrotor",
    "Underwater",
    "Tailsitter",
    "quadrotor_matrix",
    "quadrotor_matrix_inverse",
]


@dataclass(frozen=True)
class AllocationResult:
    """Outcome of allocating a U_RB request: `inputs` (clipped to the limits), `achieved`
    (the U_RB those inputs produce), `feasible` and the `violations` found (one line each)."""

    inputs: np.ndarray
    achieved: np.ndarray
    feasible: bool
    violations: tuple


class VehicleModel:
    """Common part of the vehicle models; subclasses define `map` and `allocate` and
    describe themselves:

    * `name`, `params_class` (the parameter set the constructor takes first: `model(params,
      **options)`), `actuator_chain` (the stages from a U_RB command to the body, in
      order), `reachable` (which U_RB its inputs produce), `hover_notes` (one line on its
      open-loop hover);
    * how a vehicle block wires it: `has_rotor_motors` (the allocation drives the
      quadrotor's pwm map and motors, `cvdrake.actuators.QuadrotorActuators`; the motors'
      saturation holds the limits, so the allocation is not clipped),
      `allocation_outside_core` (the allocation runs once per command sample, outside the
      continuous core), `priority_mixer` (the model has an attitude-priority `mix`),
      `failed_rotor` (a rotor missing from the start, 1..4, or None);
    * how a replay draws it: `drawing` (a shape of `cvdrake.diagrams.scene.VEHICLE_KINDS`,
      "rigid-body" by default: a box of its inertia).
    """

    name: str = ""
    params_class: type = RigidBodyParams
    actuator_chain: tuple = ()
    reachable: str = ""
    hover_notes: str = ""
    input_names: tuple = ()
    input_units: tuple = ()
    needs_state: bool = False
    has_rotor_motors: bool = False
    allocation_outside_core: bool = False
    failed_rotor = None
    drawing: str = "rigid-body"
    body: RigidBodyParams
    params: object
    options: dict = {}  # the constructor's keywords after `params`

    def with_params(self, params) -> "VehicleModel":
        """This model on the parameter set `params` (`params_class`; its numbers of any
        scalar type), its options kept."""
        return type(self)(params, **self.options)

    @property
    def priority_mixer(self) -> bool:
        """Whether the model has an attitude-priority mixer (`mix`)."""
        return callable(getattr(self, "mix", None))

    @property
    def num_inputs(self) -> int:
        """The number of inputs u (the length of `input_names`)."""
        return len(self.input_names)

    def map(self, u, x=None):
        """U_RB = M_i(u, x) = (u_t [N], tau [N m]): what the inputs `u` (in `input_units`)
        give at the state `x` (any scalar type; `x` only where `needs_state`)."""
        raise NotImplementedError(f"{type(self).__name__} defines no input map")

    def allocate(self, u_rb, x=None):
        """The inputs u that give U_RB = `u_rb` = (u_t [N], tau [N m]) at the state `x`
        (the inverse of `map` where it has one; unclipped, any scalar type)."""
        raise NotImplementedError(f"{type(self).__name__} defines no allocation")

    def clip(self, u):
        """`u` held inside [lower, upper] (scalar-generic)."""
        return np.array([smin(smax(u[i], self.lower[i]), self.upper[i])
                         if _limit(self.lower[i]) or _limit(self.upper[i]) else u[i]
                         for i in range(self.num_inputs)])

    def unreachable(self, u_rb, x=None) -> list:
        """Lines describing the parts of `u_rb` no input can produce (float)."""
        return []

    def allocation(self, u_rb, x=None) -> AllocationResult:
        """Allocate `u_rb`, clip to the limits and report what could not be met."""
        u_rb = np.asarray(value_of(as_vector(u_rb, 4, "thrust_torque")), dtype=float)
        x = None if x is None else np.asarray(value_of(x), dtype=float)
        raw = np.asarray(value_of(self.allocate(u_rb, x)), dtype=float)
        violations = list(self.unreachable(u_rb, x))
        for i, name in enumerate(self.input_names):
            unit = self.input_units[i]
            if raw[i] < self.lower[i] - 1e-12 or raw[i] > self.upper[i] + 1e-12:
                violations.append(
                    f"{self.name}: {name} = {_show(raw[i], unit)} outside "
                    f"[{_show(self.lower[i], unit)}, {_show(self.upper[i], unit)}]")
            if not np.isfinite(raw[i]):
                violations.append(f"{self.name}: {name} is not finite (no control authority)")
        raw = np.where(np.isfinite(raw), raw, 0.0)
        inputs = np.clip(raw, self.lower, self.upper)
        achieved = np.asarray(value_of(self.map(inputs, x)), dtype=float)
        return AllocationResult(inputs, achieved, not violations, tuple(violations))


def _limit(bound) -> bool:
    """Whether an actuator bound limits: a finite number, or a parameter's formula."""
    return not isinstance(bound, float) or math.isfinite(bound)


def _degrees(angle):
    """`angle` [deg] in rad, scalar-generic."""
    return angle * (math.pi / 180.0)


def _inverse3(A) -> np.ndarray:
    """The inverse of the 3x3 `A` by its adjugate (scalar-generic)."""
    a = [[A[i][j] for j in range(3)] for i in range(3)]
    cof = np.array([[a[(i + 1) % 3][(j + 1) % 3] * a[(i + 2) % 3][(j + 2) % 3]
                     - a[(i + 1) % 3][(j + 2) % 3] * a[(i + 2) % 3][(j + 1) % 3]
                     for j in range(3)] for i in range(3)])
    det = sum(a[0][j] * cof[0][j] for j in range(3))
    return cof.T / det


def _show(value, unit) -> str:
    if unit == "rad":
        return f"{np.degrees(value):.4g} deg"
    return f"{value:.4g} {unit}".strip()


class Satellite(VehicleModel):
    """Satellite (§2.3.1): U_S = (u_th, tau_x, tau_y, tau_z) = U_RB, N_S = I."""

    name = "satellite"
    drawing = "satellite"
    params_class = RigidBodyParams
    actuator_chain = ("thruster and reaction torques: U_RB applied directly",)
    reachable = "all of U_RB = R^4 inside the thrust and torque limits"
    hover_notes = "satellite with a thruster along b3"
    input_names = ("u_th", "tau_x", "tau_y", "tau_z")
    input_units = ("N", "N m", "N m", "N m")

    def __init__(self, body: RigidBodyParams | None = None, *, max_thrust=np.inf,
                 max_torque=np.inf):
        self.body = body or RigidBodyParams()
        self.params = self.body
        self.options = {"max_thrust": max_thrust, "max_torque": max_torque}
        self.lower = np.array([0.0, -max_torque, -max_torque, -max_torque])
        self.upper = np.array([max_thrust, max_torque, max_torque, max_torque])

    def map(self, u, x=None):
        return as_vector(u, 4, "satellite input")

    def allocate(self, u_rb, x=None):
        return as_vector(u_rb, 4, "thrust_torque")


# implements: (2.8) -- N_Q
def quadrotor_matrix(l: float, d: float) -> np.ndarray:
    """N_Q of (2.8): U_RB = N_Q (f1, f2, f3, f4)."""
    return np.array([[1.0, 1.0, 1.0, 1.0], [0.0, -l, 0.0, l], [-l, 0.0, l, 0.0],
                     [d, -d, d, -d]])


def quadrotor_matrix_inverse(l, d) -> np.ndarray:
    """N_Q^-1 in closed form (scalar-generic): f_i = u_t / 4 -+ tau / (2 l) +- tau_z / (4 d)."""
    a, b, c = 0.25, 0.5 / l, 0.25 / d
    return np.array([[a, 0.0, -b, c], [a, -b, 0.0, -c], [a, 0.0, b, c], [a, b, 0.0, -c]])


class Quadrotor(VehicleModel):
    """Quadrotor (§2.3.2): U_Q = rotor forces (f1..f4) [N], U_RB = N_Q U_Q (2.8), allocation
    N_Q^-1 (`allocate`), or with attitude priority inside the limits (`mix`). Limits: the
    forces of the pwm floor (0, or -cap for reversible rotors) and of the pwm cap (the
    actuator chain enforces them through the pwm saturation)."""

    name = "quadrotor"
    drawing = "quadrotor"
    params_class = QuadrotorParams
    actuator_chain = ("allocation with attitude-priority mixer (U_RB -> rotor forces)",
                      "pwm map, inverse of (2.9), saturated to [pwm_floor, pwm_cap]",
                      "first-order motors (speed)", "rotor forces (2.9)", "N_Q (2.8)")
    reachable = ("all of U_RB = R^4 while every rotor force stays between its pwm-floor "
                 "and pwm-cap values")
    hover_notes = "Pelican-like quadrotor through pwm map, motors and saturation"
    input_names = ("f1", "f2", "f3", "f4")
    input_units = ("N", "N", "N", "N")
    has_rotor_motors = True
    allocation_outside_core = True

    def __init__(self, params: QuadrotorParams | None = None):
        self.params = params or QuadrotorParams()
        self.body = self.params.body
        self.N = quadrotor_matrix(self.params.l, self.params.d)
        self.N_inv = quadrotor_matrix_inverse(self.params.l, self.params.d)
        self.lower = np.full(4, self.params.min_rotor_force())
        self.upper = np.full(4, self.params.max_rotor_force())

    def map(self, u, x=None):
        return self.N @ as_vector(u, 4, "rotor forces")

    def allocate(self, u_rb, x=None):
        return self.N_inv @ as_vector(u_rb, 4, "thrust_torque")

    def rotor_selector(self) -> np.ndarray:
        """(4, num_inputs) 0/1 matrix: the motor each input commands."""
        return np.eye(4)

    def rotor_map_model(self) -> "Quadrotor":
        """The model mapping the four motors' forces to U_RB."""
        return self

    def mix(self, u_rb, x=None):
        """Rotor forces with attitude priority (scalar-generic): the torque part
        `N^-1 (0, tau)` is scaled down only if its spread exceeds the force range, then the
        collective force is moved as little as possible so every rotor stays inside
        [lower, upper]. Torques are met exactly whenever their spread fits; the thrust gives
        way first (what keeps a saturated quadrotor controllable)."""
        u_rb = as_vector(u_rb, 4, "thrust_torque")
        zero = 0.0 * u_rb[0]
        f_tau = self.N_inv @ np.array([zero, u_rb[1], u_rb[2], u_rb[3]])
        lo, hi = self.lower[0], self.upper[0]
        top = smax(smax(f_tau[0], f_tau[1]), smax(f_tau[2], f_tau[3]))
        bottom = smin(smin(f_tau[0], f_tau[1]), smin(f_tau[2], f_tau[3]))
        k = smin(1.0 + zero, (hi - lo) / smax(top - bottom, 1e-12))
        collective = smin(smax(0.25 * u_rb[0], lo - k * bottom), hi - k * top)
        return np.array([collective + k * f_tau[i] for i in range(4)])


_AXES = {"tau_x": 1, "tau_y": 2, "tau_z": 3}


# implements: (5.1) -- N_Q without rotor 2, ERRATA 6
class FailedRotorQuadrotor(VehicleModel):
    """Quadrotor with rotor `failed` (1..4) off (5.1): three inputs, the forces of the
    working rotors, and U_RB = N_3 U with N_3 the columns of N_Q that remain.

    Reachable U_RB: exactly those for which the 4-rotor allocation gives the failed rotor no
    force, `row_failed(N_Q^-1) U_RB = 0` — a 3-dimensional subspace. For rotor 2 (the
    thesis' case) that is `tau_z = d (u_t - 2 tau_x / l)`, i.e. `tau_x = (l/2)(u_t - tau_z/d)`
    (ERRATA 6). The allocation meets u_t and two torques exactly and lets `free_axis`
    (default `tau_z`: the vehicle keeps level and spins about b3) take the value the
    subspace implies; the thesis' controller of chapter 5 uses `free_axis = "tau_x"`.
    """

    name = "quadrotor-3rotor"
    drawing = "quadrotor"
    params_class = QuadrotorParams
    actuator_chain = ("allocation on the three working rotors (u_t and two torques exact)",
                      "pwm map, inverse of (2.9), saturated to [pwm_floor, pwm_cap]",
                      "first-order motors (speed)", "rotor forces (2.9)",
                      "N_Q (2.8) with the failed rotor's force 0")
    reachable = ("a 3-dimensional subspace: row_failed(N_Q^-1) U_RB = 0; the free axis "
                 "follows it")
    hover_notes = "quadrotor with rotor 2 failed: U_RB off the reachable set, it drifts"
    input_units = ("N", "N", "N")
    has_rotor_motors = True
    allocation_outside_core = True

    def __init__(self, params: QuadrotorParams | None = None, *, failed: int = 2,
                 free_axis: str = "tau_z"):
        if failed not in (1, 2, 3, 4):
            raise ValueError(f"FailedRotorQuadrotor: failed rotor must be 1..4, got {failed!r}")
        if free_axis not in _AXES:
            raise ValueError(f"FailedRotorQuadrotor: free_axis must be one of "
                             f"{', '.join(_AXES)}, got {free_axis!r}")
        self.params = params or QuadrotorParams()
        self.body = self.params.body
        self.options = {"failed": failed, "free_axis": free_axis}
        self.failed = failed
        self.failed_rotor = failed
        self.free_axis = free_axis
        self.working = [i for i in range(4) if i != failed - 1]
        self.input_names = tuple(f"f{i + 1}" for i in self.working)
        l, d = self.params.l, self.params.d
        self.N = quadrotor_matrix(l, d)[:, self.working]
        self.reachability_row = quadrotor_matrix_inverse(l, d)[failed - 1]
        self.rows = [r for r in range(4) if r != _AXES[free_axis]]
        sub = self.N[self.rows]
        # which axis can be free is structure: the numbers (l, d > 0) do not change it
        if sub.dtype != object and abs(np.linalg.det(sub)) < 1e-12:
            raise ValueError(
                f"FailedRotorQuadrotor: with rotor {failed} failed, {free_axis} cannot be the "
                f"free axis (the other three components do not determine the forces)")
        self.sub_inv = _inverse3(sub)
        self.lower = np.full(3, self.params.min_rotor_force())
        self.upper = np.full(3, self.params.max_rotor_force())

    def map(self, u, x=None):
        return self.N @ as_vector(u, 3, "rotor forces")

    def rotor_selector(self) -> np.ndarray:
        """(4, 3) 0/1 matrix: the motor each working rotor's input commands."""
        return np.eye(4)[:, self.working]

    def rotor_map_model(self) -> Quadrotor:
        """The model mapping the four motors' forces (the failed one's 0) to U_RB."""
        return Quadrotor(self.params)

    def allocate(self, u_rb, x=None):
        u_rb = as_vector(u_rb, 4, "thrust_torque")
        return self.sub_inv @ np.array([u_rb[r] for r in self.rows])

    def reachability_residual(self, u_rb):
        """`row_failed(N_Q^-1) U_RB`: zero exactly on the reachable subspace."""
        return self.reachability_row @ as_vector(u_rb, 4, "thrust_torque")

    def unreachable(self, u_rb, x=None):
        residual = float(self.reachability_residual(u_rb))
        if abs(residual) > 1e-9 * max(1.0, np.abs(u_rb).max()):
            return [f"{self.name}: U_RB is off the reachable subspace of rotor {self.failed} "
                    f"failed (residual {residual:.4g} N); {self.free_axis} follows it"]
        return []


def _body_velocity(x):
    """Body-frame velocity R^T v of an 18-state."""
    R = np.array(x[RIGID_BODY_STATE["R"]]).reshape(3, 3)
    return R.T @ np.array(x[RIGID_BODY_STATE["v"]])


class Underwater(VehicleModel):
    """Underwater vehicle (§2.3.3): U_UW = (u_thrust [N], delta_R [rad] rudder, delta_S [rad]
    stern), `tau_x = 1/2 x_R rho c_L S_R delta_R v^2`, `tau_y` alike, `tau_z = 0` (rank 3,
    ERRATA 20): no input produces a yaw torque. `v^2` is the free stream along b3 plus the
    propeller slipstream (see UnderwaterParams), so the map depends on the state."""

    name = "underwater"
    drawing = "underwater"
    params_class = UnderwaterParams
    actuator_chain = ("allocation (U_RB -> thrust, rudder, stern), clipped to the limits",
                      "propeller thrust along b3",
                      "rudder and stern fins in the free stream and propeller slipstream")
    reachable = "tau_z = 0 only (no yaw torque); roll/pitch torque only with water flow"
    hover_notes = "underwater vehicle, rudder and stern in the propeller slipstream"
    input_names = ("u_thrust", "delta_R", "delta_S")
    input_units = ("N", "rad", "rad")
    needs_state = True

    def __init__(self, params: UnderwaterParams | None = None):
        self.params = params or UnderwaterParams()
        self.body = self.params.body
        fin = _degrees(self.params.max_fin_deg)
        self.lower = np.array([0.0, -fin, -fin])
        self.upper = np.array([self.params.max_thrust, fin, fin])

    def fin_gains(self, u_thrust, x):
        """(g_R, g_S): torque per radian of rudder and stern [N m/rad]."""
        p = self.params
        v_axial = _body_velocity(x)[2]
        v2 = v_axial * v_axial + 2.0 * smax(u_thrust, 0.0) / (p.rho * p.prop_disk_area)
        return (0.5 * p.rudder_arm * p.rho * p.lift_slope * p.rudder_area * v2,
                0.5 * p.stern_arm * p.rho * p.lift_slope * p.stern_area * v2)

    def map(self, u, x):
        u = as_vector(u, 3, "underwater input")
        g_r, g_s = self.fin_gains(u[0], x)
        return np.array([u[0], g_r * u[1], g_s * u[2], 0.0 * u[0]])

    def allocate(self, u_rb, x):
        u_rb = as_vector(u_rb, 4, "thrust_torque")
        g_r, g_s = self.fin_gains(u_rb[0], x)
        return np.array([u_rb[0], u_rb[1] / smax(g_r, 1e-12), u_rb[2] / smax(g_s, 1e-12)])

    def unreachable(self, u_rb, x=None):
        out = []
        if abs(u_rb[3]) > 1e-12:
            out.append(f"{self.name}: tau_z = {u_rb[3]:.4g} N m requested, but the vehicle "
                       "has no yaw torque (tau_z = 0)")
        g_r, g_s = self.fin_gains(u_rb[0], x)
        if (abs(u_rb[1]) > 1e-12 or abs(u_rb[2]) > 1e-12) and min(g_r, g_s) < 1e-9:
            out.append(f"{self.name}: no water flow over the fins, no roll/pitch torque")
        return out

    def allocation(self, u_rb, x=None):
        if x is None:
            raise ValueError("underwater allocation needs the rigid body state x (speed)")
        return super().allocation(u_rb, x)


class Tailsitter(VehicleModel):
    """Flying-wing tailsitter (§2.3.4): U_T = (f_r, f_l [N], delta_r, delta_l [rad]),
    U_RB by (2.11)-(2.14) with ERRATA 10 (the right flap terms use delta_r):

        v_s^2 = 2 f_s / (rho A) + e,  e = v_by^2 + max(0, v_bz)^2 (0 with zero free stream)
        u_t   = f_l + f_r
        tau_x = (k_x + p_x delta_l) v_l^2 + (k_x + p_x delta_r) v_r^2
        tau_y = k_y (v_l^2 - v_r^2) + l (f_r - f_l)
        tau_z = (k_z + p_z delta_l) v_l^2 - (k_z + p_z delta_r) v_r^2 + kappa (f_r - f_l)

    Allocation in closed form: f_l - f_r from tau_y, the forces from u_t, then
    delta_s v_s^2 from tau_x and tau_z. `free_stream=True` uses the body velocity of the
    state for e; the default is the thesis' zero free-stream velocity.
    """

    name = "tailsitter"
    drawing = "tailsitter"
    params_class = TailsitterParams
    actuator_chain = ("allocation in closed form (U_RB -> rotor forces, flap angles), clipped",
                      "two rotors along b3", "two flaps in the rotors' slipstream (2.11)-(2.14)")
    reachable = "all of U_RB = R^4 while both rotors push (f > 0) and the flaps stay inside "\
        "their limits"
    hover_notes = "flying-wing tailsitter, zero free-stream velocity"
    input_names = ("f_r", "f_l", "delta_r", "delta_l")
    input_units = ("N", "N", "rad", "rad")

    def __init__(self, params: TailsitterParams | None = None, *, free_stream: bool = False):
        self.params = params or TailsitterParams()
        self.body = self.params.body
        self.free_stream = bool(free_stream)
        self.options = {"free_stream": self.free_stream}
        self.needs_state = self.free_stream
        flap = _degrees(self.params.max_flap_deg)
        self.lower = np.array([0.0, 0.0, -flap, -flap])
        self.upper = np.array([self.params.max_rotor_force, self.params.max_rotor_force,
                               flap, flap])

    def _free_stream_term(self, x, like):
        if not self.free_stream:
            return 0.0 * like
        vb = _body_velocity(x)
        return vb[1] * vb[1] + smax(vb[2], 0.0) ** 2

    # implements: (2.10)-(2.14) -- right flap uses delta_r, ERRATA 10
    def map(self, u, x=None):
        """U_RB = (u_t, tau) of the input (f_r, f_l [N], delta_r, delta_l [rad]) by
        (2.11)-(2.14) (the class doc), at the state `x` with free stream."""
        p = self.params
        f_r, f_l, d_r, d_l = as_vector(u, 4, "tailsitter input")
        c = p.slipstream_gain()
        e = self._free_stream_term(x, f_r)
        v_l2, v_r2 = c * f_l + e, c * f_r + e
        return np.array([
            f_l + f_r,
            (p.k_x + p.p_x * d_l) * v_l2 + (p.k_x + p.p_x * d_r) * v_r2,
            p.k_y * (v_l2 - v_r2) + p.l * (f_r - f_l),
            (p.k_z + p.p_z * d_l) * v_l2 - (p.k_z + p.p_z * d_r) * v_r2 + p.kappa * (f_r - f_l),
        ])

    def allocate(self, u_rb, x=None):
        p = self.params
        u_t, tau_x, tau_y, tau_z = as_vector(u_rb, 4, "thrust_torque")
        c = p.slipstream_gain()
        e = self._free_stream_term(x, u_t)
        delta_f = tau_y / (p.k_y * c - p.l)  # f_l - f_r
        f_l, f_r = 0.5 * (u_t + delta_f), 0.5 * (u_t - delta_f)
        v_l2, v_r2 = c * f_l + e, c * f_r + e
        s = (tau_x - p.k_x * (v_l2 + v_r2)) / p.p_x  # delta_l v_l^2 + delta_r v_r^2
        t = (tau_z - p.k_z * (v_l2 - v_r2) + p.kappa * delta_f) / p.p_z  # difference
        return np.array([f_r, f_l, 0.5 * (s - t) / smax(v_r2, 1e-12),
                         0.5 * (s + t) / smax(v_l2, 1e-12)])


register_vehicle(VehicleSpec(Satellite))
register_vehicle(VehicleSpec(Quadrotor))
register_vehicle(VehicleSpec(FailedRotorQuadrotor, options={"failed": 2, "free_axis": "tau_z"}))
register_vehicle(VehicleSpec(Underwater))
register_vehicle(VehicleSpec(Tailsitter, options={"free_stream": False}))
