"""Fault-tolerant path following of a quadrotor with one failed rotor (chapter 5): the Euler
model (4.5) with the drag of (5.2), the failed rotor's input map and the thrust behind two
integrators (5.4), the virtual outputs (5.6) (alpha1, alpha2 = s o h, pi the arc length
along the path) and the feedback (5.11) with the linear laws of chapter 4, all derived by
the engine of `cvdrake.tfl`.

Extended state (14): as chapter 4's (`cvdrake.controllers.cv`: Euler angles, body rates,
position, velocity, zeta1 = u_t [N], zeta2 = u_t' [N/s]); inputs w = (u_d = u_t'' [N/s^2],
tau_q, tau_r [N m]). With rotor 2 off the forces of rotors 1, 3, 4 meet u_t, tau_q and
tau_r exactly and the roll torque follows: tau_p = (l/2)(u_t - tau_r / d) (ERRATA 6; the
vehicle model's map, `cvdrake.vehicles.FailedRotorQuadrotor` with the free axis tau_x, in
closed form: `failed_rotor_map`, whose l and d are a numeric parameter of
`FailedRotorInputMap`, so one derivation serves every arm and drag ratio). Relative
degree {4, 4, 4}, two internal states: mu1 = psi (the yaw, which the law gives up) and
mu2 = x4 / J_z + l x6 / (2 J_x d) (ERRATA 7: the printed (5.8) is not in the annihilator
of the input vector fields). The yaw rate stays bounded by the rotational drag
(Lemma 5.6.1): with tau_p = tau_q = 0 the body rates settle at (0, 0, tau_r / k_r), and
tau_p = 0 needs tau_r = d u_t, so a level hover spins at `steady_yaw_rate` = d m g / k_r.

The thesis takes k_t and k_r from the rotor-drag models it cites without printing them;
`FT_DRAG` holds the values used here.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
from pydrake.systems.framework import BasicVector, BasicVector_, DiagramBuilder, LeafSystem, \
    LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.params import QuadrotorParams, RigidBodyParams
from cvdrake.paths import Path
from cvdrake.plants import EulerRigidBodyPlant
from cvdrake.sampled import switch_command, switch_step, switch_zeta
from cvdrake.tfl import ControlAffineForm, TransverseFeedbackLinearization, VirtualOutput, extend
from cvdrake.tfl_law import TFLController
from cvdrake.controllers.cv import check_pitch, on_path_state, speed_profile

__all__ = ["FT_DRAG", "FT_GAINS", "FAILED_ROTOR", "BESIDE_FAILED", "OPPOSITE_FAILED",
           "FT_INPUTS", "FT_TRANSFORMED_NAMES",
           "FT_W_NAMES", "FaultTolerantSwitch", "check_reported_rotor", "ft_body",
           "ft_input_map", "failed_rotor_map", "FailedRotorInputMap", "FailedRotorInputMap_",
           "ft_model", "fault_tolerant_path_following", "internal_states", "steady_yaw_rate"]

# Linear drag of (5.2), the thesis' values unprinted: k_t = 0.2 N s/m (rotor drag of a
# Pelican-class quadrotor at a few m/s: 0.1-0.3 N per m/s), k_r = 0.01 N m s/rad (a spin
# of ~19 rad/s holds the yaw torque d m g of a 1.2 kg vehicle on three rotors, the order
# measured for quadrotors that lost a propeller).
FT_DRAG = {"k_t": 0.2, "k_r": 0.01}
FAILED_ROTOR = 2  # the thesis' case (§5.2)
BESIDE_FAILED = (1, 3)  # the rotors on the other arm: m g / 2 each in a level hover
OPPOSITE_FAILED = 4  # on the failed rotor's arm: it holds the roll torque l f4
FT_INPUTS = ("u_t", "tau_q", "tau_r")  # after the integrators; tau_p follows them
# the law's logged channels: its chain coordinates and its inputs w
FT_TRANSFORMED_NAMES = ([f"xi1{i}" for i in range(1, 5)] + [f"xi2{i}" for i in range(1, 5)]
                        + [f"eta{i}" for i in range(1, 5)])
FT_W_NAMES = ("u_d", "tau_q", "tau_r")
EXTENSION = [2, 0, 0]
# (s + 5)^4 on each xi chain, (s + 3)^3 on the speed error along the path (k1 = 0)
FT_GAINS = {"transversal": (625.0, 500.0, 150.0, 20.0), "tangential": (0.0, 27.0, 27.0, 9.0)}


def ft_body(quad: QuadrotorParams | None = None, **drag) -> RigidBodyParams:
    """The quadrotor's rigid body with the drag of (5.2) (`FT_DRAG`, or `k_t`, `k_r`)."""
    quad = QuadrotorParams() if quad is None else quad
    return dataclasses.replace(quad.body, **{**FT_DRAG, **drag})


