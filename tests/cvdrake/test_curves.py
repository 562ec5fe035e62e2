"""The general path type of Definition 4.2.1 (`cvdrake.paths.Path`)."""

import numpy as np
import pytest
from pydrake.symbolic import Evaluate, Variable

from cvdrake.paths import Path
from cvdrake.scalar import cos, sin


def _dense_closest(path, y, n=200001):
    lam = np.linspace(*path.domain, n)
    pts = np.array([path.sigma(x)[0] for x in lam[::100]])
    k = np.argmin(np.sum((pts - y) ** 2, axis=1)) * 100
    fine = lam[max(k - 100, 0):k + 101]
    pts = np.array([path.sigma(x)[0] for x in fine])
    return fine[np.argmin(np.sum((pts - y) ** 2, axis=1))]


# checks: (4.15)
def test_closest_point_and_arc_length_of_the_thesis_paths():
    circle = Path.circle(1.3, center=(0.5, -0.2))
    y = np.array([2.0, 1.0])
    theta = np.arctan2(1.2, 1.5)
    assert circle.closest_parameter(y) == pytest.approx(1.3 * theta, abs=1e-12)
    assert circle.distance(y) == pytest.approx(np.hypot(1.5, 1.2) - 1.3, abs=1e-12)
    assert circle.arclength(2.0) == pytest.approx(2.0, abs=1e-12)
    sinusoid = Path.sinusoid(0.8, 1.0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        y = np.array([rng.uniform(0, 8), rng.uniform(-1.2, 1.2)])
        lam = sinusoid.closest_parameter(y)
        c, c1, _ = sinusoid.sigma(lam)
        assert abs((c - y) @ c1) < 1e-12  # the first-order condition of (4.15)
        assert lam == pytest.approx(_dense_closest(sinusoid, y), abs=1e-4)
    # arc length of (l, 0.8 cos l) from -2 to 3 against a dense trapezoid rule
    lam = np.linspace(-2.0, 3.0, 200001)
    speed = np.sqrt(1 + (0.8 * np.sin(lam)) ** 2)
    assert sinusoid.arclength(3.0) == pytest.approx(np.trapezoid(speed, lam), abs=1e-8)
    line = Path.line((1.0, 1.0), (3.0, 4.0))
    assert line.distance([1.0 - 0.8, 1.0 + 0.6]) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("path", [Path.circle(1.3, center=(0.5, -0.2)),
                                  Path.circle(0.7, implicit="quadratic"),
                                  Path.line((1.0, 1.0), (3.0, 4.0)),
                                  Path.level_circle(1.5, (0.5, 0.0, -2.0))],
                         ids=["circle", "quadratic-circle", "line", "level-circle"])
def test_closed_form_distances_are_the_closest_points_distances(path):
    rng = np.random.default_rng(1)
    for _ in range(20):
        y = rng.uniform(-3.0, 3.0, path.dim)
        c = path.sigma(path.closest_parameter(y))[0]
        signed = np.linalg.norm(y - c) * (np.sign(path.s(y)[0]) if path.dim == 2 else 1.0)
        assert path.distance(y) == pytest.approx(signed, abs=1e-12)


def test_irregular_or_inconsistent_paths_are_refused_with_the_reason():
    with pytest.raises(ValueError, match="not regular"):
        Path(lambda l: [l ** 3, l ** 2], lambda y: [y[1] ** 3 - y[0] ** 2], domain=(-1, 1.3),
             name="cusp")
    with pytest.raises(ValueError, match="s does not vanish on sigma"):
        Path(lambda l: [l, l], lambda y: [y[1] - 2 * y[0]], domain=(-1, 1), name="wrong s")
    with pytest.raises(ValueError, match="not a regular value"):
        Path(lambda l: [l, 0 * l], lambda y: [y[1] ** 2], domain=(-1, 1), name="double zero")
    with pytest.raises(ValueError, match="closed, but"):
        Path(lambda l: [cos(l), sin(l)], lambda y: [y[0] ** 2 + y[1] ** 2 - 1],
             domain=(0, 3), closed=True)
    with pytest.raises(ValueError, match="domain"):
        Path.sinusoid(domain=(1.0, 1.0))


def test_a_path_in_space_with_the_corrected_implicit_form_of_5_7():
    """§5.7: sigma(l) = (l, cos l, sin l + 3); ERRATA 9: s2 = y3 - sin y1 - 3."""
    def sigma(l):
        return [l, cos(l), sin(l) + 3.0]

    helix = Path(sigma, lambda y: [y[1] - cos(y[0]), y[2] - sin(y[0]) - 3.0],
                 domain=(0.0, 10.0), name="5.7")
    assert helix.dim == 3
    assert helix.closest_parameter([2.0, np.cos(2.0), np.sin(2.0) + 3.0]) == \
        pytest.approx(2.0, abs=1e-12)
    with pytest.raises(ValueError, match="s does not vanish"):  # the printed "+ sin"
        Path(sigma, lambda y: [y[1] - cos(y[0]), y[2] + sin(y[0]) - 3.0], domain=(0.0, 10.0))


def test_the_implicit_tangential_coordinates_have_the_right_differential():
    """d/dy of S(varpi(y)) by finite differences against the gradient formula."""
    path = Path.sinusoid(0.8, 1.0)
    y_sym = np.array([Variable("a"), Variable("b")])
    out = path.tangential_output(y_sym)
    lam_c, arc_c = out.coordinates
    y = np.array([1.3, 0.2])
    lam = path.closest_parameter(y)
    env = {y_sym[0]: y[0], y_sym[1]: y[1], lam_c.symbol: lam}
    grad = np.array([float(e.Evaluate(env)) for e in arc_c.gradient(y_sym)])
    h = 1e-6
    fd = [(path.arclength(path.closest_parameter(y + h * e))
           - path.arclength(path.closest_parameter(y - h * e))) / (2 * h) for e in np.eye(2)]
    assert np.allclose(grad, fd, atol=1e-6)
    assert Evaluate([out.expr], {arc_c.symbol: 2.5})[0, 0] == 2.5


@pytest.mark.parametrize("path", [Path.sinusoid(0.8, 1.0),
                                  Path.spline((0.0, 0.6, -0.09, 0.0035, 0.0), 3.0, (-5.0, 25.0))],
                         ids=["sinusoid", "spline in space"])
def test_a_distance_check_gives_the_distances_verdict_and_an_upper_bound_below_it(path):
    """Along a wandering flight near and far from the curve (jumps included), the
    check is never below the distance, equals it above the limit, and says "beyond" exactly
    where the distance does."""
    rng = np.random.default_rng(4)
    limit = 0.5
    check = path.distance_check(limit)
    lam = np.linspace(path.domain[0] + 1.0, path.domain[1] - 1.0, 400)
    offsets = 0.4 * np.sin(lam[:, None] * [1.0, 0.7, 0.3][:path.dim]) \
        + rng.normal(0.0, 0.05, (len(lam), path.dim))
    offsets[150:160] += 1.5  # a stretch beyond the limit, and back
    beyond = 0
    for k, l in enumerate(lam[::-1] if path.dim == 3 else lam):
        y = path.sigma(l)[0] + offsets[k]
        exact, value = abs(path.distance(y)), check(y)
        assert value >= exact - 1e-12
        assert (value > limit) == (exact > limit)
        if exact > limit:
            beyond += 1
            assert value == pytest.approx(exact, abs=1e-12)
    assert 10 <= beyond < len(lam)


@pytest.mark.parametrize("path", [Path.sinusoid(0.8, 1.0, center=(0.3, -0.2)),
                                  Path.spline((0.0, 0.6, -0.09, 0.0035, 0.0), 3.0, (-5.0, 25.0)),
                                  Path.circle(1.3, center=(0.5, -0.2))],
                         ids=["sinusoid", "spline in space", "circle"])
def test_the_distances_of_many_points_are_each_points_distance(path):
    rng = np.random.default_rng(7)
    lam = rng.uniform(*path.domain, 700)
    points = np.array([path.sigma(l)[0] for l in lam]) + rng.normal(0.0, 0.4, (700, path.dim))
    one_by_one = np.array([path.distance(y) for y in points])
    assert np.allclose(path.distances(points), one_by_one, rtol=0, atol=1e-12)
    assert (path.distances(points) < 0).any() == (path.dim == 2)  # signed in the plane
