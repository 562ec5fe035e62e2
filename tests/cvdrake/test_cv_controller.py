"""The chapter-4 controller (`cvdrake.controllers.cv`): its derivation, its guards and its
references."""

import numpy as np
import pytest
from pydrake.symbolic import Variable

from cvdrake.compiled import compile_expressions
from cvdrake.controllers.cv import (
    acceleration_profile,
    cv_path_following,
    on_path_state,
    path_point,
    speed_profile,
    yaw_reference,
)
from cvdrake.paths import Path


@pytest.fixture(scope="module")
def circle_law():
    path = Path.level_circle(1.0, (0.0, 0.0, -10.0))
    return path, cv_path_following(path, period=0.001)


def test_the_level_circle_gives_relative_degree_4_4_4_2_and_no_internal_dynamics(circle_law):
    _, law = circle_law
    assert law.tfl.relative_degree == [4, 4, 4, 2]
    assert law.tfl.internal_dimension == 0


def test_the_kernel_evaluates_the_same_formulas_as_the_generated_python(circle_law):
    path, law = circle_law
    tfl = law.tfl
    python = compile_expressions(tfl.formulas, tfl.variables)
    rng = np.random.default_rng(2)
    for _ in range(5):
        x = on_path_state(path, rng.uniform(0, 6), speed=1.0) + rng.normal(scale=0.1, size=14)
        z = tfl.point(x)
        np.testing.assert_allclose(tfl._all(z), python(z), rtol=1e-12, atol=1e-9)


def test_another_body_reuses_the_derivation_and_its_compiled_law(circle_law):
    """The model's numbers are variables of the formulas (its zeros, the inertia's
    products and the drags of the §4.5 body, are structure): another body with the same
    zeros derives nothing and generates the same code, with its own parameter values; and
    the parametric form at those values is the numeric form of that body (f, G at random
    states)."""
    from cvdrake.controllers.cv import cv_model
    from cvdrake.params import RigidBodyParams
    from cvdrake.tfl import ControlAffineForm

    path, law = circle_law
    heavier = RigidBodyParams(m=5.2, J=np.diag([0.21, 0.19, 0.4]), g=9.81)
    other = cv_path_following(path, body=heavier, period=0.001)
    assert not other.tfl._derived and other.tfl.kernel_source == law.tfl.kernel_source
    assert other.tfl.parameter_values[0] == 5.2 and law.tfl.parameter_values[0] == 4.493
    para = ControlAffineForm.from_system(cv_model(heavier), parameters=True)
    numeric = ControlAffineForm.from_system(cv_model(heavier))
    assert len(para.p) == 5 and len(numeric.p) == 0  # m, J11, J22, J33, g
    f_p = compile_expressions(np.concatenate([para.f, para.G.ravel()]),
                              list(para.x) + list(para.p))
    f_n = compile_expressions(np.concatenate([numeric.f, numeric.G.ravel()]),
                              list(numeric.x))
    rng = np.random.default_rng(5)
    for _ in range(5):
        x = rng.uniform(-1, 1, 14)
        np.testing.assert_allclose(f_p(np.concatenate([x, para.p_values])), f_n(x),
                                   rtol=1e-12, atol=1e-12)
    # and the law of that body differs from the default's where the mass matters
    x = on_path_state(path, 1.0, heavier, speed=1.0)
    assert not np.allclose(other.control(x, 0.0)[0], law.control(x, 0.0)[0])


def test_on_the_path_at_the_reference_speed_the_law_holds_the_chains_at_zero(circle_law):
    path, law = circle_law
    x = on_path_state(path, 1.0, speed=1.0)
    x[12] = np.hypot(4.493 * 9.8, 4.493 * 1.0)  # thrust for 1 m/s on the unit circle
    w, eta, v = law.control(x, 0.0)
    assert np.abs(eta[0:2]).max() < 1e-12 and np.abs(eta[4:6]).max() < 1e-12  # alpha = 0


def test_pitch_near_the_chart_singularity_stops_the_law_with_one_line(circle_law):
    path, law = circle_law
    x = on_path_state(path, 1.0, speed=1.0)
    x[1] = np.radians(88.0)
    with pytest.raises(ValueError, match=r"pitch theta = 88 deg at t = 2\.5 s.*singularity"):
        law.control(x, 2.5)


def test_zero_thrust_makes_the_decoupling_matrix_singular_and_says_why(circle_law):
    path, law = circle_law
    x = on_path_state(path, 1.0, speed=1.0)
    x[12] = 0.0
    with pytest.raises(ValueError, match="decoupling matrix singular at t = 1 s.*x13 = 0"):
        law.control(x, 1.0)


def test_a_planar_path_is_refused():
    with pytest.raises(ValueError, match="space curve"):
        cv_path_following(Path.circle(1.0))


