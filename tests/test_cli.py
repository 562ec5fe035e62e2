import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cvdrake_cli import main

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib


def test_list_names_every_scenario(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "demo" in out and "free-body-flips" in out and "rigid-body-tumble" in out


def test_print_config_is_toml_with_overrides(capsys):
    assert main(["run", "rigid-body-tumble", "--set", "body.m=2.5", "--set",
                 "initial.omega=[1, 2, 3]", "--duration", "4", "--print-config"]) == 0
    config = tomllib.loads(capsys.readouterr().out)
    assert config["body"]["m"] == 2.5
    assert config["initial"]["omega"] == [1.0, 2.0, 3.0]
    assert config["duration"] == 4.0


def test_config_file_and_set_combine(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("duration = 0.5\n[initial]\nomega = [0.0, 0.0, 1.0]\n")
    out = tmp_path / "out"
    assert main(["run", "free-body-flips", "--config", str(cfg), "--set", "body.g=9.81", "--out",
                 str(out), "--no-plots"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["duration"] == 0.5
    assert summary["config"]["initial"]["omega"] == [0.0, 0.0, 1.0]
    assert summary["config"]["body"]["g"] == 9.81
    assert not list(out.glob("*.png"))


@pytest.mark.parametrize("argv,fragment", [
    (["run", "nope"], "unknown scenario 'nope'"),
    (["run", "free-body-flips", "--set", "body.mass=1"],
     "unknown config key 'body.mass'; did you mean 'body.m'"),
    (["run", "free-body-flips", "--set", "initial.omega=[1, 2]"], "config key 'initial.omega'"),
    (["run", "free-body-flips", "--set", "body.m=-1"], "config key 'body.m': -1.0 is outside its range"),
    (["run", "free-body-flips", "--set", "body.J=[[1,0,0],[0,1,0],[0,0,5]]"], "triangle inequality"),
    (["run", "free-body-flips", "--config", "/nonexistent.toml"], "not found"),
    (["run", "free-body-flips", "--set", "plant=fast"], "not one of"),
    (["run", "attitude-flips", "--set", "attitude.law=6.23"], "singular configuration"),
    (["run", "attitude-flips", "--set", "attitude.law=7.1"], "not one of"),
    (["campaign", "demo-seeds", "--out", "/tmp/never", "--keep-logs", "worst:x"],
     "--keep-logs takes run indices K,K,... or worst:K[:METRIC]"),
    (["campaign", "demo-seeds", "--out", "/tmp/never", "--keep-logs", "worst:2:lap_time"],
     "keep_logs ranks by 'lap_time'"),
])
def test_bad_input_gives_one_line_and_exit_2(argv, fragment, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("cvdrake: error: ") and fragment in err
    assert err.count("\n") == 1 and "Traceback" not in err


def _console_script():
    beside_python = Path(sys.executable).parent / "cvdrake"
    exe = str(beside_python) if beside_python.exists() else shutil.which("cvdrake")
    if exe is None:
        pytest.skip("the cvdrake command is not on PATH (package not installed)")
    return exe


@pytest.mark.slow
def test_console_script_runs_a_scenario(tmp_path):
    proc = subprocess.run([_console_script(), "run", "rigid-body-tumble", "--duration", "1",
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "energy_drift" in proc.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["reason"] is None
    assert (tmp_path / "drift.png").exists() and (tmp_path / "diagram.png").exists()


@pytest.mark.slow
def test_console_script_says_when_a_shortened_demo_has_not_converged(tmp_path):
    """One second of the demo cannot meet its metric limits, even judged after 0.5 s: it
    is shorter than the 12 s the scenario needs to settle, so 'unsettled' (exit 0) with one
    warning line, the metrics kept in summary.json beside the verdict."""
    proc = subprocess.run([_console_script(), "run", "demo", "--duration", "1", "--set",
                           "settle_time=0.5", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    warnings = [ln for ln in proc.stderr.splitlines() if ln.startswith("cvdrake: ")]
    assert warnings == [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(warnings) == 1 and warnings[0].startswith("cvdrake: warning: demo unsettled: ")
    assert "exceeds its limit" in warnings[0] and "the 12 s the scenario needs" in warnings[0]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "unsettled" and "exceeds its limit" in summary["reason"]
    assert "recovery_time" in summary["metrics"]
    assert (tmp_path / "overview.png").exists()


def test_analyze_lists_and_writes_json(tmp_path, capsys):
    from cvdrake_cli import main

    assert main(["analyze", "--list"]) == 0
    assert "relative-degree" in capsys.readouterr().out
    assert main(["analyze", "attitude-eigenvalues", "--out", str(tmp_path)]) == 0
    import json

    result = json.loads((tmp_path / "result.json").read_text())
    assert result["laws"]["6.19"]["max_error_to_designed"] < 1e-6
    assert (tmp_path / "eigenvalues.png").exists()
    assert main(["analyze", "nope"]) == 2
    assert "unknown analysis 'nope'" in capsys.readouterr().err


def test_a_run_prints_each_metric_with_its_unit_and_the_factors_as_factors(capsys):
    """The units are the glossary's (`metric_doc`); a metric without one prints bare."""
    from cvdrake.diagrams.glossary import metric_doc

    assert main(["run", "rotor-failure-in-flight", "--duration", "6.5", "--set",
                 "failure.time=0.5", "--no-plots"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "x; simulation alone " in out[0] and "x, fast engine" in out[0]
    lines = {line.split("=")[0].strip(): line.split("=")[1].split("(")[0].split()
             for line in out[1:] if " = " in line}
    assert lines["detection_delay"][1:] == ["s"]
    assert lines["yaw_rate_max_after_failure"][1:] == ["rad/s"]
    for metric, shown in lines.items():
        unit = metric_doc(metric)[0]
        assert shown[1:] == ([unit] if unit else []), metric
    # a value's note in brackets after it (the vehicle never left the tube: 0 s)
    recovery = next(line for line in out
                    if line.strip().startswith("recovery_time_after_switch"))
    assert recovery.endswith("= 0 s (never left the 0.05 m tube)")
    # and whether the actuators could do what the law asked, after the metrics
    assert out[len(lines) + 1].startswith("  feasible: yes (working rotors ")


def test_the_version_is_the_package_s():
    from importlib.metadata import version

    proc = subprocess.run([_console_script(), "--version"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == f"cvdrake {version('cvdrake')}"
