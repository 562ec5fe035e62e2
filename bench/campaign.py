"""Campaign throughput: 1000 runs of a 10-s cascade scenario (`cascade-tracking-circle` at
its defaults, Table 4.1 noise, fast engine, one noise seed per run) on a LocalCluster of two
workers, and the throughput of one worker against two on the same campaign (its first 200
runs), in one process.

Run: `python bench/campaign.py [--runs 1000]`. Prints its figures and exits 0; no timing is
asserted. Wall times include the cluster's start (worker processes importing pydrake and
loading the kernels from the on-disk cache); throughputs count runs per second of the
campaign's wall time.
"""

import argparse
import tempfile
import time

from cvdrake.analysis.campaign import campaign_from_table, run_campaign


def _campaign(runs):
    return campaign_from_table({"name": "bench", "scenario": "cascade-tracking-circle",
                                "runs": runs, "seed": 1, "duration": 10.0})


def _timed(campaign, workers):
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        result = run_campaign(campaign, out=out, workers=workers, plots=False)
        return time.perf_counter() - start, result.summary


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000)
    args = parser.parse_args()
    wall, summary = _timed(_campaign(args.runs), 2)
    print(f"{args.runs} runs of cascade-tracking-circle (10 s each) on 2 workers: "
          f"{wall:.1f} s wall, {args.runs / wall:.2f} runs/s, statuses {summary['statuses']}")
    sample = _campaign(min(200, args.runs))
    rates = {}
    for workers in (1, 2):
        wall, _ = _timed(sample, workers)
        rates[workers] = sample.size / wall
        print(f"{sample.size} runs on {workers} worker(s): {wall:.1f} s, "
              f"{rates[workers]:.2f} runs/s")
    print(f"throughput, 2 workers / 1 worker: {rates[2] / rates[1]:.2f}")


if __name__ == "__main__":
    main()
