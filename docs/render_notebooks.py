"""Execute the notebooks of docs/notebooks and write each back in place with its outputs.

    python docs/render_notebooks.py [NAME ...]

NAME is a notebook's file name with or without `.ipynb` (default: every notebook). Each runs
from a fresh kernel ("python3", a time limit per cell) in a temporary working directory, so
nothing it writes lands in the tree. The site shows the committed outputs and never executes a
notebook, so a notebook whose code changed is rendered again before it is committed
(`tests/test_notebooks.py` checks that the committed text outputs are what the code prints
now). Volatile metadata (execution timings) is stripped, so rendering an unchanged notebook
again gives the same file, byte for byte.
"""

import contextlib
import sys
import tempfile
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

NOTEBOOKS = Path(__file__).resolve().parent / "notebooks"
KERNEL = "python3"
CELL_TIMEOUT_S = 300  # one cell's limit; every notebook runs in well under a minute
LANGUAGE_INFO = ("name", "codemirror_mode", "file_extension", "mimetype", "nbconvert_exporter",
                 "pygments_lexer")  # of the kernel's language_info; its version is left out


def notebook_paths(names=()):
    """The notebooks called `names` (every notebook of docs/notebooks without any), sorted;
    SystemExit naming the known ones for a name that is not one."""
    known = sorted(NOTEBOOKS.glob("*.ipynb"))
    if not names:
        return known
    chosen = []
    for name in names:
        stem = Path(name).name.removesuffix(".ipynb")
        path = NOTEBOOKS / f"{stem}.ipynb"
        if path not in known:
            raise SystemExit(f"render_notebooks: no notebook {name!r}; known: "
                             f"{', '.join(p.stem for p in known)}")
        chosen.append(path)
    return chosen


def strip_volatile(nb):
    """`nb` without what changes from one execution to the next: the cells' execution
    timestamps and the kernel's version; outputs and execution counts stay."""
    for cell in nb.cells:
        cell.metadata.pop("execution", None)
    info = nb.metadata.get("language_info", {})
    nb.metadata["language_info"] = {k: info[k] for k in LANGUAGE_INFO if k in info}
    return nb


def execute(nb, cwd=None):
    """Run every cell of the notebook `nb` (a NotebookNode, changed in place and returned)
    in a fresh kernel with working directory `cwd` (default: a new temporary directory,
    removed after); CellExecutionError names the cell that failed."""
    with contextlib.ExitStack() as stack:
        if cwd is None:
            cwd = stack.enter_context(tempfile.TemporaryDirectory(prefix="cvdrake-notebook-"))
        client = NotebookClient(nb, kernel_name=KERNEL, timeout=CELL_TIMEOUT_S,
                                coalesce_streams=True,  # one stdout output per cell
                                resources={"metadata": {"path": str(cwd)}})
        client.execute()
    return strip_volatile(nb)


def render(path):
    """Execute the notebook at `path` and write it back with its outputs; its run's wall
    time [s]."""
    nb = nbformat.read(path, as_version=4)
    start = time.perf_counter()
    execute(nb)
    took = time.perf_counter() - start
    nbformat.write(nb, path)
    return took


def main(names):
    for path in notebook_paths(names):
        try:
            took = render(path)
        except CellExecutionError as err:
            raise SystemExit(f"{path.name}: a cell failed; the notebook is left as it was\n"
                             f"{err}") from None
        size = path.stat().st_size / 1024
        print(f"{path.name}: executed in {took:.1f} s, {size:.0f} KB")


if __name__ == "__main__":
    main(sys.argv[1:])
