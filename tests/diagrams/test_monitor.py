"""The run monitor: non-finite states, bounds, step collapse, the wall-clock budget, and the
statuses and files of runs that end early."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.symbolic import Variable
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, SymbolicVectorSystem

from cvdrake.declarations import Key
from cvdrake.plants import RIGID_BODY_STATE_NAMES, RigidBodyPlant, rigid_body_state
from cvdrake.diagrams import scenario as scenario_registry
from cvdrake.diagrams import run
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.fast import fine_trace
from cvdrake.diagrams.monitor import (
    COLLAPSE_STEPS,
    BlowUp,
    Bound,
    check_wall_budget,
    remaining_wall_time,
    wall_budget,
)
from cvdrake.diagrams.results import output_directory
from cvdrake.diagrams.scenario import Scenario, ScenarioOutput
from cvdrake.diagrams.simulation import (
    IntegratorSettings,
    RunDiverged,
    SimulationError,
    simulate,
)
from cvdrake.diagrams.timeseries import Logs, load_log


def _free_body(omega):
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("rigid_body", RigidBodyPlant())
    zero = builder.AddNamedSystem("zero_input", ConstantVectorSource(np.zeros(4)))
    builder.Connect(zero.get_output_port(), plant.get_input_port(0))
    logs = Logs()
    logs.add(builder, "state", plant.get_output_port(0), RIGID_BODY_STATE_NAMES, period=0.01)
    diagram = builder.Build()
    x0 = rigid_body_state(R=np.eye(3), Omega=[1.0, 2.0, 3.0])
    x0[9:12] = omega

    def initialize(context):
        plant.GetMyMutableContextFromRoot(context).SetContinuousState(x0)

    return diagram, plant, logs, initialize


def _growth(rate=1.0):
    """x' = rate x from x = 1, logged every 10 ms."""
    x = Variable("x")
    builder = DiagramBuilder()
    system = builder.AddNamedSystem(
        "growth", SymbolicVectorSystem(state=[x], dynamics=[rate * x], output=[x]))
    logs = Logs()
    logs.add(builder, "x", system.get_output_port(), ["x"], period=0.01)
    diagram = builder.Build()

    def initialize(context):
        system.GetMyMutableContextFromRoot(context).SetContinuousState([1.0])

    def value(x):  # the bound's value at each logged sample of the channel "x"
        return x[:, 0]

    return diagram, logs, initialize, value


def test_a_nan_body_rate_through_the_api_stops_at_once_in_one_line():
    diagram, _, logs, initialize = _free_body([np.nan, 0.0, 1.0])
    with pytest.raises(SimulationError) as err:
        simulate(diagram, logs, 5.0, initialize=initialize)
    e = err.value
    assert e.status == "stopped" and e.time == 0.0
    assert "Omega1" in e.reason and "non-finite" in e.reason
    assert str(e).startswith("stopped at t = 0 s: ") and "\n" not in str(e)


def test_a_state_that_becomes_infinite_is_named_and_the_samples_before_it_kept():
    # x' = x^2 from 1 blows up at t = 1: the steps collapse or x overflows, and the run
    # stops there with the samples logged so far
    x = Variable("x")
    builder = DiagramBuilder()
    system = builder.AddNamedSystem(
        "blowup", SymbolicVectorSystem(state=[x], dynamics=[x * x], output=[x]))
    logs = Logs()
    logs.add(builder, "x", system.get_output_port(), ["x"], period=0.01)
    def initialize(context):
        system.GetMyMutableContextFromRoot(context).SetContinuousState([1.0])

    with pytest.raises(SimulationError) as err:
        simulate(builder.Build(), logs, 3.0, initialize=initialize)
    assert err.value.status == "stopped" and 0.99 < err.value.time <= 1.0
    t = err.value.series["x"].t
    assert 0.98 <= t[-1] <= 1.0 and len(t) >= 99


def test_an_exceeded_bound_is_a_divergence_named_with_its_value_and_time():
    diagram, logs, initialize, value = _growth()
    bound = Bound("position error", "m", 10.0, value, channels=("x",))
    with pytest.raises(RunDiverged) as err:
        simulate(diagram, logs, 5.0, initialize=initialize, bounds=[bound])
    e = err.value
    # e^t passes 10 at t = ln 10 = 2.3026; the bound is checked at the 10 ms log samples:
    # the first beyond it is 2.31 s
    assert e.status == "diverged" and e.time == pytest.approx(2.31, abs=1e-9)
    # checked with the other sample checks, up to 8 log periods later; the series it
    # carries ends at the crossing
    assert e.series["x"].t[-1] == pytest.approx(2.31, abs=1e-9)
    assert e.reason.startswith("position error 10.")
    assert e.reason.endswith(" m beyond its bound 10 m")
    assert str(e).startswith("diverged at t = 2.3")


