"""Step metrics (`cvdrake.diagrams.metrics.step_metrics`) against the closed forms of a
second-order step response, sampled, and the refusals of what is not a step."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from cvdrake.diagrams.metrics import step_metrics


def _second_order(zeta, omega):
    """The unit step response of omega^2 / (s^2 + 2 zeta omega s + omega^2), 0 < zeta < 1."""
    wd = omega * math.sqrt(1.0 - zeta ** 2)
    phi = math.acos(zeta)

    def y(t):
        return 1.0 - np.exp(-zeta * omega * t) * np.sin(wd * t + phi) / math.sqrt(1 - zeta ** 2)
    return y, wd


@settings(max_examples=30, deadline=None)
@given(zeta=st.floats(0.15, 0.9), omega=st.floats(0.5, 20.0),
       start=st.floats(-5.0, 5.0), size=st.floats(0.2, 10.0), up=st.booleans())
def test_the_metrics_of_a_second_order_response_are_its_closed_forms(zeta, omega, start, size,
                                                                      up):
    """Overshoot exp(-pi zeta / sqrt(1 - zeta^2)) at the peak time pi / omega_d; rise and 2 %
    settling times by root finding on the closed form (another route), all read from 20,000
    samples, for a step up or down from any start."""
    y, wd = _second_order(zeta, omega)
    final = start + (size if up else -size)
    end = 12.0 / (zeta * omega)
    t = np.linspace(0.0, end, 20001)
    got = step_metrics(t, start + (final - start) * y(t), start, final)
    assert got.overshoot == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)),
                                          rel=1e-5)
    assert got.peak_time == pytest.approx(math.pi / wd, abs=2 * end / 20000)
    t10 = brentq(lambda s: y(s) - 0.1, 0.0, math.pi / wd)
    t90 = brentq(lambda s: y(s) - 0.9, 0.0, math.pi / wd)
    assert got.rise_time == pytest.approx(t90 - t10, rel=1e-4, abs=1e-6)
    # the last time |y - 1| = 0.02: the largest root of that band crossing before `end`
    grid = np.linspace(0.0, end, 200001)
    outside = np.nonzero(np.abs(y(grid) - 1.0) > 0.02)[0][-1]
    settle = brentq(lambda s: abs(y(s) - 1.0) - 0.02, grid[outside], grid[outside + 1])
    assert got.settling_time == pytest.approx(settle, abs=end / 20000)


def test_a_response_without_overshoot_or_that_never_arrives():
    t = np.linspace(0.0, 10.0, 1001)
    first_order = step_metrics(t, 1.0 - np.exp(-t), 0.0, 1.0)
    assert first_order.overshoot == 0.0 and first_order.peak_time is None
    assert first_order.rise_time == pytest.approx(math.log(9.0), rel=1e-4)
    assert first_order.settling_time == pytest.approx(math.log(50.0), rel=1e-4)
    slow = step_metrics(t, 0.05 * t, 0.0, 1.0)  # 50 % of the way at the end
    assert slow.rise_time is None and slow.settling_time is None


@pytest.mark.parametrize("t, y, start, final, fragment", [
    (np.arange(3.0), np.zeros(3), 1.0, 1.0, "non-zero step"),
    (np.arange(3.0), np.zeros(2), 0.0, 1.0, "matching t and y"),
    (np.arange(3.0), np.zeros(3), 0.0, math.inf, "non-zero step"),
])
def test_what_is_not_a_step_is_refused_in_one_line(t, y, start, final, fragment):
    with pytest.raises(ValueError, match=fragment):
        step_metrics(t, y, start, final)
