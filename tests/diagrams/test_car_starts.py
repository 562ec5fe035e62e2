"""The car's loop with the EKF from starts off the path: up to 1 m off the circle and the
sinusoid, every heading (45 deg apart), the servo at 0 or +-20 deg. Each run converges
(steady-state path error below 1 cm with Table 4.1 noise and the 7 deg linkage error;
without either, below 1e-6 m on the circle and at the sampled law's own floor on the
sinusoid) or stops where the law's decoupling matrix is singular (the car stops: v + x5 =
0), with that message; nothing else (the EKF does not diverge). The full grid (720 starts
per path and noise) is the same claim at 60 s; these are 12 of them per path."""

import numpy as np
import pytest

from cvdrake import diagrams
from cvdrake.diagrams.simulation import RunDiverged, SimulationError

HEADINGS = np.radians(np.arange(0, 360, 45))
STEERING = (0.0, 20.0, -20.0)
OFFSETS = (-1.0, -0.5, 0.5, 1.0)  # m, off the path along its normal (roughly)
NOISY = {}  # the scenario's defaults: Table 4.1 noise (x100), 7 deg linkage error
EXACT = {"noise.profile": "none", "linkage_error_deg": 0.0}
# without noise: the circle's steady state is exact; on the sinusoid the 100 Hz law leaves
# 3.1e-6 m of its own (fed the true state; 3.2e-7 m at 1 kHz: the sampling's, tested below)
LIMITS = {("car-circle", "noisy"): 0.01, ("car-sinusoid", "noisy"): 0.01,
          ("car-circle", "exact"): 1e-6, ("car-sinusoid", "exact"): 4e-6}
DURATION = 40.0


def _circle_start(k):
    angle = np.radians(45.0 * k + 10.0)
    radius = 1.3 + OFFSETS[k % len(OFFSETS)]
    return [radius * np.cos(angle), radius * np.sin(angle)]


def _sinusoid_start(k):
    lam = -1.5 + 0.5 * (k % 6)  # early on the path: 40 s at 0.3 m/s stay on its domain
    return [lam, 0.8 * np.cos(lam) + OFFSETS[k % len(OFFSETS)]]


def _grid(start):
    """Every heading, every servo angle, each start from its own point (12 starts: half of
    the heading-by-servo pairs)."""
    pairs = [(h, s) for h in range(len(HEADINGS)) for s in range(len(STEERING))][::2]
    return [(start(3 * h + s), float(HEADINGS[h]), STEERING[s]) for h, s in pairs]


def _outcome(scenario, overrides, point, heading, steering, engine="fast", duration=DURATION):
    config = {**overrides, "engine": engine, "initial.pose": [*point, heading],
              "initial.steering_deg": steering}
    try:
        r = diagrams.run(scenario, config, duration=duration, plots=False, progress=False)
        return r.status, r.metrics["steady_state_path_error"], None
    except RunDiverged as err:
        return err.result.status, err.result.metrics.get("steady_state_path_error"), \
            str(err)
    except SimulationError as err:
        return err.status, None, str(err)


@pytest.mark.parametrize("noise", ["noisy", "exact"])
@pytest.mark.parametrize("scenario, start", [("car-circle", _circle_start),
                                             ("car-sinusoid", _sinusoid_start)])
@pytest.mark.slow
def test_from_any_start_the_car_converges_or_names_the_singular_decoupling_matrix(
        scenario, start, noise):
    overrides = NOISY if noise == "noisy" else EXACT
    converged, failures = 0, []
    for point, heading, steering in _grid(start):
        status, error, message = _outcome(scenario, overrides, point, heading, steering)
        if status == "ok" and error < LIMITS[scenario, noise]:
            converged += 1
        elif not (status == "stopped" and "decoupling matrix singular" in message
                  and "v + x5 = 0" in message):
            failures.append((np.round(point, 3).tolist(), round(np.degrees(heading)),
                             steering, status, error, message))
    assert not failures, "\n".join(map(str, failures))
    assert converged >= 8, converged  # most starts converge; the rest stop the car


@pytest.mark.parametrize("point, heading, steering", [
    ([0.3, 0.0], np.pi, 0.0),          # inside the circle, heading along the x1 axis
    ([2.3, 0.4], -np.pi / 4, -20.0),   # outside, servo turned against the path
])
@pytest.mark.slow
def test_the_reference_engine_agrees_from_starts_off_the_path(point, heading, steering):
    fast = _outcome("car-circle", NOISY, point, heading, steering, duration=15.0)
    ref = _outcome("car-circle", NOISY, point, heading, steering, engine="reference",
                   duration=15.0)
    assert fast[0] == ref[0] and ref[0] in ("ok", "unsettled")
    assert ref[1] == pytest.approx(fast[1], rel=1e-3)


def test_the_sinusoids_floor_without_noise_is_the_sampled_laws():
    ideal = {**EXACT, "estimator": "none"}
    floors = [diagrams.run("car-sinusoid", {**ideal, "tfl.period": period},
                           duration=DURATION, plots=False, progress=False
                           ).metrics["steady_state_path_error"] for period in (0.01, 0.001)]
    assert 1e-6 < floors[0] < LIMITS["car-sinusoid", "exact"]
    assert floors[1] < floors[0] / 5  # it shrinks with the sampling period