def test_references_integrate_their_profiles():
    ref = speed_profile([(0.0, 1.0), (2.0, 0.0), (4.0, -0.5)], start=1.0)
    np.testing.assert_allclose(ref(1.0), [2.0, 1.0, 0, 0, 0])
    np.testing.assert_allclose(ref(3.0), [3.0, 0.0, 0, 0, 0])
    np.testing.assert_allclose(ref(6.0), [2.0, -0.5, 0, 0, 0])
    acc = acceleration_profile([(0.0, 1.0), (2.0, -1.0)], speed=0.5)
    np.testing.assert_allclose(acc(2.0), [0.5 * 2 + 2.0, 2.5, -1.0, 0, 0])
    np.testing.assert_allclose(acc(3.0), [3.0 + 2.5 - 0.5, 1.5, -1.0, 0, 0])
    np.testing.assert_allclose(path_point(2.5)(7.0), [2.5, 0, 0, 0, 0])
    sine = yaw_reference("sine", 0.5, 2.0)
    np.testing.assert_allclose(sine(0.3), [0.5 * np.sin(0.6), np.cos(0.6), -2 * np.sin(0.6)])
    with pytest.raises(ValueError, match="increasing"):
        speed_profile([(0.0, 1.0), (0.0, 2.0)])


def test_the_space_paths_are_checked_and_measured():
    circle = Path.level_circle(2.0, (1.0, 0.0, -3.0))
    assert circle.arclength(circle.domain[1]) == pytest.approx(4 * np.pi, rel=1e-12)
    assert circle.distance([1.0, 3.0, -3.0]) == pytest.approx(1.0, abs=1e-9)
    spline = Path.spline([0.0, 1.0, 0.0, 0.0, 0.0], 3.0, (0.0, 4.0))  # the line y = x
    assert spline.arclength(2.0) == pytest.approx(2.0 * np.sqrt(2.0), rel=1e-12)
    with pytest.raises(ValueError, match="five finite coefficients"):
        Path.spline([1.0, 2.0], 3.0)


def test_the_path_coordinates_have_a_kernel_form_that_gives_the_same_numbers():
    # the arc length at a parameter map (the spline), the closest point (the sinusoid);
    # the path's numbers are the kernel's data: one module serves another path of the kind
    from cvdrake.kernels import kernel_module, loaded_kernels
    from cvdrake.paths import SPLINE_COEFFICIENTS, make_path

    rng = np.random.default_rng(3)
    for i, (coefficients, height, domain) in enumerate((
            (SPLINE_COEFFICIENTS, 3.0, (-5.0, 25.0)),
            ((0.1, 0.5, -0.08, 0.003, 1e-5), 2.5, (-4.0, 20.0)))):
        spline = Path.spline(coefficients, height, domain)
        tfl = cv_path_following(spline, period=0.001).tfl
        part = tfl.coordinate_kernel()
        before = loaded_kernels()
        kernel = kernel_module("coordinates_test", list(part.functions), part.glue,
                               part.constants)
        if i:
            assert loaded_kernels() == before  # the second spline: the same module
        for _ in range(50):  # across the table's intervals, off the path
            x = on_path_state(spline, rng.uniform(*domain), speed=1.0)
            x[6:9] += rng.normal(scale=0.3, size=3)
            np.testing.assert_allclose(kernel.tfl_coordinates(x, part.data),
                                       tfl.with_coordinates(x)[14:], rtol=1e-14, atol=1e-13)
    circle = cv_path_following(Path.level_circle(1.0, (0.0, 0.0, -10.0)), period=0.001).tfl
    assert circle.coordinate_kernel().functions == ()  # a closed form: no coordinates
    y = np.array([Variable(f"y{k}") for k in range(2)])
    for i, (amplitude, wavenumber, center) in enumerate(((0.8, 1.0, (0.0, 0.0)),
                                                         (0.5, 1.7, (0.3, -0.2)))):
        sinusoid = make_path("sinusoid", amplitude=amplitude, wavenumber=wavenumber,
                             center=center, domain=(0.0, 20.0))  # its closest point: Newton's
        part = sinusoid.tangential_output(y).kernel
        before = loaded_kernels()
        kernel = kernel_module("closest_test", list(part.functions), part.glue,
                               part.constants)
        if i:
            assert loaded_kernels() == before
        for point in rng.uniform([0.0, -1.5], [20.0, 1.5], size=(50, 2)):
            lam = sinusoid.closest_parameter(point)
            np.testing.assert_allclose(kernel.path_coordinates(point, part.data),
                                       [lam, sinusoid.arclength(lam)], rtol=1e-13, atol=1e-12)


def test_the_profiles_give_formulas_that_switch_where_the_numbers_do():
    from pydrake.symbolic import Evaluate

    t = Variable("t")
    for ref in (speed_profile([(0.0, 1.0), (2.0, 0.0), (4.0, -0.5)], start=1.0),
                acceleration_profile([(0.0, 1.0), (2.0, -1.0)], speed=0.5)):
        formulas = ref(t)
        for value in (-1.0, 0.0, 1.3, 2.0, 2.0 - 1e-12, 3.9, 4.0, 7.5):
            got = np.array([Evaluate(np.array([e]), {t: value})[0, 0] for e in formulas])
            np.testing.assert_allclose(got, ref(value), rtol=1e-14, atol=1e-14)


def test_the_pitch_guard_raises_exactly_outside_its_bounds():
    from cvdrake.controllers.cv import check_pitch

    (index, (lo, hi)), = check_pitch.bounds.items()
    limit = np.radians(85.0)
    for theta in (0.0, lo, hi, np.nextafter(hi, 1.0), np.nextafter(lo, -1.0), -limit, limit,
                  1.0, -1.0, 1.6, np.nan, np.inf, -np.inf):
        x = np.zeros(14)
        x[index] = theta
        inside = lo <= theta <= hi
        if inside:
            check_pitch(x, 0.0)
        else:
            with pytest.raises(ValueError, match="pitch"):
                check_pitch(x, 0.0)
