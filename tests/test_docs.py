"""The documentation cannot rot: the site builds from a fresh tree with zero warnings, every
scenario and analysis has its page and its committed rendering, every config key and metric
its definition, the equation index its code and tests, and the examples and how-to
snippets run."""

import ast
import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from cvdrake.analysis.catalogue import analysis_names
from cvdrake.diagrams.glossary import metric_doc
from cvdrake.diagrams.scenarios import registered

ROOT = Path(__file__).resolve().parents[1]
SITE = ROOT / "docs" / "site"
REQUIRED = (["2.7", "2.8", "3.1"] + [f"3.{k}" for k in range(8, 14)]
            + ["4.13", "4.23", "5.2", "6.12", "6.19", "6.23"] + [f"7.{k}" for k in range(1, 9)])


def _pages():
    spec = importlib.util.spec_from_file_location("cvdrake_pages", SITE / "_ext" /
                                                  "cvdrake_pages.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("cvdrake_pages", module)  # its dataclasses look themselves up
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_the_site_builds_with_zero_warnings(tmp_path):
    out = tmp_path / "html"
    done = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-E", "-q",
                           "-b", "html", str(SITE), str(out), "-d", str(tmp_path / "trees")],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stderr.strip() == "", done.stderr[-3000:]
    footer = re.search(r'<div class="footer">(.*?)\|', (out / "index.html").read_text(), re.S)
    assert "the cvdrake developers" in footer.group(1)  # not a bare "(c)."
    generated = SITE / "generated"
    for name, scenario in registered().items():
        assert (out / "generated" / "scenarios" / f"{name}.html").exists(), name
        page = (generated / "scenarios" / f"{name}.rst").read_text()
        for key in _flat(scenario.defaults):  # every key in the table, with its default
            assert f"* - ``{key}``" in page, (name, key)
        rendering = json.loads((ROOT / "docs" / "scenarios" / f"{name}.json").read_text())
        for metric in rendering["metrics"]:
            assert f"* - ``{metric}``" in page, (name, metric)
        assert scenario.thesis in page.replace("\\", "")
    for name in analysis_names():
        assert (out / "generated" / "analyses" / f"{name}.html").exists(), name
    index = (out / "generated" / "equations.html").read_text()
    for eq in REQUIRED:
        row = re.search(rf"<td><p>\({re.escape(eq)}\)</p></td>(.*?)</tr>", index, re.S)
        assert row, eq
        links = re.findall(r'href="([^"]+)"', row.group(1))
        assert any("api/" in link for link in links), eq        # to the code
        assert any("checks.html" in link for link in links), eq  # to a test
    assert (out / "examples.html").exists() and (out / "method.html").exists()
    # every marked object's API entry has its docstring, not an empty placeholder
    pages = _pages()
    for m in pages.equation_markers():
        if m.kind != "implements":
            continue
        name = pages._documented_name(m.module, m.name)
        api = (generated / "api" / f"{m.module}.rst").read_text()
        label = pages._label("api", f"{m.module}.{name}")
        entry = api.split(f".. _{label}:", 1)
        assert len(entry) == 2, (m.module, name)
        assert "(no docstring)" not in entry[1].split(".. _api-", 1)[0], (m.module, name)


def test_the_api_reference_documents_every_entry_once_in_the_project_s_own_words():
    pages = _pages()
    marked = {}
    for m in pages.equation_markers():
        if m.kind == "implements":
            marked.setdefault(m.module, []).append(m.name)
    homes = {}
    for module in pages._modules():
        text = pages.api_page(module, marked)
        assert "(no docstring)" not in text, module
        # Drake's scalar converters and LeafSystem overrides are Drake's to document
        assert not re.search(r"^[\w\\]+\.(ToAutoDiffXd|ToScalarType|DoCalc\w*)\b", text,
                             re.M), module
        assert "-\\> '" not in text and ": '" not in text, module  # no quoted annotations
        for title in re.findall(r"^(\w[\w\\]*)(?:\(| \(property)", text, re.M):
            homes.setdefault(title.replace("\\", ""), []).append(module)
    assert "also importable from here" in pages.api_page("cvdrake.plants", marked).lower()
    assert homes["RigidBodyPlant"] == ["cvdrake.plants.rigid_body"]  # one home, not two


