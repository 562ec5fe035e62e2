"""`cvdrake analyze` talks like `run`: a short table of the headline numbers on the
terminal, the full JSON only in --out, and a heartbeat while a long analysis runs."""

import json
import time

import pytest

import cvdrake.analysis.catalogue as catalogue
from cvdrake.analysis.catalogue import headline_rows, run_analysis
from cvdrake_cli import main


def test_attitude_eigenvalues_prints_at_most_25_lines(tmp_path, capsys):
    assert main(["analyze", "attitude-eigenvalues"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert 3 <= len(out) <= 25
    assert out[0].startswith("attitude-eigenvalues: computed in")
    assert any("laws.6.19.max_error_to_designed" in line for line in out)
    # the eigenvalues themselves, not their count
    eigenvalues = next(line for line in out if "laws.6.19.eigenvalues" in line)
    assert "-2.5-3.122j" in eigenvalues and "entries" not in eigenvalues
    # the modes as one list per field: damping 5/8 and time constant 0.4 s of -2.5+-3.122j
    damping = next(line for line in out if "laws.6.19.modes.damping" in line)
    assert "0.625, 0.625" in damping
    constants = next(line for line in out if "laws.6.19.modes.time_constant_s" in line)
    assert "0.4, 0.4" in constants
    assert not any("entries" in line for line in out)
    assert not any(line.strip().startswith("{") for line in out)  # no raw JSON
    assert main(["analyze", "attitude-eigenvalues", "--out", str(tmp_path)]) == 0
    assert len(capsys.readouterr().out.splitlines()) <= 25
    full = json.loads((tmp_path / "result.json").read_text())
    assert len(full["laws"]["6.19"]["eigenvalues"]) == 6  # everything is in the file


def test_headline_rows_show_scalars_and_short_lists_and_stop_at_the_limit():
    finding = "the exact law's closed loop has the designed roots to 1.5e-08 " * 2
    rows = dict(headline_rows({"a": 1.234567, "b": {"c": [1, 2]}, "d": list(range(9)),
                               "e": True, "analysis": "x", "wall_time_s": 3.0,
                               "roots": [{"re": -3.0, "im": 4.0}, {"re": -3.0, "im": -4.0},
                                         {"re": -2.5, "im": 0.0}],
                               "modes": [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]],
                               "poles": [{"p": {"re": -1.0, "im": 2.0}, "zeta": 0.45},
                                         {"p": {"re": -1.0, "im": -2.0}, "zeta": 0.45}],
                               "mixed": [{"p": 1.0}, {"q": 2.0}],
                               "finding": finding}))
    assert rows == {"a": "1.235", "b.c": "[1, 2]", "d": "(9 entries)", "e": "true",
                    "roots": "[-3+4j, -3-4j, -2.5]", "modes": "(3 x 2)",
                    "poles.p": "[-1+2j, -1-2j]", "poles.zeta": "[0.45, 0.45]",
                    "mixed": "(2 entries)", "finding": finding}
    many = headline_rows({f"k{i}": float(i) for i in range(40)}, limit=20)
    assert len(many) == 20 and many[-1] == ("...", "21 more")


def test_a_long_analysis_says_it_is_still_running(monkeypatch):
    monkeypatch.setattr(catalogue, "HEARTBEAT_S", 0.05)
    catalogue.register_analysis(catalogue.Analysis(
        "slow-toy", "sleeps", lambda: (time.sleep(0.3) or {"x": 1.0}, {})))
    lines = []
    try:
        result = run_analysis("slow-toy", progress=lines.append)
    finally:
        catalogue.unregister_analysis("slow-toy")
    assert result["x"] == 1.0
    assert len(lines) >= 3 and all(line.startswith("slow-toy: running, ") for line in lines)


@pytest.mark.parametrize("argv", [["analyze"], ["analyze", "nope"]])
def test_bad_analyze_input_is_one_line(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("cvdrake: error:")
