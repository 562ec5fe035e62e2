"""Cost of chapter 4's controller (4.23): building it (from the derivation and kernel kept
on disk, or deriving and compiling them on a first run), the symbolic derivation itself
(Lie derivatives, relative degree, D), one evaluation of
its formulas (the kernel, and the generated Python it replaces), one call of the whole law
(coordinates, guard, formulas, auxiliary laws, D^-1), and the realtime factors of the
chapter-4 scenarios (reference engine).

Run: `python bench/cv.py`. Prints its figures and exits 0.
"""

import time

from cvdrake import diagrams
from cvdrake.compiled import compile_expressions
from cvdrake.controllers.cv import cv_path_following, on_path_state
from cvdrake.paths import SPLINE_COEFFICIENTS, Path

from timing import per_call  # bench/timing.py


def main():
    for path in (Path.spline(SPLINE_COEFFICIENTS, 3.0, (-5.0, 25.0)),
                 Path.level_circle(1.0, (0.0, 0.0, -10.0))):
        start = time.perf_counter()
        law = cv_path_following(path, period=0.001)
        build = time.perf_counter() - start
        tfl = law.tfl
        start = time.perf_counter()
        tfl._derive()  # what a first run pays (a run with the derivation on disk skips it)
        derive = time.perf_counter() - start
        x = on_path_state(path, 1.0, speed=1.0) + 0.01
        z = tfl.with_coordinates(x)
        python = compile_expressions(tfl.formulas, tfl.variables)
        print(f"{path.name:32s} law built {build:5.2f} s (derivation {derive:4.1f} s when "
              f"not on disk); formulas: kernel "
              f"{1e6 * per_call(lambda: tfl._all(z)):6.1f} us, Python "
              f"{1e6 * per_call(lambda: python(z), 200):6.0f} us; whole law "
              f"{1e6 * per_call(lambda: law.control(x, 1.0)):6.0f} us per call")
    for name in ("cv-spline-profiles", "cv-quadrotor-circle"):
        result = diagrams.run(name, progress=False)
        print(f"{name}: realtime factor {result.simulation_realtime_factor:.1f} (simulation "
              f"alone; {result.realtime_factor:.1f} with the build)")


if __name__ == "__main__":
    main()