def _flat(d, prefix=""):
    for key, value in d.items():
        if isinstance(value, dict) and value and key != "vehicle_params":
            yield from _flat(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}"


def test_every_config_key_and_rendered_metric_has_a_definition():
    for name, scenario in registered().items():
        assert scenario.thesis, f"{name}: no thesis reference"
        for key in _flat(scenario.defaults):
            assert scenario.declaration(key).meaning, (name, key)
    for name in registered():
        rendering = json.loads((ROOT / "docs" / "scenarios" / f"{name}.json").read_text())
        assert rendering["scenario"] == name
        for metric in rendering["metrics"]:
            assert metric_doc(metric)[1], (name, metric)
    with pytest.raises(KeyError):
        metric_doc("no_such_metric")
    # one meaning per name: a scenario's own window is in the name
    assert "from the failure on" in metric_doc("yaw_rate_max_after_failure")[1]
    assert "over the run" in metric_doc("yaw_rate_max")[1]


def test_every_scenario_and_analysis_has_its_committed_rendering():
    for name in registered():
        rendering = json.loads((ROOT / "docs" / "scenarios" / f"{name}.json").read_text())
        assert rendering["status"] == "ok", name
        assert (ROOT / "docs" / "scenarios" / f"{name}.png").stat().st_size > 5000, name
    for name in analysis_names():
        rendering = json.loads((ROOT / "docs" / "analyses" / f"{name}.json").read_text())
        assert rendering["analysis"] == name and rendering["headline"], name


