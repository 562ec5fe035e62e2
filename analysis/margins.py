"""Loop margins of the sampled loops, broken where they hold a command: the attitude loop at
the (u_t, tau) it holds over a 1 ms sample, the hover cascade's outer loop at the thrust
and attitude reference it holds over its 10 ms period.

Each loop is its own reference-engine diagram (the quadrotor at hover, its motors, mixer
and sensors, no noise) with a break block where it holds the command (`CommandBreak`,
`ReferenceBreak`): the block passes the command on, each channel scaled about its hover
value by `gain`, plus an injected input w. The loop's period map (`period_map` on
AutoDiffXd, with w held over the period) `x+ = A x + B w` at hover, and the rows g of the
command give the loop broken at channel i with the others closed:

    x+ = (A - B_i g_i) x + B_i w,   y = g_i x,   L_i(z) = -g_i (zI - A + B_i g_i)^-1 B_i

(closing w = y gives A back; L_i in python-control's negative-feedback convention, the
optional extra "control"). Where the map starts as the hold takes its new value (the
attitude loop: the torque hold updates at the map's first instant from the IMU's sample),
g_i is the hold's row of A, the command computed over the period; where it starts after
the command was computed (the outer loop: half a sample after its update), g_i picks the
held command itself. From L_i, discrete with the period as dt: the gain margin (a
ratio) and its phase-crossover frequency [rad/s], the phase margin [deg] at the gain
crossover [rad/s], the delay margin [s] (the least phase margin over its crossover
frequency), and the peaks of S = 1/(1 + L) and T = L/(1 + L) up to the Nyquist frequency;
from the loop's eigenvalues, the lower gain margin (where a loop opened at the channel is
unstable by itself, a gain reduction loses it too).

Checks in the time domain (`gain_check`, `delay_check`): the loop's own nonlinear diagram
with the channel's gain at 0.9, 1 and 1.1 times its gain margin, from a small start:
decays, holds, grows, at the phase-crossover frequency; the broken loop closed
through a delay of d periods on the channel: stable below the delay margin, unstable
above it.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector_, DiagramBuilder, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.controllers.position import COMMAND_SIZE, OUTER_PERIOD, carried_reference
from cvdrake.references import REFERENCE_SIZE
from cvdrake.sensors import IMU_PERIOD
from cvdrake.so3 import exp, log
from cvdrake.analysis.cascade import rotation_blocks, state_sizes
from cvdrake.analysis.linearize import discrete_state_offset, full_state, period_map

__all__ = ["CommandBreak", "CommandBreak_", "ReferenceBreak", "ReferenceBreak_",
           "BrokenLoop", "Margins", "loop_margins", "spectral_radius", "lower_gain_margin",
           "attitude_loop", "outer_loop", "gain_check", "delay_check", "ATTITUDE_CHANNELS",
           "OUTER_CHANNELS"]

ATTITUDE_CHANNELS = ("thrust", "roll torque", "pitch torque", "yaw torque")
"""The channels of the attitude loop's break: (u_t [N], tau [N m]) into the vehicle."""
OUTER_CHANNELS = ("thrust", "roll command", "pitch command", "yaw command")
"""The channels of the outer loop's break: u_t [N] and R_d turned about its body axes."""


