"""The run monitor of `cvdrake.diagrams.simulation.simulate`: stops a run that has gone
wrong instead of letting it hang or report garbage.

Installed with `Simulator.set_monitor`, it is called after every integrator step, where
it costs a time read and two comparisons. Every `check_period` seconds of simulated time
(the log period) and every `COLLAPSE_STEPS` (256) steps it checks that

- each scenario `Bound` holds at the step (else status "diverged"; not on a fast
  kernel's logs, exact at their samples only);
- every 8th check, at every sample logged since (each sample is checked, within 8 log
  periods, at the same instants on both engines): every `Bound` holds (else "diverged"),
  every sample is finite (else "stopped", naming the first non-finite one) and every
  logged attitude (nine columns R11 ... R33) is a rotation to within
  `cvdrake.so3.DRIFT_TOL` (||R^T R - I||_F; else "stopped": the integration lost the
  rotation), the first of them found in time ending the run at its sample; and every
  continuous and discrete state entry is finite (else "stopped", naming the system whose
  state it is);
- the wall-clock budget of the innermost `wall_budget(seconds)` is not used up ("stopped");
- the run makes progress: `STALL_WINDOW_S` (60) seconds of wall time that advance the
  simulated time by less than `STALL_FLOOR` (1e-3) times as much stop the run ("stopped",
  "integrator stalled", with the last step's length): an integrator crawling through a
  stiff or near-singular stretch gets a verdict in minutes, not at the wall budget;
- the steps have not collapsed: `COLLAPSE_STEPS` or more steps that together advanced
  simulated time by less than `COLLAPSE_SPAN` (1e-9 s) stop the run ("stopped").

The first failed check ends the run at that step; `RunMonitor.stop` then says why;
`simulate` also checks the samples logged since the last check once the run ends
(`RunMonitor.check_logs`).

A system that integrates many instants in one event (the fast engine's kernels) cannot
stop between them: when its state becomes non-finite inside one of its steps it raises
`BlowUp` with a fine re-integration of that step, and `RunMonitor.bounds_along` checks the
bounds on it, so a state that grew through a bound on its way to infinity ends "diverged"
there, as the reference engine's step-by-step checks see it. Any other exception that ends
a run (a system's refusal, the integrator giving up) is a divergence too if a bound is
exceeded at the state it left (`RunMonitor.beyond_bounds`).
"""

from __future__ import annotations

import contextvars
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable

import numpy as np
from pydrake.systems.framework import Diagram, EventStatus

from cvdrake.plants import RIGID_BODY_STATE
from cvdrake.so3 import DRIFT_TOL
from cvdrake.diagrams.config import ConfigError, brief
from cvdrake.diagrams.metrics import orthogonality_errors

__all__ = [
    "Bound",
    "body_rate_bound",
    "MAX_BODY_RATE",
    "BlowUp",
    "Stop",
    "RunMonitor",
    "LoggedChecks",
    "leaf_systems",
    "wall_budget",
    "remaining_wall_time",
    "check_wall_budget",
    "DEFAULT_WALL_BUDGET_S",
    "MAX_WALL_BUDGET_S",
    "COLLAPSE_STEPS",
    "COLLAPSE_SPAN",
    "STALL_WINDOW_S",
    "STALL_FLOOR",
]

DEFAULT_WALL_BUDGET_S = 1800.0
"""Wall-clock budget of a `cvdrake run` (and of `cvdrake.diagrams.run`) unless given."""
MAX_WALL_BUDGET_S = 1e6
COLLAPSE_STEPS = 256
COLLAPSE_SPAN = 1e-9
STALL_WINDOW_S = 60.0
STALL_FLOOR = 1e-3  # simulated s per wall s; the slowest engine runs at ~0.05 or more
_SINKS_EVERY = 8  # full checks between two checks of the newly logged samples
_SUM = np.add.reduce
_NOTHING = EventStatus.DidNothing()