def _differences(old, new, where=""):
    """The dotted keys at which two JSON values differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        return [d for k in sorted(set(old) | set(new))
                for d in _differences(old.get(k), new.get(k), f"{where}{k}.")]
    return [] if old == new else [where.rstrip(".")]


def test_every_scenario_rendering_was_made_with_the_defaults_it_has_now():
    """A default changed since the rendering (its resolved config is in the record) makes
    the page show numbers the scenario no longer gives."""
    from cvdrake.diagrams.runner import resolved_config

    stale = {}
    for name in registered():
        rendering = json.loads((ROOT / "docs" / "scenarios" / f"{name}.json").read_text())
        scenario = registered()[name]
        overrides = {"replay": False} if "replay" in scenario.defaults else {}
        now = json.loads(json.dumps(resolved_config(name, overrides)))
        keys = _differences(rendering.get("config"), now)
        if keys:
            stale[name] = keys[:3]
    assert not stale, ("renderings made with other defaults (python docs/render_scenarios.py "
                       f"NAME): {stale}")


def test_the_equation_markers_mark_code_and_tests():
    pages = _pages()
    markers = pages.equation_markers()
    implements = {eq for m in markers if m.kind == "implements" for eq in m.equations}
    checks = {eq for m in markers if m.kind == "checks" for eq in m.equations}
    assert set(REQUIRED) <= implements and set(REQUIRED) <= checks
    assert implements <= checks  # every implemented equation has a marked test
    texts = pages.equation_texts()  # a name and a formula for each, no other
    assert set(texts) == implements, sorted(set(texts) ^ implements)
    for eq, (name, latex) in texts.items():
        assert name and latex.count("{") == latex.count("}"), eq
    assert pages.parse_equations("(7.1)-(7.3) (6.19) -- note (9.9)") == \
        ("7.1", "7.2", "7.3", "6.19")
    with pytest.raises(ValueError, match="not a list of equations"):
        pages.parse_equations("(6.4a)")
    for m in markers:  # each sits right above the def or class it names
        source = (ROOT / m.path).read_text().splitlines()
        assert re.match(rf"\s*(async )?(def|class) {m.name.split('.')[-1]}\b",
                        source[m.line - 1]), m
        first = next(f for f, name, _ in pages._statements(ast.parse("\n".join(source)))
                     if name == m.name)  # the def's first line, decorators included
        above = first - 2
        while f"# {m.kind}:" not in source[above] and source[above].lstrip().startswith("#"):
            above -= 1  # other comments may sit between the marker and the def
        comment = source[above]
        assert f"# {m.kind}:" in comment, (m, comment)
        assert pages.parse_equations(comment.split(":", 1)[1]) == m.equations, m


def test_a_marker_that_marks_nothing_is_refused(tmp_path):
    pages = _pages()
    (tmp_path / "cvdrake").mkdir()
    (tmp_path / "tests").mkdir()
    (tmp_path / "cvdrake" / "x.py").write_text("# implements: (1.1)\nA = 1\n")
    with pytest.raises(ValueError, match="not directly above a def or class"):
        pages.equation_markers(str(tmp_path))
    (tmp_path / "cvdrake" / "x.py").write_text("# implements: (1.1)\ndef f():\n    pass\n")
    (tmp_path / "tests" / "t.py").write_text("# checks: (1.1)\ndef helper():\n    pass\n")
    with pytest.raises(ValueError, match="not a test"):
        pages.equation_markers(str(tmp_path))


def _example(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "docs" / "examples" /
                                                  f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_example_build_a_diagram(tmp_path):
    assert _example("build_a_diagram").main(str(tmp_path)) < 1e-5
    assert (tmp_path / "lambda.png").stat().st_size > 5000


def test_example_swap_a_controller():
    rows, final = _example("swap_a_controller").main()
    assert all(settle < 4.0 for settle, _ in rows.values()) and final < 1e-6


@pytest.mark.slow
def test_example_plot_a_result(tmp_path):
    rms = _example("plot_a_result").main(str(tmp_path))
    assert rms["none"] < rms["table-4.1"] < 0.02
    assert (tmp_path / "position_error.png").exists()


def test_the_how_to_snippets_run_and_show_the_five_recipes():
    text = (SITE / "howto.rst").read_text()
    blocks = re.findall(r"\.\. code-block:: python\n\n((?:   .*\n|\n)+)", text)
    assert len(blocks) == 1  # a batch of runs
    for block in blocks:
        exec(compile("\n".join(line[3:] for line in block.splitlines()), "howto.rst",
                     "exec"), {})
    # the additions are the recipes themselves (tests/test_recipes.py runs each)
    shown = re.findall(r"\.\. literalinclude:: \.\./recipes/(\S+)", text)
    assert sorted(shown) == sorted(p.name for p in (ROOT / "docs" / "recipes").iterdir())


def test_the_landing_pages_commands_run_as_written(capsys):
    """Each `cvdrake` line of the landing page's code blocks is accepted as printed: `run`
    lines resolve their config (`--print-config` in place of the run), the others run."""
    from cvdrake_cli import main

    lines = [line.strip().split("cvdrake ", 1)[1]
             for line in (SITE / "index.rst").read_text().splitlines()
             if line.strip().startswith(".venv/bin/cvdrake ")]
    assert {line.split()[0] for line in lines} >= {"run", "list", "analyze"}
    for line in lines:
        args = line.split()
        if args[0] == "run":
            args = [a for k, a in enumerate(args)
                    if a != "--out" and (k == 0 or args[k - 1] != "--out")]
            args.append("--print-config")
        assert main(args) == 0, line
    printed = capsys.readouterr().out  # the config as TOML: the values set are in it
    assert re.search(r"\[body\]\nm = 1.8\n", printed)
    assert re.search(r"\[trajectory\]\n(.+\n)*?speed = 2.0\n", printed)
