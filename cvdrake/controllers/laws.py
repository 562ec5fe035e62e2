"""The attitude-law contract (`AttitudeController`) and the registry of laws (`AttitudeLaw`).

A law is a LeafSystem_ that mixes in `AttitudeController`:

input ports  ``R`` (9, row-major, body to inertial), ``Omega`` (3) [rad/s],
             ``reference`` (15) = [R_d (9), Omega_d (3), u_d (3)] (the exosystem (6.4))
output ports ``torque`` (3) [N m], ``lyapunov`` (1) V, ``attitude_error`` (1) Lambda,
             ``f`` (3) the law's error vector, ``f_dot`` (3) its rate along the closed
             loop, then its `EXTRA_OUTPUTS` (name, size)

and defines `law(R, Omega, R_d, Omega_d, u_d) -> (u, V, f, f_dot, *extras)` (u the body
angular acceleration [rad/s^2] it asks for; the torque is `Omega x J Omega + J u`),
`input_matrix(R, R_d)` (the matrix it inverts), `error_vector(R, R_d, Omega, Omega_d)` and
`lyapunov_rate(R, Omega, R_d, Omega_d, u_d) -> (V, dV/dt)` exactly along the closed loop.
Its numbers are the attributes `NUMBERS` names (the fast engine takes them as kernel
inputs), and `SHOWN_OUTPUTS` the outputs the fast engine shows beside the torque and V.

A law with state (an integrator, a filter: `STATE_SIZE` > 0) calls `declare_law_state(period)`
in its constructor and takes that state as a last argument, `law(R, Omega, R_d, Omega_d, u_d,
state)`; `next_state(R, Omega, R_d, Omega_d, u_d, state)` gives the state after a sample. The
state (from `initial_state()`) is updated every `period` s from t = 0, the sampled loop's
rate: the torque of a sample reads the state before it (the update and the torque read the
same inputs, so both engines agree). The plain-function `torque` takes the initial state.

A law is registered next to the code that defines it, with its own parameter table
(`cvdrake.declarations.Key`, each with its default):

    register_law(AttitudeLaw("6.19", summary="(6.19) as printed, f = log(R_d^T R)",
                             parameters={"K1": GAIN_K1, "K2": GAIN_K2},
                             build=lambda *, J, K1, K2: AlmostGlobalController(J=J, K1=K1,
                                                                                K2=K2)))

`law_names()` lists them (registration order), `law_spec(name)` gives one,
`attitude_law(name, J=, **parameters)` builds the controller system (the table's defaults
for the parameters not given; ValueError naming one the law does not take),
`unregister_law(name)` removes one. Every module of the `cvdrake.controllers` package is
imported before the first look-up, so a law defined and registered in a new module of the
package needs no other edit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from pydrake.symbolic import Expression

from cvdrake.declarations import Key
from cvdrake.references import REFERENCE, REFERENCE_SIZE
from cvdrake.registry import Registry
from cvdrake.scalar import cross
from cvdrake.so3 import distance

__all__ = ["AttitudeController", "AttitudeLaw", "register_law", "unregister_law", "law_names",
           "law_spec", "attitude_law", "evaluate_once", "GAIN_K1", "GAIN_K2", "inertia_of"]

GAIN_K1 = Key("1/s^2", "attitude gain K1 (a number, a diagonal or a 3 x 3 matrix)",
              range=(1e-12, 1e12), matrix=3, default=9.0)
GAIN_K2 = Key("1/s", "rate gain K2 (a number, a diagonal or a 3 x 3 matrix)",
              range=(1e-12, 1e12), matrix=3, default=6.0)
"""The gains of the class-C_R laws (6.12): f'' + K2 f' + K1 f = 0 (their one home; the
defaults are the thesis' K1 = 9, K2 = 6)."""


