"""Simulator set-up shared by scenarios, tests and benchmarks.

The project's default integrator is Drake's error-controlled fifth-order Runge-Kutta at a
target accuracy of 1e-10: on a free rigid body tumbling at 10 rad/s it keeps
`||R^T R - I||` near 1e-10 and the energy to ~1e-11 over 60 s (`tests/cvdrake/test_plants.py`),
where Drake's own default (RK3, accuracy 1e-4) drifts to ~1e-5.

Loops closed through 1 kHz samples use `SAMPLED_LOOP_INTEGRATOR` (accuracy 1e-7): the
sample events already cut the steps to 1 ms, where RK5 meets 1e-7 in one step; a tighter
target only splits steps. On the 3.3 m/s cascade the states agree with the 1e-10 run to
~1e-8 in the transient and ~1e-12 later, at 1.5x the speed (`tests/diagrams/test_simulation.py`).
"""

from __future__ import annotations

import contextvars
import sys
from contextlib import contextmanager
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator, SimulatorStatus
from pydrake.systems.framework import Diagram
from pydrake.systems.primitives import ZeroOrderHold

from cvdrake.diagrams.config import ConfigError, brief, first_line
from cvdrake.diagrams.monitor import BlowUp, RunMonitor, leaf_systems
from cvdrake.diagrams.timeseries import up_to

__all__ = [
    "simulate_config",
    "IntegratorSettings",
    "SAMPLED_LOOP_INTEGRATOR",
    "SimulationError",
    "RunDiverged",
    "SEED_MAX",
    "MAX_DURATION_S",
    "check_seed",
    "simulation_clock",
    "configure_integrator",
    "make_simulator",
    "advance_with_progress",
    "simulate",
    "prime_sample_holds",
]

_SCHEMES = (
    "runge_kutta2",
    "runge_kutta3",
    "runge_kutta5",
    "radau3",
    "implicit_euler",
    "explicit_euler",
    "semi_explicit_euler",
    "bogacki_shampine3",
    "velocity_implicit_euler",
)
_FIXED_STEP_SCHEMES = ("runge_kutta2", "explicit_euler", "semi_explicit_euler")


@dataclass(frozen=True)
class IntegratorSettings:
    """Integrator scheme (Drake's names), target accuracy and largest step (s)."""

    scheme: str = "runge_kutta5"
    accuracy: float = 1e-10
    max_step: float = 0.1

    def __post_init__(self):
        if self.scheme not in _SCHEMES:
            raise ValueError(
                f"integrator.scheme: unknown scheme {self.scheme!r}; valid: {', '.join(_SCHEMES)}"
            )
        if not (0 < self.accuracy < 1):
            raise ValueError(f"integrator.accuracy must be in (0, 1), got {self.accuracy}")
        if not self.max_step > 0:
            raise ValueError(f"integrator.max_step must be > 0, got {self.max_step}")


SAMPLED_LOOP_INTEGRATOR = IntegratorSettings(accuracy=1e-7)


def configure_integrator(simulator: Simulator, settings: IntegratorSettings):
    """Install the integrator described by `settings` on `simulator`; returns it."""
    integrator = ResetIntegratorFromFlags(simulator, settings.scheme, settings.max_step)
    if settings.scheme not in _FIXED_STEP_SCHEMES:
        integrator.set_target_accuracy(settings.accuracy)
    return integrator


def make_simulator(diagram, settings: IntegratorSettings | None = None) -> Simulator:
    """A Simulator for `diagram` with the project's integrator settings."""
    simulator = Simulator(diagram)
    configure_integrator(simulator, settings or IntegratorSettings())
    return simulator


