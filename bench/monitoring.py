"""What two choices of the fast engine's runs are worth, each against its alternative in the
same process, alternated so that a busy machine weighs on both alike:

- the events of an inner loop: `BLOCK` (100) samples per Drake event against 10 (one
  outer-loop period; `attitude-flips` without noise, `cascade-tracking-circle` with Table
  4.1 noise and its fused outer loop);
- the run monitor's distance-to-the-path bound: `Path.distance_check` (an upper bound that
  tracks the curve, the exact distance only beyond the limit) against the exact closest
  point searched at every log sample (`fault-tolerant-path`, `cv-spline-profiles`,
  `car-sinusoid`).

Run: `python bench/monitoring.py [--duration S] [--rounds N]`. Prints the realtime factors
of the simulation alone (`RunResult.simulation_realtime_factor`), each round's pair and
their medians; exits 0, asserts no timing.
"""

import argparse
import statistics

from cvdrake import diagrams
from cvdrake.diagrams import fast
from cvdrake.paths import Path

_TRACKING_CHECK = Path.distance_check


def _exact_check(path, limit):
    """The bound's value by the exact distance at every call (the alternative)."""
    return lambda y: abs(path.distance(y))


def _factor(name, duration):
    return diagrams.run(name, {}, duration=duration, progress=False) \
        .simulation_realtime_factor


def compare(name, variants, duration, rounds):
    """{label: [factor per round]} of `name` under each of `variants` ((label, setup())
    pairs), the variants alternated within each round after one warm-up run of each."""
    for _, setup in variants:
        setup()
        _factor(name, min(duration, 1.0))
    factors = {label: [] for label, _ in variants}
    for _ in range(rounds):
        for label, setup in variants:
            setup()
            factors[label].append(_factor(name, duration))
    return factors


def _blocks(size):
    def setup():
        fast.BLOCK = size
    return setup


def _distance_check(check):
    def setup():
        Path.distance_check = check
    return setup


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds")
    parser.add_argument("--rounds", type=int, default=3, help="alternations per comparison")
    args = parser.parse_args()
    block = fast.BLOCK
    studies = [(name, [(f"{block} samples per event", _blocks(block)),
                       ("10 samples per event", _blocks(10))])
               for name in ("attitude-flips", "cascade-tracking-circle")]
    for name in ("fault-tolerant-path", "cv-spline-profiles", "car-sinusoid"):
        studies.append((name, [("tracked distance bound", _distance_check(_TRACKING_CHECK)),
                               ("exact distance per check", _distance_check(_exact_check))]))
    try:
        for name, variants in studies:
            factors = compare(name, variants, args.duration, args.rounds)
            line = "; ".join(f"{label} {statistics.median(f):.1f}x "
                             f"({', '.join(f'{x:.1f}' for x in f)})"
                             for label, f in factors.items())
            print(f"{name} ({args.duration:g} s, fast engine): {line}")
    finally:
        fast.BLOCK, Path.distance_check = block, _TRACKING_CHECK


if __name__ == "__main__":
    main()
