"""Generated straight-line code against pydrake's own evaluation of the same formulas."""

import os
import subprocess
import sys

import numpy as np
import pytest
from pydrake.symbolic import Variable, if_then_else, logical_and, max as smax, min as smin
from pydrake.symbolic import atan2, cos, pow, sin, sqrt

from cvdrake.kernels import function_source, kernel_cache_dir, kernel_module


def _formulas():
    x, y, z = Variable("x"), Variable("y"), Variable("z")
    shared = sin(x) * cos(y) + z
    return [x, y, z], [
        shared * shared + 1.0,
        if_then_else(logical_and(x < 0.5, y >= -1.0), shared / z, sqrt(x * x + 1.0)),
        smin(x, y) + smax(y, z),
        atan2(y, x) - pow(x * x + 1.0, y),
        x,  # a bare variable
    ]


@pytest.mark.parametrize("library", ["np", "math"])
def test_generated_code_matches_expression_evaluate(library):
    variables, exprs = _formulas()
    namespace = {"np": np, "math": __import__("math")}
    exec(function_source("f", exprs, variables, library=library), namespace)
    rng = np.random.default_rng(1)
    for _ in range(50):
        values = rng.uniform(-2, 2, 3)
        env = dict(zip(variables, values))
        expected = [e.Evaluate(env) if hasattr(e, "Evaluate") else env[e] for e in exprs]
        np.testing.assert_allclose(namespace["f"](values), expected, rtol=1e-14, atol=1e-15)


def test_an_untaken_branch_that_divides_by_zero_does_no_harm():
    x = Variable("x")
    expr = if_then_else(x > 0.0, 1.0 / x, 0.0 * x + 7.0)
    namespace = {"np": np}
    exec(function_source("f", [expr], [x]), namespace)
    with np.errstate(divide="ignore"):
        assert namespace["f"](np.array([0.0]))[0] == 7.0


def test_kernel_modules_are_cached_on_disk_by_source(tmp_path, monkeypatch):
    monkeypatch.setenv("CVDRAKE_KERNEL_CACHE", str(tmp_path))
    assert kernel_cache_dir() == tmp_path
    variables, exprs = _formulas()
    module = kernel_module("test_kernel", [("f", exprs, variables)], constants={"C": 2.0})
    again = kernel_module("test_kernel", [("f", exprs, variables)], constants={"C": 2.0})
    assert module is again
    assert len(list(tmp_path.glob("cvdrake_kernel_test_kernel_*.py"))) == 1
    other = kernel_module("test_kernel", [("f", exprs, variables)], constants={"C": 3.0})
    assert other is not module and other.C == 3.0
    assert np.allclose(module.f(np.array([0.1, 0.2, 0.3])),
                       [e.Evaluate(dict(zip(variables, [0.1, 0.2, 0.3])))
                        if hasattr(e, "Evaluate") else 0.1 for e in exprs])


def test_glue_must_not_be_a_closure():
    k = 1.0

    def closure(x):
        return x + k

    with pytest.raises(ValueError, match="closure"):
        kernel_module("test_closure", glue=[closure])


_RUN = """
import numpy as np
from cvdrake import diagrams
from cvdrake.diagrams.simulation import RunDiverged
states = []
for name, overrides in (("attitude-flips", {"noise.profile": "table-4.1"}), ("car-circle", {}),
                        ("cv-quadrotor-circle", {"noise.profile": "table-4.1",
                                                 "augmented_noise": True, "settle_time": 0.1})):
    try:  # too short to converge: the result comes with the verdict
        r = diagrams.run(name, overrides, duration=0.3, progress=False)
    except RunDiverged as err:
        r = err.result
    assert r.engine == "fast", name
    states.append(r.series["state"].data.ravel())
np.save(r"%s", np.concatenate(states))
"""


def test_the_fast_engine_runs_without_jit_and_gives_the_same_states(tmp_path):
    outs = {}  # the attitude, car and chapter-4 loops, each kernel as Python and compiled
    for jit in ("0", "1"):
        path = tmp_path / f"state_{jit}.npy"
        env = dict(os.environ, NUMBA_DISABLE_JIT=jit)
        subprocess.run([sys.executable, "-c", _RUN % path], check=True, env=env,
                       timeout=600)
        outs[jit] = np.load(path)
    np.testing.assert_allclose(outs["1"], outs["0"], rtol=0, atol=1e-12)


_CORRUPTIBLE = """
import sys
import numpy as np
from cvdrake.kernels import first_calls, kernel_module

def twice(x):
    return 2.0 * x

module = kernel_module("corruptible", glue=[twice])
print(first_calls(lambda: module.twice(np.ones(3)))[0])
"""


def test_a_corrupted_entry_of_numbas_cache_is_rebuilt_not_an_error(tmp_path):
    env = {**os.environ, "CVDRAKE_KERNEL_CACHE": str(tmp_path)}
    script = tmp_path / "corruptible.py"
    script.write_text(_CORRUPTIBLE)

    def run():
        return subprocess.run([sys.executable, str(script)], env=env, capture_output=True,
                              text=True, timeout=300)

    assert run().stdout.strip() == "2.0"  # compiled and cached
    entries = list((tmp_path / "__pycache__").glob("cvdrake_kernel_corruptible_*.nb[ic]"))
    assert entries
    for path in entries:
        path.write_bytes(b"\x35 not a pickle")
    again = run()
    assert again.returncode == 0 and again.stdout.strip() == "2.0", again.stderr[-2000:]
