"""The F_{R,Omega} controller on chapter 6's starts: fro-stabilization from 179.94 deg and
fro-flips, on the vehicle block's IMU at 1 kHz; example 5 stops where A2 fails."""

import numpy as np
import pytest

from cvdrake import diagrams
from cvdrake.diagrams.simulation import SimulationError


@pytest.mark.slow
def test_fro_stabilization_recovers_from_179_94_deg_on_g_zero():
    r = diagrams.run("fro-stabilization")
    m = r.metrics
    assert m["initial_attitude_error"] > 2.8 and m["final_attitude_error"] < 1e-3
    assert m["g_final"] < 1e-6  # on g = 0, up to what the 1 kHz sampling leaves
    assert m["max_torque"] < 3.0  # softer than (6.19)'s 5 N m from the same start
    g = r.series["g"]  # g' = -K g is exact in continuous time (tests/cvdrake); sampled at
    late = g.t >= 4.0  # 1 kHz a residual proportional to the attitude error remains
    assert np.abs(g.data[late]).max() < 1e-4


def test_fro_flips_track_the_flips():
    r = diagrams.run("fro-flips", duration=6.0)
    assert r.metrics["steady_state_attitude_error_max"] < 1e-3  # 4.8-6 s (20 s: below 1e-6)
    assert r.metrics["revolutions"] > 2.0


@pytest.mark.slow
def test_example_five_stops_where_its_differential_vanishes():
    with pytest.raises(SimulationError) as info:
        diagrams.run("fro-stabilization", {"attitude.function": "5"})
    err = info.value
    assert err.status == "stopped" and "A2 fails here" in err.reason
    assert "\n" not in err.reason and err.result.stop_time < 10.0


@pytest.mark.slow
def test_fro_noise_compares_the_laws_over_the_same_seeds():
    """Short version of `fro-noise` (2 seeds, 16 s): the same torque noise (both laws put
    the gain 6 on the rate), a larger steady attitude error for example 2, whose slow root
    is -1 against (6.19)'s double -3; settling and peak torque as without noise."""
    m = diagrams.run("fro-noise", {"seeds": 2, "duration": 16.0}).metrics
    assert m["torque_ratio"] == pytest.approx(1.0, abs=0.02)  # 0.9999 over 6 seeds, 20 s
    assert 1.1 < m["lambda_ratio"] < 2.0  # 1.36 over 6 seeds
    assert 5e-4 < m["baseline_steady_state_attitude_error_mean"] < 2e-3
    assert m["fro_settled_fraction"] == m["baseline_settled_fraction"] == 1.0
    assert m["fro_settling_time_mean"] == pytest.approx(6.35, abs=0.2)
    assert m["baseline_settling_time_mean"] == pytest.approx(2.8, abs=0.2)
    assert m["fro_max_torque_mean"] < 3.0 < m["baseline_max_torque_mean"]


def test_fro_noise_refuses_a_fractional_seed_count():
    with pytest.raises(ValueError, match="'seeds': expected an integer") as info:
        diagrams.run("fro-noise", {"seeds": 2.5})
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="seeds"):
        diagrams.run("fro-noise", {"seeds": 0})
    with pytest.raises(ValueError, match="seeds run k with seed \\+ k"):  # seeds <= 1000
        diagrams.run("fro-noise", {"seeds": 3}, seed=2**32 - 2)
