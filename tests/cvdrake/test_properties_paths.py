"""Property tests for `cvdrake.paths.Path`: random regular circles, lines and sinusoids and
random points (hypothesis)."""

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cvdrake.paths import Path, make_path
from cvdrake.scalar import cos, sin

SETTINGS = settings(max_examples=20, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
coordinate = st.floats(-10.0, 10.0, allow_nan=False)
point = st.tuples(coordinate, coordinate)


@st.composite
def paths(draw):
    kind = draw(st.sampled_from(["circle", "line", "sinusoid"]))
    if kind == "circle":
        return Path.circle(draw(st.floats(0.2, 20.0)), draw(point))
    if kind == "line":
        angle = draw(st.floats(-np.pi, np.pi))
        return Path.line(draw(point), (np.cos(angle), np.sin(angle)))
    return Path.sinusoid(draw(st.floats(0.0, 2.0)), draw(st.floats(0.1, 3.0)),
                         center=draw(point))


def _distance(path, lam, y):
    return float(np.linalg.norm(path.sigma(lam)[0] - y))


def _away_from_the_focal_set(path, y):
    """Points where the closest point is unique and non-degenerate: off the circle's centre,
    and (sinusoid) inside its curvature radius' reach."""
    if path.kind == "circle":
        return np.linalg.norm(y - path.center) > 0.05 * path.radius
    if path.kind == "sinusoid":
        a, b = path.amplitude, path.wavenumber
        return abs(y[1] - path.center[1]) <= abs(a) + 0.5 / max(a * b * b, 1e-9)
    return True


# checks: (4.15)
@SETTINGS
@given(paths(), point, st.floats(0.0, 1.0))
def test_the_closest_point_is_a_local_minimiser_of_the_distance(path, y, where):
    y = np.asarray(y)
    if path.kind == "sinusoid":  # a point above the checked stretch of the domain
        lo, hi = path.domain
        y = np.array([path.center[0] + lo + 0.2 + where * (hi - lo - 0.4), y[1]])
    assume(_away_from_the_focal_set(path, y))
    lam = path.closest_parameter(y)
    c, c1, _ = path.sigma(lam)
    scale = 1.0 + np.linalg.norm(y - c)
    assert abs((c - y) @ c1) <= 1e-9 * scale * np.linalg.norm(c1)  # first-order condition
    d = _distance(path, lam, y)
    for step in (1e-3, 1e-2, 1e-1):
        assert d <= _distance(path, lam + step, y) + 1e-12
        assert d <= _distance(path, lam - step, y) + 1e-12
    assert abs(path.distance(y)) == pytest.approx(d, abs=1e-12)
    if path.kind == "circle":  # the closed form
        assert d == pytest.approx(abs(np.linalg.norm(y - path.center) - path.radius), abs=1e-9)


# checks: (7.17) -- alpha1 vanishes on the path
@SETTINGS
@given(paths(), st.lists(st.floats(0.0, 1.0), min_size=1, max_size=5))
def test_s_vanishes_on_sigma_and_alpha1_with_it(path, fractions):
    lo, hi = path.domain
    for f in fractions:
        c = path.sigma(lo + f * (hi - lo))[0]
        assert np.max(np.abs(path.s(c))) <= 1e-9 * (1.0 + np.max(np.abs(c)))
        a1 = path.functions(c[0], c[1])[0]
        assert abs(a1) <= 1e-9 * (1.0 + np.max(np.abs(c)))


@SETTINGS
@given(paths(), st.lists(st.floats(0.0, 1.0), min_size=2, max_size=6, unique=True))
def test_the_arc_length_increases_along_the_path(path, fractions):
    lo, hi = path.domain
    lams = sorted(lo + f * (hi - lo) for f in fractions)
    assume(min(np.diff(lams)) > 1e-6 * (hi - lo))
    arcs = [path.arclength(lam) for lam in lams]
    assert all(b > a for a, b in zip(arcs, arcs[1:]))
    # never shorter than the chord, and exactly the parameter for arc-length curves
    for (l1, a1), (l2, a2) in zip(zip(lams, arcs), zip(lams[1:], arcs[1:])):
        chord = np.linalg.norm(path.sigma(l2)[0] - path.sigma(l1)[0])
        assert a2 - a1 >= chord - 1e-9
        if path.kind in ("circle", "line"):
            assert a2 - a1 == pytest.approx(l2 - l1, abs=1e-9)


# checks: (7.17) -- the gradients d_xy alpha_i
@SETTINGS
@given(paths(), point, st.floats(0.0, 1.0))
def test_the_closed_forms_have_the_gradients_of_their_values(path, y, where):
    y = np.asarray(y)
    assume(_away_from_the_focal_set(path, y))
    a1, g1, _, a2, g2, _ = path.functions(*y)
    h = 1e-6
    for k, e in enumerate(np.eye(2)):
        plus, minus = path.functions(*(y + h * e)), path.functions(*(y - h * e))
        assert (plus[0] - minus[0]) / (2 * h) == pytest.approx(g1[k], abs=1e-5 * (1 + abs(g1[k])))
        if path.kind != "circle":  # (the circle's atan2 jumps across its branch cut)
            assert (plus[3] - minus[3]) / (2 * h) == pytest.approx(g2[k],
                                                                   abs=1e-5 * (1 + abs(g2[k])))
    assert path.tangent_gain(*y) >= 0


@SETTINGS
@given(st.floats(-2.0, 2.0), st.floats(0.5, 3.0))
def test_paths_with_a_cusp_or_a_stop_are_refused(where, scale):
    with pytest.raises(ValueError, match="not regular"):
        Path(lambda l: [scale * (l - where) ** 3, scale * (l - where) ** 2],
             lambda y: [y[0] ** 2 * scale - y[1] ** 3], domain=(-3.0, 3.0), name="cusp")
    with pytest.raises(ValueError, match="not regular"):
        Path(lambda l: [where + 0.0 * l, scale + 0.0 * l], lambda y: [y[0] - where],
             domain=(0.0, 1.0), name="a point")


@SETTINGS
@given(st.floats(-1e3, 0.0), st.floats(0.0, 1e-13), st.floats(-np.pi, np.pi),
       st.sampled_from([np.nan, np.inf]))
def test_degenerate_thesis_paths_are_refused(radius, length, angle, bad):
    with pytest.raises(ValueError, match="radius must be > 0"):
        Path.circle(radius)
    with pytest.raises(ValueError, match="direction must be a non-zero"):
        Path.line((0.0, 0.0), (length * np.cos(angle), length * np.sin(angle)))
    with pytest.raises(ValueError, match="center must be a finite 2-vector"):
        Path.circle(1.0, (bad, 0.0))


def test_unknown_path_kinds_name_the_known_ones():
    with pytest.raises(ValueError, match="known kinds: circle, line, sinusoid"):
        make_path("ellipse")
    ellipse = Path(lambda l: [2 * cos(l), sin(l)], lambda y: [y[0] ** 2 / 4 + y[1] ** 2 - 1],
                   domain=(0, 2 * np.pi), closed=True, name="ellipse")
    assert not ellipse.has_closed_forms
    with pytest.raises(ValueError, match="no closed-form"):
        ellipse.functions(1.0, 0.0)
