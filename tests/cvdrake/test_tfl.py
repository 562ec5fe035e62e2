"""The transverse feedback linearisation engine (`cvdrake.tfl`), on the car (chapter 3)
and on a second plant."""

import numpy as np
import pytest
from pydrake.symbolic import Variable, sin as ssin
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, LogVectorOutput, SymbolicVectorSystem
from scipy.linalg import expm

from cvdrake.compiled import compile_expressions
from cvdrake.controllers.car import car_model, car_path_following, on_path_state
from cvdrake.params import CarParams
from cvdrake.paths import Path
from cvdrake.tfl import (
    ControlAffineForm,
    DynamicExtension,
    TransverseFeedbackLinearization,
    VirtualOutput,
)
from cvdrake.tfl_law import TFLController, constant_speed_reference
from cvdrake.diagrams.simulation import IntegratorSettings, configure_integrator

P = CarParams()


def test_compiled_expressions_equal_drake_evaluation():
    a, b = Variable("a"), Variable("b")
    exprs = np.array([ssin(a) * b ** 3 / (1 + a * a), (a - b) * (a - b) + 2.0])
    fn = compile_expressions(exprs, [a, b])
    for v in np.random.default_rng(0).uniform(-2, 2, (5, 2)):
        ref = [e.Evaluate({a: v[0], b: v[1]}) for e in exprs]
        assert np.allclose(fn(v), ref, rtol=1e-14)
    with pytest.raises(ValueError, match="variable c is not among the inputs"):
        compile_expressions([a + Variable("c")], [a])


# checks: (3.1) (3.4) (3.5)
def test_control_affine_form_of_the_extended_car_is_3_5():
    form = ControlAffineForm.from_system(car_model(P, 0.3))
    fg = compile_expressions(np.concatenate([form.f, form.G.reshape(-1)]), list(form.x))
    for x in np.random.default_rng(1).uniform(-1, 1, (5, 6)):
        v = fg(x)
        speed = 0.3 + x[4]
        f = [speed * np.cos(x[2]), speed * np.sin(x[2]), speed * np.tan(x[3]) / P.l, 0.0,
             x[5], 0.0]
        G = np.zeros((6, 2))
        G[5, 0] = G[3, 1] = 1.0
        assert np.allclose(v[:6], f) and np.allclose(v[6:].reshape(6, 2), G)
    u = Variable("u")
    square = SymbolicVectorSystem(state=[Variable("q")], input=[u], dynamics=[u * u],
                                  output=[u])
    with pytest.raises(ValueError, match="not affine in its input"):
        ControlAffineForm.from_system(square)


# checks: (3.4) (4.12)
def test_dynamic_extension_integrates_its_chains():
    ext = DynamicExtension([2, 0], [0.3, 0.1])
    ctx = ext.CreateDefaultContext()
    ctx.SetContinuousState([0.2, -0.5])
    ext.get_input_port(0).FixValue(ctx, [4.0, 0.7])
    assert np.allclose(ext.GetOutputPort("u").Eval(ctx), [0.5, 0.8])
    assert np.allclose(ext.EvalTimeDerivatives(ctx).CopyToVector(), [-0.5, 4.0])


# checks: (3.6) (3.7)
def test_relative_degree_and_decoupling_determinant_are_3_7():
    """Unit circle with the thesis' outputs (3.6): pi = atan(x2/x1), alpha = x1^2+x2^2-1."""
    form = ControlAffineForm.from_system(car_model(P, 0.3))
    path = Path.circle(1.0, implicit="quadratic")
    h = form.x[:2]
    tfl = TransverseFeedbackLinearization(
        form, h, [VirtualOutput.of("pi", path.tangential_output(h)),
                  VirtualOutput("alpha", path.transversal_outputs(h)[0])],
        at=on_path_state(path, 1.0, P))
    assert tfl.relative_degree == [3, 3] and tfl.internal_dimension == 0
    rng = np.random.default_rng(2)
    for _ in range(6):  # points of Gamma: on the circle, any heading, steering and x5, x6
        th = rng.uniform(0, 2 * np.pi)
        x = np.array([np.cos(th), np.sin(th), rng.uniform(-3, 3), rng.uniform(-1.2, 1.2),
                      rng.uniform(-0.2, 0.5), rng.uniform(-1, 1)])
        printed = 2 * (0.3 + x[4]) ** 2 / (P.l * np.cos(x[3]) ** 2)
        assert abs(np.linalg.det(tfl.decoupling_matrix(x))) == pytest.approx(printed,
                                                                            rel=1e-12)