@dataclass(frozen=True)
class Bound:
    """A divergence bound a scenario declares: its value (in `unit`) above `limit` stops
    the run with status "diverged", e.g. "position error 12.3 m beyond its bound 10 m".
    `value(*rows)` -> (N,): the values at N instants from the rows (N, k) of each of the
    run's log `channels` (names, default the state) there. Checked at every logged sample,
    so both engines check the same instants."""

    name: str
    unit: str
    limit: float
    value: Callable[..., np.ndarray]
    channels: tuple = ("state",)

    def __post_init__(self):
        if not (isinstance(self.limit, (int, float)) and math.isfinite(self.limit)):
            raise ValueError(f"Bound {self.name!r}: limit must be a finite number, got "
                             f"{self.limit!r}")


MAX_BODY_RATE = 1e3  # rad/s: beyond it a run has diverged


def body_rate_bound() -> Bound:
    """The divergence bound |Omega| <= MAX_BODY_RATE on the logged rigid-body state (the
    channel "state", `RIGID_BODY_STATE_NAMES`)."""
    return Bound("body rate", "rad/s", MAX_BODY_RATE,
                 lambda x: np.linalg.norm(x[:, RIGID_BODY_STATE["Omega"]], axis=1))


class BlowUp(ValueError):
    """A sampled system stopped inside one of its blocks: its state became non-finite in an
    integration step, or its law refused a sample. `trace`: (t [s], x) pairs it passed
    through on the way (for a blow-up, ending in a fine re-integration of that step up to
    its last finite point); `show(root_context, t, x)` puts one of them into the context
    (time and the system's state) so the run's bounds read it first. `event_time` [s] is
    when it stopped."""

    def __init__(self, message: str, *, time: float, trace, show):
        super().__init__(message)
        self.event_time = float(time)
        self.trace = list(trace)
        self.show = show


@dataclass(frozen=True)
class Stop:
    """Why a run ended early: status "stopped" | "diverged", the simulated time (s) and a
    one-line reason without the time."""

    status: str
    time: float
    reason: str


def _beyond(bound: Bound, value: float, t: float) -> Stop:
    unit = f" {bound.unit}" if bound.unit else ""
    return Stop("diverged", t, f"{bound.name} {value:.4g}{unit} beyond its bound "
                               f"{bound.limit:g}{unit}")


def check_wall_budget(seconds) -> float:
    """`seconds` as a float if it is a usable wall-clock budget, else ConfigError."""
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)):
        raise ConfigError(f"wall-clock budget must be a number of seconds, got {brief(seconds)}")
    if not (0 < seconds <= MAX_WALL_BUDGET_S):
        raise ConfigError(f"wall-clock budget must be in (0, {MAX_WALL_BUDGET_S:g}] s, got "
                          f"{brief(seconds)}")
    return float(seconds)


_BUDGET: contextvars.ContextVar = contextvars.ContextVar("cvdrake_wall_budget", default=None)


@contextmanager
def wall_budget(seconds: float):
    """Every `simulate` inside this block stops (status "stopped") once `seconds` of wall
    time have passed since the block began; nested budgets keep the tighter deadline."""
    seconds = check_wall_budget(seconds)
    mine = (time.monotonic() + seconds, seconds)
    outer = _BUDGET.get()
    token = _BUDGET.set(outer if outer is not None and outer[0] <= mine[0] else mine)
    try:
        yield
    finally:
        _BUDGET.reset(token)


def remaining_wall_time() -> float | None:
    """Seconds left of the current wall budget (None outside any `wall_budget`)."""
    budget = _BUDGET.get()
    return None if budget is None else budget[0] - time.monotonic()


def leaf_systems(diagram):
    """Every leaf system of `diagram`, those of its nested Diagrams too."""
    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            yield from leaf_systems(system)
        else:
            yield system


_ROTATION_COLUMNS = [f"R{i}{j}" for i in range(1, 4) for j in range(1, 4)]


def _rotation_starts(columns) -> list[int]:
    """Where a run of the nine columns R11 ... R33 (a logged attitude) starts."""
    return [k for k in range(len(columns) - 8) if list(columns[k:k + 9]) == _ROTATION_COLUMNS]


def _first_bad(values) -> tuple[int, float]:
    k = int(np.argmax(~np.isfinite(values)))
    return k, float(values[k])


