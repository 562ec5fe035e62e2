"""`compare-attitude-laws`: every registered law from the same 150 deg start, with the claims
its page makes."""

import numpy as np
import pytest

from cvdrake import diagrams
from cvdrake.controllers import law_names
from cvdrake.diagrams.glossary import law_prefix
from cvdrake.diagrams.scenarios.compare import angle_degrees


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
