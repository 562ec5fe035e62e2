"""Every verdict is the run's own: a status per outcome, the same on both engines, a failure
after the start never reported as bad input, no run that crawls without a verdict, result
directories that never mix, and the machine's faults named as such."""

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from cvdrake import diagrams
from cvdrake.diagrams import monitor
from cvdrake.diagrams.simulation import SimulationError, simulate
from cvdrake.diagrams.timeseries import Logs
from cvdrake_cli import main

ROTATION = [f"R{i}{j}" for i in range(1, 4) for j in range(1, 4)]


def _one_line(capsys):
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# --- the attitude on SO(3), on both engines ---------------------------------------------

def test_the_monitor_stops_a_logged_attitude_that_left_so3_at_its_sample():
    builder = DiagramBuilder()
    sheared = np.eye(3)
    sheared[0, 1] = 0.2  # ||R^T R - I|| = 0.286
    source = builder.AddSystem(ConstantVectorSource(sheared.reshape(-1)))
    logs = Logs()
    logs.add(builder, "state", source.get_output_port(), ROTATION, period=0.01)
    with pytest.raises(SimulationError) as err:
        simulate(builder.Build(), logs, 1.0)
    assert err.value.status == "stopped" and err.value.time == 0.0
    assert err.value.reason.startswith("the attitude 'state.R' left SO(3) (||R^T R - I|| = "
                                       "0.286, beyond 0.01)")


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_a_body_spun_at_1000_rad_s_is_integrated_on_so3_by_both_engines(engine):
    """The fast engine takes as many RK4 steps as the rate needs (0.05 rad each): both
    engines run to the same verdict and the same final attitude error."""
    r = diagrams.run("attitude-stabilization", {"initial.omega": [1000.0, 0.0, 0.0],
                                                "engine": engine}, duration=3.0)
    assert r.status == "ok" and r.engine == engine
    assert r.metrics["final_attitude_error"] < 0.05


def test_a_failure_after_the_run_started_is_stopped_not_bad_input(monkeypatch, capsys):
    import cvdrake.diagrams.scenarios.car as car

    def broken(*args, **kwargs):
        raise ValueError("a scoring step failed")

    monkeypatch.setattr(car, "car_metrics", broken)
    assert main(["run", "car-circle", "--duration", "1", "--no-plots"]) == 1
    line = _one_line(capsys)
    assert line == ("cvdrake: car-circle stopped: ValueError after the run started: a "
                    "scoring step failed")


# --- progress ------------------------------------------------------------------------------

class _Crawler(LeafSystem):
    """A discrete update every microsecond that costs 2 ms of wall time: 5e-4 simulated
    seconds per wall second."""

    def __init__(self):
        super().__init__()
        state = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(1e-6, 0.0, self._tick)
        self.DeclareStateOutputPort("count", state)

    def _tick(self, context, discrete):
        time.sleep(0.002)
        discrete.get_mutable_vector().SetAtIndex(0, context.get_discrete_state_vector()[0] + 1)


def test_a_run_that_crawls_is_stopped_as_stalled(monkeypatch):
    monkeypatch.setattr(monitor, "STALL_WINDOW_S", 0.5)
    builder = DiagramBuilder()
    crawler = builder.AddNamedSystem("crawler", _Crawler())
    logs = Logs()
    logs.add(builder, "count", crawler.get_output_port(), ["n"], period=0.01)
    with pytest.raises(SimulationError) as err:
        simulate(builder.Build(), logs, 10.0)  # 10^7 steps of 2 ms each without the guard
    assert err.value.status == "stopped" and err.value.time < 0.01
    assert err.value.reason.startswith("integrator stalled: ")
    assert "s of wall time (last step 1e-06 s)" in err.value.reason


# --- result directories ---------------------------------------------------------------------

