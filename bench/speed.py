"""Speed against an all-C++ Drake baseline: the realtime factor of each scenario family on
the "fast" and the "reference" engine, next to Drake's own quadrotor under LQR, and the
start-up time of a cached command-line run.

Run: `python bench/speed.py [--repeats 3] [--quick] [--cold]`. Prints its figures and exits
0; no timing is asserted. `--quick` runs a fifth of every duration, once; `--cold` adds the
first runs below (about a minute per family).

The baseline runs in this process, before the families and again before each of them (the
ratios use the median of all its runs), and has no Python callback: `pydrake.examples`'
QuadrotorPlant stabilised at hover by StabilizingLQRController, the command held at 1 kHz
by a ZeroOrderHold, Drake's RK3 integrator in fixed 1 ms steps, released 0.1 m and 3 deg of
roll off hover; its time is that of AdvanceTo alone. A scenario's factor is its
`RunResult.simulation_realtime_factor` (simulated time over the wall time of its
simulators alone, as for the baseline; building, kernel loading and scoring are in the
start-up time below). A fast run that fell back to the reference engine is marked
"(ref)". Every figure is the median of the repeats. "n/a": the scenario refuses the
`engine` key; a run that stopped or diverged shows its status instead of a number.
Cascade scenarios score their errors after `settle_time`; a default beyond half of the
family's duration is brought to that half.

Changed numbers: per family, a 0.5 s fast run after its benchmark runs with numbers a
user varies (`CHANGED_NUMBERS`: the body, the vehicle's own numbers, a model error,
gains, a trajectory's, a path's or a reference's numbers, the car's linkage error and
marker offset, the EKF's steps), with the count of kernel modules it
made that the process had not loaded (each one code to compile; 0 expected) and its wall
time.

First runs (`--cold`): per family, the wall time of a first fast run (0.5 s simulated, no
plots) in a subprocess with an empty kernel cache of its own (`CVDRAKE_KERNEL_CACHE`), as
after an install, and the count of kernel modules it compiled.

Start-up: the wall time of `python -m cvdrake_cli run attitude-flips --duration 0.01 ...`
(and of `run car-circle --duration 0.1 ...`) in a subprocess, each run into a fresh output
directory, after one uncounted run that warms the caches; and that of
`python -c "from cvdrake.diagrams import run"` (the package loads its modules on first
use).
"""

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.examples import QuadrotorPlant, StabilizingLQRController
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ZeroOrderHold

from cvdrake import diagrams
from cvdrake.diagrams.simulation import SimulationError

