"""Sphinx extension: the pages generated from the project itself, written into
`generated/` of the docs source before Sphinx reads it (so they cannot drift from the code):

- `generated/scenarios/NAME.rst`: per registered scenario, what it reproduces, the command,
  its config keys (default, unit, allowed values, meaning: `cvdrake.diagrams.glossary`), its
  metrics (definition, unit, the value of the committed rendering), and its figure, all
  from the scenario registry and `docs/scenarios/NAME.{png,json}` (rendered by
  `docs/render_scenarios.py`, not at build time);
- `generated/analyses/NAME.rst`: per analysis, from its registry entry and
  `docs/analyses/NAME.{png,json}` (`docs/render_analyses.py`);
- `generated/equations.rst`: the equation index, from the `# implements: (n.m)` markers in
  the library and the `# checks: (n.m)` markers in the tests (`equation_markers`);
- `generated/checks.rst`: the source of every marked test;
- `generated/statuses.rst`: the table of run statuses, included by the how-to page;
- `generated/api/*.rst`: per module, its docstring and every public (and every marked)
  function and class with its signature and docstring, shown as written;
- `generated/notebooks/`: the notebooks of `docs/notebooks` as they are committed (with
  their outputs; `docs/render_notebooks.py`), and their index.
"""

from __future__ import annotations

import ast
import functools
import importlib
import importlib.util
import inspect
import json
import os
import re
import sys
from dataclasses import dataclass

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
LIBRARY = {"cvdrake": "cvdrake", "diagrams": "cvdrake.diagrams", "analysis": "cvdrake.analysis"}
_MARK = re.compile(r"^\s*# (implements|checks): (.*)$")
_EQ = re.compile(r"\((\d+)\.(\d+)\)(?:-\((\d+)\.(\d+)\))?")


# ------------------------------------------------------------------ equation markers
@dataclass(frozen=True)
class Marker:
    """One marker: the `kind` ("implements" or "checks"), the equations it names, the
    file (relative to the repository), the line of the marked statement, the qualified
    name of the function or class it marks, the module it lives in, and its note."""

    kind: str
    equations: tuple
    path: str
    line: int
    name: str
    module: str
    note: str


def parse_equations(text: str) -> tuple:
    """Equation numbers "n.m" named by a marker's text: (6.19), (7.1)-(7.8), ...; ValueError
    for anything else before the " -- " note."""
    head = text.split(" -- ")[0]
    rest = _EQ.sub("", head).strip()
    if rest or not _EQ.search(head):
        raise ValueError(f"marker {text!r}: not a list of equations like (6.19) or "
                         "(7.1)-(7.8)")
    found = []
    for m in _EQ.finditer(head):
        a, b = int(m.group(1)), int(m.group(2))
        if m.group(3):
            if int(m.group(3)) != a or int(m.group(4)) < b:
                raise ValueError(f"bad equation range in marker: {text!r}")
            found += [f"{a}.{k}" for k in range(b, int(m.group(4)) + 1)]
        else:
            found.append(f"{a}.{b}")
    return tuple(found)