def _closed_loop(controller, model, x0, duration, period=0.05, max_step=0.01):
    builder = DiagramBuilder()
    plant = builder.AddSystem(model)
    ctrl = builder.AddSystem(controller)
    builder.Connect(plant.GetOutputPort("state"), ctrl.get_input_port(0))
    builder.Connect(ctrl.GetOutputPort("input"), plant.get_input_port(0))
    states = LogVectorOutput(plant.GetOutputPort("state"), builder, period)
    chains = LogVectorOutput(ctrl.GetOutputPort("transformed"), builder, period)
    diagram = builder.Build()
    sim = Simulator(diagram)
    configure_integrator(sim, IntegratorSettings(max_step=max_step))
    plant.GetMyMutableContextFromRoot(sim.get_mutable_context()).SetContinuousState(x0)
    sim.AdvanceTo(duration)
    ctx = sim.get_context()
    return (states.FindLog(ctx).sample_times(), states.FindLog(ctx).data().T,
            chains.FindLog(ctx).data().T)


# checks: (3.8)-(3.13)
def test_along_trajectories_xi_is_the_designed_linear_system():
    path = Path.circle(1.3)
    ctrl = car_path_following(path, speed=0.3)
    x0 = np.array([1.6, 0.3, 1.7, 0.0, 0.0, 0.0])
    t, x, chains = _closed_loop(ctrl, car_model(P, 0.3), x0, 4.0)
    k1, k2, k3 = 30.0, 20.0, 10.0
    A = np.array([[0, 1, 0], [0, 0, 1], [-k1, -k2, -k3]])
    xi0 = chains[0, 3:]
    predicted = np.array([expm(A * tk) @ xi0 for tk in t])
    assert np.max(np.abs(chains[:, 3:] - predicted)) <= 1e-6
    # and the speed along the path obeys s^2 + 20 s + 30 around 0.3 m/s
    B = np.array([[0, 1], [-30.0, -20.0]])
    e0 = np.array([chains[0, 1] - 0.3, chains[0, 2]])
    pred = np.array([expm(B * tk) @ e0 for tk in t])
    assert np.max(np.abs(chains[:, 1] - 0.3 - pred[:, 0])) <= 1e-6


# checks: (3.11) (3.12) (3.13) -- path invariance, speed profile
@pytest.mark.parametrize("path", [Path.circle(1.3), Path.sinusoid(0.8, 1.0, domain=(-2, 30))],
                         ids=["circle", "sinusoid"])
@pytest.mark.slow
def test_started_on_the_path_the_car_stays_on_it(path):
    ctrl = car_path_following(path, speed=0.3)
    x0 = on_path_state(path, 0.5, P)
    t, x, chains = _closed_loop(ctrl, car_model(P, 0.3), x0, 60.0, period=0.1, max_step=0.1)
    error = np.array([path.distance(p) for p in x[:, :2]])
    assert np.max(np.abs(error)) <= 1e-8
    assert np.max(np.abs(0.3 + x[:, 4] - 0.3)) <= 1e-8  # the speed profile, exactly
    if not path.closed:  # 18 m along the path in 60 s
        assert chains[-1, 0] - chains[0, 0] == pytest.approx(0.3 * 60.0, rel=1e-6)


def test_a_stopped_car_is_a_named_singularity():
    ctrl = car_path_following(Path.circle(1.3), speed=0.3)
    x = on_path_state(Path.circle(1.3), 1.0, P)
    x[4] = -0.3  # v + x5 = 0
    with pytest.raises(ValueError, match=r"decoupling matrix singular.*v \+ x5 = 0"):
        ctrl.control(x, 0.0)


def test_the_engine_is_not_car_specific_a_point_mass_on_a_circle():
    """x'' = u in the plane: outputs alpha (circle) and pi (arc length), relative degree
    {2, 2}, no extension needed; from off the path it converges and then stays."""
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [np.zeros((2, 4))]])
    B = np.vstack([np.zeros((2, 2)), np.eye(2)])
    plant = LinearSystem(A, B, np.eye(4), np.zeros((4, 2)))
    form = ControlAffineForm.from_system(plant)
    path = Path.circle(2.0)
    h = form.x[:2]
    tfl = TransverseFeedbackLinearization(
        form, h, [VirtualOutput.of("pi", path.tangential_output(h)),
                  VirtualOutput("alpha", path.transversal_outputs(h)[0])],
        at=[2.0, 0.0, 0.0, 1.0])
    assert tfl.relative_degree == [2, 2]
    ctrl = TFLController(tfl, [[0.0, 4.0], [9.0, 6.0]], [constant_speed_reference(1.0, 2),
                                                            None])
    builder = DiagramBuilder()
    p, c = builder.AddSystem(plant), builder.AddSystem(ctrl)
    builder.Connect(p.get_output_port(0), c.get_input_port(0))
    builder.Connect(c.GetOutputPort("input"), p.get_input_port(0))
    log = LogVectorOutput(p.get_output_port(0), builder, 0.05)
    sim = Simulator(builder.Build())
    configure_integrator(sim, IntegratorSettings(max_step=0.01))
    p.GetMyMutableContextFromRoot(sim.get_mutable_context()).SetContinuousState(
        [2.6, 0.5, 0.0, 0.8])
    sim.AdvanceTo(15.0)
    x = log.FindLog(sim.get_context()).data().T
    radius = np.hypot(x[:, 0], x[:, 1])
    assert abs(radius[-1] - 2.0) < 1e-6 and abs(np.hypot(x[-1, 2], x[-1, 3]) - 1.0) < 1e-6


