"""Batched runs' throughput: vehicle-samples per second (1 kHz inner-loop samples) of
`cascade-tracking-circle` (Table 4.1 noise on the IMU and the IPS, the priority mixer, the
rotor motors, float64) run as a batch (`cvdrake.diagrams.batch.KernelBatch`) on one
and two threads, against the same runs one simulation at a time on the fast engine
(`simulate`, one Drake Simulator per run, the diagram built once), in one process.

Run: `python bench/batch.py [--runs 400] [--duration 2]`. Prints its figures and exits 0;
no timing is asserted. The batch's figures count everything a batched run does: its
noise draws, the kernel, the logs at 100 Hz and the monitor's checks of them.
"""

import argparse
import time

from cvdrake.diagrams.batch import KernelBatch
from cvdrake.diagrams.cascade import build_cascade
from cvdrake.diagrams.runner import resolved_config
from cvdrake.diagrams.scenarios.cascade import cascade_bounds
from cvdrake.diagrams.simulation import simulate


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=400)
    parser.add_argument("--duration", type=float, default=2.0)
    args = parser.parse_args()
    config = resolved_config("cascade-tracking-circle", {}, args.duration)
    build = build_cascade(config)
    bounds = cascade_bounds(build)
    start = time.perf_counter()
    batch = KernelBatch(build.diagram, build.logs)
    x0 = batch.kernel.initial_state(build.x0)
    batch.run([0, 1], x0, args.duration, bounds=bounds)  # compiles once, or loads
    print(f"batch set up and its kernel loaded in {time.perf_counter() - start:.1f} s")
    samples = args.runs * args.duration * 1000.0
    seeds = list(range(1, args.runs + 1))
    rates = {}
    for threads in (1, 2):
        start = time.perf_counter()
        runs = batch.run(seeds, x0, args.duration, bounds=bounds, threads=threads)
        wall = time.perf_counter() - start
        rates[threads] = samples / wall
        clean = sum(run.clean for run in runs)
        print(f"batch of {args.runs} runs x {args.duration:g} s on {threads} thread(s): "
              f"{wall:.2f} s, {rates[threads] / 1e3:.0f} k vehicle-samples/s, "
              f"{args.runs / wall:.0f} runs/s ({clean} clean)")
    single_runs = min(20, args.runs)
    start = time.perf_counter()
    for seed in seeds[:single_runs]:
        simulate(build.diagram, build.logs, args.duration, seed=seed,
                 initialize=build.initialize, bounds=bounds)
    single = single_runs * args.duration * 1000.0 / (time.perf_counter() - start)
    print(f"one simulation at a time (fast engine, {single_runs} runs): "
          f"{single / 1e3:.0f} k vehicle-samples/s")
    print(f"batch on 2 threads / one simulation at a time: {rates[2] / single:.2f}; "
          f"2 threads / 1 thread: {rates[2] / rates[1]:.2f}")


if __name__ == "__main__":
    main()
