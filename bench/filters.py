"""The attitude filters' cost: per sample on the reference engine (one update and the
outputs it feeds, float) and the simulation's realtime factor of the demo and the flips
closed on each estimator, Table 4.1 noise plus `filter-vs-raw`'s gyro bias, on both
engines (the fast engine runs the filter inside its inner-loop kernel).

Run: `python bench/filters.py [--duration S] [--samples N]`. Prints its figures, exits 0.
"""

import argparse
import time

import numpy as np

from cvdrake import diagrams
from cvdrake.attitude_filters import ComplementaryFilter, MultiplicativeEKF
from cvdrake.so3 import exp

BIAS = {"noise.profile": "table-4.1", "noise.gyro_bias": [0.01, -0.02, 0.015],
        "noise.gyro_bias_walk": 1e-4}


def per_sample_us(filt, samples):
    """One Drake update plus the attitude and rates outputs, with a new input each sample."""
    ctx = filt.CreateDefaultContext()
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for k in range(samples):
        ctx.SetTime(k * 1e-3)
        filt.rates_in.FixValue(ctx, rng.normal(0.0, 0.02, 3))
        filt.attitude_in.FixValue(ctx, exp(rng.normal(0.0, 1e-4, 3)).ravel())
        ctx.SetDiscreteState(filt.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector()
                             .get_value())
        filt.GetOutputPort("attitude").Eval(ctx)
        filt.GetOutputPort("rates").Eval(ctx)
    return (time.perf_counter() - start) / samples * 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    parser.add_argument("--samples", type=int, default=2000, help="filter samples to time")
    args = parser.parse_args()
    for label, filt in (("complementary filter", ComplementaryFilter()),
                        ("MEKF", MultiplicativeEKF(gyro_sigma=0.02, attitude_sigma=1.75e-4))):
        print(f"{label:21s} per sample: {per_sample_us(filt, args.samples):6.0f} us")
    for scenario in ("demo", "attitude-flips"):
        extra = {"vehicle": "quadrotor"} if scenario == "attitude-flips" else \
            {"settle_time": 0.8 * args.duration}
        for engine in ("fast", "reference"):
            line = []
            for estimator in ("none", "complementary", "mekf", "truth"):
                r = diagrams.run(scenario, {**extra, **BIAS, "estimator": estimator,
                                            "engine": engine},
                                 duration=args.duration, progress=False)
                assert r.engine == engine, r.engine_note
                line.append(f"{estimator} {r.simulation_realtime_factor:6.1f}")
            print(f"{scenario:15s} {engine:9s} realtime factor with the bias: "
                  + ", ".join(line))


if __name__ == "__main__":
    main()
