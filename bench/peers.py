"""Peers: vehicle-samples per second (1 kHz samples of one vehicle) of batched quadrotor
simulators on this machine, side by side in one process tree: Drake's all-C++ loop,
crazyflow's compiled batched step, RotorPy's torch-batched simulator and cvdrake's batched
cascade.

Run: `python bench/peers.py [--rounds 3] [--duration 1] [--sizes 1000,10000]` in an
environment with the `bench` extra (`pip install -e '.[bench]'`; on a machine without a
GPU install torch's CPU build first, e.g. `pip install torch --index-url
https://download.pytorch.org/whl/cpu`, or pip takes a CUDA build of several GB). Prints
its table and exits 0; no timing is asserted. A peer that is not installed is left out
and says so.

Each measurement runs in a child process of its own (`--child NAME N`), the contestants
interleaved round by round (every contestant once per round, in the same order), and the
table shows the median over the rounds. What each one simulates, at 1 kHz:

* `drake-cpp`: `bench/speed.py`'s loop, one vehicle: `pydrake.examples`' QuadrotorPlant
  under StabilizingLQRController through a 1 kHz hold, RK3 in fixed 1 ms steps, no Python
  callback (its rate: the realtime factor times 1000).
* `crazyflow` (JAX on the CPU, float32, no noise): `Sim(n_worlds=N, dynamics=
  "first_principles", control="state", integrator="rk4", freq=1000, state_freq=100,
  attitude_freq=1000)` hovering, `sim.step(1000 * duration)` (one compiled scan); its
  first two calls compile (the second again, for the data the first one leaves) and are
  timed apart, the rate is that of the faster of the next two.
* `rotorpy` (torch on the CPU, float64): `BatchedMultirotor` (RK4, aerodynamics on, its
  Crazyflie) under `BatchedSE3Control` at every 1 ms step, hovering, stepped from Python.
* `cvdrake`: `cascade-tracking-circle` as a batch (`cvdrake.diagrams.batch.KernelBatch`),
  N runs with their own seeds: Table 4.1 noise on the IMU and the IPS, (6.19) at 1 kHz,
  the tracking outer loop at 100 Hz, the priority mixer, first-order rotor motors, RK4
  with the substeps the motors need, float64, logged at 100 Hz and checked by the run
  monitor, on every core; the first batch of two runs (loading or compiling its kernel)
  is timed apart.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CONTESTANTS = ("drake-cpp", "crazyflow", "rotorpy", "cvdrake")
ROTORPY_SIZE = 1000  # RotorPy steps from Python: one size, the one its batching is made for


def drake_cpp(n: int, duration: float) -> dict:
    sys.path.insert(0, str(Path(__file__).parent))
    from speed import cpp_baseline_factor

    return {"rate": cpp_baseline_factor(duration) * 1000.0, "vehicles": 1}


def crazyflow(n: int, duration: float) -> dict:
    import jax
    import numpy as np
    from crazyflow.sim import Sim

    sim = Sim(n_worlds=n, n_drones=1, dynamics="first_principles", control="state",
              integrator="rk4", freq=1000, state_freq=100, attitude_freq=1000)
    command = np.zeros((n, 1, 16))
    command[..., 2] = 1.0  # hover 1 m up
    command[..., 12] = 1.0  # identity attitude (qw)
    sim.state_control(command)
    steps = int(round(1000 * duration))

    def call():
        start = time.perf_counter()
        sim.step(steps)
        jax.block_until_ready(sim.data.states.pos)
        return time.perf_counter() - start

    walls = [call() for _ in range(4)]  # the first two compile (the second for the data
    # as the first call leaves it); the others run what is compiled
    wall = min(walls[2:])
    if not np.all(np.isfinite(np.asarray(sim.data.states.pos))):
        raise RuntimeError("crazyflow's states came out non-finite")
    return {"rate": n * steps / wall, "first_s": walls[0] + walls[1] - 2 * wall,
            "vehicles": n}


def rotorpy(n: int, duration: float) -> dict:
    import torch
    from rotorpy.controllers.quadrotor_control import BatchedSE3Control
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import BatchedMultirotor, BatchedMultirotorParams

    device = torch.device("cpu")
    params = BatchedMultirotorParams([quad_params] * n, n, device)
    hover = (quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"])) ** 0.5
    state = {"x": torch.zeros(n, 3, dtype=torch.double),
             "v": torch.zeros(n, 3, dtype=torch.double),
             "q": torch.tensor([0.0, 0.0, 0.0, 1.0]).repeat(n, 1).double(),
             "w": torch.zeros(n, 3, dtype=torch.double),
             "wind": torch.zeros(n, 3, dtype=torch.double),
             "rotor_speeds": torch.full((n, 4), hover, dtype=torch.double)}
    vehicle = BatchedMultirotor(params, n, state, device, integrator="rk4")
    control = BatchedSE3Control(params, n, device)
    zeros = torch.zeros(n, 3, dtype=torch.double)
    flat = {"x": zeros.clone(), "x_dot": zeros, "x_ddot": zeros, "x_dddot": zeros,
            "x_ddddot": zeros, "yaw": torch.zeros(n, dtype=torch.double),
            "yaw_dot": torch.zeros(n, dtype=torch.double),
            "yaw_ddot": torch.zeros(n, dtype=torch.double)}
    flat["x"][:, 2] = 1.0

    def steps(count, state):
        for k in range(count):
            state = vehicle.step(state, control.update(k * 1e-3, state, flat), 1e-3)
        return state

    state = steps(10, state)  # warm up
    count = int(round(1000 * duration))
    start = time.perf_counter()
    state = steps(count, state)
    wall = time.perf_counter() - start
    if not bool(torch.all(torch.isfinite(state["x"]))):
        raise RuntimeError("RotorPy's states came out non-finite")
    return {"rate": n * count / wall, "vehicles": n}


def cvdrake(n: int, duration: float) -> dict:
    from cvdrake.diagrams.batch import KernelBatch
    from cvdrake.diagrams.cascade import build_cascade
    from cvdrake.diagrams.runner import resolved_config
    from cvdrake.diagrams.scenarios.cascade import cascade_bounds

    build = build_cascade(resolved_config("cascade-tracking-circle", {}, duration))
    bounds = cascade_bounds(build)
    batch = KernelBatch(build.diagram, build.logs)
    x0 = batch.kernel.initial_state(build.x0)
    start = time.perf_counter()
    batch.run([0, 1], x0, duration, bounds=bounds)
    first = time.perf_counter() - start
    start = time.perf_counter()
    clean = batch.run(range(1, n + 1), x0, duration, bounds=bounds,
                      reduce=lambda k, run: run.clean)
    wall = time.perf_counter() - start
    return {"rate": n * duration * 1000.0 / wall, "first_s": first, "vehicles": n,
            "clean": sum(clean)}


def child(name: str, n: int, duration: float):
    try:
        result = globals()[name.replace("-", "_")](n, duration)
    except ImportError as err:
        result = {"missing": f"{err.name or err}: not installed (pip install -e '.[bench]')"}
    print(json.dumps(result))


def measure(name: str, n: int, duration: float) -> dict:
    # in a scratch directory: a peer may write logs where it runs (MuJoCo's MUJOCO_LOG.TXT)
    with tempfile.TemporaryDirectory() as scratch:
        out = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", name,
                              str(n), "--duration", str(duration)], capture_output=True,
                             text=True, cwd=scratch)
    lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
    if out.returncode != 0 or not lines:
        tail = (out.stderr.strip().splitlines() or ["no output"])[-1]
        return {"failed": f"exit {out.returncode}: {tail}"}
    return json.loads(lines[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--duration", type=float, default=1.0)
    parser.add_argument("--sizes", default="1000,10000")
    parser.add_argument("--child", nargs=2, metavar=("NAME", "N"))
    args = parser.parse_args()
    if args.child:
        child(args.child[0], int(args.child[1]), args.duration)
        return
    sizes = [int(s) for s in args.sizes.split(",")]
    plan = [("drake-cpp", 1)] + [(name, n) for n in sizes for name in ("crazyflow", "cvdrake")] \
        + [("rotorpy", ROTORPY_SIZE)]
    results = {key: [] for key in plan}
    print(f"{os.cpu_count()} cores; {args.rounds} rounds of {args.duration:g} s simulated per "
          f"vehicle")
    for r in range(args.rounds):
        for key in plan:
            results[key].append(measure(*key, args.duration))
            last = results[key][-1]
            shown = (f"{last['rate'] / 1e3:.0f} k/s" if "rate" in last
                     else last.get("missing") or last.get("failed"))
            print(f"  round {r + 1}: {key[0]} N = {key[1]}: {shown}", flush=True)
    rates = {}
    print(f"\n{'simulator':<12} {'N':>6} {'vehicle-samples/s':>18} {'first call [s]':>15}  note")
    for key, runs in results.items():
        done = [run for run in runs if "rate" in run]
        if not done:
            print(f"{key[0]:<12} {key[1]:>6} {'-':>18} {'-':>15}  "
                  f"{runs[0].get('missing') or runs[0].get('failed')}")
            continue
        rates[key] = statistics.median(run["rate"] for run in done)
        first = [run["first_s"] for run in done if "first_s" in run]
        note = f"{done[0]['clean']} of {key[1]} runs clean" if "clean" in done[0] else ""
        print(f"{key[0]:<12} {key[1]:>6} {rates[key] / 1e3:>16.0f} k "
              f"{(f'{statistics.median(first):.1f}' if first else '-'):>15}  {note}")
    print()
    for n in sizes:
        ours, theirs = rates.get(("cvdrake", n)), rates.get(("crazyflow", n))
        if ours and theirs:
            print(f"cvdrake / crazyflow at N = {n}: {ours / theirs:.2f}")
    cpp = rates.get(("drake-cpp", 1))
    if cpp:
        for key, rate in rates.items():
            if key[0] != "drake-cpp":
                print(f"{key[0]} N = {key[1]} / Drake's C++ loop (one vehicle): {rate / cpp:.1f}")


if __name__ == "__main__":
    main()
