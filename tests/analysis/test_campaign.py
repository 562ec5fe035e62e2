"""Campaigns: sampling as a pure function of (campaign seed, k), refused specs, and the same
table from one worker, two workers, a loopback cluster of `dask worker` processes, a
cluster that loses a worker, and a resume after the client was killed."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from cvdrake.analysis.campaign import (
    WorstRuns,
    campaign_from_table,
    read_table,
    run_campaign,
    sample_run,
)
from cvdrake.diagrams.config import ConfigError


def _small(runs=8, **extra):
    """Attitude stabilization from random attitudes, 2 s each (about 0.05 s of wall)."""
    return campaign_from_table({
        "name": "small", "scenario": "attitude-stabilization", "runs": runs, "seed": 11,
        "duration": 2.0, "vary": {"initial.rotvec": {"distribution": "rotation",
                                                      "max_angle": 3.0}},
        "base": {"noise.profile": "table-4.1"}, **extra})


def test_a_run_s_sample_and_seed_depend_only_on_the_campaign_seed_and_its_index():
    c = _small()
    assert sample_run(c, 3) == sample_run(c, 3)
    assert sample_run(c, 3) != sample_run(c, 4)
    other = campaign_from_table({**c.as_table(), "seed": 12})
    assert sample_run(other, 3) != sample_run(c, 3)
    seed, overrides = sample_run(c, 5)
    assert overrides["noise.profile"] == "table-4.1"
    assert np.linalg.norm(overrides["initial.rotvec"]) <= 3.0


@pytest.mark.slow
def test_the_distributions_draw_what_they_say():
    c = campaign_from_table({
        "scenario": "attitude-stabilization", "runs": 4000,
        "vary": {"initial.rotvec": {"distribution": "rotation"},
                 "initial.omega": {"distribution": "ball", "radius": 2.0},
                 "body.J": {"scale": "uniform", "low": 0.9, "high": 1.1},
                 "body.m": {"distribution": "log-uniform", "low": 1.0, "high": 100.0},
                 "attitude.law": {"distribution": "choice", "values": ["6.19", "6.23"]}}})
    draws = [sample_run(c, k)[1] for k in range(4000)]
    angle = np.array([np.linalg.norm(d["initial.rotvec"]) for d in draws])
    # Haar measure: the angle has density (1 - cos a) / pi on [0, pi], mean pi/2 + 2/pi
    assert angle.max() <= np.pi and angle.mean() == pytest.approx(np.pi / 2 + 2 / np.pi,
                                                                  abs=0.03)
    radius = np.array([np.linalg.norm(d["initial.omega"]) for d in draws])
    assert radius.max() <= 2.0 and np.mean(radius ** 3) == pytest.approx(4.0, rel=0.05)
    J = np.array([d["body.J"] for d in draws]) / np.array([0.177, 0.177, 0.344])
    assert J.min() >= 0.9 and J.max() <= 1.1 and np.std(J[:, 0] - J[:, 1]) > 0.05
    m = np.log10([d["body.m"] for d in draws])
    assert m.min() >= 0.0 and m.max() <= 2.0 and np.mean(m) == pytest.approx(1.0, abs=0.05)
    assert {d["attitude.law"] for d in draws} == {"6.19", "6.23"}


@pytest.mark.parametrize("table, fragment", [
    ({"scenario": "nope"}, "unknown scenario 'nope'"),
    ({"scenario": "demo", "color": 1}, "unknown field color"),
    ({"scenario": "demo", "runs": 0}, "runs must be a whole number"),
    ({"scenario": "demo", "seed": -1}, "seed must be an integer"),
    ({"scenario": "demo", "vary": {"a": {"distribution": "cauchy"}}}, "unknown distribution"),
    ({"scenario": "demo", "vary": {"a": {"distribution": "uniform", "low": 1.0}}}, "needs high"),
    ({"scenario": "demo", "vary": {"a": {"distribution": "uniform", "low": 2.0,
                                         "high": 1.0}}}, "low <= high"),
    ({"scenario": "demo", "vary": {"a": {"distribution": "normal", "mean": 0.0,
                                         "std": float("nan")}}}, "finite number"),
    ({"scenario": "demo", "grid": {"a": []}}, "non-empty list"),
    ({"scenario": "demo", "grid": {"a": [1]}, "base": {"a": 2}}, "given twice"),
    ({"scenario": "demo", "vary": {"a": {"distribution": "rotation", "max_angle": 0.0}}},
     "max_angle must lie in"),
    ({"scenario": "demo", "vary": {"a": {"distribution": "uniform", "low": 0.0, "high": 1.0,
                                         "hihg": 2.0}}}, "unknown field hihg"),
    ({"scenario": "demo", "base": 3}, "'base' must be a table"),
    ({"scenario": "demo", "vary": [1]}, "'vary' must be a table"),
    ({"scenario": "demo", "name": 5}, "'name' must be a string"),
])
def test_a_bad_campaign_is_refused_with_one_line(table, fragment):
    with pytest.raises(ConfigError, match=fragment) as err:
        campaign_from_table(table)
    assert "\n" not in str(err.value)


def test_a_scale_on_a_matrix_scales_its_axes_and_keeps_it_symmetric():
    from cvdrake.analysis.campaign_spec import _draw

    J = np.array([[0.2, 0.05, 0.0], [0.05, 0.2, 0.0], [0.0, 0.0, 0.3]])
    rng = np.random.default_rng(0)
    for _ in range(20):
        scaled = np.array(_draw(rng, {"scale": "uniform", "low": 0.5, "high": 2.0}, J))
        assert np.allclose(scaled, scaled.T)  # S J S, S = diag(sqrt(f))
        factors = np.diag(scaled) / np.diag(J)
        assert 0.5 <= factors.min() and factors.max() <= 2.0
        assert scaled[0, 1] == pytest.approx(0.05 * np.sqrt(factors[0] * factors[1]))


def test_every_value_comes_back_from_the_table_as_it_was_written(tmp_path):
    from cvdrake.analysis.campaign_tables import csv_text

    rows = [{"index": 0, "seed": 7, "status": "ok", "reason": "", "flag": True,
             "law": "6.19", "code": "007", "x": 0.1, "n": 3, "v": [1.0, 2.5]},
            {"index": 1, "seed": 8, "status": "diverged", "reason": "a, \"quoted\" reason",
             "flag": False, "law": "6.23", "code": "1e3", "x": 1e-300, "n": -1,
             "v": [0.0, -1.0]}]
    path = tmp_path / "runs.csv"
    path.write_text(csv_text(rows))
    assert read_table(str(path)) == rows
    assert csv_text(read_table(str(path))) == path.read_text()
    (tmp_path / "foreign.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ConfigError, match="not a campaign table"):
        read_table(str(tmp_path / "foreign.csv"))


def test_a_run_that_raises_something_unexpected_is_a_row_with_its_error(monkeypatch):
    from cvdrake import diagrams
    from cvdrake.analysis.campaign import _run_batch

    real = diagrams.run

    def flaky(name, overrides, **kw):
        if kw["seed"] == sample_run(_small(), 2)[0]:
            raise RuntimeError("a bug in a system")
        return real(name, overrides, **kw)

    monkeypatch.setattr(diagrams, "run", flaky)
    rows = _run_batch(_small().as_table(), [1, 2, 3], batched=False)  # each run alone
    assert [r["status"] != "error" for r in rows] == [True, False, True]
    assert rows[1]["reason"] == "RuntimeError: a bug in a system"


@pytest.mark.slow
def test_a_resume_of_another_campaign_is_refused(tmp_path):
    run_campaign(_small(runs=2), out=str(tmp_path), workers=1, plots=False)
    other = campaign_from_table({**_small(runs=4).as_table(), "seed": 12})
    with pytest.raises(ConfigError, match="holds another campaign"):
        run_campaign(other, out=str(tmp_path), workers=1, resume=True)
    more = run_campaign(_small(runs=3), out=str(tmp_path), workers=1, resume=True,
                        plots=False)
    assert more.summary["executed"] == 1 and more.summary["runs"] == 3
    fewer = run_campaign(_small(runs=1), out=str(tmp_path), workers=1, resume=True,
                         plots=False)
    assert fewer.summary["executed"] == 0 and fewer.summary["runs"] == 1
    with pytest.raises(ConfigError, match="either workers"):
        run_campaign(_small(), workers=1, scheduler="tcp://127.0.0.1:1")


def test_a_key_the_scenario_does_not_have_is_refused_before_any_worker_starts():
    c = _small(vary={"initial.spin": {"distribution": "uniform", "low": 0.0, "high": 1.0}})
    with pytest.raises(ConfigError, match="initial.spin"):
        run_campaign(c, workers=1)


@pytest.mark.slow
def test_one_and_two_workers_give_the_same_table_and_a_resume_completes_a_cut_table(tmp_path):
    c = _small()
    one, two = tmp_path / "one", tmp_path / "two"
    a = run_campaign(c, out=str(one), workers=1, plots=False)
    b = run_campaign(c, out=str(two), workers=2, batch=1)
    table = (one / "runs.csv").read_text()
    assert table == (two / "runs.csv").read_text()
    assert a.summary["statuses"] == b.summary["statuses"] and a.summary["runs"] == 8
    assert b.summary["workers"] == 2
    assert {"histograms.png", "success_map.png"} <= set(os.listdir(two))
    summary = json.loads((two / "summary.json").read_text())
    assert summary["metrics"]["final_attitude_error"]["count"] == 8  # diverged ones too
    lines = table.splitlines()
    (two / "runs.csv").write_text("\n".join(lines[:4]) + "\n")  # runs 0-2 kept
    resumed = run_campaign(c, out=str(two), workers=1, resume=True, plots=False)
    assert resumed.summary["executed"] == 5
    assert (two / "runs.csv").read_text() == table


@pytest.mark.slow
def test_a_run_that_fails_is_a_row_with_its_status_not_a_lost_campaign(tmp_path):
    # body rates of 1273 rad/s cross the scenario's 1000 rad/s bound at once
    c = _small(runs=12, vary={"initial.omega": {"distribution": "choice", "values": [
        [0.0, 0.0, 0.0], [900.0, 900.0, 0.0]]}})
    result = run_campaign(c, out=str(tmp_path), workers=1, plots=False)
    rows = read_table(str(tmp_path / "runs.csv"))
    assert len(rows) == 12
    spun = {r["index"] for r in rows if r["initial.omega[0]"] == 900.0}
    failed = [r for r in rows if r["status"] != "ok"]
    assert spun and {r["index"] for r in failed} >= spun
    assert all("body rate" in r["reason"] for r in failed if r["index"] in spun)
    assert result.summary["success_fraction"] == sum(r["status"] == "ok" for r in rows) / 12
    assert result.summary["feasible"] is None  # the satellite's attitude loop has no limits
    assert not any("feasible" in r for r in rows)


@pytest.mark.slow
def test_the_runs_say_whether_their_actuators_could_fly_them(tmp_path):
    """Chapter 5's ideal actuators: the transient from the printed start asks far beyond
    the rotors, in runs.csv and in the summary's count."""
    c = campaign_from_table({"name": "feasible", "scenario": "fault-tolerant-path",
                             "runs": 2, "seed": 1, "duration": 2.0,
                             "grid": {"path.speed": [0.3, 0.35]}})
    result = run_campaign(c, out=str(tmp_path), workers=1, plots=False)
    rows = read_table(str(tmp_path / "runs.csv"))
    assert [r["feasible"] for r in rows] == [False, False]
    assert result.summary["feasible"] == {"yes": 0, "no": 2}