def test_a_bound_that_holds_changes_nothing():
    diagram, logs, initialize, value = _growth(rate=-1.0)
    series = simulate(diagram, logs, 2.0, initialize=initialize,
                      bounds=[Bound("x", "", 1.5, value, channels=("x",))])
    assert series["x"].data[-1, 0] == pytest.approx(np.exp(-2.0), rel=1e-6)


def test_a_bound_that_cannot_be_evaluated_stops_the_run_and_says_so():
    diagram, logs, initialize, _ = _growth()

    def broken(x):
        raise KeyError("no column")

    with pytest.raises(SimulationError, match="run monitor: KeyError"):
        simulate(diagram, logs, 1.0, initialize=initialize,
                 bounds=[Bound("x", "m", 1.0, broken, channels=("x",))])


def test_a_bound_on_a_channel_the_run_does_not_log_is_refused_by_name():
    diagram, logs, initialize, value = _growth()
    with pytest.raises(ValueError, match=r"Bound 'x' reads the log channels \['state'\]"):
        simulate(diagram, logs, 1.0, initialize=initialize, bounds=[Bound("x", "m", 1.0, value)])


def test_a_bound_needs_a_finite_limit():
    with pytest.raises(ValueError, match="finite"):
        Bound("x", "m", float("nan"), lambda c: 0.0)


class _Ticker(LeafSystem):
    """A discrete counter updated every `period` seconds: with a period of 1e-13 s the
    simulator's steps collapse to 1e-13 s."""

    def __init__(self, period):
        super().__init__()
        state = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._tick)
        self.DeclareStateOutputPort("count", state)

    def _tick(self, context, discrete):
        discrete.get_mutable_vector().SetAtIndex(0, context.get_discrete_state_vector()[0] + 1)


def test_a_step_collapse_is_stopped_in_one_line():
    builder = DiagramBuilder()
    ticker = builder.AddNamedSystem("ticker", _Ticker(1e-13))
    logs = Logs()
    logs.add(builder, "count", ticker.get_output_port(), ["n"], period=0.01)
    with pytest.raises(SimulationError) as err:
        simulate(builder.Build(), logs, 1.0)
    e = err.value
    assert e.status == "stopped" and e.time < 1e-9
    match = re.fullmatch(r"integrator step collapse: (\d+) steps advanced the time by less than "
                         r"1e-09 s", e.reason)
    assert match and COLLAPSE_STEPS <= int(match.group(1)) <= 2 * COLLAPSE_STEPS


def test_an_integrator_step_far_below_a_nanosecond_is_a_collapse_too():
    diagram, logs, initialize, _ = _growth()
    with pytest.raises(SimulationError, match="step collapse"):
        simulate(diagram, logs, 1.0, initialize=initialize,
                 settings=IntegratorSettings(scheme="runge_kutta2", max_step=1e-12))


def test_the_wall_budget_stops_a_run_that_would_take_too_long():
    diagram, logs, initialize, _ = _growth(rate=-1.0)
    settings = IntegratorSettings(scheme="runge_kutta2", max_step=1e-5)  # 10^5 steps per s
    with wall_budget(0.2):
        with pytest.raises(SimulationError) as err:
            simulate(diagram, logs, 1e4, initialize=initialize, settings=settings)
    e = err.value
    assert e.status == "stopped" and e.reason == "wall-clock budget of 0.2 s used up"
    assert 0 < e.time < 1e4 and e.series["x"].t[-1] <= e.time


def test_wall_budgets_nest_to_the_tighter_deadline_and_are_validated():
    assert remaining_wall_time() is None
    with wall_budget(100.0):
        with wall_budget(1000.0):
            assert remaining_wall_time() <= 100.0
        with wall_budget(1.0):
            assert remaining_wall_time() <= 1.0
    assert remaining_wall_time() is None
    for bad in (0, -1.0, float("nan"), float("inf"), True, "10", 1e7):
        with pytest.raises(ConfigError, match="wall-clock budget"):
            check_wall_budget(bad)