# implements: (5.1) (5.2) -- the tau_p row, ERRATA 6
def failed_rotor_map(l, d) -> np.ndarray:
    """(4, 3) U_RB = (u_t, tau_p, tau_q, tau_r) from (u_t, tau_q, tau_r) with rotor
    `FAILED_ROTOR` off, for the arm `l` [m] and drag ratio `d` [m] (scalar-generic): the
    working rotors' forces that meet u_t, tau_q, tau_r, through the quadrotor's N_Q (2.8),
    give tau_p = (l/2)(u_t - tau_r / d) (ERRATA 6); its zeros are structure."""
    zero, one = 0.0 * l, 1.0 + 0.0 * l
    return np.array([[one, zero, zero], [0.5 * l, zero, -0.5 * l / d],
                     [zero, one, zero], [zero, zero, one]])


def ft_input_map(quad: QuadrotorParams | None = None) -> np.ndarray:
    """`failed_rotor_map` of the quadrotor `quad` (default QuadrotorParams()), floats."""
    quad = QuadrotorParams() if quad is None else quad
    return np.asarray(failed_rotor_map(quad.l, quad.d), dtype=float)


@TemplateSystem.define("FailedRotorInputMap_", scope=sys.modules[__name__])
def FailedRotorInputMap_(T):
    class Impl(LeafSystem_[T]):
        """`failed_rotor_map` as a system: input port ``u`` (3) = (u_t [N], tau_q, tau_r
        [N m]), output port ``thrust_torque`` (4) = U_RB. Numeric parameter
        `numbers_index`: (l, d) [m] of `quad` (a QuadrotorParams)."""

        def _construct(self, quad=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.quad = QuadrotorParams() if quad is None else quad
            self.numbers_index = self.DeclareNumericParameter(
                BasicVector_[T]([self.quad.l, self.quad.d]))
            self.input_port = self.DeclareVectorInputPort("u", 3)
            self.DeclareVectorOutputPort("thrust_torque", 4, self._calc,
                                         prerequisites_of_calc={self.all_sources_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.quad, converter=converter)

        def _calc(self, context, output):
            l, d = context.get_numeric_parameter(self.numbers_index).CopyToVector()
            output.SetFromVector(failed_rotor_map(l, d) @ self.input_port.Eval(context))

    return Impl


FailedRotorInputMap = FailedRotorInputMap_[None]


# implements: (5.2) (5.4)
def ft_model(quad: QuadrotorParams | None = None, body: RigidBodyParams | None = None):
    """The extended model (5.4): `EulerRigidBodyPlant(body)` (default `ft_body(quad)`)
    behind `FailedRotorInputMap(quad)` and the dynamic extension of u_t; input w (3),
    state (14)."""
    quad = QuadrotorParams() if quad is None else quad
    body = ft_body(quad) if body is None else body
    builder = DiagramBuilder()
    mix = builder.AddNamedSystem("failed_rotor_map", FailedRotorInputMap(quad))
    plant = builder.AddNamedSystem("euler", EulerRigidBodyPlant(body))
    builder.Connect(mix.get_output_port(), plant.get_input_port())
    builder.ExportInput(mix.get_input_port(), "u")
    builder.ExportOutput(plant.get_output_port(), "state")
    inner = builder.Build()
    inner.set_name("quadrotor, rotor 2 off (5.2)")
    return extend(inner, EXTENSION, name="quadrotor, rotor 2 off (extended, 5.4)")


# implements: (5.6) (5.11)
def fault_tolerant_path_following(path: Path, *, quad: QuadrotorParams | None = None,
                                  body: RigidBodyParams | None = None, gains=None,
                                  path_reference=None, period: float | None = None,
                                  offset: float = 0.0, at=None):
    """The chapter-5 controller for the space curve `path`: a `TFLController` with input
    ``state`` (14) and output ``input`` (w = (u_d, tau_q, tau_r)); its `.tfl` holds the
    derivation. `quad`: the quadrotor (l, d of its input map); `body`: the controller's
    model of the rigid body (default `ft_body(quad)`); `gains`: {"transversal": 4,
    "tangential": 4} (FT_GAINS); `path_reference`: fn(t) -> 5 values for pi (default 0.3
    m/s, §5.7); `period`, `offset` as for TFLController; `at`: the design point (default on
    the path at the middle of its domain, hovering, moving along it at 0.3 m/s)."""
    quad = QuadrotorParams() if quad is None else quad
    body = ft_body(quad) if body is None else body
    if path.dim != 3:
        raise ValueError(f"fault_tolerant_path_following: needs a space curve, got the "
                         f"planar {path.name}")
    gains = {**FT_GAINS, **(gains or {})}
    form = ControlAffineForm.from_system(ft_model(quad, body), parameters=True)
    h, q = form.x[6:9], path.number_variables
    s = path.transversal_outputs(h, q)
    lam0 = 0.5 * (path.domain[0] + path.domain[1])
    tfl = TransverseFeedbackLinearization(
        form, h, [VirtualOutput("alpha1", s[0]), VirtualOutput("alpha2", s[1]),
                  VirtualOutput.of("pi", path.tangential_output(h, q))],
        at=on_path_state(path, lam0, body, 0.3) if at is None else at,
        numbers=(q, path.numbers),
        singular_hint="x13 = 0 (no thrust) or phi = +-90 deg: det(dT/dx) (5.9) is "
                      "proportional to x13^4 cos(phi)")
    tfl.compile_kernel()
    length = path.arclength(path.domain[1]) if path.closed else None
    return TFLController(
        tfl, [gains["transversal"], gains["transversal"], gains["tangential"]],
        [None, None, path_reference or speed_profile([(0.0, 0.3)])],
        periods=[None, None, length], period=period, offset=offset, guard=check_pitch)


# implements: (5.8) -- corrected mu2, ERRATA 7
def internal_states(x, quad: QuadrotorParams | None = None, body=None):
    """(mu1, mu2) of extended states `x` (..., 14, or their first six: angles and body
    rates): the yaw psi [rad] and x4 / J_z +
    l x6 / (2 J_x d) (ERRATA 7)."""
    quad = QuadrotorParams() if quad is None else quad
    J = np.asarray((body or quad.body).J, float)
    x = np.asarray(x, float)
    return np.stack([x[..., 2], x[..., 3] / J[2, 2] + quad.l * x[..., 5]
                     / (2.0 * J[0, 0] * quad.d)], axis=-1)


def steady_yaw_rate(quad: QuadrotorParams | None = None, body=None) -> float:
    """The yaw rate [rad/s] of a level hover on three rotors (module doc): d m g / k_r."""
    quad = QuadrotorParams() if quad is None else quad
    body = ft_body(quad) if body is None else body
    return quad.d * body.m * body.g / body.k_r


def check_reported_rotor(rotor: float, t: float):
    """ValueError (one line) where a detector reports a rotor (1..4, 0: none) other than
    `FAILED_ROTOR` at t [s]: the chapter-5 law is derived for that one only."""
    if rotor != 0.0 and rotor != FAILED_ROTOR:
        raise ValueError(f"rotor {int(rotor)} reported failed at t = {t:.6g} s: the "
                         f"fault-tolerant law is derived for rotor {FAILED_ROTOR} only")


class FaultTolerantSwitch(LeafSystem):
    """Hands the vehicle from a nominal controller to the chapter-5 law once a detector
    reports rotor `FAILED_ROTOR` failed, and carries that law's thrust integrators (5.4),
    sampled like a flight computer: every `period` s it integrates them exactly over the
    sample with the law's held u_d and sends a command held until the next.

    Input ports ``nominal`` (4): the nominal controller's U_RB = (u_t [N], tau [N m]);
    ``fault_tolerant`` (3): the chapter-5 law's w = (u_d [N/s^2], tau_q, tau_r [N m]),
    held between samples; ``failed_rotor`` (1): 0, or the rotor a detector reports. Output
    ports ``thrust_torque`` (4): the nominal U_RB before the switch, after it
    `input_map` (u_t = zeta1 at the last sample, tau_q, tau_r); ``zeta`` (2): (u_t [N],
    u_t' [N/s]) for the law's extended state, the integrators' value at the current time
    (so the law's sample reads them at its own instant; before the switch the nominal
    thrust and 0, the values the switch starts them from); ``mode`` (1): 0 nominal, 1 fault
    tolerant; ``switched_at`` (1): the switch's time [s], -1 before. Discrete state (zeta1,
    zeta2, their time, mode, switch time). Before the
    switch zeta follows the nominal thrust (rate 0); at the first sample with a report the
    switch starts the law from there. A report of another rotor stops the run (ValueError,
    one line): the law is derived for rotor `FAILED_ROTOR` only. Float only (a plain
    LeafSystem): a mode switch has no derivative; each law is linearised on its own."""

    def __init__(self, input_map, *, period=0.001):
        LeafSystem.__init__(self)
        self.input_map = np.asarray(input_map, float)
        if self.input_map.shape != (4, 3):
            raise ValueError(f"FaultTolerantSwitch: input_map must be (4, 3), got "
                             f"{self.input_map.shape}")
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"FaultTolerantSwitch: period must be > 0 s, got {period}")
        self.period = float(period)
        self.nominal_port = self.DeclareVectorInputPort("nominal", 4)
        self.law_port = self.DeclareVectorInputPort("fault_tolerant", 3)
        self.report_port = self.DeclareVectorInputPort("failed_rotor", 1)
        self._state = self.DeclareDiscreteState(BasicVector([0.0, 0.0, 0.0, 0.0, -1.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        state = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort(
            "thrust_torque", 4, self._calc_command, prerequisites_of_calc=state | {
                self.input_port_ticket(self.nominal_port.get_index()),
                self.input_port_ticket(self.law_port.get_index())})
        self.DeclareVectorOutputPort(
            "zeta", 2, self._calc_zeta, prerequisites_of_calc=state | {
                self.time_ticket(), self.input_port_ticket(self.law_port.get_index()),
                self.input_port_ticket(self.nominal_port.get_index())})
        self.DeclareVectorOutputPort("mode", 1, self._calc_mode, prerequisites_of_calc=state)
        self.DeclareVectorOutputPort("switched_at", 1, self._calc_switched,
                                     prerequisites_of_calc=state)

    def switch_time(self, context) -> float:
        """The time [s] of the switch, -1 before it."""
        return float(context.get_discrete_state(self._state).get_value()[4])

    def _zeta_at(self, context, x):
        """The integrators at the context's time (`cvdrake.sampled.switch_zeta`)."""
        return switch_zeta(x, self.nominal_port.Eval(context)[0],
                           self.law_port.Eval(context)[0], context.get_time())

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value()
        t = context.get_time()
        rotor = 0.0
        if x[3] == 0.0:
            rotor = float(round(self.report_port.Eval(context)[0]))
            check_reported_rotor(rotor, t)
        discrete_state.get_mutable_vector(self._state).SetFromVector(switch_step(
            x, self.nominal_port.Eval(context)[0], self.law_port.Eval(context)[0], rotor, t))

    def _calc_command(self, context, output):
        x = context.get_discrete_state(self._state).get_value()
        if x[3] == 0.0:  # the law's held output is not read before the switch
            output.SetFromVector(self.nominal_port.Eval(context))
            return
        output.SetFromVector(switch_command(x, self.nominal_port.Eval(context),
                                            self.law_port.Eval(context), self.input_map))

    def _calc_zeta(self, context, output):
        output.SetFromVector(self._zeta_at(context, context.get_discrete_state(self._state)
                                           .get_value()))

    def _calc_mode(self, context, output):
        output.SetAtIndex(0, context.get_discrete_state(self._state).get_value()[3])

    def _calc_switched(self, context, output):
        output.SetAtIndex(0, self.switch_time(context))