class RunMonitor:
    """The monitor `simulate` installs (see the module doc). `channels` are (name, logger
    sink, column names, the port it logs) of the run's logs (`Logs.channels`); `bounds`
    its `Bound`s, on those channels."""

    def __init__(self, diagram, *, check_period: float, channels=(), bounds=()):
        self.diagram = diagram
        self.check_period = float(check_period)
        self.channels = [(name, sink, list(columns), 0) for name, sink, columns, _ in channels]
        self._rotations = {name: _rotation_starts(columns) for name, _, columns, _ in channels}
        self._sinks = {name: sink for name, sink, _, _ in channels}
        self._ports = {name: port for name, _, _, port in channels}
        self.bounds = tuple(bounds)
        for bound in self.bounds:
            missing = [c for c in bound.channels if c not in self._sinks]
            if missing:
                raise ValueError(f"Bound {bound.name!r} reads the log channels {missing}, "
                                 f"which the run does not log")
        self._bounds_seen = [0] * len(self.bounds)  # samples each bound has checked
        # the bounds also checked at the step: those on a channel that is exact between
        # its samples (not `samples_only`, as a fast kernel's)
        self._between = [bound for bound in self.bounds if not all(
            getattr(self._sinks[c], "samples_only", False) for c in bound.channels)]
        self.stop: Stop | None = None
        budget = _BUDGET.get()
        self._deadline, self._budget = budget if budget is not None else (None, None)
        self._calls = 0
        self._checks = 0
        self._next_check = -math.inf
        self._window = (-math.inf, 0)  # (time, calls) when the time last moved on
        self._progress = (time.monotonic(), None)  # (wall, simulated time) of the window
        self._last_t = None  # the simulated time of the previous step
        self._step = 0.0  # the last step's length when last checked

    def install(self, simulator):
        """Make this the simulator's monitor (called on every step)."""
        simulator.set_monitor(self)

    def __call__(self, context):
        self._calls += 1
        t = context.get_time()
        last, self._last_t = self._last_t, t
        if t < self._next_check and self._calls % COLLAPSE_STEPS:
            return _NOTHING
        self._step = t - last if last is not None else 0.0
        # a hair early, so the checks fall on the log samples (whose outputs are cached)
        self._next_check = t + self.check_period * (1.0 - 1e-9)
        stop = self._guarded(t, lambda: self._collapse(t) or self.check(context))
        return self._end(stop) if stop is not None else _NOTHING

    @staticmethod
    def _guarded(t, check) -> Stop | None:
        """`check()`; a check that raises (a bound that cannot be evaluated) is a Stop
        naming the error."""
        try:
            return check()
        except Exception as err:
            text = str(err).strip().splitlines()
            return Stop("stopped", t, f"run monitor: {type(err).__name__}: "
                                      f"{brief(text[0] if text else '', 120)}")

    def final_check(self, context) -> Stop | None:
        """Once the run has ended: why it stopped early, else the samples logged since
        the last check (finite, rotations, bounds) and the bounds at the end."""
        return self.stop or self._guarded(context.get_time(), lambda: self.check_samples(context)
                                          or self._bounds_between(context))

    def _collapse(self, t) -> Stop | None:
        """A step collapse: COLLAPSE_STEPS or more steps since the time last moved on by
        COLLAPSE_SPAN."""
        t0, calls0 = self._window
        if t - t0 >= COLLAPSE_SPAN:
            self._window = (t, self._calls)
            return None
        steps = self._calls - calls0
        if steps >= COLLAPSE_STEPS:
            return Stop("stopped", t, f"integrator step collapse: {steps} steps advanced the "
                                      f"time by less than {COLLAPSE_SPAN:g} s")
        return None

    def _end(self, stop: Stop):
        self.stop = stop
        return EventStatus.ReachedTermination(self.diagram, stop.reason)

    def check(self, context) -> Stop | None:
        """The full check at the current step: None if all is well. One sum per array
        screens for non-finite entries (a NaN or an infinity makes the sum non-finite);
        only a suspect array is searched entry by entry."""
        t = context.get_time()
        now = time.monotonic()
        if self._deadline is not None and now > self._deadline:
            return Stop("stopped", t, f"wall-clock budget of {self._budget:g} s used up")
        stall = self._stalled(t, now)
        if stall is not None:
            return stall
        self._checks += 1
        if self._checks % _SINKS_EVERY == 1:
            stop = self.check_samples(context) or self._check_states(context)
            if stop is not None:
                return stop
        return self._bounds_between(context)

    def check_samples(self, context) -> Stop | None:
        """The samples logged since the last look: the first of them where a bound is
        crossed, a signal is not finite or an attitude left SO(3) (`check_logs`), as a
        Stop at its instant; else None."""
        stops = [stop for stop in (self.check_logs(context), self._bounds_on_samples(context))
                 if stop is not None]
        return min(stops, key=lambda stop: stop.time) if stops else None

    def _bounds_on_samples(self, context) -> Stop | None:
        """Every bound at the samples of its channels logged since it last looked."""
        first = None
        for i, bound in enumerate(self.bounds):
            logs = [self._sinks[name].FindLog(context) for name in bound.channels]
            seen, n = self._bounds_seen[i], min(log.num_samples() for log in logs)
            if n <= seen:
                continue
            values = np.asarray(bound.value(*(np.asarray(log.data())[:, seen:n].T
                                              for log in logs)), float).reshape(-1)
            self._bounds_seen[i] = n
            beyond = ~(values <= bound.limit)
            if np.any(beyond):
                k = int(np.argmax(beyond))
                t, value = float(logs[0].sample_times()[seen + k]), float(values[k])
                stop = _beyond(bound, value, t) if math.isfinite(value) else \
                    Stop("stopped", t, f"{bound.name} is not finite ({value})")
                if first is None or stop.time < first.time:
                    first = stop
        return first

    def _bounds_between(self, context) -> Stop | None:
        """The bounds at the context's point, a step between two logged samples (those on
        channels exact between their samples)."""
        t = context.get_time()
        for bound in self._between:
            value = self._value_at(bound, context)
            if not math.isfinite(value):
                return (self.check_logs(context) or self._check_states(context)
                        or Stop("stopped", t, f"{bound.name} is not finite ({value})"))
            if value > bound.limit:
                return _beyond(bound, value, t)
        return None

    def _value_at(self, bound: Bound, context) -> float:
        """`bound`'s value at the context's point, from its channels' ports there."""
        rows = []
        for name in bound.channels:
            port = self._ports[name]
            rows.append(np.asarray(port.Eval(port.get_system().GetMyContextFromRoot(context)),
                                   float)[None, :])
        return float(np.asarray(bound.value(*rows), float).reshape(-1)[0])

    def beyond_bounds(self, context) -> Stop | None:
        """A "diverged" Stop for the first bound exceeded at the context's point, else None
        (a bound that cannot be read there holds no verdict): the verdict on a run a system
        or the integrator ended with an exception, whose state may have crossed a bound
        since the last check."""
        for bound in self.bounds:
            try:
                value = self._value_at(bound, context)
            except (ValueError, RuntimeError, ArithmeticError):
                continue
            if math.isfinite(value) and value > bound.limit:
                return _beyond(bound, value, context.get_time())
        return None

    def bounds_along(self, context, blow_up: BlowUp) -> Stop | None:
        """`beyond_bounds` at each point of `blow_up.trace` in turn: the first crossing, or
        None if the state stays within every bound up to its last finite point. Leaves
        `context` at the last point it looked at (the run is over)."""
        if not self.bounds:
            return None
        for t, x in blow_up.trace:
            blow_up.show(context, t, x)
            stop = self.beyond_bounds(context)
            if stop is not None:
                return stop
        return None

    def _check_states(self, context) -> Stop | None:
        """Every continuous and discrete state entry finite, else a Stop naming the first
        non-finite logged sample or the system whose state it is."""
        t = context.get_time()
        xc = context.get_continuous_state_vector().CopyToVector()
        if not math.isfinite(_SUM(xc)) and not np.all(np.isfinite(xc)):
            return self.check_logs(context) or Stop("stopped", t,
                                                     self._bad_state(context, "continuous"))
        discrete = context.get_discrete_state()
        for i in range(discrete.num_groups()):
            xd = discrete.value(i)
            if not math.isfinite(_SUM(xd, axis=None)) and not np.all(np.isfinite(xd)):
                return self.check_logs(context) or Stop("stopped", t,
                                                         self._bad_state(context, "discrete"))
        return None

    def _stalled(self, t, now) -> Stop | None:
        """A Stop if the last STALL_WINDOW_S of wall time advanced the simulated time by less
        than STALL_FLOOR times as much (module doc)."""
        wall0, t0 = self._progress
        if t0 is None:
            self._progress = (now, t)
            return None
        if now - wall0 < STALL_WINDOW_S:
            return None
        self._progress = (now, t)
        if t - t0 < STALL_FLOOR * (now - wall0):
            return Stop("stopped", t, f"integrator stalled: {t - t0:.3g} s simulated in "
                                      f"{now - wall0:.0f} s of wall time (last step "
                                      f"{self._step:.3g} s)")
        return None

    def check_logs(self, context) -> Stop | None:
        """The samples logged since the last look: a Stop at the first non-finite one."""
        for i, (name, sink, columns, seen) in enumerate(self.channels):
            log = sink.FindLog(context)
            n = log.num_samples()
            if n > seen:
                fresh = log.data()[:, seen:n]
                if not math.isfinite(_SUM(fresh, axis=None)) and not np.all(np.isfinite(fresh)):
                    k = int(np.argmax(~np.all(np.isfinite(fresh), axis=0)))
                    col, value = _first_bad(fresh[:, k])
                    when = float(log.sample_times()[seen + k])
                    return Stop("stopped", when, f"signal '{name}.{columns[col]}' became "
                                                 f"non-finite ({value})")
                for start in self._rotations[name]:
                    R = fresh[start:start + 9].T.reshape(-1, 3, 3)
                    defects = orthogonality_errors(R)
                    if np.max(defects) > DRIFT_TOL:
                        k = int(np.argmax(defects > DRIFT_TOL))
                        when = float(log.sample_times()[seen + k])
                        return Stop("stopped", when, f"the attitude '{name}.R' left SO(3) "
                                                     f"(||R^T R - I|| = {defects[k]:.3g}, "
                                                     f"beyond {DRIFT_TOL:g}): the "
                                                     "integration lost the rotation")
                self.channels[i] = (name, sink, columns, n)
        return None

    def _bad_state(self, context, kind: str) -> str:
        """Which system's state is non-finite, and the first bad entry."""
        for system in leaf_systems(self.diagram):
            sub = system.GetMyContextFromRoot(context)
            if kind == "continuous":
                groups = [sub.get_continuous_state_vector().CopyToVector()]
            else:
                ds = sub.get_discrete_state()
                groups = [ds.value(i) for i in range(ds.num_groups())]
            for values in groups:
                if values.size and not np.all(np.isfinite(values)):
                    k, value = _first_bad(values)
                    return (f"{kind} state of '{system.get_name()}' became non-finite "
                            f"(entry {k} = {value})")
        return f"{kind} state became non-finite"


