"""`compare-attitude-laws`: every registered law from the same 150 deg start, with the claims
its page makes."""

import numpy as np
import pytest

from cvdrake import diagrams
from cvdrake.controllers import law_names
from cvdrake.diagrams.glossary import law_prefix
from cvdrake.diagrams.scenarios.compare import angle_degrees
from cvdrake.diagrams.simulation import SimulationError


@pytest.mark.slow
def test_every_law_flies_the_same_start_and_the_comparison_says_how():
    result = diagrams.run("compare-attitude-laws", plots=False, progress=False)
    m = result.metrics
    assert result.status == "ok"
    assert {law_prefix(law) + "settled" for law in law_names()} <= set(m)
    for law in ("6.19", "exact", "lee-se3", "linear", "fro"):
        p = law_prefix(law)
        assert m[p + "settled"] == 1.0 and m[p + "settling_time"] < 7.0, law
        assert m[p + "overshoot"] < 0.01 and m[p + "rise_time"] < 3.0, law
    # (6.23) from beyond its domain ends at its other equilibrium, the half turn
    assert m["law_6_23_settled"] == 0.0 and m["laws_unsettled"] == 1.0
    final = angle_degrees({k[len("law_6_23_"):]: v for k, v in result.series.items()
                           if k.startswith("law_6_23_")})[-1]
    assert final > 179.0
    # the SE(3) baseline starts slowly near a half turn, with a fifth of (6.19)'s torque
    assert m["law_lee_se3_max_torque"] < m["law_6_19_max_torque"] / 4.0
    assert m["law_lee_se3_rise_time"] > 1.4 * m["law_6_19_rise_time"]
    assert np.isclose(m["law_6_19_revolutions"], m["law_lee_se3_revolutions"], atol=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_a_law_that_refuses_the_start_is_a_row_of_the_comparison_not_its_end(engine):
    """From a half turn (6.23) refuses the start (its D is singular there); the others fly,
    and a run too short to settle is "unsettled", never "ok"."""
    result = diagrams.run("compare-attitude-laws", {"engine": engine,
                                                    "initial.rotvec": [np.pi, 0.0, 0.0]},
                          duration=1.0, plots=False, progress=False)
    assert result.status == "unsettled"
    assert result.metrics["law_6_23_settled"] == 0.0
    assert result.notes["law_6_23_settled"].startswith("refused the start: LocalController")
    assert result.metrics["laws_unsettled"] == len(law_names())
    assert "law_6_19_max_torque" in result.metrics


@pytest.mark.slow
def test_compare_controllers_flies_each_controller_on_each_case_and_says_which_failed():
    """The claims of the README's table: on the circle the thesis' rate terms keep 6 mm
    where the LQR (none) lags by 3.6 cm; with 10 % mass error the LQR's stiffer height
    loop sags a quarter as much; upside down the SE(3) law does not converge (a row with
    its note) and the LQR recovers later; the LQR settles the steps faster, with more
    tilt; (7.5) over the SE(3) law is (7.5) over (6.19) wherever both fly; integral
    action removes most of the sag."""
    result = diagrams.run("compare-controllers", plots=False, progress=False)
    m = result.metrics
    assert result.status == "ok" and m["runs_not_converged"] == 4.0
    assert 0.004 < m["thesis_circle_position_rms_error"] < 0.008
    assert 0.03 < m["lqr_circle_position_rms_error"] < 0.04
    assert m["lqr_model_error_position_rms_error"] < m["thesis_model_error_position_rms_error"] / 3
    assert m["thesis_upside_down_recovered"] == 1.0
    assert m["lqr_upside_down_recovery_time"] > m["thesis_upside_down_recovery_time"]
    assert m["lee_se3_upside_down_converged"] == 0.0
    assert result.notes["lee_se3_upside_down_converged"].startswith("diverged")
    assert m["lqr_fast_circle_converged"] == 0.0  # no rate feed-forward at 48 deg of tilt
    for case in ("position_step", "attitude_step"):
        assert m[f"lqr_{case}_step_settling_time"] < m[f"thesis_{case}_step_settling_time"]
        assert m[f"lqr_{case}_max_torque"] > m[f"thesis_{case}_max_torque"]
        assert m[f"thesis_{case}_step_overshoot"] < 0.01
    for case in ("circle", "fast_circle", "position_step"):
        assert m[f"lee_se3_{case}_position_rms_error"] == pytest.approx(
            m[f"thesis_{case}_position_rms_error"], rel=0.1), case
    # integral action: a sixth of the sag with model error, bought with a slower, 38 %
    # overshooting step (the integral of the step's error) and a slower recovery
    assert m["thesis_integral_model_error_position_rms_error"] < \
        m["thesis_model_error_position_rms_error"] / 5
    assert m["thesis_integral_position_step_step_overshoot"] == pytest.approx(0.38, abs=0.02)
    assert m["thesis_integral_position_step_step_settling_time"] > \
        1.5 * m["thesis_position_step_step_settling_time"]
    assert m["thesis_integral_upside_down_recovery_time"] > \
        m["thesis_upside_down_recovery_time"]
    # the LQR's faster steps overshoot (their signed errors cross zero)
    assert m["lqr_attitude_step_step_overshoot"] == pytest.approx(0.19, abs=0.02)
    # PX4 at its default position gains (k_x 2.1, k_v 1.8 in x, y) and without the rate
    # terms lags the circle by 21 cm; its flip, limited to 220 deg/s, falls 10 m
    assert m["px4_circle_position_rms_error"] == pytest.approx(0.21, abs=0.01)
    assert m["px4_upside_down_converged"] == 0.0
    assert m["px4_attitude_step_step_overshoot"] == pytest.approx(0.067, abs=0.01)


@pytest.mark.slow
def test_compare_controllers_gives_the_same_numbers_on_both_engines():
    runs = {engine: diagrams.run("compare-controllers", {"case": "attitude_step",
                                                         "engine": engine},
                                 duration=3.0, plots=False, progress=False)
            for engine in ("fast", "reference")}
    assert {e: r.engine for e, r in runs.items()} == {"fast": "fast", "reference": "reference"}
    for name, value in runs["reference"].metrics.items():
        assert runs["fast"].metrics[name] == pytest.approx(value, rel=1e-6, abs=1e-9), name


@pytest.mark.slow
def test_a_comparison_whose_every_run_diverged_is_diverged_naming_each():
    with pytest.raises(SimulationError) as err:
        diagrams.run("compare-controllers", {"case": "circle", "noise.scale": 1000.0},
                     duration=3.0, plots=False, progress=False)
    assert err.value.status == "diverged"
    assert err.value.reason.startswith("every run of the comparison diverged; thesis_circle: "
                                     "diverged at t = ")
