"""Speed of the chapter-3 loop: per-call costs of the path-following law (circle: closed-form
tangential function; sinusoid: closest point and arc length computed per call) and of one
EKF update, the fast engine's kernels per 10 ms event, and the realtime factor of
`car-circle` (IPS noise, EKF, 100 Hz) on both engines.

Run: `python bench/car.py`. Prints its figures and exits 0.
"""

import numpy as np

from cvdrake import diagrams
from cvdrake.controllers.car import car_model, car_path_following, on_path_state
from cvdrake.diagrams.car import build_car_loop
from cvdrake.estimation import ExtendedKalmanFilter
from cvdrake.paths import Path
from cvdrake.sensors import NoiseProfile

from timing import per_call  # bench/timing.py


def main():
    for path in (Path.circle(1.3), Path.sinusoid(0.8, 1.0)):
        ctrl = car_path_following(path, speed=0.3)
        x = on_path_state(path, 1.0) + np.array([0.05, -0.03, 0.1, 0.02, 0.01, 0.0])
        print(f"path-following law, {path.name:28s} per call {1e6 * per_call(lambda: ctrl.control(x, 0.0)):7.0f} us")
    for substeps in (1, 2, 4):
        ekf = ExtendedKalmanFilter(car_model(), lambda z: z[:3], period=0.01,
                                   Q=np.eye(6) * 1e-6, R=np.eye(3) * 1e-6, x0=np.zeros(6),
                                   P0=np.eye(6), angles=(2,), substeps=substeps)
        P = np.eye(6)
        x = np.array([0.0, 0.0, 0.3, 0.1, 0.0, 0.0])
        cost = per_call(lambda: ekf.step(x, P, [0.1, 0.2], [0.0, 0.0, 0.3]), 300)
        print(f"EKF update, 6 states, {substeps} RK4 substeps per period   per call "
              f"{1e6 * cost:7.0f} us")
    loop, _ = build_car_loop(Path.circle(1.3), noise=NoiseProfile("table-4.1", 100.0),
                             engine="fast")
    kernel = loop.truth.kernel
    state = kernel.CreateDefaultContext().get_discrete_state_vector().CopyToVector()
    state.setflags(write=False)
    noise, coordinates = np.zeros(3), np.zeros(0)
    cost = per_call(lambda: kernel.kernels.control(
        2e-4, kernel.kernels.estimate(2e-4, state, noise), coordinates))
    print(f"fast engine, one 10 ms event's kernels (car, EKF, law)   per call "
          f"{1e6 * cost:7.0f} us")
    for engine in ("reference", "fast"):
        result = diagrams.run("car-circle", {"engine": engine}, duration=30.0,
                              progress=False)
        print(f"car-circle (IPS noise, EKF, 100 Hz), 30 s, {engine} engine: realtime factor "
              f"{result.simulation_realtime_factor:.1f} (simulation alone; "
              f"{result.realtime_factor:.1f} with the build)")


if __name__ == "__main__":
    main()