def test_a_run_and_a_campaign_never_share_a_directory(tmp_path, capsys):
    run_dir, campaign_dir = tmp_path / "run", tmp_path / "campaign"
    assert main(["run", "rigid-body-tumble", "--duration", "0.5", "--out", str(run_dir),
                 "--no-plots"]) == 0
    capsys.readouterr()
    for args in ([], ["--resume"]):
        assert main(["campaign", "demo-seeds", "--runs", "1", "--out", str(run_dir),
                     *args]) == 2
        assert "holds a run's results, not a campaign's; choose another --out" in \
            _one_line(capsys)
    campaign_dir.mkdir()
    (campaign_dir / "runs.csv").write_text("index,seed,status\n")  # a campaign's, from before
    assert main(["run", "rigid-body-tumble", "--duration", "0.5", "--out",
                 str(campaign_dir)]) == 2
    assert "holds a campaign's results, not a run's" in _one_line(capsys)
    assert main(["analyze", "attitude-eigenvalues", "--out", str(run_dir)]) == 2
    assert "holds a run's results, not an analysis'" in _one_line(capsys)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["scenario"] == "rigid-body-tumble"  # untouched


def test_the_temporary_files_of_a_killed_run_go_with_the_next_run(tmp_path):
    out = tmp_path / "run"
    diagrams.run("rigid-body-tumble", duration=0.5, out=str(out), plots=False)
    for name in (".tmp-abcd1234.html", ".tmp-efgh5678.png"):
        (out / name).write_text("left by a killed run")
    diagrams.run("rigid-body-tumble", duration=0.5, out=str(out), plots=False)
    assert not [n for n in os.listdir(out) if n.startswith(".tmp-")]


@pytest.mark.slow
def test_sigterm_cleans_up_like_ctrl_c_and_exits_143(tmp_path):
    exe = Path(sys.executable).parent / "cvdrake"
    if not exe.exists():
        pytest.skip("the cvdrake command is not installed beside this Python")
    out = tmp_path / "run"
    proc = subprocess.Popen([str(exe), "run", "rigid-body-tumble", "--duration", "10000",
                             "--out", str(out), "--no-plots"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / ".lock").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert proc.poll() is None, proc.stderr.read()
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    status = proc.wait(timeout=60)
    err = proc.stderr.read()
    assert status == 143, err
    assert err.strip().splitlines() == ["cvdrake: terminated"] or \
        err.strip().splitlines()[-1] == "cvdrake: terminated"
    assert not out.exists() or not [n for n in os.listdir(out) if n.startswith(".tmp-")
                                    or n == ".lock"]


def test_a_full_disk_is_said_so_with_exit_status_1(monkeypatch, tmp_path, capsys):
    import cvdrake.diagrams.runner as runner

    def full(scene, out, note):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), os.path.join(out, "replay.html"))

    monkeypatch.setattr(runner, "_write_replay", full)
    out = tmp_path / "run"
    assert main(["run", "rigid-body-tumble", "--duration", "0.5", "--out", str(out),
                 "--no-plots"]) == 1
    line = _one_line(capsys)
    assert line.startswith("cvdrake: no space left on device (") and "replay.html" in line
    assert not (out / "summary.json").exists()  # no summary: the result is not complete


# --- logs ----------------------------------------------------------------------------------

def test_a_log_with_non_finite_samples_replays_up_to_the_last_finite_one(tmp_path):
    from cvdrake.diagrams.runner import resolved_config, run_scene
    from cvdrake.diagrams.timeseries import finite_part

    r = diagrams.run("rigid-body-tumble", duration=1.0, plots=False)
    series = dict(r.series)
    state = series["state"]
    data = state.data.copy()
    data[60:, 9] = np.nan  # the body rate blew up at sample 60
    series["state"] = type(state)(state.t, data, state.columns)
    cut = finite_part(series)
    assert len(cut["state"].t) == 60 and np.all(np.isfinite(cut["state"].data))
    scene = run_scene("rigid-body-tumble", resolved_config("rigid-body-tumble"), series)
    assert scene is not None
    assert max(len(body.t) for body in scene.bodies) == 60


def test_a_corrupted_log_is_refused_in_one_line_without_unpickling_advice(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "rigid-body-tumble", "--duration", "0.5", "--out", str(out),
                 "--no-plots"]) == 0
    capsys.readouterr()
    (out / "log.npz").write_bytes(b"PK\x03\x04 not a zip at all")
    assert main(["replay", str(out)]) == 2
    line = _one_line(capsys)
    assert "is not a log.npz of a run (cut short or corrupted" in line
    assert "pickle" not in line


# --- a loop that blows up between two checks ------------------------------------------------