def _statements(tree):
    """(first line incl. decorators, qualified name, node) of every def and class."""
    out = []

    def walk(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                first = min([child.lineno] + [d.lineno for d in child.decorator_list])
                out.append((first, prefix + child.name, child))
                walk(child, prefix + child.name + ".")
    walk(tree, "")
    return sorted(out, key=lambda s: s[0])


def _module_of(rel: str) -> str:
    parts = rel[:-3].split(os.sep)
    if parts[0] in LIBRARY:
        parts = LIBRARY[parts[0]].split(".") + parts[1:]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def equation_markers(root: str = ROOT) -> list:
    """Every marker in the library (implements) and the tests (checks). ValueError for a
    marker that marks no def or class on the next line (decorators aside), or a checks
    marker not on a test function."""
    markers = []
    folders = [("implements", d) for d in LIBRARY] + [("checks", "tests")]
    for kind, folder in folders:
        for dirpath, dirs, names in os.walk(os.path.join(root, folder)):
            dirs.sort()
            for fname in sorted(names):
                if not fname.endswith(".py"):
                    continue
                path = os.path.join(dirpath, fname)
                rel = os.path.relpath(path, root)
                lines = open(path, encoding="utf-8").read().splitlines()
                marks = [(i + 1, _MARK.match(line)) for i, line in enumerate(lines)]
                marks = [(n, m) for n, m in marks if m]
                if not marks:
                    continue
                statements = _statements(ast.parse("\n".join(lines)))
                for number, m in marks:
                    if m.group(1) != kind:
                        raise ValueError(f"{rel}:{number}: a '{m.group(1)}' marker belongs "
                                         f"in {'the tests' if kind == 'implements' else 'the library'}")
                    after = [s for s in statements if s[0] > number]
                    nxt = number + 1
                    while nxt <= len(lines) and lines[nxt - 1].strip().startswith("#"):
                        nxt += 1
                    if not after or after[0][0] != nxt:
                        raise ValueError(f"{rel}:{number}: the marker is not directly above "
                                         "a def or class")
                    first, name, node = after[0]
                    if kind == "checks" and not name.split(".")[-1].startswith("test"):
                        raise ValueError(f"{rel}:{number}: a checks marker on {name}, not a "
                                         "test")
                    text = m.group(2)
                    note = text.split(" -- ", 1)[1].strip() if " -- " in text else ""
                    markers.append(Marker(kind, parse_equations(text), rel, node.lineno,
                                          name, _module_of(rel), note))
    return markers


# ------------------------------------------------------------------ reST helpers
def _title(text: str, ch: str = "=") -> str:
    return f"{text}\n{ch * max(len(text), 3)}\n"


def _literal(value) -> str:
    text = json.dumps(value) if not isinstance(value, str) else value
    text = text.replace("`", "'")
    return f"``{text}``" if text else "(empty)"


def _text(value: str) -> str:
    """Text safe inside reST: markup characters escaped, and a name between single
    backticks (the docstrings' and the glossary's way) set as a literal."""
    parts = str(value).split("`")
    if len(parts) % 2 == 0:  # an unpaired backtick stays a character
        parts = ["'".join(parts)]
    out = []
    for k, part in enumerate(parts):
        if k % 2 == 0:
            out.append(re.sub(r"([\\*|_<>\[\]])", r"\\\1", part))
            continue
        if not part.strip():  # the empty pair of a reST ``literal``: its text stays plain
            continue
        before = out[-1][-1:] if out and out[-1] else ""
        after = parts[k + 1][:1] if k + 1 < len(parts) else ""
        out.append(("\\ " if before and not before.isspace() and before not in "([{'\"" else "")
                   + f"``{part.strip()}``"
                   + ("\\ " if after and after.isalnum() else ""))
    return "".join(out)


def _block(text: str, language: str = "text") -> str:
    body = "\n".join("   " + line if line.strip() else "" for line in
                     inspect.cleandoc(text or "(no docstring)").splitlines())
    return f".. code-block:: {language}\n\n{body}\n"


_BULLET = re.compile(r"^([-*]|\d+\.) ")


def _prose(doc: str | None) -> str:
    """A docstring as reST prose: its paragraphs with `name` set as literals, its "- " / "* "
    / "1. " lists as lists, and an indented or `>>>` block, or a block laid out in columns,
    kept as it is written (a literal block)."""
    if not doc:
        raise ValueError("an API entry without a docstring")
    out = []
    for block in re.split(r"\n\s*\n", inspect.cleandoc(doc)):
        lines = block.splitlines()
        if not lines:
            continue
        laid_out = any(re.search(r"\S {2,}\S", line) for line in lines)
        if lines[0].startswith((" ", ">>>")) or laid_out:
            out.append("::\n\n" + "\n".join("   " + line for line in lines) + "\n")
        elif _BULLET.match(lines[0]):
            items = []
            for line in lines:
                if _BULLET.match(line):
                    items.append(_BULLET.sub("", line).strip())
                else:
                    items[-1] += " " + line.strip()
            out.append("\n".join(f"- {_text(item)}" for item in items) + "\n")
        else:
            out.append(_text(" ".join(line.strip() for line in lines)) + "\n")
    return "\n".join(out)


def _table(header, rows, widths=None) -> str:
    out = [".. list-table::", "   :header-rows: 1"]
    if widths:
        out.append("   :widths: " + " ".join(str(w) for w in widths))
    out.append("")
    for row in [header] + rows:
        out.append("   * - " + (row[0] or " "))
        out += ["     - " + (cell or " ") for cell in row[1:]]
    return "\n".join(out) + "\n"


def _label(kind: str, name: str) -> str:
    """A reference label (Sphinx folds case: a capital becomes "-c-" so that `Exp` and `exp`
    differ)."""
    name = re.sub(r"[A-Z]", lambda m: f"-{m.group(0).lower()}-", name)
    return f"{kind}-" + re.sub(r"[^a-z0-9_]+", "-", name).strip("-")


def _documented_name(module_name: str, qual: str) -> str:
    """The name a marked object is documented under: a scalar-type template `X_`
    (TemplateSystem) under its default instantiation `X`."""
    top, _, rest = qual.partition(".")
    if top.endswith("_"):
        module = importlib.import_module(module_name)
        if hasattr(module, top[:-1]):
            if rest.startswith("Impl."):  # a method of the template's class
                rest = rest[len("Impl."):]
            elif rest == "Impl":
                rest = ""
            return top[:-1] + ("." + rest if rest else "")
    return qual


_WRITTEN: set = set()  # the files the build step wrote (`generate`)


def _write(path: str, text: str | bytes):
    """`path` holds `text` (bytes: a figure): replaced in one step where it differs, so a
    build reading it alongside (two builds of one tree at once) never sees half a file."""
    _WRITTEN.add(os.path.abspath(path))
    data = text.encode("utf-8") if isinstance(text, str) else text
    try:
        with open(path, "rb") as fh:
            if fh.read() == data:
                return
    except OSError:
        pass
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "wb") as fh:
        fh.write(data)
    os.replace(tmp, path)