ENGINES = ("reference", "fast")
FAMILIES = [
    # (label, scenario name, config overrides, simulated seconds)
    ("attitude-flips", "attitude-flips", {}, 20.0),
    ("cascade-tracking-circle 3.3 m/s", "cascade-tracking-circle",
     {"trajectory.speed": 3.3}, 10.0),
    ("cascade-pathfollow-circle 3.3 m/s", "cascade-pathfollow-circle",
     {"trajectory.speed": 3.3}, 10.0),
    ("demo", "demo", {}, 10.0),
    ("car-circle", "car-circle", {}, 20.0),
    ("car-sinusoid", "car-sinusoid", {}, 20.0),
    ("cv-spline-profiles", "cv-spline-profiles", {}, 20.0),
    ("cv-quadrotor-circle, noise, noisy zeta", "cv-quadrotor-circle",
     {"noise.profile": "table-4.1", "augmented_noise": True}, 20.0),
    ("fault-tolerant-path", "fault-tolerant-path", {}, 20.0),
    ("rotor-failure-in-flight", "rotor-failure-in-flight", {}, 15.0),
]
# a family whose scenario needs a longer run than asked (the failure 6 s before its end)
MIN_DURATION = {"rotor-failure-in-flight": 6.5}
BASELINE_DURATION_S = 20.0
CHANGED_NUMBERS = {
    "attitude-flips": {"body.J": [0.02, 0.025, 0.03], "attitude.K1": [30.0, 30.0, 30.0],
                       "reference.rate": 2.0},
    "cascade-tracking-circle": {"body.m": 1.71, "model_error.inertia_scale": [1.05, 0.95, 1.0],
                                "position.k_x": 5.0, "trajectory.speed": 3.0,
                                "trajectory.radius": 1.2},
    "cascade-pathfollow-circle": {"body.m": 1.71, "position.k_x": 5.0,
                                  "trajectory.radius": 1.2, "trajectory.speed": 3.0},
    "demo": {"body.m": 1.71, "body.k_t": 0.05, "vehicle_params.quadrotor.l": 0.23,
             "vehicle_params.quadrotor.pwm_cap": 170.0,
             "vehicle_params.quadrotor.motor_time_constant": 0.012},
    "car-circle": {"tfl.k_transversal": [25.0, 20.0, 10.0], "noise.scale": 50.0,
                   "path.radius": 1.5, "path.center": [0.2, 0.1], "path.speed": 0.35,
                   "linkage_error_deg": 5.0, "ips_marker_offset": [0.01, 0.0],
                   "ekf.substeps": 3},
    "car-sinusoid": {"tfl.k_transversal": [25.0, 20.0, 10.0], "path.amplitude": 0.6,
                     "path.wavenumber": 1.2},
    "cv-spline-profiles": {"model_error.mass_scale": 1.05,
                           "model_error.inertia_scale": [1.05, 1.0, 0.95],
                           "path.coefficients": [0.1, 0.5, -0.08, 0.003, 0.0],
                           "path.height": 2.5, "speed_profile.speeds": [0.8, 0.0, -1.0],
                           "yaw.amplitude": 0.5},
    "cv-quadrotor-circle": {"model_error.mass_scale": 1.05, "path.radius": 1.2,
                            "path.center": [0.1, 0.0, -10.0], "path.speed": 0.8, "yaw": 0.2},
    "fault-tolerant-path": {"tfl.k_transversal": [9.0, 20.0, 15.0, 5.0],
                            "rotors.l": 0.23, "rotors.d": 0.018, "path.speed": 0.25,
                            "path.domain": [-4.0, 28.0]},
    "rotor-failure-in-flight": {"body.m": 1.25, "body.k_r": 0.012, "failure.time": 0.45,
                                "detector.threshold": 35.0, "detector.latency": 0.002,
                                "rotors.motor_time_constant": 0.004, "rotors.l": 0.22},
}
CONTROL_PERIOD_S = 1e-3
# 0.01 s of attitude-flips started on its reference (so that it ends "ok"), ten samples
CLI_RUN = ["run", "attitude-flips", "--duration", "0.01", "--set", "log_period=0.001",
           "--set", "initial.rotvec=[0,0,0]", "--set", "initial.omega=[2.5,0,0]", "--no-plots"]
# 0.1 s of car-circle started on the circle (ten IPS samples, ends "ok")
CAR_CLI_RUN = ["run", "car-circle", "--duration", "0.1", "--set",
               "initial.pose=[1.3,0,1.5707963267948966]", "--no-plots"]


def cpp_baseline_factor(duration: float) -> float:
    """Realtime factor of Drake's quadrotor under LQR through a 1 kHz hold, RK3 fixed steps."""
    builder = DiagramBuilder()
    plant = builder.AddSystem(QuadrotorPlant())
    controller = builder.AddSystem(StabilizingLQRController(plant, [0.0, 0.0, 1.0]))
    hold = builder.AddSystem(ZeroOrderHold(CONTROL_PERIOD_S, plant.get_input_port(0).size()))
    builder.Connect(plant.get_output_port(0), controller.get_input_port())
    builder.Connect(controller.get_output_port(), hold.get_input_port())
    builder.Connect(hold.get_output_port(), plant.get_input_port(0))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    integrator = ResetIntegratorFromFlags(simulator, "runge_kutta3", CONTROL_PERIOD_S)
    integrator.set_fixed_step_mode(True)
    start = np.zeros(12)  # x, y, z, roll, pitch, yaw, then their rates
    start[:4] = [0.1, 0.0, 1.0, math.radians(3.0)]
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    plant_context.SetContinuousState(start)
    simulator.Initialize()
    wall = time.perf_counter()
    simulator.AdvanceTo(duration)
    return duration / (time.perf_counter() - wall)