class _GrowingLog:
    """Rows of a log array (entries x samples) as a logger sink the monitor reads
    (`LoggedChecks`): its first `count` samples, one every `period` s from t = 0."""

    samples_only = True

    def __init__(self, rows, period: float):
        self._rows, self._period, self.count = rows, period, 0

    def FindLog(self, context):
        return self

    def num_samples(self) -> int:
        return self.count

    def sample_times(self):
        return np.arange(self.count) * self._period

    def data(self):
        return self._rows[:, :self.count]


class LoggedChecks:
    """The run monitor's checks of the logged samples (a non-finite signal, an attitude
    off SO(3), a crossed bound of `bounds`) of a run logged without a simulator
    (`cvdrake.diagrams.batch`) into the columns of one array as it grows: `channels`
    (name, its rows of that array (a view: entries x samples), columns), one sample every
    `period` s. `look(count)` checks the samples logged since the last look, up to
    `count`, and returns the first Stop there (the earliest of each kind's first), or
    None: the Stop the simulator's monitor finds in the same samples."""

    def __init__(self, channels, bounds=(), *, period: float):
        self._sinks = [_GrowingLog(rows, period) for _, rows, _ in channels]
        self._monitor = RunMonitor(None, check_period=1.0, bounds=bounds, channels=[
            (name, sink, columns, None) for (name, _, columns), sink in zip(channels,
                                                                            self._sinks)])

    def look(self, count: int) -> Stop | None:
        """Check the first `count` logged samples; the Stop the first failing check gives,
        or None."""
        for sink in self._sinks:
            sink.count = count
        return self._monitor.check_samples(None)