# ------------------------------------------------------------------ scenarios
def _flat(d: dict, prefix: str = ""):
    for key, value in d.items():
        if isinstance(value, dict) and value and key != "vehicle_params":
            yield from _flat(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def _allowed(key, scenario) -> str:
    if key in scenario.choices:
        return ", ".join(_literal(c) for c in scenario.choices_of(key))
    if key in scenario.ranges:
        lo, hi = scenario.ranges[key]
        return f"[{lo:g}, {hi:g}]"
    return ""


def _figure_section(kind: str, name: str, figures: list) -> list:
    """The page's figures: the committed rendering's (`docs/KIND/NAME.png`, then
    `docs/KIND/NAME.STEM.png` for an analysis's further figures), as (the run's file name,
    the copy in the build) pairs."""
    if not figures:
        return []
    out = [_title("Figures" if len(figures) > 1 else "Figure", "-")]
    for shown, copy in figures:
        source = copy.split("-", 1)[1]
        what = {"overview.png": "The run at a glance", "diagram.svg": "Its block diagram",
                "diagram.png": "Its block diagram",
                "replay.png": "A still of its 3-D replay (``replay.html``, at 70 % of the "
                              "flight)"}.get(shown)
        out += [(f"{what}: " if what else "") + f"``{shown}`` of the committed rendering "
                f"(``docs/{kind}/{source}``), not made at docs-build time.\n",
                f".. image:: ../figures/{copy}\n   :width: 90%\n"]
    return out


def scenario_page(name: str, scenario, rendering: dict | None, figures: list) -> str:
    """A scenario's page, story first: what it shows and reproduces, its figure, its
    metrics, then its keys."""
    from cvdrake.diagrams.glossary import metric_doc

    out = [f".. _{_label('scenario', name)}:\n", _title(name), _text(scenario.summary) + "\n",
           f"**Reproduces:** {_text(scenario.thesis)}\n"]
    out.append(f"**Command:** ``cvdrake run {name} --out DIR`` (writes summary.json, log.npz, "
               + ("replay.html, a 3-D replay to open in any browser, " if scenario.scene
                  is not None else "")
               + "and the figures)\n")
    out += _figure_section("scenarios", name, figures)
    out.append(_title("Metrics", "-"))
    if rendering is None:
        out.append("No rendering committed (``python docs/render_scenarios.py "
                   f"{name}``).\n")
    else:
        rows = []
        for metric, value in rendering["metrics"].items():
            unit, meaning = metric_doc(metric)
            rows.append([f"``{metric}``", f"{value:.4g}", _text(unit), _text(meaning)])
        out.append(f"The values are those of the committed rendering: ``{rendering['command']}``"
                   f" with the defaults and seed 0 ({rendering['engine']} engine, "
                   f"status ``{rendering['status']}``, {rendering['wall_time_s']:g} s of wall "
                   "time), made by ``docs/render_scenarios.py``, not at docs-build time.\n")
        out.append(_table(["metric", "rendering", "unit", "definition"], rows, [30, 12, 8, 50]))
    if scenario.metric_limits:
        limits = ", ".join(f"``{k}`` <= {v:g}" for k, v in scenario.metric_limits.items())
        out.append(f"A finished run is ``diverged`` beyond these limits: {limits}; a run "
                   f"shorter than the settling horizon, {scenario.horizon(scenario.defaults):g}"
                   " s at the defaults, is "
                   "``unsettled`` instead (see :ref:`run-statuses`).\n")
    rows = []
    for key, default in _flat(scenario.defaults):
        entry = scenario.declaration(key)
        unit, meaning = entry.unit, entry.meaning
        rows.append([f"``{key}``", _literal(default), _text(unit), _allowed(key, scenario),
                     _text(meaning)])
    out += [_title("Config keys", "-"),
            "Override any key with ``--set key=value`` (TOML syntax) or ``--config FILE.toml``; "
            "``--print-config`` prints them all.\n",
            _table(["key", "default", "unit", "allowed", "meaning"], rows, [22, 18, 8, 16, 36])]
    return "\n".join(out)


def analysis_page(name: str, analysis, rendering: dict | None, figures: list) -> str:
    out = [f".. _{_label('analysis', name)}:\n", _title(name), _text(analysis.summary) + "\n",
           f"**Checks in the thesis:** {_text(analysis.thesis)}\n",
           f"**Command:** ``cvdrake analyze {name} [--out DIR]`` (prints the headline numbers; "
           "``--out`` writes result.json and the figures)\n",
           _title("What it computes", "-"),
           _block(analysis.compute.__doc__ or analysis.summary)]
    if rendering is not None:
        out += [_title("Headline numbers", "-"),
                f"From the committed rendering (``docs/render_analyses.py``, not at "
                f"docs-build time; {rendering['wall_time_s']:g} s of wall time); the keys "
                "are those of result.json, their units in the description above:\n",
                _table(["result key", "value"], [[f"``{k}``", _text(v)] for k, v in
                                                 rendering["headline"]], [50, 50])]
    out += _figure_section("analyses", name, figures)
    return "\n".join(out)


# ------------------------------------------------------------------ equations and API
def _eq_key(eq: str):
    a, b = eq.split(".")
    return int(a), int(b)


def equation_texts() -> dict:
    """{"n.m": (name, LaTeX)}: each implemented equation's name and formula in the
    project's frame (`thesis_equations.EQUATIONS`, next to this file)."""
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "thesis_equations.py")
    spec = importlib.util.spec_from_file_location("thesis_equations", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.EQUATIONS


def _math_cell(name: str, latex: str) -> str:
    """A table cell: the equation's name, then its formula as display maths."""
    body = "\n".join("          " + line for line in latex.strip().splitlines())
    return f"{_text(name)}\n\n       .. math::\n\n{body}\n"


def equations_page(markers: list) -> str:
    texts = equation_texts()
    implements, checks = {}, {}
    for m in markers:
        for eq in m.equations:
            (implements if m.kind == "implements" else checks).setdefault(eq, []).append(m)
    rows = []
    for eq in sorted(set(implements) | set(checks), key=_eq_key):
        code = "; ".join(f":ref:`{m.module}.{_documented_name(m.module, m.name)} "
                         f"<{_label('api', m.module + '.' + _documented_name(m.module, m.name))}>`"
                         f" (``{m.path}:{m.line}``)" + (f" {_text(m.note)}" if m.note else "")
                         for m in implements.get(eq, [])) or "not marked"
        tests = "; ".join(f":ref:`{m.name} <{_label('check', m.path + '-' + m.name)}>` "
                          f"(``{m.path}``)" for m in checks.get(eq, [])) or "no marked test"
        if eq not in texts:
            raise ValueError(f"equation ({eq}) is implemented but has no name and formula in "
                             "docs/site/_ext/thesis_equations.py")
        rows.append([f"({eq})", _math_cell(*texts[eq]), code, tests])
    return "\n".join([".. _equations:\n", _title("Equation index"),
                      "Every thesis equation the project implements, by number: the function or "
                      "class that implements it (in the project's frame, z down, with the "
                      "corrections of ERRATA.md where they apply) and the tests that check it. "
                      "Each formula is written as the project implements it, in its frame. "
                      "Generated from the ``# implements: (n.m)`` comments above the code and "
                      "the ``# checks: (n.m)`` comments above the tests, so it stays true.\n",
                      _table(["", "equation", "implemented by", "checked by"], rows,
                             [6, 38, 30, 26])])


def checks_page(markers: list) -> str:
    out = [_title("The tests behind the equation index")]
    for m in (m for m in markers if m.kind == "checks"):
        source = open(os.path.join(ROOT, m.path), encoding="utf-8").read()
        node = next(s[2] for s in _statements(ast.parse(source)) if s[1] == m.name)
        out += [f".. _{_label('check', m.path + '-' + m.name)}:\n",
                _title(f"{m.path}::{m.name}", "-"),
                "Checks " + ", ".join(f"({e})" for e in m.equations) + ".\n",
                _block(ast.get_source_segment(source, node), "python")]
    return "\n".join(out)


@functools.lru_cache(maxsize=None)
def _modules() -> tuple:
    """Every module of the three layers, by name (walked once per build)."""
    names = []
    for folder, package in LIBRARY.items():
        for dirpath, dirs, files in os.walk(os.path.join(ROOT, folder)):
            dirs.sort()
            for fname in sorted(files):
                if fname.endswith(".py") and not fname.startswith("_") or fname == "__init__.py":
                    rel = os.path.relpath(os.path.join(dirpath, fname), ROOT)
                    names.append(_module_of(rel))
    return tuple(sorted(set(names)))


def _public(module) -> list:
    names = getattr(module, "__all__", None)
    if names is None:
        names = [n for n, v in vars(module).items() if not n.startswith("_") and
                 (inspect.isfunction(v) or inspect.isclass(v)) and
                 getattr(v, "__module__", None) == module.__name__]
    return list(names)


class _Annotation:
    """An annotation shown as written (`from __future__ import annotations` keeps them as
    strings, which a signature would print in quotes)."""

    def __init__(self, text):
        text = text if isinstance(text, str) else inspect.formatannotation(text)
        if text[:1] in "'\"" and text[-1:] == text[:1]:  # a forward reference, "Name"
            text = text[1:-1]
        self.text = text

    def __repr__(self):
        return self.text


def _signature(obj) -> str:
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return "(...)"
    empty = inspect.Parameter.empty
    sig = sig.replace(
        parameters=[p.replace(annotation=_Annotation(p.annotation))
                    if p.annotation is not empty else p for p in sig.parameters.values()],
        return_annotation=_Annotation(sig.return_annotation)
        if sig.return_annotation is not empty else empty)
    return " ".join(str(sig).split())


def _own(name: str, value) -> bool:
    """Whether a class member is the project's own: not one Drake's TemplateSystem adds
    (the scalar converters such as `ToAutoDiffXd`), nor an override of a LeafSystem method
    (`DoCalcTimeDerivatives`: Drake documents what it does)."""
    from pydrake.systems.framework import LeafSystem

    function = value.fget if isinstance(value, property) else value
    return (str(getattr(function, "__module__", "")).startswith("cvdrake")
            and not hasattr(LeafSystem, name))


def _member(obj, qual: str):
    for part in qual.split("."):
        obj = getattr(obj, part, None)
    return obj


def _methods(cls) -> list:
    """(name, function) of the public methods and properties a class defines itself."""
    out = []
    for name, value in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(value, (staticmethod, classmethod)):
            value = value.__func__
        if (inspect.isfunction(value) or isinstance(value, property)) and _own(name, value):
            out.append((name, value))
    return out


def api_page(module_name: str, marked: dict) -> str:
    module = importlib.import_module(module_name)
    out, labels = [_title(module_name), _prose(module.__doc__)], set()

    def entry(qual, obj, level, suffix="", owner=None):
        if obj is None:
            raise ValueError(f"{module_name}.{qual}: marked, but no such object")
        labels.add(qual)
        if isinstance(obj, property):
            sig, doc = " (property)", inspect.getdoc(obj)
        elif inspect.isclass(obj):
            init = obj.__dict__.get("__init__")
            sig = _signature(init).replace("(self, ", "(").replace("(self)", "()") \
                .removesuffix(" -> None") if inspect.isfunction(init) else ""
            doc = inspect.getdoc(obj)
        else:
            sig, doc = _signature(obj), inspect.getdoc(obj)
            if owner is not None:  # a method: `self` / `cls` left out, as Python's docs do
                sig = re.sub(r"^\((self|cls)(, |\))", lambda m: "(" if m.group(2) == ", "
                             else "()", sig)
        for base in (owner.__mro__[1:] if owner is not None and not doc else ()):
            if qual.rpartition(".")[2] in vars(base):  # an override says what its base says
                doc = inspect.getdoc(vars(base)[qual.rpartition(".")[2]])
                break
        out.extend([f".. _{_label('api', module_name + '.' + qual)}:\n",
                    ".. rst-class:: api-entry\n",
                    _title(_text(qual + sig + suffix), level), _prose(doc)])

    mine = list(dict.fromkeys(_documented_name(module_name, q)
                              for q in marked.get(module_name, [])))
    public = _public(module)
    pages, moved = set(_modules()), []  # the modules that have a page
    for name in dict.fromkeys(n for n in public if not (n.endswith("_") and n[:-1] in public)):
        obj = getattr(module, name, None)
        if obj is None or not (inspect.isclass(obj) or callable(obj)):
            continue
        home = getattr(obj, "__module__", module_name)
        if home != module_name and home in pages and name in _public(
                importlib.import_module(home)) and getattr(sys.modules[home], name) is obj:
            moved.append(f":ref:`{name} <{_label('api', home + '.' + name)}>` "  # one home
                         f"(``{home}``)")
            continue
        entry(name, obj, "-")
        if inspect.isclass(obj):
            for method, value in _methods(obj):
                entry(f"{name}.{method}", value, "^", owner=obj)
        for qual in (q for q in mine if q.startswith(name + ".") and q not in labels):
            entry(qual, _member(module, qual), "^")
    for qual in mine:  # marked, not public: shown too, for the equation index
        if qual not in labels:
            entry(qual, _member(module, qual), "-", " (internal)")
    if moved:
        out.insert(2, "Also importable from here, documented in their home modules: "
                   + ", ".join(moved) + ".\n")
    return "\n".join(out)


def statuses_table() -> str:
    """The table of run statuses (`cvdrake.diagrams.runner.STATUSES`)."""
    from cvdrake.diagrams.runner import STATUSES

    return _table(["status", "exit", "when"],
                  [[f"``{name}``", str(code), _text(when)]
                   for name, (code, when) in STATUSES.items()], [12, 6, 82])


# ------------------------------------------------------------------ the build step
def generate(srcdir: str):
    """Write every generated page under `srcdir/generated` (and its figures)."""
    from cvdrake.analysis.catalogue import analysis_names, get_analysis
    from cvdrake.diagrams.scenarios import registered

    gen = os.path.join(srcdir, "generated")
    figures = os.path.join(gen, "figures")
    _WRITTEN.clear()
    _modules.cache_clear()  # a module added since the last build in this process counts

    def rendering(kind, name):
        base = os.path.join(ROOT, "docs", kind, name)
        record = json.load(open(base + ".json")) if os.path.exists(base + ".json") else None
        shown = []
        if os.path.exists(base + ".png") and record is not None:
            shown.append((record["figure"], f"{name}.png"))
            for extra in record.get("more_figures", []):
                stem, ext = os.path.splitext(extra)
                shown.append((extra, f"{name}.{stem}{ext or '.png'}"))
        copies = []
        for run_name, committed in shown:
            copy = f"{kind}-{committed}"
            with open(os.path.join(ROOT, "docs", kind, committed), "rb") as fh:
                _write(os.path.join(figures, copy), fh.read())
            copies.append((run_name, copy))
        return record, copies

    scenarios = registered()
    for name, scenario in scenarios.items():
        try:
            page = scenario_page(name, scenario, *rendering("scenarios", name))
        except KeyError as err:
            raise ValueError(f"scenario {name!r}: {err.args[0]!r} has no entry in "
                             "cvdrake.diagrams.glossary (add its unit and meaning)") from None
        _write(os.path.join(gen, "scenarios", f"{name}.rst"), page)
    _write(os.path.join(gen, "scenarios", "index.rst"), "\n".join([
        _title("Scenarios"),
        "Every named experiment (``cvdrake list``), with its config keys, metrics and figure.\n",
        _table(["scenario", "what it shows"],
               [[f":ref:`{n} <{_label('scenario', n)}>`", _text(s.summary)]
                for n, s in scenarios.items()], [30, 70]),
        ".. toctree::\n   :hidden:\n\n" + "\n".join(f"   {n}" for n in scenarios)]))
    names = analysis_names()
    for name in names:
        _write(os.path.join(gen, "analyses", f"{name}.rst"),
               analysis_page(name, get_analysis(name), *rendering("analyses", name)))
    _write(os.path.join(gen, "analyses", "index.rst"), "\n".join([
        _title("Analyses"),
        "The named analyses (``cvdrake analyze --list``).\n",
        _table(["analysis", "what it checks"],
               [[f":ref:`{n} <{_label('analysis', n)}>`", _text(get_analysis(n).summary)]
                for n in names], [30, 70]),
        ".. toctree::\n   :hidden:\n\n" + "\n".join(f"   {n}" for n in names)]))
    _write(os.path.join(gen, "statuses.rst"), statuses_table())
    markers = equation_markers()
    _write(os.path.join(gen, "equations.rst"), equations_page(markers))
    _write(os.path.join(gen, "checks.rst"), checks_page(markers))
    marked = {}
    for m in markers:
        if m.kind == "implements":
            marked.setdefault(m.module, []).append(m.name)
    modules = _modules()
    for module_name in modules:
        _write(os.path.join(gen, "api", f"{module_name}.rst"), api_page(module_name, marked))
    _write(os.path.join(gen, "api", "index.rst"), "\n".join([
        _title("API reference"),
        "Every module of the three layers (``cvdrake``, ``cvdrake.diagrams``, "
        "``cvdrake.analysis``), from its docstrings as written.\n",
        ".. toctree::\n   :maxdepth: 1\n\n" + "\n".join(f"   {m}" for m in modules)]))
    notebooks = sorted(n for n in os.listdir(os.path.join(ROOT, "docs", "notebooks"))
                       if n.endswith(".ipynb"))
    for name in notebooks:  # shown with the outputs committed in them, not executed here
        with open(os.path.join(ROOT, "docs", "notebooks", name), "rb") as fh:
            _write(os.path.join(gen, "notebooks", name), fh.read())
    _write(os.path.join(gen, "notebooks", "index.rst"), "\n".join([
        _title("Notebooks"),
        "Worked examples as Jupyter notebooks (``docs/notebooks``), shown here with the "
        "outputs they give: the tests execute each one and compare its printed outputs "
        "with these (``python docs/render_notebooks.py`` renders them again). Run one "
        "yourself with ``.venv/bin/pip install -e '.[notebooks]'`` and Jupyter, or "
        "execute it as the tests do.\n",
        ".. toctree::\n   :maxdepth: 1\n\n" + "\n".join(
            f"   {os.path.splitext(n)[0]}" for n in notebooks)]))
    for folder, _, files in os.walk(gen):  # nothing of a removed scenario stays behind
        for name in files:
            path = os.path.abspath(os.path.join(folder, name))
            if path not in _WRITTEN and not name.endswith(".tmp"):
                os.remove(path)


def _on_builder_inited(app):
    generate(app.srcdir)


def setup(app):
    app.connect("builder-inited", _on_builder_inited)
    return {"version": "1", "parallel_read_safe": True}
