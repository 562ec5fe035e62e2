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

import sys
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import Diagram
from pydrake.systems.primitives import ZeroOrderHold

__all__ = [
    "IntegratorSettings",
    "SAMPLED_LOOP_INTEGRATOR",
    "SimulationError",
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
    (stderr) when `progress` is True, or when None and the run takes longer than 2 s."""
    stream = stream or sys.stderr
    start_wall = time.perf_counter()
    t0 = simulator.get_context().get_time()
    chunks = 50
    shown = False
    for k in range(1, chunks + 1):
        simulator.AdvanceTo(t0 + (duration - t0) * k / chunks)
        elapsed = time.perf_counter() - start_wall
        if progress or (progress is None and elapsed > 2.0):
            end = "\r" if getattr(stream, "isatty", lambda: False)() else "\n"
            if end == "\r" or k % 10 == 0 or not shown:
                stream.write(f"{label} {100 * k // chunks:3d}%  t = "
                             f"{simulator.get_context().get_time():.2f} / {duration:g} s  "
                             f"wall {elapsed:.1f} s{end}")
                stream.flush()
                shown = True
    if shown and getattr(stream, "isatty", lambda: False)():
        stream.write("\n")


class SimulationError(RuntimeError):
    """A run stopped: a system refused a state (singularity, bad value) or a logged
    signal became non-finite. The message says which and when."""


def simulate(diagram, logs, duration: float, *, settings: IntegratorSettings | None = None,
             seed: int = 0, initialize=None, label: str = "", progress: bool | None = None):
    """Run `diagram` for `duration` s and return the logged series (`logs.collect`).

    `seed` seeds every random source through `SetRandomContext`; `initialize(context)` then
    sets initial states. Any exception raised by a system, and any non-finite logged value,
    becomes a `SimulationError` naming the time and the signal.
    """
    if not (duration > 0 and duration < float("inf")):
        raise ValueError(f"duration must be a positive finite number of seconds, got {duration}")
    simulator = make_simulator(diagram, settings)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(int(seed)))
    if initialize is not None:
        initialize(context)
    prime_sample_holds(diagram, context)
    try:
        simulator.Initialize()
        advance_with_progress(simulator, duration, label=label, progress=progress)
    except (ValueError, RuntimeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise SimulationError(f"simulation stopped at t = {context.get_time():.6g} s: {first}")\
            from err
    series = logs.collect(context)
    for name, s in series.items():
        bad = ~np.all(np.isfinite(s.data), axis=1)
        if np.any(bad):
            k = int(np.argmax(bad))
            col = s.columns[int(np.argmax(~np.isfinite(s.data[k])))]
            raise SimulationError(f"signal '{name}.{col}' became non-finite at t = {s.t[k]:.6g} s")
    return series


def _sample_holds(diagram):
    for system in diagram.GetSystems():
        if isinstance(system, ZeroOrderHold):
            yield system
        elif isinstance(system, Diagram):
            yield from _sample_holds(system)


def prime_sample_holds(diagram, root_context):
    """Load every ZeroOrderHold of `diagram` (nested ones too) with its input's value at the
    current state, so a sampled signal holds its first sample from t = 0 on instead of
    Drake's default zero (the periodic update at t = 0 then takes the same value)."""
    holds = list(_sample_holds(diagram))
    for _ in range(2):  # a hold fed by another hold needs the second pass
        for hold in holds:
            ctx = hold.GetMyMutableContextFromRoot(root_context)
            hold.SetVectorState(ctx, hold.get_input_port().Eval(ctx))
