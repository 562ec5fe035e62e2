"""The install claims one namespace: `cvdrake`, `cvdrake.diagrams`, `cvdrake.analysis` (and
the `cvdrake_cli` entry module), so it cannot clash with PyPI packages called `diagrams` or
`analysis`."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cvdrake.diagrams.config import tomllib

ROOT = Path(__file__).resolve().parents[1]
LAYERS = {"cvdrake": "cvdrake", "diagrams": "cvdrake.diagrams", "analysis": "cvdrake.analysis"}


def _config():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_package_folder_is_listed_under_its_namespace():
    found = set()
    for folder, namespace in LAYERS.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder).parts
            found.add(".".join((namespace, *rel)))
    assert set(_config()["packages"]) == found
    assert _config()["package-dir"] == {v: k for k, v in LAYERS.items()}


def test_editable_install_maps_the_layers():
    import cvdrake.analysis
    import cvdrake.diagrams

    assert Path(cvdrake.diagrams.__file__).parent == ROOT / "diagrams"
    assert Path(cvdrake.analysis.__file__).parent == ROOT / "analysis"


@pytest.mark.slow
def test_wheel_holds_only_the_cvdrake_namespace(tmp_path):
    source = tmp_path / "source"  # a copy: building in the checkout would leave build/ there
    source.mkdir()
    for name in ("pyproject.toml", "README.md", "cvdrake_cli.py"):
        shutil.copy(ROOT / name, source / name)
    for folder in LAYERS:
        shutil.copytree(ROOT / folder, source / folder,
                        ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                    str(tmp_path), str(source)], check=True, capture_output=True)
    wheel, = tmp_path.glob("cvdrake-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"cvdrake", "cvdrake_cli.py"}
    assert "cvdrake/diagrams/runner.py" in names
    assert "cvdrake/diagrams/scenarios/cascade.py" in names
    assert "cvdrake/analysis/catalogue.py" in names
    assert "cvdrake/analysis/campaigns/demo-seeds.toml" in names  # the built-in campaigns


def test_importing_a_diagrams_module_loads_neither_scenarios_nor_matplotlib():
    code = ("import sys, cvdrake.diagrams.simulation, cvdrake.diagrams.config; "
            "print('matplotlib' in sys.modules, 'cvdrake.diagrams.scenarios' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT.parent)
    assert out.stdout.split() == ["False", "False"]
