"""The hover cascade closed on an attitude filter (beyond the thesis, §8.2.4), linearised:
the filter-free eigenvalues stay, the filter's own modes are the closed form's, and the
complementary filter's gains lose the cascade exactly at the closed-form boundary of its
error dynamics (checked by the period map and by runs)."""

import numpy as np
import pytest

from cvdrake.analysis.cascade import (
    cascade_spectrum,
    filter_gain_sweep,
    filter_spectra,
    hover_filter,
)
from cvdrake.attitude_filters import error_modes


@pytest.fixture(scope="module")
def spectra():
    return filter_spectra()


def test_a_filter_keeps_the_cascade_eigenvalues_and_adds_its_closed_form_modes(spectra):
    none = spectra["none"]
    assert none["spectral_radius"] == pytest.approx(0.98356, abs=1e-5)
    for kind in ("complementary", "mekf"):
        s = spectra[kind]
        assert s["states"] > none["states"]
        assert s["shift"] < 1e-5, (kind, s["shift"])  # 1.2e-6 and 1.0e-6
        assert s["prediction_error"] < 1e-5, (kind, s["prediction_error"])
        # the bias estimation is the cascade's slowest mode, slower than the outer loop
        assert s["slowest"][0].real == pytest.approx(-s["bias_mode_rate"], rel=1e-5)
        assert s["time_scales"]["outer_over_bias_mode"] > 5.0
        assert s["time_scales"]["attitude_mode_over_inner"] > 10.0
    # the complementary filter's rates: the roots of s^2 + k_P s + k_I, near k_I / k_P and k_P
    c = spectra["complementary"]
    assert c["bias_mode_rate"] == pytest.approx(0.3, rel=0.01)
    z = error_modes(100.0, 30.0, 1e-3) ** 10
    assert c["filter_modes"] == pytest.approx(sorted(np.repeat(np.abs(z), 3)), abs=1e-5)


def test_the_rectangle_rule_would_couple_the_vehicle_into_the_filter(monkeypatch):
    """Propagating with the previous sample's rate alone moves the filter-free eigenvalues by
    about 2.8e-4, two orders above the trapezoidal rule's (the module doc's claim)."""
    import cvdrake.attitude_filters as filters

    base = cascade_spectrum(2.0, 10.0)["mu"]
    for T in (float, filters.AutoDiffXd):
        impl = filters.ComplementaryFilter_[T]
        original = impl._step

        def rectangle(self, R, b, omega_prev, omega, extra, R_m, first, _step=original):
            return _step(self, R, b, omega_prev, omega_prev, extra, R_m, first)

        monkeypatch.setattr(impl, "_step", rectangle)
    mu = cascade_spectrum(2.0, 10.0, estimator=hover_filter("complementary"))["mu"]
    shift = max(np.min(np.abs(mu - b)) for b in base[np.abs(base) > 1e-9])
    assert 1e-4 < shift < 1e-3, shift


@pytest.mark.slow
def test_the_gain_sweep_loses_the_cascade_at_the_closed_form_boundary():
    points = filter_gain_sweep(((1990.0, 30.0), (2010.0, 30.0), (100.0, 3.7e6),
                                (100.0, 3.9e6)))
    assert [p["stable"] for p in points] == [True, False, True, False]
    for p in points:
        # to 1e-8 where stable; 0.4 % at k_I = 3.9e6, where the mode grows 16-fold a period
        assert p["spectral_radius"] == pytest.approx(p["predicted_radius"],
                                                     rel=1e-6 if p["stable"] else 1e-2)
        # the filter's own modes, also where the filter-free radius is the larger: 4e-6
        # with real modes (k_I = 30), 3e-3 where they ring at the sampling rate (k_I 3.7e6)
        assert p["mode_error"] < (1e-5 if p["k_I"] == 30.0 else 1e-2), p
        inside = p["k_P"] < p["boundary_k_P"] and p["k_I"] < p["boundary_k_I"]
        assert inside == p["stable"]
        if p["stable"]:
            assert p["final_error_m"] < 0.1, p  # from 0.2 m in 3 s, bias estimate off
        else:
            assert p["final_error_m"] > 1.0, p  # 9 m and 35 m: diverging


@pytest.mark.parametrize("call,match", [
    (lambda: filter_gain_sweep([(100.0, 30.0)], duration=-1.0), "duration must be a positive"),
    (lambda: filter_gain_sweep((100.0, 30.0)), "a non-empty list of .k_P, k_I. pairs"),
    (lambda: filter_gain_sweep([(1.0, 2.0, 3.0)], simulate=False), "each point must be"),
    (lambda: hover_filter("mekf", k_P=100.0), "the complementary filter's gains"),
    (lambda: hover_filter("kalman"), "unknown attitude filter"),
])
def test_bad_arguments_are_refused_in_one_line(call, match):
    with pytest.raises(ValueError, match=match) as info:
        call()
    assert "\n" not in str(info.value)
