"""A seeded fuzz of `--set` overrides: random keys of each scenario's config with random
values (wrong types, huge, negative, zero and non-finite numbers, lists of the wrong
length, tables, dates, escape sequences, perturbed defaults). 200 cases are generated
deterministically; 50 of them run under a 0.2 s `--duration` and a 60 s wall budget.

Every run ends with status 0, 1 or 2, never a traceback nor an internal error, one line on
stderr when it fails or is unsettled, and a `summary.json` (when written) with a status and
no NaN/inf."""

import json
import random

import pytest

from cvdrake.diagrams.config import flatten
from cvdrake.diagrams.scenarios import get_scenario, scenario_names
from cvdrake_cli import main

CASES = 200
SEED = 20_240

_ODD_VALUES = [
    "nan", "inf", "-inf", "1e300", "-1e300", "9" * 400, "-" + "9" * 30, "0", "-1", "1e-300",
    "-0.0", "2.5", "1e6", "-1e6", "1e12", '"text"', "true", "false", "[]", "[1, 2]", "[[1]]",
    "[nan, 1, 2]", "[1, 2, 3, 4]", "[[1, 0, 0], [0, 1, 0], [0, 0, -1]]", "1979-05-27",
    "{ a = 1 }", '"\\u001b[31mred"', "bogus-name", "[true, false, true]", '["a", "b", "c"]',
]


def _number(rng, default):
    return rng.choice([0.0, -1.0, 0.5, 2.0, 10.0, 1e3, 1e-3, -1e3]) * (default or 1.0)


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if value == value else "nan"
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, str):
        return json.dumps(value)
    return str(value)


def _value(rng, default, choices) -> str:
    """TOML text of a random value for a key whose default is `default`."""
    if default is None or rng.random() < 0.3:
        return rng.choice(_ODD_VALUES)
    if isinstance(default, bool):
        return _toml(not default)
    if isinstance(default, int):
        return str(rng.choice([0, -1, 1, 3, 10**6, default + 1]))
    if isinstance(default, float):
        return _toml(_number(rng, default))
    if isinstance(default, str):
        return _toml(rng.choice(list(choices or ["bogus"])) if rng.random() < 0.8 else "bogus")
    if isinstance(default, list):
        length = len(default) if rng.random() < 0.7 else rng.choice([0, 1, len(default) + 1])
        flat = [v for v in default if isinstance(v, (int, float))] or [1.0]
        return _toml([_number(rng, rng.choice(flat)) for _ in range(length)])
    return rng.choice(_ODD_VALUES)


def fuzz_cases(n: int = CASES, seed: int = SEED) -> list[tuple[str, tuple[str, ...]]]:
    """n deterministic (scenario, --set assignments) cases, round-robin over the scenarios
    (cases 0, 4, 8, ... too, so the tested quarter covers every scenario)."""
    rng = random.Random(seed)
    names = scenario_names()
    cases = []
    for i in range(n):
        name = names[(i // 4 + i % 4) % len(names)]  # every 4th case walks all the names
        scenario = get_scenario(name)
        flat = flatten(scenario.defaults)
        keys = sorted(k for k in flat if k != "duration")
        assignments = []
        for _ in range(rng.randint(1, 2)):
            key = rng.choice(keys) if rng.random() < 0.93 else rng.choice(["no.such.key", "body"])
            assignments.append(f"{key}={_value(rng, flat.get(key), scenario.choices_of(key))}")
        cases.append((name, tuple(assignments)))
    return cases


def _no_constants(text):
    raise ValueError(f"summary.json holds {text}")


def test_the_fuzz_set_is_deterministic_and_covers_every_scenario():
    cases = fuzz_cases()
    assert len(cases) == CASES and cases == fuzz_cases()
    assert {name for name, _ in cases[::4]} == set(scenario_names())


@pytest.mark.parametrize("index", range(0, CASES, 4))
@pytest.mark.slow
def test_a_fuzzed_override_never_breaks_the_command(index, tmp_path, capsys):
    name, assignments = fuzz_cases()[index]
    out = tmp_path / "out"
    argv = ["run", name, "--duration", "0.2", "--max-wall", "60", "--out", str(out)]
    if index % 20:
        argv.append("--no-plots")
    if "settle_time" in get_scenario(name).defaults:
        argv += ["--set", "settle_time=0"]
    for assignment in assignments:
        argv += ["--set", assignment]
    status = main(argv)
    captured = capsys.readouterr()
    err = captured.err
    assert status in (0, 1, 2), err
    assert "Traceback" not in err and "internal error" not in err, err[:2000]
    # leave out the progress lines and the once-per-structure compile notice
    lines = [line for line in err.splitlines() if "%  t = " not in line
             and not line.startswith("cvdrake: compiling kernels")]
    if status:
        assert len(lines) == 1 and lines[0].startswith("cvdrake: "), err[:2000]
        assert lines[0].startswith("cvdrake: error: ") == (status == 2), lines[0]
    elif lines:  # a run too short to settle says so in one warning line
        assert len(lines) == 1 and lines[0].startswith(f"cvdrake: warning: {name} unsettled: ")
    summary_path = out / "summary.json"
    if summary_path.exists():
        assert status in (0, 1), err
        summary = json.loads(summary_path.read_text(), parse_constant=_no_constants)
        assert summary["status"] in (("ok", "unsettled") if status == 0 else
                                     ("stopped", "diverged"))
        assert (summary["status"] == "unsettled") == bool(lines and status == 0)
        assert (summary["reason"] is None) == (summary["status"] == "ok")
    else:
        assert status == 2, (status, err)
