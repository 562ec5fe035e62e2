"""The path-following law on the chains of a `cvdrake.tfl.TransverseFeedbackLinearization`:
`TFLController` closes linear loops on them (`v_j = ref_j^(r_j) - sum_i k_ji (y_j^(i-1) -
ref_j^(i-1))`, (3.12), (3.13)), optionally with integral action on an output's error
(`- zeta_j`, `zeta_j = k_Ij int e_j dt` clipped at a bound: anti-windup; not in the
thesis), as a Drake system evaluated through code generated from the formulas;
`Reference` and `constant_speed_reference` are its references along the tangential
outputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from cvdrake.sampled import bind
from cvdrake.tfl import TransverseFeedbackLinearization

__all__ = ["TFLController", "Reference", "constant_speed_reference", "UNBOUNDED"]

UNBOUNDED = 1e9  # the integral terms' bound where none is given (a kernel input: finite)


@dataclass(eq=False)
class Reference:
    """A reference for one output of a `TFLController` whose numbers are data: `of(t,
    numbers)` -> the reference and its r_j derivatives (r_j + 1 values), written for any
    scalar type (float t and numbers, or symbolic ones: a kernel takes the numbers as an
    input, so another speed or profile compiles nothing); `numbers` its float values.
    Calling it gives `of(t, numbers)`."""

    of: object
    numbers: np.ndarray

    def __post_init__(self):
        self.numbers = np.asarray(self.numbers, float).reshape(-1)

    def __call__(self, t):
        values = self.of(t, self.numbers)
        return np.array(values, dtype=float if isinstance(t, (int, float)) else object)


def _constant_speed(order):
    def of(t, numbers):
        start, speed = numbers[0], numbers[1]
        return [start + speed * t] + [speed] * min(order, 1) + [0.0] * (order - 1)
    return of


def constant_speed_reference(speed, order, start=0.0):
    """Reference for a tangential chain of length `order`: position `start + speed t`,
    speed `speed`, higher derivatives 0 (a `Reference`, numbers (start, speed))."""
    return Reference(_constant_speed(order), [start, speed])


class TFLController(LeafSystem):
    """Linear loops on the chains of a `TransverseFeedbackLinearization` (module doc).

    Input port ``state`` (n): the plant's (extended) state, measured or estimated.
    Output ports ``input`` (m): w; ``transformed`` (sum r): the chain coordinates;
    ``auxiliary`` (m): v. With `period` [s] the law is sampled (held between samples, at
    `offset`); with `period=None` it is evaluated continuously. Its discrete state (sampled):
    [w, chains, v, zeta (m)].
    `gains`: per output the r_j gains (k_1 on y_j, ..., k_r on y_j^(r-1)); `references`:
    per output None (regulate to 0), a `Reference` (its numbers data of a kernel) or fn(t)
    -> r_j + 1 values (the reference and its derivatives, the last one the feedforward;
    a kernel compiles in the numbers of such a function); `periods`: per output None, or the length
    of a closed path (errors of that output are wrapped into half a period); `guard`:
    fn(x, t) raising ValueError with one line where the state is outside the law's domain
    (e.g. a chart's singularity), checked before every evaluation; a guard whose domain is a
    box may say so in its attribute `bounds` ({state index: (lo, hi)}: it raises exactly
    where some x[i] is not in [lo, hi], NaN included), so a kernel can check it.
    `integral_gains` (per output, >= 0; None: none) and `integral_limits` (per output,
    finite and > 0; None: `UNBOUNDED`):
    the integral action of the module doc, a sampled law's only (each sample adds `period
    k_I e`, e the output's error as its first gain sees it).

    Float only (a plain LeafSystem, not a TemplateSystem): it evaluates the engine's formulas
    through generated float code; for symbolic or AutoDiffXd work use the engine's formulas
    (`tfl.D`, `tfl.b`, `tfl.chains`) directly.
    """

    def __init__(self, tfl: TransverseFeedbackLinearization, gains, references=None, *,
                 periods=None, period=None, offset=0.0, guard=None, integral_gains=None,
                 integral_limits=None):
        super().__init__()
        self.tfl = tfl
        self.guard = guard
        m = len(tfl.relative_degree)
        self.gains = [np.asarray(g, float) for g in gains]
        for g, r, o in zip(self.gains, tfl.relative_degree, tfl.outputs):
            if g.shape != (r,):
                raise ValueError(f"TFLController: output {o.name!r} has relative degree {r}, "
                                 f"got {g.size} gains")
        if len(self.gains) != m:
            raise ValueError(f"TFLController: need gains for {m} outputs, got {len(gains)}")
        self.integral_gains = np.zeros(m) if integral_gains is None else \
            np.asarray(integral_gains, float)
        self.integral_limits = np.full(m, UNBOUNDED) if integral_limits is None else \
            np.asarray(integral_limits, float)
        if self.integral_gains.shape != (m,) or not np.all(self.integral_gains >= 0) \
                or not np.all(np.isfinite(self.integral_gains)):
            raise ValueError(f"TFLController: integral_gains must be {m} numbers >= 0, got "
                             f"{integral_gains!r}")
        if self.integral_limits.shape != (m,) or not np.all(self.integral_limits > 0) \
                or not np.all(np.isfinite(self.integral_limits)):
            raise ValueError(f"TFLController: integral_limits must be {m} numbers > 0, got "
                             f"{integral_limits!r}")
        if period is None and np.any(self.integral_gains > 0):
            raise ValueError("TFLController: integral action needs a sampled law (a period)")
        self.references = list(references) if references is not None else [None] * m
        self.periods = list(periods) if periods is not None else [None] * m
        n = len(tfl.form.x)
        self.DeclareVectorInputPort("state", n)
        total = sum(tfl.relative_degree)
        self.period = period
        if period is None:
            deps = {self.all_input_ports_ticket(), self.time_ticket()}
            self.DeclareVectorOutputPort("input", m, lambda c, o: o.SetFromVector(
                self._law(c)[0]), prerequisites_of_calc=deps)
            self.DeclareVectorOutputPort("transformed", total, lambda c, o: o.SetFromVector(
                self._law(c)[1]), prerequisites_of_calc=deps)
            self.DeclareVectorOutputPort("auxiliary", m, lambda c, o: o.SetFromVector(
                self._law(c)[2]), prerequisites_of_calc=deps)
        else:
            if not (period > 0 and 0 <= offset < period):
                raise ValueError("TFLController: need period > 0 and 0 <= offset < period")
            self.DeclareDiscreteState(np.zeros(m + total + m + m))
            self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)
            deps = {self.all_state_ticket()}
            for name, lo, size in (("input", 0, m), ("transformed", m, total),
                                   ("auxiliary", m + total, m)):
                self.DeclareVectorOutputPort(
                    name, size, self._held(lo, size), prerequisites_of_calc=deps)
        self._memo = (None, None)
        # `cvdrake.sampled`'s law on the engine's formulas (read at each call: a compiled
        # kernel may replace them) and this controller's references
        self._algorithms = bind(
            ("tfl_command",), tfl_all=lambda z: tfl._all(z), references=self._targets, M=m,
            TOTAL=total, RELATIVE_DEGREE=np.array(tfl.relative_degree, float))

    def _held(self, lo, size):
        def calc(context, output):
            output.SetFromVector(context.get_discrete_state_vector().CopyToVector()[
                lo:lo + size])
        return calc

    def _update(self, context, state):
        m = len(self.gains)
        held = context.get_discrete_state_vector().CopyToVector()
        x = self.get_input_port(0).Eval(context)
        w, eta, v, zeta = self.command(x, context.get_time(), held[-m:])
        state.get_mutable_vector().SetFromVector(np.concatenate([w, eta, v, zeta]))

    # implements: (3.12) (3.13) (4.25)-(4.27) -- gains positive, signs flipped
    def command(self, x, t, zeta=None):
        """(w, transformed coordinates, v, the integral terms after this sample) at state x
        and time t after the integral terms `zeta` (m; None: zeros) (plain function): the
        guard, then `cvdrake.sampled.tfl_command` (the fast engine's algorithm too), then
        the decoupling check."""
        if self.guard is not None:
            self.guard(x, t)
        zeta = np.zeros(len(self.gains)) if zeta is None else np.asarray(zeta, float)
        w, chains, v, det, b_finite, zeta = self._algorithms.tfl_command(
            float(t), self.tfl.point(x), self.command_numbers, zeta)
        self.tfl.check_decoupling(det, b_finite, t=t)
        return w, chains, v, zeta

    def control(self, x, t):
        """(w, transformed coordinates, v) at state x and time t without integral terms
        (`command`)."""
        return self.command(x, t)[:3]

    @property
    def command_numbers(self) -> np.ndarray:
        """What `cvdrake.sampled.tfl_command` takes besides t, z and zeta: the gains, output
        after output, the outputs' periods (0 for none), the integral gains and bounds, the
        sample period (0: continuous), then the numbers of the references that are
        `Reference`s, in order."""
        return np.concatenate([*self.gains, [per or 0.0 for per in self.periods],
                               self.integral_gains, self.integral_limits,
                               [self.period or 0.0],
                               *(ref.numbers for ref in self.references
                                 if isinstance(ref, Reference))])

    def _targets(self, tt):
        """The references at time tt[0] with their numbers tt[1:] (`command_numbers`' last
        part), output after output (r_j + 1 values each: zeros for None)."""
        t, values, k = float(tt[0]), [], 1
        for ref, r in zip(self.references, self.tfl.relative_degree):
            if ref is None:
                values.append(np.zeros(r + 1))
            elif isinstance(ref, Reference):
                numbers = tt[k:k + ref.numbers.size]
                k += ref.numbers.size
                values.append(np.asarray(ref.of(t, numbers), float))
            else:
                values.append(np.asarray(ref(t), float))
        return np.concatenate(values)

    def _law(self, context):
        x = self.get_input_port(0).Eval(context)
        t = context.get_time()
        key = (t, x.tobytes())
        if self._memo[0] != key:
            self._memo = (key, self.control(x, t))
        return self._memo[1]
