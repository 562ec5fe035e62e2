import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _commands():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```bash\n(.*?)\n```", text, flags=re.S)


def test_readme_has_exactly_two_commands_and_ci_runs_the_test_one_verbatim():
    commands = _commands()
    assert len(commands) == 2
    demo, tests = commands
    assert "cvdrake run demo" in demo and "pytest" in tests
    ci_lines = (ROOT / ".ci" / "run").read_text().splitlines()
    assert tests.strip() in [line.strip() for line in ci_lines]


@pytest.mark.slow
def test_the_readme_s_test_counts_are_the_suite_s():
    """The counts the README gives: the whole suite's and the quick loop's (`-m "not
    slow"`), as pytest collects them."""
    import subprocess
    import sys

    def collected(*args):
        done = subprocess.run([sys.executable, "-m", "pytest", "--co", "-q", *args],
                              cwd=ROOT, capture_output=True, text=True, timeout=300)
        return int(re.search(r"(\d+)(?:/\d+)? tests? collected", done.stdout).group(1))

    text = (ROOT / "README.md").read_text()
    total, quick = collected(), collected("-m", "not slow")
    assert f"test suite ({total} tests)" in text
    assert f"runs {quick} of the {total} " in text.replace("\n", " ")


# a README picture that is no scenario's rendering, and the command (in its caption) that
# makes it
MADE_ELSEWHERE = {"docs/cascade_region_of_attraction.png":
                  "cascade-region-of-attraction --runs 100000"}


def test_readme_picture_exists():
    for path in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", (ROOT / "README.md").read_text()):
        assert (ROOT / path).is_file(), path


def test_the_readme_s_pictures_are_committed_renderings_or_say_how_they_are_made():
    """A scenario's picture is one of its rendering's figures (docs/scenarios/NAME.*, held to
    the scenario's defaults by tests/test_docs.py), so it cannot show an older demo."""
    import json

    text = (ROOT / "README.md").read_text()
    for caption, path in re.findall(r"!\[([^\]]*)\]\(([^)]+)\)", text):
        if path in MADE_ELSEWHERE:
            assert MADE_ELSEWHERE[path] in caption, path
            continue
        match = re.fullmatch(r"docs/scenarios/([\w-]+?)(?:\.([\w]+))?\.(png|svg)", path)
        assert match, f"{path}: not a committed scenario rendering"
        name, stem, ext = match.groups()
        record = json.loads((ROOT / "docs" / "scenarios" / f"{name}.json").read_text())
        shown = record["figure"] if stem is None else f"{stem}.{ext}"
        assert shown == record["figure"] or shown in record.get("more_figures", []), path


@pytest.mark.slow
def test_readme_python_examples_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the examples write results/ relative to the cwd
    blocks = re.findall(r"```python\n(.*?)\n```", (ROOT / "README.md").read_text(), flags=re.S)
    assert len(blocks) >= 3
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})


_MARKER = re.compile(r"<!--\s*check:\s*(.*?)\s*-->", flags=re.S)


def _checks():
    """README numbers that quote a scenario carry a marker right after them:
    `<!-- check: SCENARIO [--set key=value ...] [--duration S] [--seed N] metric=value ... -->`.
    Runs are grouped so that each distinct run happens once."""
    import shlex

    from cvdrake.diagrams.config import parse_assignment

    text = (ROOT / "README.md").read_text()
    runs: dict = {}
    for match in _MARKER.finditer(text):
        words = shlex.split(match.group(1))
        name, rest = words[0], words[1:]
        overrides, duration, seed, expected = {}, None, 0, {}
        k = 0
        while k < len(rest):
            word = rest[k]
            if word in ("--set", "--duration", "--seed"):
                value = rest[k + 1]
                if word == "--set":
                    key, parsed = parse_assignment(value)
                    overrides[key] = parsed
                elif word == "--duration":
                    duration = float(value)
                else:
                    seed = int(value)
                k += 2
                continue
            metric, value = word.split("=", 1)
            expected[metric] = value
            k += 1
        before = text[max(0, match.start() - 600):match.start()]
        key = (name, tuple(sorted((k, repr(v)) for k, v in overrides.items())), duration, seed)
        runs.setdefault(key, (overrides, []))[1].append((expected, before))
    return runs


def _rounds_to(value: float, printed: str) -> bool:
    """`value` written with the digits of `printed` (e.g. '1.57', '2.9e-3', '48') gives it."""
    mantissa = printed.lower().split("e")[0]
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    exponent = int(printed.lower().split("e")[1]) if "e" in printed.lower() else 0
    step = 10.0 ** (exponent - decimals)
    return abs(value - float(printed)) <= 0.5 * step * (1 + 1e-9)


_RUNS = _checks()


@pytest.mark.parametrize("run_key", list(_RUNS), ids=[f"{k[0]}-{i}" for i, k in enumerate(_RUNS)])
@pytest.mark.slow
def test_readme_numbers_match_a_fresh_run(run_key):
    from cvdrake import diagrams

    name, _, duration, seed = run_key
    overrides, claims = _RUNS[run_key]
    result = diagrams.run(name, overrides, duration=duration, seed=seed, progress=False)
    for expected, before in claims:
        for metric, printed in expected.items():
            scale = 1.0
            if ":" in printed:  # metric=1.5:1e-3 quotes the value in units of 1e-3
                printed, unit = printed.split(":")
                scale = float(unit)
            assert printed in before.replace("\u2212", "-"), \
                f"README does not show {printed} before its check of {name} {metric}"
            value = result.metrics[metric] / scale
            assert _rounds_to(value, printed), f"{name} {metric}: README {printed}, run {value:.6g}"


def test_the_readme_s_table_of_statuses_is_the_runner_s():
    from cvdrake.diagrams.runner import STATUSES

    rows = re.findall(r"^\| `(\w+)` \| (\d) \| ", (ROOT / "README.md").read_text(), flags=re.M)
    assert {name: int(code) for name, code in rows} == \
        {name: code for name, (code, _) in STATUSES.items()}
