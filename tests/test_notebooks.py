"""The notebooks of docs/notebooks cannot rot: each runs from a fresh kernel with its own checks
holding, and the text it prints now is the text committed in it, which is what the
documentation site shows (the site never executes a notebook; `python docs/render_notebooks.py
NAME` renders one again)."""

import importlib.util
import shutil
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "docs" / "notebooks").glob("*.ipynb"))
MAX_BYTES = 300 * 1024  # a committed notebook, figures included


def _renderer():
    """docs/render_notebooks.py as a module: the one way a notebook is executed."""
    spec = importlib.util.spec_from_file_location("render_notebooks",
                                                  ROOT / "docs" / "render_notebooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _code_cells(nb):
    return [(k, cell) for k, cell in enumerate(nb.cells) if cell.cell_type == "code"]


def _text_outputs(nb):
    """Per code cell (by index): its stdout, its stderr and the text/plain of its execute
    results, each joined in order; figures and other displays left out."""
    texts = {}
    for k, cell in _code_cells(nb):
        out = {"stdout": "", "stderr": "", "result": ""}
        for output in cell.outputs:
            if output.output_type == "stream":
                out[output.name] += output.text
            elif output.output_type == "execute_result":
                out["result"] += output.data.get("text/plain", "")
        texts[k] = out
    return texts


def test_every_code_cell_of_every_committed_notebook_has_outputs_and_no_error():
    assert len(NOTEBOOKS) >= 3, [p.name for p in NOTEBOOKS]
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        for k, cell in _code_cells(nb):
            assert cell.outputs, (f"{path.name}: code cell {k} has no output; run "
                                  f"`python docs/render_notebooks.py {path.stem}`")
            errors = [o for o in cell.outputs if o.output_type == "error"
                      or (o.output_type == "stream" and o.name == "stderr")]
            assert not errors, f"{path.name}: code cell {k} shows an error: {errors[0]}"


def test_every_notebook_asserts_its_claim_shows_a_figure_and_stays_small():
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        cells = _code_cells(nb)
        assert any(line.lstrip().startswith("assert ") for _, cell in cells
                   for line in cell.source.splitlines()), path.name
        assert any("image/png" in o.get("data", {}) for _, cell in cells
                   for o in cell.outputs), path.name
        assert path.stat().st_size < MAX_BYTES, f"{path.name}: {path.stat().st_size} bytes"
        # as docs/render_notebooks.py writes it: nothing that changes from run to run
        assert not any("execution" in cell.metadata for cell in nb.cells), path.name
        assert "version" not in nb.metadata.get("language_info", {}), path.name


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_a_notebook_runs_and_prints_the_outputs_committed_in_it(path, tmp_path):
    """A copy runs in `tmp_path` (its asserts are the notebook's own claims); its text outputs
    must be the committed ones, cell by cell."""
    copy = tmp_path / path.name
    shutil.copyfile(path, copy)
    fresh = nbformat.read(copy, as_version=4)
    renderer = _renderer()
    try:
        renderer.execute(fresh, cwd=tmp_path)
    except renderer.CellExecutionError as err:
        pytest.fail(f"{path.name} does not run: {err}")
    committed = _text_outputs(nbformat.read(path, as_version=4))
    now = _text_outputs(fresh)
    stale = [k for k in committed if committed[k] != now[k]]
    if stale:
        k = stale[0]
        which = next(name for name in now[k] if now[k][name] != committed[k][name])
        pytest.fail(f"{path.name}: code cell {k} ({which}) prints other text than the committed "
                    f"outputs (cells {stale}); run `python docs/render_notebooks.py {path.stem}`"
                    f"\n--- committed\n{committed[k][which]}\n--- now\n{now[k][which]}")
