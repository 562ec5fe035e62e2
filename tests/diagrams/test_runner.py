import json
import os

import numpy as np
import pytest

from cvdrake import diagrams
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.timeseries import load_log


def test_scenarios_are_listed():
    names = diagrams.scenario_names()
    assert {"demo", "free-body-flips", "rigid-body-tumble", "attitude-flips"} <= set(names)


@pytest.mark.slow
def test_tumble_run_writes_a_complete_result(tmp_path):
    out = tmp_path / "tumble"
    result = diagrams.run("rigid-body-tumble", {"initial.omega": [3.0, 9.0, 2.0]},
                          duration=20.0, out=str(out), seed=3)
    # the claims of the scenario: conservation and orthogonality over 20 s at ~10 rad/s
    assert result.metrics["energy_drift"] <= 1e-8
    assert result.metrics["momentum_drift"] <= 1e-8
    assert result.metrics["orthogonality_error"] <= 1e-9
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= {"scenario", "seed", "config", "metrics", "sim_time_s",
                            "wall_time_s", "realtime_factor", "versions"}
    assert summary["scenario"] == "rigid-body-tumble" and summary["seed"] == 3
    assert summary["config"]["duration"] == 20.0
    assert summary["metrics"] == result.metrics
    assert summary["versions"]["drake"] not in ("", None)
    for name in ["log.npz", "drift.png", "body_rates.png", "diagram.png", "diagram.dot"]:
        assert (out / name).stat().st_size > 0, name
    assert not [f for f in os.listdir(out) if f.startswith(".tmp-") or ".tmp" in f]
    log = load_log(str(out / "log.npz"))
    state = log["state"]
    assert state.columns[:3] == ["R11", "R12", "R13"] and state.data.shape[1] == 18
    assert state.t[-1] == pytest.approx(20.0)
    assert np.allclose(state.block("Omega1", "Omega2", "Omega3")[0], [3.0, 9.0, 2.0])


def test_free_body_flips_show_intermediate_axis_flips_with_conservation():
    result = diagrams.run("free-body-flips")
    assert result.metrics["flips"] >= 3  # 4 flips of the middle axis in the default 30 s
    assert result.metrics["energy_drift"] <= 1e-9
    assert result.metrics["momentum_drift"] <= 1e-9
    assert result.metrics["orthogonality_error"] <= 1e-9


def test_compiled_plant_gives_the_same_run():
    a = diagrams.run("rigid-body-tumble", duration=2.0)
    b = diagrams.run("rigid-body-tumble", {"plant": "compiled"}, duration=2.0)
    assert np.abs(a.series["state"].data - b.series["state"].data).max() < 1e-8


def test_same_seed_same_log():
    a = diagrams.run("free-body-flips", duration=1.0, seed=5)
    b = diagrams.run("free-body-flips", duration=1.0, seed=5)
    assert np.array_equal(a.series["state"].data, b.series["state"].data)


def test_bad_inputs_are_refused_before_running(tmp_path):
    with pytest.raises(ConfigError,
                       match=r"unknown scenario 'nope' \(the full list: cvdrake list\)"):
        diagrams.run("nope")
    with pytest.raises(ConfigError, match="duration"):
        diagrams.run("free-body-flips", duration=-1.0)
    with pytest.raises(ConfigError, match="config key 'body.m': -1.0 is outside its range"):
        diagrams.run("free-body-flips", {"body.m": -1.0}, out=str(tmp_path / "x"))
    with pytest.raises(ConfigError, match="seed must be an integer in"):
        diagrams.run("free-body-flips", seed=2**32)
    with pytest.raises(ConfigError, match="wall-clock budget"):
        diagrams.run("free-body-flips", max_wall=0)
    assert not (tmp_path / "x").exists()


def test_a_failed_rerun_leaves_no_stale_summary(tmp_path, monkeypatch):
    out = tmp_path / "run"
    diagrams.run("free-body-flips", duration=0.5, out=str(out), plots=False)
    assert (out / "summary.json").exists()
    import cvdrake.diagrams.runner as runner

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(runner, "save_log", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        diagrams.run("free-body-flips", duration=0.5, out=str(out), plots=False)
    assert not (out / "summary.json").exists()
    assert not [f for f in os.listdir(out) if f.startswith(".tmp-")]


def test_result_files_are_readable_as_the_umask_says(tmp_path):
    old = os.umask(0o027)
    try:
        diagrams.run("rigid-body-tumble", duration=0.5, out=str(tmp_path / "run"))
    finally:
        os.umask(old)
    names = os.listdir(tmp_path / "run")
    assert {"summary.json", "log.npz", "drift.png", "diagram.png", "diagram.dot"} <= set(names)
    for name in names:
        assert (tmp_path / "run" / name).stat().st_mode & 0o777 == 0o640, name


def test_a_rerun_replaces_the_files_of_the_previous_result(tmp_path):
    out = tmp_path / "run"
    diagrams.run("rigid-body-tumble", duration=0.5, out=str(out))
    assert (out / "drift.png").exists()
    diagrams.run("rigid-body-tumble", duration=0.5, out=str(out), plots=False)
    summary = json.loads((out / "summary.json").read_text())
    assert sorted(os.listdir(out)) == sorted(summary["files"] + ["summary.json", ".cvdrake-kind"])
    assert summary["files"] == ["log.npz", "replay.html"]  # the replay is not a figure


def test_an_interrupted_write_leaves_no_temporary_file(tmp_path):
    from cvdrake.diagrams.results import atomic_write, write_json

    def interrupted(tmp):
        with open(tmp, "w") as fh:
            fh.write("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(str(tmp_path / "a.json"), interrupted)
    with pytest.raises(ValueError):
        write_json(str(tmp_path / "b.json"), {"x": float("nan")})
    assert os.listdir(tmp_path) == []


def test_summary_json_says_ok_for_a_finished_run(tmp_path):
    result = diagrams.run("rigid-body-tumble", duration=0.5, out=str(tmp_path), plots=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == result.status == "ok"
    assert summary["reason"] is None and summary["stop_time"] is None


def test_the_body_defaults_follow_the_chosen_vehicle():
    """`--set vehicle=...` flies that vehicle's own body; `body.*` keys still override it."""
    import numpy as np

    from cvdrake.diagrams.runner import resolved_config
    from cvdrake.diagrams.vehicles import own_body

    quad = own_body("quadrotor")
    for name in ("attitude-stabilization", "cascade-tracking-circle"):
        cfg = resolved_config(name, {"vehicle": "quadrotor"})
        assert cfg["body"]["m"] == quad.m
        assert np.allclose(cfg["body"]["J"], np.diag(quad.J))
        cfg = resolved_config(name, {"vehicle": "satellite", "body.m": 2.0})
        assert cfg["body"]["m"] == 2.0
        assert np.allclose(cfg["body"]["J"], np.diag(own_body("satellite").J))


def test_a_scenario_of_several_runs_says_the_engine_they_ran_on_and_why_not():
    from cvdrake.diagrams.scenario import engine_of_runs

    assert engine_of_runs([("a", "fast", None), ("b", "fast", None)]) == \
        {"engine": "fast", "engine_note": None}
    mixed = engine_of_runs([("exact", "fast", None), ("6.19", "reference", "no form"),
                            ("again", "reference", "no form")])
    assert mixed == {"engine": "mixed", "engine_note": "6.19, again: no form"}
    compare = diagrams.run("cascade-compare-outer-loops", {"settle_time": 0.2}, duration=0.5,
                           progress=False, plots=False)
    assert compare.engine == "fast" and compare.engine_note is None