@TemplateSystem.define("CommandBreak_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__])
def CommandBreak_(T):
    class Impl(LeafSystem_[T]):
        """A loop break on a vector command: ``command`` (n) in, ``w`` (n) injected,
        ``command_out`` (n) = nominal + gain (command - nominal) + w per channel (no
        state, direct feed-through). Keyword arguments ``nominal``, ``gain`` (n each)."""

        def _construct(self, nominal=(0.0,), gain=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.nominal = np.asarray(nominal, float)
            self.gain = np.ones(len(self.nominal)) if gain is None else \
                np.asarray(gain, float)
            n = len(self.nominal)
            self.DeclareVectorInputPort("command", n)
            self.DeclareVectorInputPort("w", n)
            self.DeclareVectorOutputPort("command_out", BasicVector_[T](n), self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.nominal, other.gain, converter=converter)

        def _calc(self, context, output):
            u = self.get_input_port(0).Eval(context)
            w = self.get_input_port(1).Eval(context)
            output.SetFromVector(self.nominal + self.gain * (u - self.nominal) + w)

    return Impl


@TemplateSystem.define("ReferenceBreak_", T_list=[float, AutoDiffXd],
                       scope=sys.modules[__name__])
def ReferenceBreak_(T):
    class Impl(LeafSystem_[T]):
        """A loop break on an outer loop's held command: ``command`` (COMMAND_SIZE, the
        outer loop's discrete state: `cvdrake.controllers.position.carried_reference`) and
        ``w`` (4) in;
        the command with u_t' = u_0 + gain_0 (u_t - u_0) + w_0 and R_d' = R_0 exp(hat(gain_123
        log(R_0^T R_d))) exp(hat(w_123)) (turned about its body axes; Omega_d, Omega_d'
        kept) out as ``thrust_out`` (1) [N] and ``reference_out`` (15), the reference carried
        from it to the context's time, as the outer loop's own outputs are. Keyword
        arguments ``thrust`` (u_0 [N]), ``R_0`` (3 x 3, the hover R_d), ``gain`` (4)."""

        def _construct(self, thrust=0.0, R_0=np.eye(3), gain=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.thrust, self.R_0 = float(thrust), np.asarray(R_0, float)
            self.gain = np.ones(4) if gain is None else np.asarray(gain, float)
            self.DeclareVectorInputPort("command", COMMAND_SIZE)
            self.DeclareVectorInputPort("w", 4)
            self.DeclareVectorOutputPort("thrust_out", BasicVector_[T](1),
                                         lambda c, o: o.SetFromVector(self._command(c)[0:1]))
            self.DeclareVectorOutputPort(
                "reference_out", BasicVector_[T](REFERENCE_SIZE),
                lambda c, o: o.SetFromVector(carried_reference(self._command(c),
                                                               c.get_time())))

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.thrust, other.R_0, other.gain, converter=converter)

        def _command(self, context):
            command = np.array(self.get_input_port(0).Eval(context), dtype=object)
            w = np.asarray(self.get_input_port(1).Eval(context))
            command[0] = self.thrust + self.gain[0] * (command[0] - self.thrust) + w[0]
            R_k = command[1:10].reshape(3, 3)
            turned = self.R_0 @ exp(self.gain[1:4] * log(self.R_0.T @ R_k)) @ exp(w[1:4])
            command[1:10] = turned.reshape(9)
            return command

    return Impl


CommandBreak = CommandBreak_[None]
ReferenceBreak = ReferenceBreak_[None]


@dataclass
class Margins:
    """The margins of one broken channel (module doc): `gain_margin` (ratio; inf where the
    phase never crosses -180 deg), `phase_crossover` [rad/s], `phase_margin` [deg],
    `gain_crossover` [rad/s], `delay_margin` [s], `sensitivity_peak` (max |S|),
    `complementary_peak` (max |T|), `period` [s] (the loop's dt), and
    `lower_gain_margin`: the gain below which the loop is lost (0: none; above 0 where the
    loop opened at this channel is unstable by itself, the other channels' loops
    failing to hold it)."""

    lower_gain_margin: float
    gain_margin: float
    phase_crossover: float
    phase_margin: float
    gain_crossover: float
    delay_margin: float
    sensitivity_peak: float
    complementary_peak: float
    period: float

    @property
    def gain_margin_db(self) -> float:
        """The gain margin in dB."""
        return float(20.0 * np.log10(self.gain_margin))

    @property
    def delay_margin_periods(self) -> float:
        """The delay margin in periods of the loop."""
        return self.delay_margin / self.period

    def as_dict(self) -> dict:
        """The fields and the derived numbers as plain floats (for JSON)."""
        return {**{k: float(v) for k, v in self.__dict__.items()},
                "gain_margin_db": self.gain_margin_db,
                "delay_margin_periods": self.delay_margin_periods}


def _relevant(A, b, c):
    """The coordinates of (A, b, c) that the input reaches and the output sees (by the
    exact zeros of the matrices): the others do not change the loop's transfer."""
    n = len(A)

    def closure(start, step):
        seen, frontier = set(start), list(start)
        while frontier:
            i = frontier.pop()
            for k in step(i):
                if k not in seen:
                    seen.add(k)
                    frontier.append(k)
        return seen

    reached = closure(np.nonzero(b)[0], lambda i: np.nonzero(A[:, i])[0])
    seen = closure(np.nonzero(c)[0], lambda i: np.nonzero(A[i, :])[0])
    return sorted(reached & seen) if reached & seen else list(range(min(n, 1)))


@dataclass
class BrokenLoop:
    """A sampled loop's period map with its break (module doc): `A`, `B` (the injection's
    columns), `G` (the rows of the command it computes), `period` [s], `channels` (names),
    and for the time-domain checks `simulate(gain, duration, start) -> (t, command)`."""

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    period: float
    channels: tuple
    simulate: object = None

    def opened(self, i: int) -> tuple:
        """(A - b g, b, g) of the loop broken at channel `i` (module doc) on the coordinates
        its input reaches and its output sees (`_relevant`)."""
        b, g = self.B[:, i], self.G[i]
        A0 = self.A - np.outer(b, g)
        keep = _relevant(A0, b, g)
        return A0[np.ix_(keep, keep)], b[keep], g[keep]

    def open_loop(self, i: int):
        """The loop broken at channel `i` (the others closed): a python-control discrete
        `StateSpace` L_i (negative-feedback convention) on its relevant coordinates."""
        import control

        A0, b, g = self.opened(i)
        return control.ss(A0, b[:, None], -g[None, :], 0.0, self.period)

    def frequency_response(self, i: int, w) -> np.ndarray:
        """L_i at the frequencies `w` [rad/s] (complex, z = exp(j w dt))."""
        import control

        return np.asarray(control.frequency_response(self.open_loop(i), np.asarray(w, float))
                          .complex).ravel()

    def closed_with_delay(self, i: int, periods: int) -> np.ndarray:
        """The loop's matrix, on the coordinates the channel's loop reaches and sees, with
        the command of channel `i` reaching the plant `periods` periods late (the others
        closed at once): a shift register on the channel."""
        A0, b, g = self.opened(i)
        n, d = len(A0), int(periods)
        if d == 0:
            return A0 + np.outer(b, g)
        M = np.zeros((n + d, n + d))
        M[:n, :n] = A0
        M[:n, n + d - 1] = b  # the oldest command held reaches the plant
        M[n, :n] = g  # the newest enters the register
        for k in range(1, d):
            M[n + k, n + k - 1] = 1.0
        return M


def loop_margins(loop: BrokenLoop, i: int, points: int = 6000) -> Margins:
    """The margins of `loop` broken at channel `i` (module doc): python-control's
    `stability_margins` on the loop's frequency response at `points` log-spaced
    frequencies from 0.01 rad/s to the Nyquist frequency pi / dt (the response of the
    state space, exact at each; not through a polynomial form, which at dt = 1 ms is too
    ill-conditioned to trust)."""
    import control

    w = np.logspace(-2, np.log10(np.pi / loop.period) - 1e-9, points)
    response = loop.frequency_response(i, w)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(control.frd(response, w),
                                                       returnall=True)
    gm, pm, wpc, wgc = (np.atleast_1d(np.asarray(v, float)) for v in (gm, pm, wpc, wgc))
    # the margins that count: the least gain increase, the least phase margin
    finite = [(g, f) for g, f in zip(gm, wpc) if np.isfinite(g) and g > 1.0 and f > 0]
    gain_margin, crossover = min(finite) if finite else (np.inf, np.nan)
    crossings = [(p, f) for p, f in zip(pm, wgc) if np.isfinite(p) and f > 0]
    if crossings:
        phase_margin, gain_crossover = min(crossings)
        delay = min((np.radians(p) / f for p, f in crossings if p > 0), default=0.0)
    else:
        phase_margin, gain_crossover, delay = np.inf, np.nan, np.inf
    S = 1.0 / (1.0 + response)
    return Margins(lower_gain_margin(loop, i), float(gain_margin), float(crossover),
                   float(phase_margin),
                   float(gain_crossover), float(delay), float(np.max(np.abs(S))),
                   float(np.max(np.abs(response * S))), loop.period)


def spectral_radius(loop: BrokenLoop, i: int, gain: float) -> float:
    """The largest |eigenvalue| of the loop closed with channel `i`'s gain at `gain`, on
    the coordinates that channel's loop reaches and sees."""
    A0, b, g = loop.opened(i)
    return float(np.max(np.abs(np.linalg.eigvals(A0 + gain * np.outer(b, g)))))


def lower_gain_margin(loop: BrokenLoop, i: int, tol: float = 1e-6) -> float:
    """The least gain on channel `i` down to which the loop stays stable (bisection on
    `spectral_radius` between 0 and 1): 0 where any gain above `tol` keeps it (opened,
    the loop may be marginal: a double integrator's eigenvalues at 1)."""
    if spectral_radius(loop, i, tol) < 1.0:
        return 0.0
    low, high = 0.0, 1.0
    while high - low > tol:
        mid = 0.5 * (low + high)
        low, high = (low, mid) if spectral_radius(loop, i, mid) < 1.0 else (mid, high)
    return float(high)


def _reduced_index(lin, full_index):
    """The reduced coordinate whose basis vector is the full state entry `full_index`."""
    column = np.nonzero(np.abs(lin.basis[full_index]) > 0.5)[0]
    return int(column[0])


def _settle(diagram, initialize, t_start):
    """(simulator, context) of `diagram` (its injection input 0 at zero) started by
    `initialize(context)`, its holds primed, advanced to `t_start` [s]."""
    from cvdrake.diagrams.simulation import (SAMPLED_LOOP_INTEGRATOR, make_simulator,
                                             prime_sample_holds)

    simulator = make_simulator(diagram, SAMPLED_LOOP_INTEGRATOR)
    context = simulator.get_mutable_context()
    diagram.get_input_port(0).FixValue(context, np.zeros(diagram.get_input_port(0).size()))
    initialize(context)
    prime_sample_holds(diagram, context)
    simulator.Initialize()
    simulator.AdvanceTo(t_start)
    return simulator, context


def _broken(diagram, context, period, rows, channels, rerun, held):
    """BrokenLoop of `diagram` at `context`: the period map with the exported injection
    (input 0) and the command's coordinates `rows`, one per channel: a full state index,
    (offset, axis) for a tangent coordinate of the rotation block at offset, or None for a
    channel the loop does not compute (a constant: a zero row). `held`: the command acting
    over the period is the state there (its map starts after the command was computed);
    else the hold is overwritten at the map's start by the command computed from the
    state, so its row of A is the command (module doc)."""
    x = full_state(context)
    lin = period_map(diagram, context, period,
                     so3_offsets=rotation_blocks(x, state_sizes(context)),
                     input_port=diagram.get_input_port(0))
    G = np.zeros((len(rows), len(lin.A)))
    for k, row in enumerate(rows):
        if row is None:
            continue
        if isinstance(row, tuple):
            offset, axis = row
            index = lin.names.index(f"delta{axis + 1}@x{offset}")
        else:
            index = _reduced_index(lin, row)
        if held:
            G[k, index] = 1.0
        else:
            G[k] = lin.A[index]
    return BrokenLoop(lin.A, lin.B, G, period, channels, rerun)


def _trace(diagram, initialize, t_start, duration, probe, start):
    """(t, signal) of the nonlinear `diagram` from its hover start moved by `start` (a
    rotation vector [rad] in body axes and a position offset [m], 6) from t_start on,
    sampling `probe(context)` at every IMU sample."""
    simulator, context = _settle(diagram, lambda c: initialize(c, start), t_start)
    times = t_start + IMU_PERIOD * np.arange(int(round(duration / IMU_PERIOD)) + 1)
    values = []
    for t in times:
        simulator.AdvanceTo(t)
        values.append(probe(context))
    return times - t_start, np.array(values)


def _hover_initializer(loop_state, R_0):
    """initialize(context, start=None): the vehicle at hover (position (0, 0, -1) m,
    attitude R_0), moved by `start` (rotation vector [rad], position offset [m])."""
    from cvdrake.plants import rigid_body_state

    def initialize(context, start=None):
        start = np.zeros(6) if start is None else np.asarray(start, float)
        loop_state(context, rigid_body_state(R=R_0 @ exp(start[:3]),
                                             chi=np.array([0.0, 0.0, -1.0]) + start[3:]))
    return initialize


def attitude_loop(tables: dict, vehicle: str = "quadrotor", gain=None) -> BrokenLoop:
    """The attitude loop of the controller `tables` (its ``attitude`` table) on `vehicle`
    at hover (thrust m g, R = R_d = I), broken at the (u_t, tau) it holds (module doc);
    `gain`: the break's gain per channel (`CommandBreak`; default 1)."""
    from cvdrake.references import constant
    from cvdrake.diagrams.attitude import add_attitude_loop, attitude_controller
    from cvdrake.diagrams.vehicles import make_vehicle

    def build(gains):
        block = make_vehicle(vehicle)
        body = block.body
        builder = DiagramBuilder()
        cut = builder.AddNamedSystem("loop_break", CommandBreak(
            nominal=[body.m * body.g, 0.0, 0.0, 0.0], gain=gains))
        loop = add_attitude_loop(builder, attitude_controller(tables["attitude"], body),
                                 constant(np.eye(3)), vehicle=block,
                                 thrust=body.m * body.g, command_in=cut.get_input_port(0))
        builder.Connect(cut.get_output_port(0), block.GetInputPort("thrust_torque"))
        builder.ExportInput(cut.get_input_port(1), "w")
        diagram = builder.Build()
        diagram.set_name("attitude loop break")
        hold = diagram.GetSubsystemByName("torque_hold")
        return diagram, loop, body, hold

    diagram, loop, body, hold = build(gain)
    t_start = 10 * IMU_PERIOD
    _, context = _settle(diagram, _hover_initializer(loop.plant_or_vehicle.set_state, np.eye(3)),
                         t_start)
    torque_at = discrete_state_offset(diagram, context, hold)

    def rerun(gains, duration, start):
        d, lp, _, h = build(gains)

        def probe(ctx):  # the held (u_t = its constant, tau): the torque channels
            return np.concatenate([[0.0], h.GetMyContextFromRoot(ctx)
                                   .get_discrete_state_vector().CopyToVector()])
        return _trace(d, _hover_initializer(lp.plant_or_vehicle.set_state, np.eye(3)), t_start,
                      duration, probe, start)

    return _broken(diagram, context, IMU_PERIOD,
                   [None] + [torque_at + k for k in range(3)], ATTITUDE_CHANNELS, rerun,
                   held=False)


def outer_loop(tables: dict, vehicle: str = "quadrotor", gain=None) -> BrokenLoop:
    """The hover cascade of the controller `tables` (``attitude``, ``position``: the keys of
    `cvdrake.diagrams.cascade.tracking_options` and ``thrust_projection``, at their
    defaults where not given; the heading fixed) on `vehicle`, broken at the thrust and
    attitude reference its outer loop holds (module doc; the rate terms Omega_d, Omega_d'
    stay closed); `gain`: the break's gain per
    channel (`ReferenceBreak`; default 1). The period map starts half an IMU sample after
    an outer update, so that the held command acts over the whole period."""
    from cvdrake.references import hover_at, initial_heading
    from cvdrake.diagrams.cascade import add_cascade, tracking_options
    from cvdrake.diagrams.vehicles import make_vehicle

    reference = hover_at([0.0, 0.0, -1.0])
    heading = initial_heading(reference)
    position = tables["position"]

    def build(gains):
        block = make_vehicle(vehicle)
        body = block.body
        R_0 = _hover_attitude(heading)

        def between(builder, outer):
            cut = builder.AddNamedSystem("loop_break", ReferenceBreak(
                thrust=body.m * body.g, R_0=R_0, gain=gains))
            builder.Connect(outer.GetOutputPort("command"), cut.GetInputPort("command"))
            builder.ExportInput(cut.GetInputPort("w"), "w")
            return cut.GetOutputPort("thrust_out"), cut.GetOutputPort("reference_out")

        builder = DiagramBuilder()
        cascade = add_cascade(
            builder, reference, vehicle=block, attitude=tables["attitude"],
            thrust_projection=position.get("thrust_projection", False), between=between,
            **{**tracking_options(position, heading), "heading_mode": "fixed"})
        diagram = builder.Build()
        diagram.set_name("outer loop break")
        return diagram, cascade, body, R_0

    diagram, cascade, body, R_0 = build(gain)
    t_start = 0.5 + 0.5 * IMU_PERIOD  # between an outer update (+0.1 ms) and the next sample
    _, context = _settle(diagram, _hover_initializer(cascade.set_state, R_0), t_start)
    command_at = discrete_state_offset(diagram, context, cascade.outer)

    def rerun(gains, duration, start):
        d, c, b, R0 = build(gains)

        def probe(ctx):
            command = c.outer.GetMyContextFromRoot(ctx).get_discrete_state_vector() \
                .CopyToVector()
            return np.concatenate([[command[0] - b.m * b.g],
                                   log(R0.T @ command[1:10].reshape(3, 3))])
        return _trace(d, _hover_initializer(c.set_state, R0), t_start, duration, probe,
                      start)

    return _broken(diagram, context, OUTER_PERIOD,
                   [command_at] + [(command_at + 1, k) for k in range(3)], OUTER_CHANNELS,
                   rerun, held=True)


def _hover_attitude(heading):
    """R_d at hover for the heading vector v_d (b3d = e3, b1d = e3 x v_d normalised)."""
    b3 = np.array([0.0, 0.0, 1.0])
    b1 = np.cross(b3, heading)
    b1 = b1 / np.linalg.norm(b1)
    return np.column_stack([b1, np.cross(b3, b1), b3])


def _oscillation(t, signal):
    """(frequency [rad/s], growth rate [1/s]) of an oscillating `signal` from its zero
    crossings and the log of its half-cycle peaks (a least-squares line)."""
    s = signal - np.mean(signal[len(signal) // 2:])
    cross = np.nonzero(np.sign(s[1:]) != np.sign(s[:-1]))[0]
    if len(cross) < 4:
        return np.nan, np.nan
    # interpolated crossing times
    tc = t[cross] - s[cross] * (t[cross + 1] - t[cross]) / (s[cross + 1] - s[cross])
    frequency = np.pi * (len(tc) - 1) / (tc[-1] - tc[0])
    peaks = [np.max(np.abs(s[a:b + 1])) for a, b in zip(cross[:-1], cross[1:])]
    mid = 0.5 * (tc[:-1] + tc[1:])
    growth = np.polyfit(mid, np.log(np.maximum(peaks, 1e-300)), 1)[0]
    return float(frequency), float(growth)


def gain_check(loop: BrokenLoop, i: int, margins: Margins, factors=(0.9, 1.0, 1.1),
               duration=None, start=1e-3) -> list:
    """The loop's nonlinear diagram with channel `i`'s gain at each of `factors` times its
    gain margin, from hover moved by `start` (rad about the channel's axis; m down for the
    thrust): per factor a dict of `factor`, `frequency` [rad/s] of the oscillation,
    `growth` [1/s] of its envelope (negative: it decays) and `predicted_frequency` (the
    phase crossover). `duration` [s]: 20 cycles of the phase crossover by default."""
    if not np.isfinite(margins.gain_margin):
        raise ValueError(f"channel {loop.channels[i]!r} has no finite gain margin to check")
    duration = duration or max(0.1, 20 * 2 * np.pi / margins.phase_crossover)
    offset = np.zeros(6)
    offset[i - 1 if i > 0 else 5] = start
    out = []
    for factor in factors:
        gains = np.ones(4)
        gains[i] = factor * margins.gain_margin
        t, values = loop.simulate(gains, duration, offset)
        frequency, growth = _oscillation(t, values[:, i])
        out.append({"factor": float(factor), "frequency": frequency, "growth": growth,
                    "predicted_frequency": margins.phase_crossover})
    return out


def delay_check(loop: BrokenLoop, i: int, margins: Margins, factors=(0.9, 1.1)) -> list:
    """Per factor: the largest |eigenvalue| of the loop closed through a delay of `factor`
    times the delay margin on channel `i` (rounded to whole periods): below 1 is stable."""
    out = []
    for factor in factors:
        periods = int(round(factor * margins.delay_margin_periods))
        radius = float(np.max(np.abs(np.linalg.eigvals(loop.closed_with_delay(i, periods)))))
        out.append({"factor": float(factor), "periods": periods, "spectral_radius": radius})
    return out
