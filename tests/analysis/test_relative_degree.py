import pytest

from cvdrake.analysis import relative_degree as rd


# checks: (3.7)
def test_car_is_3_7_up_to_sign():
    r = rd.car()
    assert r["relative_degree"] == [3, 3] and r["internal_dimension"] == 0
    assert r["det_D_ratio_to_3_7"]["min"] == pytest.approx(-1.0, abs=1e-9)
    assert r["det_D_ratio_to_3_7"]["max"] == pytest.approx(-1.0, abs=1e-9)


# checks: (4.13) (4.16) (4.19) -- ERRATA 22
@pytest.mark.parametrize("path", ["circle", "spline"])
@pytest.mark.slow
def test_cv_extended_model_has_relative_degree_4_4_4_2_and_4_19_without_l2(path):
    r = rd.cv_extended(path, samples=4)
    assert r["relative_degree"] == [4, 4, 4, 2] and r["internal_dimension"] == 0
    ratio = r["det_D_ratio_to_4_19_without_l2"]
    assert ratio["min"] == pytest.approx(-1.0, abs=1e-8)
    assert ratio["max"] == pytest.approx(-1.0, abs=1e-8)


# checks: (5.4) (5.6) (5.8) (5.9) -- ERRATA 7
@pytest.mark.slow
def test_failed_rotor_relative_degree_annihilator_and_5_9():
    r = rd.failed_rotor(samples=4)
    assert r["relative_degree"] == [4, 4, 4] and r["internal_dimension"] == 2
    assert r["annihilator_corrected_mu2"] < 1e-12 < 1.0 < r["annihilator_printed_mu2"]
    ratio = r["det_dT_ratio_to_5_9"]  # a constant: (5.9) up to the scale of mu2 and sigma'
    assert ratio["max"] - ratio["min"] < 1e-9 * abs(ratio["min"])


# checks: (7.18) (7.19) (7.20)
def test_xy_outer_loop_is_7_20():
    r = rd.xy_outer_loop()
    assert r["relative_degree"] == [2, 2]
    assert r["det_D_ratio_to_7_20"]["min"] == pytest.approx(1.0, abs=1e-12)
    assert r["det_D_ratio_to_7_20"]["max"] == pytest.approx(1.0, abs=1e-12)