def evaluate_once(system, context, compute):
    """`compute(R (3 x 3), Omega, R_d, Omega_d, u_d[, state])` at the inputs (and, for a
    law with state, the state) of an attitude law `system` (its ports ``R``, ``Omega``,
    ``reference``: `R_port`, `Omega_port`, `reference_port`); kept in `system._memo` for
    float inputs and for symbolic ones (by their text: a symbolic form reads every output
    at the same variables), so that all the outputs of one evaluation share it.
    AutoDiffXd inputs are evaluated each time."""
    R = np.asarray(system.R_port.Eval(context)).reshape(3, 3)
    Omega = np.asarray(system.Omega_port.Eval(context))
    ref = np.asarray(system.reference_port.Eval(context))
    state = (np.asarray(context.get_discrete_state_vector().CopyToVector()),) \
        if system.STATE_SIZE else ()
    key = None
    if R.dtype != object and all(x.dtype != object for x in state):
        key = (R.tobytes(), Omega.tobytes(), ref.tobytes(), *(x.tobytes() for x in state))
    elif R.dtype == object and isinstance(R.flat[0], Expression):
        key = tuple(str(e) for e in (*R.flat, *Omega, *ref, *(e for x in state for e in x)))
    if key is not None and system._memo[0] == key:
        return system._memo[1]
    result = compute(R, Omega, ref[REFERENCE["R_d"]].reshape(3, 3), ref[REFERENCE["Omega_d"]],
                     ref[REFERENCE["u_d"]], *state)
    if key is not None:
        system._memo = (key, result)
    return result


def inertia_of(J) -> np.ndarray:
    """The 3x3 inertia [kg m^2] of `J`: a RigidBodyParams, a 3x3 matrix or its diagonal."""
    from cvdrake.params import RigidBodyParams

    if isinstance(J, RigidBodyParams):
        return np.array(J.J)
    return np.array(RigidBodyParams(J=J).J)


class AttitudeController:
    """The attitude-law contract (module doc): ports, the once-per-evaluation output
    plumbing, the start check and the plain-function torque (mixin for a LeafSystem_;
    `declare_attitude_ports(J)` in its constructor)."""

    NUMBERS: tuple = ("J",)
    SHOWN_OUTPUTS: tuple = ()
    EXTRA_OUTPUTS: tuple = ()
    STATE_SIZE: int = 0

    def declare_attitude_ports(self, J):
        """Set `J` (3x3) and declare the ports of the module doc."""
        self.J = inertia_of(J)
        self.R_port = self.DeclareVectorInputPort("R", 9)
        self.Omega_port = self.DeclareVectorInputPort("Omega", 3)
        self.reference_port = self.DeclareVectorInputPort("reference", REFERENCE_SIZE)
        self._memo = (None, None)
        outputs = (("torque", 3), ("lyapunov", 1), ("attitude_error", 1), ("f", 3),
                   ("f_dot", 3)) + tuple(self.EXTRA_OUTPUTS)
        for index, (name, size) in enumerate(outputs):
            self.DeclareVectorOutputPort(name, size, self._output_calc(index),
                                         prerequisites_of_calc={self.all_input_ports_ticket(),
                                                                self.all_state_ticket()})

    def declare_law_state(self, period: float):
        """Declare the state of a law with `STATE_SIZE` entries (module doc): its initial
        value `initial_state()`, updated by `next_state` every `period` [s] from t = 0."""
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"{type(self).__name__.split('_')[0]}: the state's period must "
                             f"be a number > 0 [s], got {period!r}")
        self.period = float(period)
        self.DeclareDiscreteState(np.asarray(self.initial_state(), dtype=float))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update_state)

    def initial_state(self) -> np.ndarray:
        """The state of a law with state at the start (`STATE_SIZE` floats)."""
        return np.zeros(self.STATE_SIZE)

    def next_state(self, R, Omega, R_d, Omega_d, u_d, state):
        """The state of a law with state after a sample at these inputs (any scalar type)."""
        raise NotImplementedError

    def _update_state(self, context, discrete_state):
        R = np.asarray(self.R_port.Eval(context)).reshape(3, 3)
        ref = np.asarray(self.reference_port.Eval(context))
        discrete_state.get_mutable_vector().SetFromVector(self.next_state(
            R, np.asarray(self.Omega_port.Eval(context)), ref[REFERENCE["R_d"]].reshape(3, 3),
            ref[REFERENCE["Omega_d"]], ref[REFERENCE["u_d"]],
            context.get_discrete_state_vector().CopyToVector()))

    def _output_calc(self, index):
        def calc(context, output):
            output.SetFromVector(np.atleast_1d(self._evaluate(context)[index]))
        return calc

    def _evaluate(self, context):
        """(torque, V, Lambda, f, f', *extras) at the inputs, once for all the outputs."""
        def compute(R, Omega, R_d, Omega_d, u_d, *state):
            u, V, f, f_dot, *extras = self.law(R, Omega, R_d, Omega_d, u_d, *state)
            torque = cross(Omega, self.J @ Omega) + self.J @ u
            return (torque, V, distance(R_d, R), f, f_dot, *extras)

        return evaluate_once(self, context, compute)

    def law(self, R, Omega, R_d, Omega_d, u_d):
        """(u [rad/s^2], V, f, f', *extras) at one state (any scalar type)."""
        raise NotImplementedError

    def input_matrix(self, R, R_d):
        """The matrix the law inverts at (R, R_d) (float 3x3)."""
        raise NotImplementedError

    def error_vector(self, R, R_d, Omega=None, Omega_d=None):
        """The law's error vector f (3) at one state (scalar-generic)."""
        raise NotImplementedError

    def lyapunov_rate(self, R, Omega, R_d, Omega_d, u_d):
        """(V, dV/dt) at one state, exactly along the closed loop (float inputs)."""
        raise NotImplementedError

    def check_start(self, R, R_d, Omega=None, Omega_d=None, min_det: float = 1e-3):
        """ValueError if the law's input matrix is (nearly) singular at the start: on or
        next to the excluded set, where the torques would be unbounded."""
        det = float(np.linalg.det(self.input_matrix(np.asarray(R, float),
                                                    np.asarray(R_d, float))))
        if abs(det) < min_det:
            raise ValueError(
                f"{type(self).__name__.split('_')[0]}: the start (Lambda = "
                f"{float(distance(np.asarray(R_d, float), np.asarray(R, float))):.4f}) is at a "
                f"singular configuration of the law (|det| = {abs(det):.2e} < {min_det:g})")

    def torque(self, R, Omega, R_d, Omega_d=np.zeros(3), u_d=np.zeros(3)):
        """Body torque [N m] of the law at one point (plain function form; a law with
        state at its initial state)."""
        state = (self.initial_state(),) if self.STATE_SIZE else ()
        u = self.law(np.asarray(R), np.asarray(Omega), np.asarray(R_d), np.asarray(Omega_d),
                     np.asarray(u_d), *state)[0]
        return cross(Omega, self.J @ Omega) + self.J @ u