def run_overrides(name: str, overrides: dict, duration: float) -> dict:
    """`overrides` with a default `settle_time` beyond half of `duration` brought to it, and
    a rotor failure 6 s before the end where the default is later."""
    defaults = diagrams.get_scenario(name).defaults
    out = dict(overrides)
    default_settle = defaults.get("settle_time")
    if default_settle is not None and "settle_time" not in out and default_settle > duration / 2:
        out["settle_time"] = duration / 2
    failure = defaults.get("failure", {}).get("time")
    if failure is not None and "failure.time" not in out and failure > duration - 6.0:
        out["failure.time"] = duration - 6.0
    return out


def engine_factor(name: str, overrides: dict, engine: str, duration: float,
                  repeats: int) -> float | str:
    """Median realtime factor of `name` on `engine`; "n/a" when the scenario refuses the
    engine key, the run's status when it stopped or diverged."""
    factors = []
    for _ in range(repeats):
        try:
            result = diagrams.run(name, {**overrides, "engine": engine}, duration=duration,
                                  progress=False)
        except ValueError as err:  # ConfigError is one; it quotes the key it refuses
            if "'engine'" in str(err):
                return "n/a"
            raise
        except SimulationError as err:
            return err.status
        if result.engine != engine:
            return "(ref)"
        factors.append(result.simulation_realtime_factor)
    return statistics.median(factors)


def median_wall(command: list[str], repeats: int, *, fresh_out: bool = False) -> float:
    """Median wall time (s) of subprocess `command` after one uncounted warm-up run; with
    `fresh_out`, each run writes into a new `--out` directory."""
    times = []
    for _ in range(repeats + 1):
        with tempfile.TemporaryDirectory() as tmp:
            args = command + (["--out", str(Path(tmp) / "out")] if fresh_out else [])
            start = time.perf_counter()
            done = subprocess.run(args, capture_output=True, text=True)
            times.append(time.perf_counter() - start)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(args)} exited {done.returncode}: {done.stderr.strip()}")
    return statistics.median(times[1:])


def changed_numbers_compiles(name: str, overrides: dict) -> tuple[int, float] | str:
    """(kernel modules made that this process had not loaded, wall time [s]) of a 0.5 s
    fast run (`MIN_DURATION` where longer) of `name` with `overrides` and
    CHANGED_NUMBERS[name]; its status if it fails."""
    from cvdrake.kernels import loaded_kernels

    before = loaded_kernels()
    start = time.perf_counter()
    duration = max(0.5, MIN_DURATION.get(name, 0.0))
    try:
        diagrams.run(name, {**run_overrides(name, overrides, duration),
                            **CHANGED_NUMBERS[name], "engine": "fast"}, duration=duration,
                     progress=False)
    except SimulationError as err:
        return err.status
    return len(loaded_kernels() - before), time.perf_counter() - start


def cold_first_run(name: str, overrides: dict) -> tuple[int, float] | str:
    """(kernel modules compiled, wall time [s]) of a first 0.5 s fast run (`MIN_DURATION`
    where longer) of `name` with `overrides` from the command line, in an empty kernel
    cache of its own; the error's last line if it fails."""
    import json

    duration = max(0.5, MIN_DURATION.get(name, 0.0))
    fitted = {**run_overrides(name, overrides, duration), "engine": "fast"}
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
        args = [sys.executable, "-m", "cvdrake_cli", "run", name, "--duration",
                str(duration), "--no-plots", "--out", str(Path(out) / "out")]
        for key, value in fitted.items():
            args += ["--set", f"{key}={json.dumps(value)}"]
        start = time.perf_counter()
        done = subprocess.run(args, capture_output=True, text=True,
                              env={**os.environ, "CVDRAKE_KERNEL_CACHE": cache})
        wall = time.perf_counter() - start
        if done.returncode != 0:
            return (done.stderr.strip().splitlines() or ["exited"])[-1]
        return len(list(Path(cache).glob("cvdrake_kernel_*.py"))), wall