@pytest.mark.slow
def test_the_worst_runs_are_kept_failed_ones_first_then_the_largest_metric(tmp_path):
    """keep_logs=WorstRuns(k): the diverged runs (every odd one spins beyond the body-rate
    bound) before the unsettled and the ok ones, those by the largest final attitude error
    (the scenario's metric with a limit), then by index."""
    c = _small(runs=6, grid={"initial.omega": [[0.0, 0.0, 0.0], [900.0, 900.0, 0.0]]})
    result = run_campaign(c, out=str(tmp_path), workers=1, plots=False,
                          keep_logs=WorstRuns(1))
    statuses = [r["status"] for r in result.rows]
    assert statuses[1::2] == ["diverged"] * 3 and "diverged" not in statuses[0::2]
    assert result.summary["kept_runs"] == ["runs/1"]  # no metrics: the lowest index first
    rest = sorted(result.rows[0::2], key=lambda r: (r["status"] == "ok",
                                                     -r["metric.final_attitude_error"]))
    again = run_campaign(c, out=str(tmp_path / "again"), workers=1, plots=False,
                         keep_logs=WorstRuns(4, "final_attitude_error"))
    assert again.summary["kept_runs"] == [f"runs/{k}" for k in sorted([1, 3, 5,
                                                                         rest[0]["index"]])]