@dataclass(frozen=True)
class AttitudeLaw:
    """A registered law: `name`, `build(*, J, **parameters)` returning the controller
    system (an `AttitudeController`), a one-line `summary` and its `parameters` (name ->
    `Key` with its default: the law's own table, e.g. K1, K2)."""

    name: str
    build: Callable
    summary: str
    parameters: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"AttitudeLaw: name must be a non-empty string, got {self.name!r}")
        if not callable(self.build):
            raise ValueError(f"AttitudeLaw {self.name!r}: build must be callable")
        for key, entry in self.parameters.items():
            if not isinstance(entry, Key) or entry.default is None:
                raise ValueError(f"AttitudeLaw {self.name!r}: parameter {key!r} must be a "
                                 f"Key with a default")

    def defaults(self) -> dict:
        """The default of each parameter."""
        return {key: entry.default for key, entry in self.parameters.items()}


_LAWS = Registry("attitude law", AttitudeLaw, "cvdrake.controllers")
register_law, unregister_law = _LAWS.register, _LAWS.unregister
law_names, law_spec = _LAWS.names, _LAWS.get
"""`register_law(AttitudeLaw)`, `unregister_law(name)`, `law_names()` (registration
order), `law_spec(name)` (ValueError listing the known ones): `cvdrake.registry.Registry`'s
methods for the laws."""


def attitude_law(name: str, *, J, **parameters):
    """The controller system of law `name` for inertia `J` (3x3, its diagonal or a
    RigidBodyParams) with its `parameters` (the law's table: e.g. K1, K2 for the class-C_R
    laws; the defaults for those not given); ValueError naming one the law does not take."""
    spec = law_spec(name)
    unknown = sorted(set(parameters) - set(spec.parameters))
    if unknown:
        raise ValueError(f"attitude law {name!r} takes no parameter {', '.join(unknown)} (its "
                         f"parameters: {', '.join(spec.parameters) or 'none'})")
    return spec.build(J=J, **{**spec.defaults(), **parameters})
