import numpy as np
import pytest

from cvdrake.analysis.lyapunov import (
    check_attitude_candidate,
    check_body_rate_drag,
    region_of_attraction,
    sample_attitude_states,
)
from cvdrake.so3 import distance, is_rotation


def test_samples_respect_the_region():
    states = sample_attitude_states(500, max_lambda=1.0, max_rate=2.0, seed=3)
    lam = [distance(Rd, R) for R, _, Rd, _, _ in states]
    assert max(lam) <= 1.0 + 1e-12 and min(lam) < 0.2
    assert all(is_rotation(R) for R, *_ in states[:20])
    assert max(np.linalg.norm(W) for _, W, *_ in states) <= 2.0


# checks: (6.12) (6.19)
@pytest.mark.slow
def test_exact_law_and_scalar_6_19_have_no_violation_on_10_4_states():
    for name in ("exact", "6.19"):
        rep = check_attitude_candidate(name, K1=9.0, K2=6.0,
                                       samples=10000 if name == "6.19" else 3000)
        assert rep.violations.size == 0 and rep.max_v_dot < 0


# checks: (6.14) (6.15) -- the printed V fails, ERRATA 15
def test_anisotropic_gains_and_the_printed_v_fail_where_the_report_says():
    aniso = check_attitude_candidate("6.19", K1=np.diag([4.0, 9.0, 25.0]), samples=2000)
    printed = check_attitude_candidate("6.19-printed", K1=9.0, samples=2000)
    assert 0.05 < aniso.summary()["violation_fraction"] < 0.5
    assert printed.summary()["violation_fraction"] > 0.2
    # near R_d both still decrease: the failures are away from the equilibrium
    assert aniso.summary()["min_lambda_of_violation"] > 0.5


# checks: (5.14) (5.16)
def test_lemma_5_6_1_holds_with_the_proof_s_rate():
    rep = check_body_rate_drag(samples=10000)
    assert rep.violations.size == 0 and rep.bound_error < 1e-9


# checks: (6.23)
@pytest.mark.slow
def test_region_of_attraction_of_6_23_matches_lambda_below_2():
    runs = region_of_attraction(samples=24, seed=1)
    for lam, converged in runs:
        if lam < 1.9:
            assert converged, lam
        if lam > 2.05:
            assert not converged, lam
