"""The sampled Lyapunov check of the F_{R,Omega} controller g' = -K g (beyond the thesis,
§8.2.1): V = |g|^2 / (2K) + |log E|^2 / 2 decreases on every sampled tracking state for
examples 1 and 2, fails for 3 and 4 only beyond 8 sin(theta) = theta (159.6 deg), and
fails near the identity for 5 (whose trace factor vanishes there); the law is exact through
the plant and the reduced dynamics on g = 0 have the closed-form dV_r/dt."""

import numpy as np
import pytest

from cvdrake.analysis.lyapunov import check_fro


@pytest.fixture(scope="module")
def reports():
    return {name: check_fro(name, samples=600) for name in "12345"}


@pytest.mark.parametrize("name", list("12345"))
@pytest.mark.slow
def test_the_law_is_exact_and_the_reduced_dynamics_are_first_order(reports, name):
    r = reports[name]
    assert r["samples"] + r["a2_fails"] == 600
    assert r["exactness_error"] < 1e-12
    assert r["reduced_rate_error"] < 1e-12


def test_where_the_composite_v_decreases(reports):
    for name in "12":
        assert reports[name]["violations"] == 0 and reports[name]["max_v_dot"] < 0
    for name in "34":
        r = reports[name]
        assert r["violations"] > 0  # close to pi the reduced flow stops (sin theta -> 0)
        assert r["min_angle_of_violation_deg"] > np.degrees(2.7859)  # 8 sin t = t
    five = reports["5"]
    assert five["violations"] > 0 and five["min_angle_of_violation_deg"] < 60.0


@pytest.mark.slow
def test_a_smaller_weight_on_g_loses_examples_1_and_2():
    """Negative control: with alpha K = 1/20 < 1/4 the cross term phi . g wins somewhere."""
    for name in "12":
        assert check_fro(name, samples=600, alpha=0.01)["violations"] > 0


@pytest.mark.parametrize("kwargs,match", [
    ({"K": -1.0}, "K must be a positive number"), ({"alpha": 0.0}, "alpha must be"),
    ({"samples": 0}, "samples must be a positive integer"),
    ({"tolerance": -1.0}, "tolerance must be"), ({"body": "quad"}, "RigidBodyParams"),
])
def test_bad_arguments_are_refused_in_one_line(kwargs, match):
    with pytest.raises(ValueError, match=match) as info:
        check_fro("2", **kwargs)
    assert "\n" not in str(info.value)