def test_a_nearly_stopped_car_is_refused_before_inverting_relative_to_the_design_point():
    """|det D| scales with (v + x5)^2: 1 % of the nominal speed is the edge (ratio 1e-4)."""
    from cvdrake.tfl import SINGULAR_RATIO

    path = Path.circle(1.3)
    ctrl = car_path_following(path, speed=0.3)
    x = on_path_state(path, 1.0, P)
    tfl = ctrl.tfl
    ratio = abs(np.linalg.det(tfl.decoupling_matrix(x))) / tfl.det_scale
    assert ratio == pytest.approx(1.0, rel=1e-9)  # at the nominal speed on the path
    for fraction, ok in ((0.05, True), (0.005, False)):
        x[4] = -0.3 * (1.0 - fraction)  # v + x5 = fraction of v
        r = abs(np.linalg.det(tfl.decoupling_matrix(x))) / tfl.det_scale
        assert r == pytest.approx(fraction ** 2, rel=1e-6)
        if ok:
            assert np.all(np.isfinite(ctrl.control(x, 0.0)[0]))
        else:
            assert r < SINGULAR_RATIO
            with pytest.raises(ValueError, match=r"^decoupling matrix singular at t = 1\.5 s "
                                                 r"\(\|det D\| = .*v \+ x5 = 0, the car stops"):
                ctrl.control(x, 1.5)


def test_a_derivation_is_kept_on_disk_and_a_rerun_starts_from_it(tmp_path, monkeypatch):
    monkeypatch.setenv("CVDRAKE_KERNEL_CACHE", str(tmp_path))
    path = Path.sinusoid(0.8, 1.0)
    first = car_path_following(path, speed=0.3)
    kept = list((tmp_path / "tfl").glob("*.json"))
    assert len(kept) == 1
    again = car_path_following(path, speed=0.3)
    assert not again.tfl._derived  # from disk: nothing symbolic derived yet
    x = on_path_state(path, 1.0) + np.array([0.05, -0.03, 0.1, 0.02, 0.01, 0.0])
    assert again.tfl.relative_degree == first.tfl.relative_degree == [3, 3]
    np.testing.assert_array_equal(again.control(x, 0.5)[0], first.control(x, 0.5)[0])
    # the formulas are derived on demand, and they are the ones kept
    D = compile_expressions(again.tfl.D, again.tfl.variables)
    np.testing.assert_allclose(D(again.tfl.point(x)), first.tfl.decoupling_matrix(x),
                               rtol=1e-12)
    kept[0].write_text("{not json")  # a damaged record is derived again and replaced
    third = car_path_following(path, speed=0.3)
    assert third.tfl._derived and "relative_degree" in kept[0].read_text()


def test_without_a_usable_cache_the_derivation_still_runs(monkeypatch):
    import cvdrake.tfl_cache as tfl_cache

    def unusable():
        raise OSError("no cache here")

    monkeypatch.setattr(tfl_cache, "kernel_cache_dir", unusable)
    law = car_path_following(Path.circle(1.3), speed=0.3)
    assert law.tfl.relative_degree == [3, 3] and law.tfl._derived


def test_a_row_vanishes_by_its_values_at_the_probes_and_expands_only_where_they_are_unclear(
        monkeypatch):
    """Below 1e-10 at every probe: vanishes; clearly away from 0 at one: does not, with
    no expansion (which can take minutes on a large formula); in between, Drake's
    expansion decides."""
    import cvdrake.tfl as tfl_module
    from pydrake.symbolic import cos as scos, sin as ssin

    tfl = car_path_following(Path.circle(1.3), speed=0.3).tfl
    x = tfl.variables[2]
    expanded = []

    def is_zero(e):
        expanded.append(e)
        return e.Expand().EqualTo(0.0)

    monkeypatch.setattr(tfl_module, "_is_zero", is_zero)
    probes = tfl._probe_values
    assert tfl._vanishes([ssin(x) ** 2 + scos(x) ** 2 - 1.0], probes)  # unsimplified 0
    assert not tfl._vanishes([5.0 + ssin(x)], probes) and expanded == []
    assert not tfl._vanishes([1e-8 * (2.0 + ssin(x))], probes) and len(expanded) == 1
    assert tfl._vanishes([1e-8 * (x - x)], probes)