def cell(value: float | str) -> str:
    return value if isinstance(value, str) else f"{value:.2f}"


def ratio(value: float | str, baseline: float) -> str:
    return "" if isinstance(value, str) else f"{value / baseline:.3g}"


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3,
                        help="runs per figure (default 3; --quick: 1)")
    parser.add_argument("--quick", action="store_true",
                        help="a fifth of every duration, one repeat")
    parser.add_argument("--cold", action="store_true",
                        help="also time each family's first run in an empty kernel cache")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    repeats, scale = (1, 0.2) if args.quick else (args.repeats, 1.0)

    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    # the baseline runs before every family too, so a machine that slows down or speeds up
    # during the run moves both sides of the ratios
    baselines = [cpp_baseline_factor(BASELINE_DURATION_S * scale) for _ in range(repeats)]
    factors = []
    for label, name, overrides, duration in FAMILIES:
        baselines.append(cpp_baseline_factor(BASELINE_DURATION_S * scale))
        duration = max(duration * scale, MIN_DURATION.get(name, 0.0))
        fitted = run_overrides(name, overrides, duration)
        factors.append((f"{label} ({duration:g} s)",
                        {engine: engine_factor(name, fitted, engine, duration, repeats)
                         for engine in ENGINES}))
    baseline = statistics.median(baselines)
    print(f"C++ baseline (Drake QuadrotorPlant + LQR, 1 kHz hold, RK3 fixed 1 ms): realtime "
          f"factor {baseline:.0f} (median of {len(baselines)} runs through the benchmark, "
          f"{min(baselines):.0f}-{max(baselines):.0f}); load average {load} on "
          f"{os.cpu_count()} CPUs at the start")

    header = ("family", "reference x", "fast x", "fast / C++", "reference / C++")
    rows = [(label, cell(factor["reference"]), cell(factor["fast"]),
             ratio(factor["fast"], baseline), ratio(factor["reference"], baseline))
            for label, factor in factors]
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(len(header))]
    for row in (header, *rows):
        print(" | ".join(text.ljust(width) for text, width in zip(row, widths)).rstrip())

    print("changed numbers (a 0.5 s fast run after the family's runs): kernels compiled, "
          "wall time")
    for label, name, overrides, _ in FAMILIES:
        outcome = changed_numbers_compiles(name, overrides)
        text = outcome if isinstance(outcome, str) else f"{outcome[0]} ({outcome[1]:.1f} s)"
        print(f"  {label}: {', '.join(CHANGED_NUMBERS[name])}: {text}")

    if args.cold:
        print("first runs in an empty kernel cache (0.5 s fast, no plots): kernels "
              "compiled, wall time")
        for label, name, overrides, _ in FAMILIES:
            outcome = cold_first_run(name, overrides)
            text = outcome if isinstance(outcome, str) else \
                f"{outcome[0]} ({outcome[1]:.1f} s)"
            print(f"  {label}: {text}")

    cli = median_wall([sys.executable, "-m", "cvdrake_cli", *CLI_RUN], repeats, fresh_out=True)
    print(f"CLI start-up of a cached run: {cli:.2f} s (import, build, kernel load; 0.01 s "
          f"simulated)")
    car = median_wall([sys.executable, "-m", "cvdrake_cli", *CAR_CLI_RUN], repeats,
                      fresh_out=True)
    print(f"CLI start-up of a cached car run: {car:.2f} s (the law's derivation included; "
          f"0.1 s simulated)")
    imported = median_wall([sys.executable, "-c", "from cvdrake.diagrams import run"],
                           repeats)
    print(f"import of cvdrake.diagrams.run alone: {imported:.3f} s")


if __name__ == "__main__":
    main()