@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_a_loop_that_blows_up_within_one_sample_is_diverged_on_both_engines(engine):
    """Gains 1e4 on the three-rotor law: the sampled loop blows up within 8 ms. The fast
    engine's block of ten samples finds its state non-finite (after steps 16 and 256 times
    shorter), and the bounds, checked on the block's samples and a fine re-integration of
    the last one, see the body pass a bound on the way, as the reference's checks do."""
    with pytest.raises(SimulationError) as err:
        diagrams.run("fault-tolerant-path", {"tfl.k_transversal": [1e4] * 4,
                                             "engine": engine}, duration=0.5, plots=False)
    e = err.value
    assert e.status == "diverged" and e.engine == engine and e.time < 0.01
    assert e.reason.startswith("body rate ") and "rad/s beyond its bound 1000 rad/s" in e.reason


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_an_attitude_law_that_blows_up_is_diverged_on_both_engines(engine):
    with pytest.raises(SimulationError) as err:
        diagrams.run("attitude-stabilization", {"attitude.K2": 1e12, "engine": engine},
                     duration=0.5, plots=False)
    e = err.value
    assert e.status == "diverged" and e.engine == engine and e.time < 0.01
    assert e.reason.startswith("body rate ") and "beyond its bound 1000 rad/s" in e.reason


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_a_car_state_that_overflows_in_one_step_is_diverged_on_both_engines(engine):
    """An acceleration of 1e300 m/s^2: the fast engine's step overflows, the reference's
    integrator gives up below its minimum step; both see the car beyond its bound there."""
    from cvdrake.diagrams.car import build_car_loop
    from cvdrake.diagrams.scenarios.car import _bounds
    from cvdrake.paths import Path

    path = Path.circle(1.3)
    loop, logs = build_car_loop(path, engine=engine, estimator=False)
    x0 = np.array([1.3, 0.0, 1.6, 0.0, 0.0, 1e300])

    def initialize(context):
        if engine == "fast":
            loop.truth.set_state(context, x0)
        else:
            loop.truth.GetMyMutableContextFromRoot(context).SetContinuousState(x0)

    with pytest.raises(SimulationError) as err:
        simulate(loop.diagram, logs, 1.0, initialize=initialize, bounds=_bounds(path, 0.3))
    e = err.value
    assert e.status == "diverged" and e.time <= 0.01
    assert e.reason.startswith("distance to the path ") and "beyond its bound 23 m" in e.reason


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_a_chapter_4_body_spun_up_by_huge_gains_is_diverged_at_once_on_both_engines(engine):
    """Yaw gains 1e8: the body spins up past 1000 rad/s within milliseconds. Both engines
    stop there with the body-rate bound, instead of the reference integrator crawling
    through the spin (it used to stall for a minute) while the fast one runs on."""
    with pytest.raises(SimulationError) as err:
        diagrams.run("cv-spline-profiles", {"tfl.k_yaw": [1e8, 1e8], "engine": engine,
                                            "settle_time": 0.0}, duration=0.5, plots=False)
    e = err.value
    assert e.status == "diverged" and e.engine == engine and e.time < 0.05
    assert e.reason.startswith("body rate ") and "beyond its bound 1000 rad/s" in e.reason


@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_a_run_that_ends_before_its_blow_up_ends_as_the_reference_does(engine):
    """K2 = 1500 on the satellite: the sampled rate loop is unstable and passes the body
    rate bound at t = 0.054 s. A 50 ms run ends before that on both engines, although the
    fast engine's block holds 100 ms: it computes no sample after the run's end."""
    run = diagrams.run("attitude-stabilization", {"attitude.K2": 1500.0, "engine": engine,
                                                  "log_period": 0.001}, duration=0.05,
                       plots=False)
    assert run.status == "unsettled" and run.engine == engine
    assert run.series["state"].t[-1] == pytest.approx(0.05)
    assert np.linalg.norm(run.series["state"].data[-1, 9:12]) < 1000.0
    with pytest.raises(SimulationError) as err:
        diagrams.run("attitude-stabilization", {"attitude.K2": 1500.0, "engine": engine,
                                                "log_period": 0.001}, duration=0.07,
                     plots=False)
    assert err.value.status == "diverged" and err.value.time == pytest.approx(0.054)