def advance_with_progress(simulator: Simulator, duration: float, *, label: str = "",
                          progress: bool | None = None, stream=None):
    """Advance `simulator` to `duration` (s) in 2% chunks, printing progress to `stream`
    (stderr) when `progress` is True, or when None, the stream is a terminal and the run
    takes longer than 2 s (a log, a notebook or a pipe gets no lines that depend on the
    wall clock). Returns the last `SimulatorStatus`; stops early when a monitor ends the
    run."""
    stream = stream or sys.stderr
    terminal = getattr(stream, "isatty", lambda: False)()
    start_wall = time.perf_counter()
    t0 = simulator.get_context().get_time()
    chunks = 50
    shown = False
    status = None
    for k in range(1, chunks + 1):
        status = simulator.AdvanceTo(t0 + (duration - t0) * k / chunks)
        if status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition:
            break
        elapsed = time.perf_counter() - start_wall
        if progress or (progress is None and terminal and elapsed > 2.0):
            end = "\r" if terminal else "\n"
            if end == "\r" or k % 10 == 0 or not shown:
                stream.write(f"{label} {100 * k // chunks:3d}%  t = "
                             f"{simulator.get_context().get_time():.2f} / {duration:g} s  "
                             f"wall {elapsed:.1f} s{end}")
                stream.flush()
                shown = True
    if shown and terminal:
        stream.write("\n")
    return status


class SimulationError(RuntimeError):
    """A run ended early: a system refused a state (a singularity, a bad value), a state or
    logged signal became non-finite, the integrator's steps collapsed, the wall-clock
    budget ran out (status "stopped"), or a scenario bound was exceeded (status
    "diverged", see `RunDiverged`).

    Attributes: `status` ("stopped" | "diverged"), `time` (simulated s, None when the
    verdict came after the run), `reason` (one line, without the time), `series` (the
    logged series up to the stop, when there are any), `engine` and `engine_note` (set by
    the scenario that ran) and, from `cvdrake.diagrams.run`, `result` (the `RunResult` of
    what ran). `str(err)` reads "stopped at t = 0.31 s: ...".
    """

    def __init__(self, reason: str, *, status: str = "stopped", time: float | None = None,
                 series: dict | None = None):
        self.reason = reason
        self.status = status
        self.time = time
        self.series = series
        self.result = None
        self.engine = self.engine_note = None
        when = f" at t = {time:.6g} s" if time is not None else ""
        super().__init__(f"{status}{when}: {reason}")


class RunDiverged(SimulationError):
    """A run left a scenario's bound or metric limit: status "diverged"."""

    def __init__(self, reason: str, *, time: float | None = None, series: dict | None = None):
        super().__init__(reason, status="diverged", time=time, series=series)


SEED_MAX = 2**32 - 1
"""Largest seed: Drake's RandomGenerator (a 32-bit Mersenne twister) keeps only the low 32
bits of a seed, so 2**32 + k would repeat the noise of seed k."""
MAX_DURATION_S = 1e6