def test_a_run_past_its_wall_budget_reports_stopped_and_writes_what_ran(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(SimulationError) as err:
        run("free-body-flips", max_wall=0.05, out=str(out), progress=False)
    e = err.value
    assert e.status == "stopped" and "wall-clock budget of 0.05 s" in e.reason
    result = e.result
    assert result.status == "stopped" and result.metrics == {}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "stopped" and summary["reason"] == e.reason
    assert summary["metrics"] == {} and 0 <= summary["stop_time"] < 30.0
    assert summary["files"] == ["log.npz", "replay.html"]  # what ran, replayed
    log = load_log(str(out / "log.npz"))
    assert log["state"].t[-1] <= summary["stop_time"]
    assert sorted(os.listdir(out)) == [".cvdrake-kind", "log.npz", "replay.html",
                                       "summary.json"]


@pytest.fixture
def toy_scenario():
    """Registers a cheap toy scenario (removed after the test): the growth x' = rate x,
    with a metric that can be made NaN and a metric limit."""

    def simulate_toy(config, *, seed=0, progress=None):
        diagram, logs, initialize, value = _growth(config["rate"])
        bounds = [Bound("x", "", config["bound"], value, channels=("x",))] \
            if config["bound"] > 0 else []
        series = simulate(diagram, logs, config["duration"], seed=seed, initialize=initialize,
                          bounds=bounds, progress=progress)
        final = series["x"].data[-1, 0]
        return ScenarioOutput(diagram=diagram, series=series,
                              metrics={"final": final, "ratio": (final - final) / (final - final)
                                       if config["nan_metric"] else 1.0},
                              sim_time_s=config["duration"])

    toy = Scenario("toy-growth", "x' = rate x", {
        "duration": 1.0, "log_period": 0.01, "rate": -1.0, "bound": 0.0, "nan_metric": False,
        "substeps": 2, "integrator": {"scheme": "runge_kutta3"}}, simulate_toy,
        keys={"rate": Key("1/s", "growth rate", range=(-5.0, 5.0)),
              "bound": Key("", "the bound on x (0: none)", range=(0.0, 1e6)),
              "nan_metric": Key("", "make the metric ratio NaN"),
              "substeps": Key("", "unused", range=(1, 10))},
        metric_limits={"final": 2.0})
    scenario_registry.register(toy)
    yield toy.name
    scenario_registry.unregister(toy.name)


def test_a_metric_limit_exceeded_is_a_divergence_that_keeps_its_metrics(toy_scenario, tmp_path):
    assert run(toy_scenario).status == "ok"
    with pytest.raises(RunDiverged) as err:
        run(toy_scenario, {"rate": 1.0}, out=str(tmp_path))
    result = err.value.result
    assert result.status == "diverged" and result.stop_time is None
    assert result.reason == f"final = {np.e:.4g} exceeds its limit 2"
    assert result.metrics["final"] == pytest.approx(np.e, rel=1e-3)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "diverged" and summary["metrics"] == result.metrics


def test_a_non_finite_metric_stops_the_run_instead_of_reporting_it(toy_scenario, tmp_path):
    with pytest.raises(SimulationError) as err:
        run(toy_scenario, {"nan_metric": True}, out=str(tmp_path))
    # 0/0 is NaN: refused, no metric written
    result = err.value.result
    assert result.status == "stopped" and result.reason == "metric 'ratio' came out nan"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "stopped" and summary["metrics"] == {}


def test_a_bound_during_a_scenario_run_gives_status_diverged(toy_scenario, tmp_path):
    with pytest.raises(RunDiverged) as err:
        run(toy_scenario, {"rate": 2.0, "bound": 3.0}, out=str(tmp_path), plots=False)
    result = err.value.result
    assert result.status == "diverged" and result.metrics == {}
    assert np.log(3.0) / 2 <= result.stop_time <= np.log(3.0) / 2 + 0.011
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["reason"].startswith("x 3.0") and summary["stop_time"] == result.stop_time


def test_a_second_run_into_a_locked_directory_is_refused_at_once(tmp_path, capsys):
    from cvdrake_cli import main

    out = tmp_path / "shared"
    with output_directory(str(out)):
        assert main(["run", "rigid-body-tumble", "--duration", "0.5", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("cvdrake: error: output directory") and "in use by another run" in err
        assert err.count("\n") == 1
        assert sorted(os.listdir(out)) == [".cvdrake-kind", ".lock"]
    assert not out.exists()  # the lock goes with its holder, and the empty directory it made


@pytest.mark.slow
def test_two_concurrent_runs_into_one_directory_never_mix_their_files(tmp_path):
    exe = Path(sys.executable).parent / "cvdrake"
    if not exe.exists():
        pytest.skip("the cvdrake command is not installed beside this Python")
    out = tmp_path / "shared"
    runs = [subprocess.Popen([str(exe), "run", "rigid-body-tumble", "--duration", duration,
                              "--out", str(out), "--no-plots"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
            for duration in ("10", "15")]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in runs]
    for status, err in results:
        assert status == 0 or (status == 2 and "in use by another run" in err), err
    assert any(status == 0 for status, _ in results)
    summary = json.loads((out / "summary.json").read_text())
    log = load_log(str(out / "log.npz"))
    assert log["state"].t[-1] == pytest.approx(summary["config"]["duration"])
    assert sorted(os.listdir(out)) == [".cvdrake-kind", "log.npz", "replay.html",
                                       "summary.json"]


# --- a state that blows up inside one event ------------------------------------------------

def _rk4_square(t, x, h):
    """One RK4 step of x' = x^2 (x = 1 / (1 - t) from x(0) = 1: infinite at t = 1)."""
    f = lambda x: x * x  # noqa: E731
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_a_fine_trace_follows_a_blow_up_to_its_last_finite_point():
    trace = fine_trace(_rk4_square, 0.0, np.array([1.0]), 2.0, steps=100)
    times = np.array([t for t, _ in trace])
    values = np.array([x[0] for _, x in trace])
    assert np.all(np.diff(times) > 0) and np.all(np.isfinite(values))
    assert times[-1] > 0.99 and values.max() > 1e3  # up to the pole at t = 1
    on_time = times < 0.8  # where the solution is smooth, RK4 (h = 0.02) follows it
    assert np.allclose(values[on_time], 1.0 / (1.0 - times[on_time]), rtol=1e-4)
    assert len(trace) <= 4 * 100 + 1


def test_a_fine_trace_of_a_finite_stretch_reaches_its_end():
    trace = fine_trace(lambda t, x, h: x * np.exp(-h), 1.0, np.array([2.0]), 0.5, steps=50)
    assert len(trace) == 51 and trace[-1][0] == pytest.approx(1.5)
    assert trace[-1][1][0] == pytest.approx(2.0 * np.exp(-0.5))


class _OneBigStep(LeafSystem):
    """x' = x^2 from x(0) = 1 in one event at t = 0.5 that finds the state non-finite
    (as a fast kernel's too long step would) and raises BlowUp with a fine trace."""

    def __init__(self):
        super().__init__()
        self.DeclareDiscreteState(1)
        self.DeclareVectorOutputPort("x", 1, lambda c, o: o.SetFromVector(
            c.get_discrete_state_vector().value()))
        self.DeclarePeriodicDiscreteUpdateEvent(1.0, 0.5, self._step)

    def _step(self, context, discrete):
        def show(root_context, t, x):
            root_context.SetTime(t)
            self.GetMyMutableContextFromRoot(root_context).SetDiscreteState(x)

        raise BlowUp("the state became non-finite at t = 1.5 s", time=1.5,
                     trace=fine_trace(_rk4_square, 0.0, np.array([1.0]), 1.5), show=show)


def _blow_up_run(limit):
    builder = DiagramBuilder()
    system = builder.AddNamedSystem("big step", _OneBigStep())
    logs = Logs()
    logs.add(builder, "x", system.get_output_port(), ["x"], period=0.1)
    diagram = builder.Build()

    def initialize(context):
        system.GetMyMutableContextFromRoot(context).SetDiscreteState([1.0])

    with pytest.raises(SimulationError) as err:
        simulate(diagram, logs, 3.0, initialize=initialize,
                 bounds=[Bound("x", "m", limit, lambda x: x[:, 0], channels=("x",))])
    return err.value


def test_a_blow_up_that_passes_a_bound_on_its_way_is_diverged_where_it_passes():
    e = _blow_up_run(10.0)
    # x = 1 / (1 - t) passes 10 at t = 0.9; the trace's points are 1.5 ms apart
    assert isinstance(e, RunDiverged) and e.status == "diverged"
    assert 0.9 <= e.time < 0.9 + 0.0016
    assert e.reason.startswith("x 10.") and e.reason.endswith(" m beyond its bound 10 m")
    assert e.series["x"].t[-1] == 0.5  # the samples logged before the event are kept


def test_a_blow_up_within_every_bound_is_stopped_with_its_own_message():
    e = _blow_up_run(1e300)
    assert not isinstance(e, RunDiverged) and e.status == "stopped" and e.time == 1.5
    assert e.reason == "the state became non-finite at t = 1.5 s"
