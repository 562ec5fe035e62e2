"""Speed of the cascade on the reference engine: realtime factor of `cascade-tracking-circle`
at 3.3 m/s (Table 4.1 noise, motors, 1 kHz inner / 100 Hz outer loop), Python and compiled
vehicle core, and where the time goes (`bench/speed.py` compares both engines).

Run: `python bench/cascade.py [--duration S]`. Prints its figures and exits 0. "C++" is the
time spent inside Drake's simulator itself (integrator, C++ systems and the compiled core's
symbolic evaluation); "Python" the Python systems' callbacks (controllers, sensors' Euler
angles and rotation noise, thrust sensor).
"""

import argparse
import cProfile
import pstats

from cvdrake import diagrams
def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=8.0,
                        help="simulated seconds (metrics start at 5 s)")
    args = parser.parse_args()
    overrides = {"trajectory.speed": 3.3}
    for plant in ("python", "compiled"):
        result = diagrams.run("cascade-tracking-circle",
                              {**overrides, "plant": plant, "engine": "reference"},
                              duration=args.duration, progress=False)
        print(f"cascade-tracking-circle 3.3 m/s, vehicle core {plant:8s}: realtime factor "
              f"{result.realtime_factor:6.2f}  (position rms "
              f"{result.metrics['position_rms_error']:.2e} m)")
    profiler = cProfile.Profile()
    profiler.enable()
    diagrams.run("cascade-tracking-circle",
                 {**overrides, "plant": "compiled", "engine": "reference"},
                 duration=args.duration, progress=False)
    profiler.disable()
    stats = pstats.Stats(profiler)
    total = sum(v[2] for v in stats.stats.values())  # tottime over all functions
    cpp = sum(v[2] for k, v in stats.stats.items() if k[2] == "<built-in method "
              "pydrake.systems.analysis.AdvanceTo>")
    print(f"compiled run, share of time: C++ simulator {100 * cpp / total:4.1f} %, "
          f"Python {100 * (total - cpp) / total:4.1f} %")
    top = sorted(((v[2], k) for k, v in stats.stats.items() if k[0] != "~"), reverse=True)[:5]
    for seconds, (file, line, func) in top:
        print(f"  {seconds / total * 100:5.1f} %  {func}  ({file.rsplit('/', 1)[-1]}:{line})")


if __name__ == "__main__":
    main()