def check_seed(seed) -> int:
    """`seed` if it is an integer in [0, SEED_MAX], else ConfigError."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ConfigError(f"seed must be an integer, got {brief(seed)}")
    if not 0 <= seed <= SEED_MAX:
        raise ConfigError(f"seed must be in [0, {SEED_MAX}] (Drake's random generator takes "
                          f"32-bit seeds), got {brief(int(seed))}")
    return int(seed)


class SimulationClock:
    """Wall time [s] spent advancing simulators (`Initialize` and `AdvanceTo`, not building
    or scoring) while it is active (`simulation_clock()`), and whether a simulation has
    started (`started`: from then on a failure is the run's, not its input's)."""

    def __init__(self):
        self.seconds = 0.0
        self.started = False


_CLOCK = contextvars.ContextVar("simulation_clock", default=None)


@contextmanager
def simulation_clock():
    """Measure the wall time of every `simulate` inside the block: yields a
    SimulationClock."""
    clock = SimulationClock()
    token = _CLOCK.set(clock)
    try:
        yield clock
    finally:
        _CLOCK.reset(token)


def simulate(diagram, logs, duration: float, *, settings: IntegratorSettings | None = None,
             seed: int = 0, initialize=None, label: str = "", progress: bool | None = None,
             bounds=()):
    """Run `diagram` for `duration` s and return the logged series (`logs.collect`).

    `seed` (0 <= seed <= `SEED_MAX`) seeds every random source through `SetRandomContext`;
    `initialize(context)` then sets initial states. The run monitor
    (`cvdrake.diagrams.monitor`) checks states, logged samples and `bounds` at the log
    rate, watches for a step collapse and the wall-clock budget. Any failure — a monitor
    stop, an exception raised by a system, a non-finite logged value — raises
    `SimulationError` (status "stopped"; `RunDiverged` for a bound) naming the time and the
    cause, carrying the series logged so far as `err.series`.
    """
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or \
            not (0 < duration <= MAX_DURATION_S):
        raise ConfigError(f"duration must be a number of seconds in (0, {MAX_DURATION_S:g}], "
                          f"got {brief(duration)}")
    seed = check_seed(seed)
    simulator = make_simulator(diagram, settings)
    context = simulator.get_mutable_context()
    period = logs.min_period()
    monitor = RunMonitor(diagram, check_period=max(period or duration / 1000.0, duration * 1e-6),
                         channels=logs.channels(), bounds=bounds)
    monitor.install(simulator)
    diagram.SetRandomContext(context, RandomGenerator(seed))
    if initialize is not None:
        initialize(context)
    for system in leaf_systems(diagram):  # a fast kernel computes no sample after the end
        if hasattr(system, "set_run_end"):
            system.set_run_end(duration)
    prime_sample_holds(diagram, context)
    start = time.perf_counter()
    clock = _CLOCK.get()
    if clock is not None:
        clock.started = True
    try:
        status = simulator.Initialize()
        if status.reason() != SimulatorStatus.ReturnReason.kReachedTerminationCondition:
            advance_with_progress(simulator, duration, label=label, progress=progress)
    except (ValueError, RuntimeError, ArithmeticError) as err:
        series = logs.collect(context)
        stop = (monitor.bounds_along(context, err) if isinstance(err, BlowUp)
                else monitor.beyond_bounds(context))
        if stop is not None:
            raise RunDiverged(stop.reason, time=stop.time, series=series) from err
        # a system that runs several instants in one event names the one that failed
        raise SimulationError(first_line(err), time=getattr(err, "event_time",
                                                                 context.get_time()),
                              series=series) from err
    finally:
        if clock is not None:
            clock.seconds += time.perf_counter() - start
    series = logs.collect(context)
    stop = monitor.final_check(context)
    if stop is not None:
        if stop.status == "diverged":  # what was logged up to the crossing
            raise RunDiverged(stop.reason, time=stop.time, series=up_to(series, stop.time))
        raise SimulationError(stop.reason, time=stop.time, series=series)
    return series


def _sample_holds(diagram):
    for system in diagram.GetSystems():
        if isinstance(system, ZeroOrderHold) or hasattr(system, "prime_samples"):
            yield system
        elif isinstance(system, Diagram):
            yield from _sample_holds(system)


def prime_sample_holds(diagram, root_context):
    """Load every ZeroOrderHold of `diagram` (nested ones too) with its input's value at the
    current state, so a sampled signal holds its first sample from t = 0 on instead of
    Drake's default zero (the periodic update at t = 0 then takes the same value). Systems
    with holds of their own (a `prime_samples(root_context)` method: the fast engine's
    inner loop, noise samplers) are primed the same way, in diagram order, twice over."""
    holds = list(_sample_holds(diagram))
    for _ in range(2):  # a hold fed by another hold needs the second pass
        for hold in holds:
            if isinstance(hold, ZeroOrderHold):
                ctx = hold.GetMyMutableContextFromRoot(root_context)
                hold.SetVectorState(ctx, hold.get_input_port().Eval(ctx))
            else:
                hold.prime_samples(root_context)


def simulate_config(diagram, logs, config: dict, *, initialize, bounds=(), seed: int = 0,
                    label: str = "", progress: bool | None = None, engine: str | None = None,
                    engine_note: str | None = None):
    """`simulate` for a scenario's resolved `config`: its `duration` [s] with its
    `integrator` table. A run that stops carries the `engine` that ran it and why not the
    other (`engine_note`) on its SimulationError."""
    try:
        return simulate(diagram, logs, config["duration"],
                        settings=IntegratorSettings(**config["integrator"]), seed=seed,
                        initialize=initialize, label=label, progress=progress, bounds=bounds)
    except SimulationError as err:
        if engine is not None:
            err.engine, err.engine_note = engine, engine_note
        raise