@pytest.mark.parametrize("text, spec", [("worst:3", WorstRuns(3)),
                                        ("worst:2:max_torque", WorstRuns(2, "max_torque"))])
def test_the_worst_runs_read_from_the_command_line(text, spec):
    assert WorstRuns.parse(text) == spec


@pytest.mark.parametrize("text", ["worst", "worst:0", "worst:x", "worst:2:", "worse:2"])
def test_a_bad_worst_runs_spec_is_one_line(text):
    with pytest.raises(ConfigError, match="--keep-logs takes run indices") as err:
        WorstRuns.parse(text)
    assert "\n" not in str(err.value)


def test_the_worst_runs_rank_by_a_metric_the_scenario_reports():
    from cvdrake.diagrams.scenarios import get_scenario

    scenario = get_scenario("attitude-stabilization")
    assert WorstRuns(2).checked(scenario).metric == "final_attitude_error"
    with pytest.raises(ConfigError, match="'lap_time', which attitude-stabilization does not"):
        WorstRuns(2, "lap_time").checked(scenario)
    with pytest.raises(ConfigError, match="needs an output directory"):
        run_campaign(_small(runs=2), keep_logs=WorstRuns(1))


def _start_cluster(tmp_path, workers=2):
    scheduler_file = tmp_path / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    processes = [subprocess.Popen(
        [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
         "--no-dashboard", "--scheduler-file", str(scheduler_file)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)]
    deadline = time.time() + 60
    address = None
    while address is None and time.time() < deadline:  # the file may be half-written
        try:
            address = json.loads(scheduler_file.read_text())["address"]
        except (FileNotFoundError, ValueError, KeyError):
            time.sleep(0.1)
    assert address, "the dask scheduler did not start"
    for _ in range(workers):
        processes.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
             "--no-nanny", "--no-dashboard", "--host", "127.0.0.1"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
    from distributed import Client

    with Client(address, timeout="60s") as client:
        client.wait_for_workers(workers, timeout=120)
    return address, processes


def _stop(processes):
    for p in processes:
        if p.poll() is None:
            p.kill()
        p.wait(timeout=30)


@pytest.mark.slow
def test_a_loopback_cluster_gives_the_local_table_bit_for_bit_and_loses_no_run_of_a_dead_worker(
        tmp_path):
    c = _small(runs=24)
    local = run_campaign(c, out=str(tmp_path / "local"), workers=2, plots=False)
    address, processes = _start_cluster(tmp_path)
    try:
        remote = tmp_path / "remote"
        run_campaign(c, out=str(remote), scheduler=address, plots=False)
        assert (remote / "runs.csv").read_text() == (tmp_path / "local" / "runs.csv").read_text()
        # again, killing one worker as soon as the first batch is in
        killed = tmp_path / "killed"

        at_kill = []

        def kill_when_started():
            while not (killed / "runs.csv").exists():
                time.sleep(0.01)
            processes[1].send_signal(signal.SIGKILL)
            at_kill.append(len(read_table(str(killed / "runs.csv"))))

        killer = threading.Thread(target=kill_when_started, daemon=True)
        killer.start()
        result = run_campaign(c, out=str(killed), scheduler=address, batch=2, plots=False)
        killer.join(timeout=60)
        assert processes[1].poll() is not None and at_kill[0] < 24  # it died mid-campaign
        assert result.summary["statuses"] == local.summary["statuses"]
        assert result.summary["runs"] == 24
        assert (killed / "runs.csv").read_text() == (tmp_path / "local" / "runs.csv").read_text()
    finally:
        _stop(processes)


@pytest.mark.slow
def test_a_resume_after_the_client_was_killed_runs_only_what_the_table_lacks(tmp_path):
    spec = tmp_path / "small.toml"
    spec.write_text('scenario = "attitude-stabilization"\nruns = 60\nseed = 11\n'
                    'duration = 2.0\n[vary."initial.rotvec"]\ndistribution = "rotation"\n'
                    'max_angle = 3.0\n')
    out = tmp_path / "out"
    client = subprocess.Popen([sys.executable, "-m", "cvdrake_cli", "campaign", str(spec),
                               "--out", str(out), "--workers", "1", "--no-plots"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and client.poll() is None:
            table = out / "runs.csv"
            if table.exists() and len(table.read_text().splitlines()) > 5:
                break
            time.sleep(0.05)
    finally:
        os.killpg(client.pid, signal.SIGKILL)  # the client and its workers
        client.wait(timeout=30)
    kept = len(read_table(str(out / "runs.csv")))
    assert 0 < kept < 60  # killed mid-campaign, the table whole
    from cvdrake.analysis.campaigns import load_campaign

    campaign = load_campaign(str(spec))
    resumed = run_campaign(campaign, out=str(out), workers=1, resume=True, plots=False)
    assert resumed.summary["executed"] == 60 - kept
    fresh = run_campaign(campaign, out=str(tmp_path / "fresh"), workers=1, plots=False)
    assert (out / "runs.csv").read_text() == (tmp_path / "fresh" / "runs.csv").read_text()
    assert fresh.summary["runs"] == 60


def test_the_readme_s_campaign_file_and_every_built_in_campaign_are_valid(tmp_path):
    import pathlib
    import re

    from cvdrake.analysis.campaigns import campaign_names, get_campaign
    from cvdrake.diagrams.runner import resolved_config

    readme = (pathlib.Path(__file__).parents[2] / "README.md").read_text()
    (block,) = re.findall(r"```toml\n(.*?)\n```", readme, flags=re.S)
    (tmp_path / "c.toml").write_text(block)
    from cvdrake.analysis.campaigns import load_campaign

    campaign = load_campaign(str(tmp_path / "c.toml"))
    assert campaign.size == 200 and campaign.scenario == "cascade-tracking-circle"
    for c in [campaign] + [get_campaign(name) for name in campaign_names()]:
        for k in (0, c.size - 1):  # the first and the last run resolve to a valid config
            resolved_config(c.scenario, sample_run(c, k)[1], c.duration)


def test_a_campaign_is_one_toml_file_in_its_directory(tmp_path):
    from cvdrake.analysis.campaigns import CAMPAIGN_DIR, campaign_names, get_campaign
    from cvdrake.diagrams.config import ConfigError

    assert campaign_names() == sorted(p.stem for p in __import__("pathlib").Path(
        CAMPAIGN_DIR).glob("*.toml"))
    (tmp_path / "toy-sweep.toml").write_text(
        'scenario = "attitude-stabilization"\nsummary = "a toy"\nduration = 1.0\n'
        '[grid]\n"attitude.K1" = [4.0, 9.0]\n')
    assert campaign_names(str(tmp_path)) == ["toy-sweep"]
    toy = get_campaign("toy-sweep", str(tmp_path))
    assert toy.name == "toy-sweep" and toy.size == 2 and toy.summary == "a toy"
    with pytest.raises(ConfigError, match="unknown campaign 'toy-swept'; did you mean"):
        get_campaign("toy-swept", str(tmp_path))


@pytest.mark.slow
def test_the_campaign_command_lists_refuses_in_one_line_and_runs(tmp_path, capsys):
    from cvdrake_cli import main

    assert main(["campaign", "--list"]) == 0
    assert "cascade-region-of-attraction" in capsys.readouterr().out
    assert main(["campaign", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown campaign 'nope'" in err
    assert main(["campaign", "attitude-gain-sweep", "--runs", "0"]) == 2
    assert "runs must be a whole number" in capsys.readouterr().err
    assert main(["campaign", "attitude-gain-sweep", "--batch", "0"]) == 2
    assert "batch (runs per task) must be a whole number >= 1, got 0" in \
        capsys.readouterr().err
    assert main(["campaign", "attitude-gain-sweep", "--keep-logs", "1,x"]) == 2
    assert "--keep-logs takes run indices K,K,... or worst:K[:METRIC], got '1,x'" in capsys.readouterr().err
    assert main(["campaign", "attitude-gain-sweep", "--runs", "4", "--workers", "1",
                 "--batch", "3", "--keep-logs", "1", "--out", str(tmp_path),
                 "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert "4 runs of attitude-stabilization" in out and (tmp_path / "runs.csv").exists()
    assert f"runs kept on their own: {tmp_path}/runs/1/" in out
    assert (tmp_path / "runs" / "1" / "log.npz").exists()


@pytest.mark.parametrize("spec, fragment", [
    ({"grid": {"body.m": [1.0, -1.0]}},
     "grid 'body.m' value 1 gives body.m = -1.0, which the scenario refuses: config key "
     "'body.m'"),
    ({"vary": {"body.m": {"distribution": "normal", "mean": 1.0, "std": 0.5}}},
     "vary 'body.m' (normal) at its mean - 6 std gives body.m = -2.0"),
    ({"vary": {"body.m": {"distribution": "uniform", "low": 1.0, "high": 1e9}}},
     "vary 'body.m' (uniform) at its high gives body.m = 1000000000.0"),
    ({"vary": {"body.J": {"scale": "uniform", "low": -1.0, "high": 2.0}}},
     "vary 'body.J' (uniform) at its factor low"),
    ({"vary": {"plant": {"scale": "uniform", "low": 0.5, "high": 2.0}}},
     "vary 'plant' (scale): its value python is not a number"),
    ({"vary": {"plant": {"distribution": "choice", "values": ["compiled", "pyton"]}}},
     "vary 'plant' (choice) at its values[1] gives plant = pyton"),
])
def test_every_grid_value_and_the_support_of_every_distribution_are_checked_before_a_run(
        spec, fragment, monkeypatch):
    import cvdrake.analysis.campaign as campaign_module

    def no_run(*args, **kwargs):
        raise AssertionError("a run started")

    monkeypatch.setattr(campaign_module, "_dask_client", no_run)
    c = campaign_from_table({"name": "spec", "scenario": "rigid-body-tumble", "runs": 4,
                             "duration": 0.5, **spec})
    with pytest.raises(ConfigError) as err:
        run_campaign(c, workers=1)
    assert fragment in str(err.value) and "\n" not in str(err.value)


@pytest.mark.slow
def test_an_unreachable_scheduler_is_refused_within_seconds(monkeypatch):
    """The client waits the stated 5 s for the scheduler (its timeout), then the campaign
    is refused in one line naming the address."""
    import distributed

    timeouts = []

    class Client(distributed.Client):
        def __init__(self, *args, **kwargs):
            timeouts.append(kwargs.get("timeout"))
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(distributed, "Client", Client)
    with pytest.raises(ConfigError, match=r"no dask scheduler answers at 'tcp://127\.0\.0\.1:9' "
                                          r"within 5 s"):
        run_campaign(_small(runs=2), scheduler="tcp://127.0.0.1:9")
    assert timeouts == ["5.0s"]


@pytest.mark.slow
def test_a_campaign_its_first_run_says_takes_more_than_a_day_needs_yes(monkeypatch, tmp_path):
    import cvdrake.analysis.campaign as campaign_module

    plain = run_campaign(_small(runs=4), workers=1, out=str(tmp_path / "c"), plots=False)
    monkeypatch.setattr(campaign_module, "PILOT_RUNS", 3)
    monkeypatch.setattr(campaign_module, "DAY_S", 1e-3)  # any campaign is "long" now
    with pytest.raises(ConfigError, match=r"campaign: 4 runs take about .* h on 1 workers "
                                          r"\(the first took .* s\); pass --yes to start it"):
        run_campaign(_small(runs=4), workers=1, out=str(tmp_path / "a"))
    result = run_campaign(_small(runs=4), workers=1, yes=True, out=str(tmp_path / "b"),
                          plots=False)
    assert [r["seed"] for r in result.rows] == [r["seed"] for r in plain.rows]
    assert (tmp_path / "b" / "runs.csv").read_text() == (tmp_path / "c" / "runs.csv").read_text()


@pytest.mark.slow
def test_a_batched_campaign_gives_the_rows_of_runs_alone():
    """The cascade's runs of one config but their start's attitude run as one batch, one
    batch per config; a run the monitor stops there (5 km off its trajectory) ends in the
    batch with the status and reason of the run alone; every row is the row of the run
    alone (but its wall time)."""
    from cvdrake.analysis.campaign import _run_batch

    table = campaign_from_table({
        "name": "batched", "scenario": "demo", "runs": 5, "seed": 2, "duration": 1.0,
        "grid": {"initial.position": [[1.0, 0.0, -1.0], [5000.0, 0.0, -1.0]]},
        "vary": {"initial.rotvec": {"distribution": "rotation", "max_angle": 0.5},
                 "initial.omega": {"distribution": "ball", "radius": 3.0}}}).as_table()
    batched, alone = (_run_batch(table, list(range(5)), batched=flag) for flag in (True, False))
    for a, b in zip(batched, alone):
        a, b = dict(a), dict(b)
        assert a.pop("wall_time_s") > 0 and b.pop("wall_time_s") > 0
        assert a == b and list(a) == list(b)
    statuses = [r["status"] for r in batched]
    assert statuses[1] == statuses[3] == "diverged" and "ok" in statuses[0::2]
    assert "position error" in batched[1]["reason"]
    # the rotors' saturation says a finished run is feasible, one the monitor stopped nothing
    assert all(r["feasible"] is True for r in batched[0::2])
    assert "feasible" not in batched[1] and "feasible" not in batched[3]
    assert len({r["metric.position_rms_error"] for r in batched[0::2]}) == 3


@pytest.mark.slow
def test_the_kept_runs_are_written_on_their_own_as_their_rows_say(tmp_path):
    c = _small(runs=3)
    result = run_campaign(c, out=str(tmp_path), workers=1, plots=False, keep_logs=[2, 0])
    assert result.summary["kept_runs"] == ["runs/0", "runs/2"]
    for k in (0, 2):
        kept = json.loads((tmp_path / "runs" / str(k) / "summary.json").read_text())
        row = result.rows[k]
        assert (kept["status"], kept["seed"]) == (row["status"], row["seed"])
        assert kept["metrics"] and all(value == row[f"metric.{name}"]
                                       for name, value in kept["metrics"].items())
        assert (tmp_path / "runs" / str(k) / "log.npz").exists()
    assert not (tmp_path / "runs" / "1").exists()
    with pytest.raises(ConfigError, match="keep_logs names run 3, not one of the campaign's"):
        run_campaign(c, out=str(tmp_path), workers=1, keep_logs=[3])
    run_campaign(c, out=str(tmp_path), workers=1, plots=False)  # a new campaign there
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("base", [{"failure.time": 1.0},
                                  {"failure.time": 1.0, "detector.threshold": 1.0}],
                         ids=["recovers", "false-alarm"])
@pytest.mark.slow
def test_a_batched_rotor_failure_campaign_gives_the_rows_of_runs_alone(base):
    """rotor-failure-in-flight's seeds as one batch: a run that recovers and the verdicts
    its scoring raises (a false alarm) are the rows of the runs alone."""
    from cvdrake.analysis.campaign import _run_batch

    table = campaign_from_table({"name": "rff", "scenario": "rotor-failure-in-flight",
                                 "runs": 2, "seed": 4, "duration": 7.0,
                                 "base": base}).as_table()
    batched, alone = (_run_batch(table, [0, 1], batched=flag) for flag in (True, False))
    for a, b in zip(batched, alone):
        a, b = dict(a), dict(b)
        a.pop("wall_time_s"), b.pop("wall_time_s")
        assert a == b
    statuses = {r["status"] for r in batched}
    assert statuses == ({"ok"} if len(base) == 1 else {"stopped"})


def test_the_campaign_figures_label_their_axes_with_units_and_centre_a_constant(
        tmp_path, monkeypatch):
    import cvdrake.diagrams.results as results
    from cvdrake.analysis.campaign_figures import write_figures
    from cvdrake.analysis.campaign_tables import CampaignResult

    campaign = campaign_from_table({
        "name": "grid", "scenario": "attitude-stabilization", "duration": 2.0,
        "grid": {"attitude.K1": [25.0, 50.0], "attitude.K2": [5.0, 10.0]}})
    rows = [{"index": k, "seed": k, "status": "ok", "reason": "",
             "attitude.K1": [25.0, 50.0][k // 2], "attitude.K2": [5.0, 10.0][k % 2],
             "metric.max_torque": 10.0 * (k + 1), "metric.settled": 1.0} for k in range(4)]
    seen = {}

    def keep(fig, path):
        seen[os.path.basename(path)] = fig

    monkeypatch.setattr(results, "save_figure", keep)
    write_figures(CampaignResult(campaign, rows, {}), str(tmp_path))
    histograms = seen["histograms.png"].axes
    assert [ax.get_xlabel() for ax in histograms[:2]] == ["max_torque [N m]", "settled"]
    assert all(ax.get_ylabel() == "runs" for ax in histograms[:2])
    bars = [p for p in histograms[1].patches if p.get_height() > 0]
    assert len(bars) == 1 and bars[0].get_x() < 1.0 < bars[0].get_x() + bars[0].get_width()
    assert "all 4 runs 1" in histograms[1].get_title()
    grid_map = seen["grid_map.png"].axes
    assert grid_map[0].get_xlabel() == "attitude.K1 [1/s^2]"
    assert grid_map[0].get_ylabel() == "attitude.K2 [1/s]"
    assert seen["vs_attitude_K1.png"].axes[0].get_ylabel() == "max_torque [N m]"
