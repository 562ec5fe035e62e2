"""Every class of bad input is refused by the command line in one line, with the right exit
status and no traceback: `cvdrake: error: ...` and status 2 before anything runs;
`cvdrake: NAME stopped|diverged ...` and status 1 for a run that ended early."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cvdrake_cli import main

ESC = "\x1b"
BIG = "9" * 400
HUGE_TEXT = "a" * 100_000


def _one_line(err: str, prefix: str) -> str:
    assert "Traceback" not in err and ESC not in err, err[:2000]
    lines = err.splitlines()
    assert len(lines) == 1 and err.endswith("\n"), err[:2000]
    assert lines[0].startswith(prefix), lines[0][:300]
    return lines[0]


def refused(capsys, argv, fragment, status=2):
    """`argv` exits with `status` and one stderr line holding `fragment`; returns the line."""
    code = main(argv)
    captured = capsys.readouterr()
    line = _one_line(captured.err, "cvdrake: error: " if status == 2 else "cvdrake: ")
    assert code == status, line
    assert fragment in line, line
    return line


# --- the command line itself -------------------------------------------------------------

@pytest.mark.parametrize("argv,fragment", [
    ([], "the following arguments are required: command"),                      # no command
    (["frobnicate"], "invalid choice: 'frobnicate'"),                          # unknown command
    (["run"], "the following arguments are required: name"),                   # no scenario
    (["run", "rigid-body-tumble", "--frob"], "unrecognized arguments: --frob"),  # unknown option
    (["run", "nope"], "unknown scenario 'nope' (the full list: cvdrake list)"),   # unknown scenario
    (["analyze", "nope"], "unknown analysis 'nope'"),                          # unknown analysis
    (["analyze"], "analyze needs an analysis name or --list"),                 # analyze, no name
], ids=["no-command", "unknown-command", "no-scenario", "unknown-option", "unknown-scenario",
        "unknown-analysis", "analyze-without-name"])
def test_command_line_errors(capsys, argv, fragment):
    refused(capsys, argv, fragment)


# --- durations, samples, seeds, budgets ---------------------------------------------------

@pytest.mark.parametrize("argv,fragment", [
    (["--duration", "1e300"], "duration must be a number of seconds in (0, 1e+06], got 1e+300"),
    (["--duration", "0"], "duration must be a number of seconds in (0, 1e+06]"),
    (["--duration", "-3"], "duration must be a number of seconds in (0, 1e+06]"),
    (["--duration", "nan"], "duration must be a number of seconds"),
    (["--duration", "inf"], "duration must be a number of seconds"),
    (["--duration", "abc"], "argument --duration: invalid float value: 'abc'"),
    (["--set", "duration=1e300"], "config key 'duration'"),
    (["--set", "log_period=-0.01"], "config key 'log_period'"),
    (["--set", "log_period=0"], "config key 'log_period'"),
    (["--duration", "1", "--set", "log_period=0.5"], "for 10 to 1e+07 samples, got 0.5"),
], ids=["duration-1e300", "duration-zero", "duration-negative", "duration-nan", "duration-inf",
        "duration-not-a-number", "duration-key-huge", "log-period-negative", "log-period-zero",
        "log-period-too-long"])
def test_durations_and_log_periods(capsys, argv, fragment):
    refused(capsys, ["run", "rigid-body-tumble", *argv], fragment)


@pytest.mark.parametrize("argv,fragment", [
    (["--duration", "4", "--set", "settle_time=8"],
     "config key 'settle_time': must be in [0, 3.9] s"),
    (["--set", "settle_time=-5"], "config key 'settle_time'"),
    (["--duration", "9", "--set", "settle_time=8.95"], "at least 10 samples"),
], ids=["settle-after-the-end", "settle-negative", "settle-too-late"])
def test_settle_times_that_leave_too_few_samples(capsys, argv, fragment):
    refused(capsys, ["run", "cascade-upside-down", *argv], fragment)


@pytest.mark.parametrize("scenario,seed", [
    ("rigid-body-tumble", "-1"),
    ("rigid-body-tumble", str(2**64)),
    ("rigid-body-tumble", str(2**32)),       # Drake keeps 32 bits: 2^32 would repeat seed 0
    ("car-six-runs", str(2**32 - 3)),        # run k uses seed + k: refused before running
    ("rigid-body-tumble", "9" * 5000),       # beyond Python's int parsing limit
], ids=["seed-negative", "seed-2^64", "seed-2^32", "seed-near-the-top-with-offsets",
        "seed-5000-digits"])
def test_seeds_outside_drakes_range(capsys, scenario, seed):
    line = refused(capsys, ["run", scenario, "--seed", seed], "seed")
    assert len(line) < 400


def test_a_seed_that_is_not_an_integer(capsys):
    refused(capsys, ["run", "rigid-body-tumble", "--seed", "1.5"],
            "argument --seed: invalid int value: '1.5'")


@pytest.mark.parametrize("value", ["0", "-5", "nan", "inf", "1e7"])
def test_wall_budgets_that_are_not_usable(capsys, value):
    refused(capsys, ["run", "rigid-body-tumble", "--max-wall", value], "wall-clock budget")


# --- config values -------------------------------------------------------------------------

@pytest.mark.parametrize("scenario,assignment,fragment", [
    ("free-body-flips", "body.mass=1",
     "unknown config key 'body.mass'; did you mean 'body.m'"),
    ("free-body-flips", "initial.omega=[1, 2]", "config key 'initial.omega': expected list of 3"),
    ("free-body-flips", "body.m=heavy", "config key 'body.m': expected number"),
    ("free-body-flips", "body.m=1979-05-27", "config key 'body.m': expected number"),
    ("car-circle", "steering_limit=1", "config key 'steering_limit': expected bool"),
    ("free-body-flips", "body.m=nan", "config key 'body.m': value nan is not finite"),
    ("free-body-flips", "initial.omega=[1, inf, 2]", "config key 'initial.omega': value inf"),
    ("free-body-flips", f"body.m={BIG}", "config key 'body.m': <integer of about 400 digits> "
                                         "is out of range"),
    ("free-body-flips", "body.m=1e300", "config key 'body.m': 1e+300 is out of range"),
    ("free-body-flips", "body.m=-1", "config key 'body.m': -1.0 is outside its range"),
    ("car-circle", "ekf.substeps=2.5", "config key 'ekf.substeps': expected an integer like 2"),
    ("car-circle", "ekf.substeps=0", "config key 'ekf.substeps': 0 is outside its range"),
    ("attitude-stabilization", "thrust_fraction=-1", "config key 'thrust_fraction': -1.0 is "
                                                     "outside its range"),
    ("free-body-flips", "plant=fast", "config key 'plant': 'fast' is not one of"),
    ("free-body-flips", "body=1", "config key 'body' is a table, not a value"),
    ("free-body-flips", "body.m.x=1", "config key 'body.m.x': 'body.m' is a value, not a table"),
    ("free-body-flips", "initial.omega=[1, 2", "--set initial.omega: cannot read value"),
    ("free-body-flips", "nothing", "--set expects key=value"),
    ("free-body-flips", "=1", "--set expects key=value"),
    ("free-body-flips", "initial.omega=" + "[" * 5000 + "]" * 5000, "cannot read value"),
    ("attitude-flips", "attitude.K1=[1, 2]", "config key 'attitude.K1': expected a number, a "
                                            "list of 3 numbers"),
    ("attitude-flips", "attitude.K1=[[1, 2, 0], [0, 1, 0], [0, 0, 1]]", "is not symmetric"),
    ("attitude-flips", "attitude.K1=[-1, 1, 1]", "config key 'attitude.K1': eigenvalues"),
    ("rigid-body-tumble", "initial.omega=[0, 0, 0]", "config key 'initial.omega'"),
], ids=["unknown-key", "wrong-shape", "text-for-number", "date-for-number", "number-for-bool",
        "nan", "inf-in-list", "400-digit-integer", "huge-float", "outside-range",
        "integer-key-fraction", "integer-key-range", "thrust-fraction-negative",
        "unknown-choice", "value-for-table", "table-for-value", "unclosed-list", "no-equals",
        "empty-key", "deep-nesting", "matrix-wrong-shape", "matrix-not-symmetric",
        "matrix-not-positive", "free-body-at-rest"])
def test_config_values(capsys, scenario, assignment, fragment):
    refused(capsys, ["run", scenario, "--set", assignment], fragment)


def test_a_table_key_given_beside_duration_is_refused_not_dropped(capsys):
    refused(capsys, ["run", "rigid-body-tumble", "--set", "duration.x=1", "--duration", "3"],
            "config key 'duration.x': 'duration' is a value, not a table")


@pytest.mark.parametrize("assignment", [
    "plant=\x1b[31mred",                      # not TOML, not a bare word
    'plant="\\u001b[2J\\u001b[31mred"',       # a TOML string holding escape sequences
    "x\x1b[31m=1",                            # in the key
    'plant="line one\\nline two"',            # a newline in the value
], ids=["escape-bare", "escape-in-string", "escape-in-key", "newline-in-value"])
def test_terminal_escapes_are_never_echoed(capsys, assignment):
    line = refused(capsys, ["run", "free-body-flips", "--set", assignment], "")
    assert "\\x1b" in line or "\\n" in line


@pytest.mark.parametrize("assignment", [f"plant={HUGE_TEXT}", f"{HUGE_TEXT}=1",
                                        f"initial.omega=[{', '.join(['1'] * 20000)}]"],
                         ids=["long-value", "long-key", "long-list"])
def test_huge_values_are_shortened_in_the_message(capsys, assignment):
    line = refused(capsys, ["run", "free-body-flips", "--set", assignment], "...")
    assert len(line) < 600


def test_free_text_without_choices_is_bounded():
    from cvdrake.diagrams.config import ConfigError, resolve_config

    assert resolve_config({"label": "a"}, {"label": "run 3"})["label"] == "run 3"
    for bad in ("x" * 201, "tab\there"):
        with pytest.raises(ConfigError, match="config key 'label'.*is not a name"):
            resolve_config({"label": "a"}, {"label": bad})


# --- files ---------------------------------------------------------------------------------

def test_config_files_that_cannot_be_read(tmp_path, capsys):
    broken = tmp_path / "broken.toml"
    broken.write_text("duration = = 3\n")
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00duration = 3")
    giant = tmp_path / "giant.toml"
    giant.write_text("duration = " + "9" * 5000 + "\n")
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[duration]\nx = 1\n")
    for path, fragment in [(broken, "config file"), (binary, "config file"),
                           (giant, "config file"), (tmp_path, "is a directory"),
                           (tmp_path / "missing.toml", "not found"),
                           (wrong, "config key 'duration.x': 'duration' is a value")]:
        refused(capsys, ["run", "rigid-body-tumble", "--config", str(path)], fragment)


def test_output_directories_that_cannot_be_used(tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    refused(capsys, ["run", "rigid-body-tumble", "--duration", "0.5", "--out", str(a_file)],
            "exists and is not a directory")
    refused(capsys, ["run", "rigid-body-tumble", "--duration", "0.5", "--out",
                     str(a_file / "sub")], "cannot create output directory")
    assert a_file.read_text() == "x"


# --- runs that end early: status 1 --------------------------------------------------------

def test_a_run_past_its_wall_budget_stops_in_one_line(tmp_path, capsys):
    line = refused(capsys, ["run", "free-body-flips", "--max-wall", "0.05", "--out",
                            str(tmp_path)], "wall-clock budget of 0.05 s used up", status=1)
    assert line.startswith("cvdrake: free-body-flips stopped at t = ")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "stopped" and summary["metrics"] == {}


def test_an_integrator_step_collapse_stops_in_one_line(capsys):
    line = refused(capsys, ["run", "rigid-body-tumble", "--duration", "1", "--set",
                            "integrator.max_step=1e-12"], "integrator step collapse", status=1)
    assert line.startswith("cvdrake: rigid-body-tumble stopped at t = ")


@pytest.mark.parametrize("argv", [["run", "attitude-stabilization", "--duration", "1"],
                                  ["run", "car-circle", "--duration", "2"],
                                  ["run", "fault-tolerant-path", "--duration", "1"]])
def test_a_run_too_short_to_settle_is_unsettled_with_a_warning_not_diverged(capsys, argv,
                                                                              tmp_path):
    """`--duration` alone: a default settle_time the run has no room for (20 s for the
    fault-tolerant path) moves to its end, and a missed limit is 'unsettled'."""
    code = main([*argv, "--out", str(tmp_path), "--no-plots"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    lines = [ln for ln in captured.err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"cvdrake: warning: {argv[1]} unsettled: ")
    assert "exceeds its limit" in lines[0] and "the scenario needs to settle" in lines[0]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "unsettled" and summary["metrics"]
    assert summary["reason"] in lines[0]


def test_a_run_long_enough_to_settle_that_misses_its_limit_is_diverged(capsys):
    # (6.19) with a tenth of its gains has not settled after the scenario's 10 s
    line = refused(capsys, ["run", "attitude-stabilization", "--set", "attitude.K1=0.3",
                            "--set", "attitude.K2=0.1", "--no-plots"],
                   "exceeds its limit", status=1)
    assert line.startswith("cvdrake: attitude-stabilization diverged: final_attitude_error = ")


def test_an_unexpected_failure_is_one_line_unless_debugging(monkeypatch, capsys):
    import cvdrake.diagrams.runner as runner

    def broken(*args, **kwargs):
        raise ZeroDivisionError("float division by zero\nsecond line")

    monkeypatch.setattr(runner, "run", broken)
    refused(capsys, ["run", "rigid-body-tumble"],
            "cvdrake: internal error: ZeroDivisionError: float division by zero (rerun with "
            "CVDRAKE_DEBUG=1 for the traceback)", status=1)
    monkeypatch.setenv("CVDRAKE_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        main(["run", "rigid-body-tumble"])


def test_an_interrupt_leaves_no_partial_or_temporary_file(monkeypatch, tmp_path, capsys):
    import cvdrake.diagrams.runner as runner

    def interrupted(path, series):
        with open(path, "wb") as fh:
            fh.write(b"half a log")
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "save_log", interrupted)
    out = tmp_path / "out"
    refused(capsys, ["run", "rigid-body-tumble", "--duration", "0.5", "--out", str(out)],
            "cvdrake: interrupted", status=130)
    assert not out.exists() or os.listdir(out) == []


# --- the installed command ----------------------------------------------------------------

def _exe():
    exe = Path(sys.executable).parent / "cvdrake"
    if not exe.exists():
        pytest.skip("the cvdrake command is not installed beside this Python")
    return str(exe)


@pytest.mark.parametrize("args,status,fragment", [
    (["run", "rigid-body-tumble", "--duration", "1e300"], 2, "duration must be"),
    (["run", "rigid-body-tumble", "--set", f"body.m={BIG}"], 2, "out of range"),
    (["run", "free-body-flips", "--set", "plant=\x1b[31mred"], 2, "cannot read value"),
    (["run", "car-six-runs", "--seed", str(2**64 - 1)], 2, "seed must be an integer"),
    (["run", "rigid-body-tumble", "--set", "integrator.max_step=1e-12", "--duration", "1"], 1,
     "integrator step collapse"),
], ids=["duration-1e300", "400-digits", "escape", "seed-top", "step-collapse"])
@pytest.mark.slow
def test_the_installed_command_gives_one_line(args, status, fragment):
    proc = subprocess.run([_exe(), *args], capture_output=True, text=True, timeout=300)
    line = _one_line(proc.stderr, "cvdrake: error: " if status == 2 else "cvdrake: ")
    assert proc.returncode == status and fragment in line, line
    assert proc.stdout == ""


@pytest.mark.parametrize("argv, hint", [
    (["run", "dmeo"], "did you mean 'demo'? (the full list: cvdrake list)"),
    (["run", "demo", "--set", "body.mas=2"], "did you mean 'body.m'"),
    (["run", "car-circle", "--set", "controller.k_transverse=[1,2,3]"],
     "did you mean 'tfl.k_transversal'"),
    (["run", "demo", "--set", "zzzzzz=1"], "'zzzzzz' (the full list: --print-config)"),
    (["analyze", "attitude-eigenvalue"], "did you mean 'attitude-eigenvalues'?"),
    (["campaign", "demo-seed"], "did you mean 'demo-seeds'?"),
])
def test_an_unknown_name_gets_its_closest_matches_in_a_short_line(capsys, argv, hint):
    line = refused(capsys, argv, hint)
    assert len(line) <= 200, line
