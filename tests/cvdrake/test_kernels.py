"""Generated straight-line code against pydrake's own evaluation of the same formulas."""

import json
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


def test_products_with_a_unit_coefficient_are_written_without_it_and_equal_to_the_bit():
    """Drake's c * f1 * f2 with c = 1 or -1 is written as the factors or their negative:
    the same numbers as Expression.Evaluate to the bit (signed zeros, infinities)."""
    x, y, z = Variable("x"), Variable("y"), Variable("z")
    exprs = [x * y, -x * y, x * y * z, -(x * y * z), -x, 2.0 * x * y, -x * sin(y) + z]
    source = function_source("f", exprs, [x, y, z])
    assert "1.0 *" not in source
    namespace = {"np": np, "math": __import__("math")}
    exec(source, namespace)
    rng = np.random.default_rng(3)
    points = [rng.uniform(-2, 2, 3) for _ in range(20)]
    points += [np.array([-0.0, 2.0, 1.0]), np.array([0.0, -3.0, -0.0]),
               np.array([np.inf, -1.0, 2.0]), np.array([1e300, 1e300, -1e10])]
    for values in points:
        env = dict(zip([x, y, z], values))
        with np.errstate(all="ignore"):
            got = namespace["f"](values)
        expected = np.array([e.Evaluate(env) for e in exprs])
        np.testing.assert_array_equal(got, expected)
        np.testing.assert_array_equal(np.signbit(got), np.signbit(expected))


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


@pytest.mark.slow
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


@pytest.mark.slow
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


_LISTENING = """
import numpy as np
from cvdrake.kernels import kernel_module, on_compile

heard = []
on_compile(heard.append)


def thrice(x):
    return 3.0 * x

module = kernel_module("listened", glue=[thrice])
module.thrice(np.ones(3))
print(len(heard), heard[0].startswith("cvdrake_kernel_listened_") if heard else "-")
"""


@pytest.mark.slow
def test_a_listener_hears_of_a_kernel_that_compiles_not_of_one_numba_cached(tmp_path):
    """`on_compile` (the command line's "compiling kernels ..." line): a fresh cache
    compiles the kernel and tells the listener once; the next process loads it, silently."""
    env = {**os.environ, "CVDRAKE_KERNEL_CACHE": str(tmp_path)}
    script = tmp_path / "listening.py"
    script.write_text(_LISTENING)

    def run():
        done = subprocess.run([sys.executable, str(script)], env=env, capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-2000:]
        return done.stdout.split()

    assert run() == ["1", "True"]
    assert run() == ["0", "-"]


def test_the_command_line_says_once_that_it_compiles(tmp_path, monkeypatch, capsys):
    import cvdrake_cli

    monkeypatch.setenv("CVDRAKE_KERNEL_CACHE", str(tmp_path))

    def four(x):
        return 4.0 * x

    def five(x):
        return 5.0 * x

    stop = cvdrake_cli._announce_compiling()
    try:
        for fn in (four, five):  # two kernels new to the cache: one line
            getattr(kernel_module(f"said_{fn.__name__}", glue=[fn]), fn.__name__)(1.0)
    finally:
        stop()
    assert capsys.readouterr().err == f"cvdrake: {cvdrake_cli.COMPILING}\n"


# --- the bounded cache ------------------------------------------------------------------------

def _fake_module(directory, name, size, used_hours_ago, now):
    """A kernel module of `size` bytes (source and compiled code) last used that long ago."""
    (directory / "__pycache__").mkdir(exist_ok=True)
    source = directory / f"cvdrake_kernel_{name}.py"
    source.write_text("x" * (size // 2))
    (directory / "__pycache__" / f"cvdrake_kernel_{name}.f-3.py311.nbc").write_bytes(
        b"x" * (size - size // 2))
    marker = source.with_suffix(".used")
    marker.touch()
    os.utime(marker, (now - 3600 * used_hours_ago,) * 2)
    return source


def test_the_cache_loses_its_least_recently_used_kernels_beyond_its_bound(tmp_path):
    import time

    from cvdrake.kernels import prune_cache

    now = time.time()
    for name, hours in (("a_old", 30), ("b_older", 40), ("c_kept", 50), ("d_recent", 0.5),
                        ("e_newer", 2)):
        _fake_module(tmp_path, name, 1000, hours, now)
    removed = prune_cache(tmp_path, limit=3000, keep={"cvdrake_kernel_c_kept"}, now=now)
    # 5000 bytes: the oldest two (not the kept one, never one used within the hour) go
    assert removed == ["cvdrake_kernel_b_older", "cvdrake_kernel_a_old"]
    left = sorted(p.name for p in tmp_path.rglob("*") if p.is_file())
    assert not any("old" in name for name in left)
    assert sum("c_kept" in n for n in left) == 3 and sum("d_recent" in n for n in left) == 3
    assert prune_cache(tmp_path, limit=10 ** 9, now=now) == []  # within its bound: kept


def test_a_process_that_adds_a_kernel_bounds_the_cache_first(tmp_path, monkeypatch):
    import time

    from cvdrake import kernels

    monkeypatch.setenv("CVDRAKE_KERNEL_CACHE", str(tmp_path))
    monkeypatch.setenv("CVDRAKE_KERNEL_CACHE_MB", "0.001")  # 1000 bytes
    monkeypatch.setattr(kernels, "_PRUNED", [])
    stale = _fake_module(tmp_path, "stale_0", 5000, 48, time.time())
    variables, exprs = _formulas()
    module = kernel_module("bounded_test", [("f", exprs, variables)], constants={"C": 7.0})
    assert module.C == 7.0 and not stale.exists()
    made = list(tmp_path.glob("cvdrake_kernel_bounded_test_*.py"))
    assert len(made) == 1 and made[0].with_suffix(".used").exists()


@pytest.mark.parametrize("value", ["-1", "lots", "nan"])
def test_a_cache_bound_that_is_not_a_size_is_named(monkeypatch, value):
    from cvdrake.kernels import cache_limit_bytes

    monkeypatch.setenv("CVDRAKE_KERNEL_CACHE_MB", value)
    with pytest.raises(ValueError, match="CVDRAKE_KERNEL_CACHE_MB must be a number of "
                                         "megabytes >= 0"):
        cache_limit_bytes()
    monkeypatch.delenv("CVDRAKE_KERNEL_CACHE_MB")
    assert cache_limit_bytes() == 1024e6


_RACER = """
import json

import numpy as np
from pydrake.symbolic import Variable, sin
from cvdrake.kernels import first_calls, kernel_module

x, y = Variable("x"), Variable("y")

def scaled(v):
    return 3.0 * f(v)

module = kernel_module("racer", [("f", np.array([sin(x) * y, x + y]), [x, y])], glue=[scaled])
print(json.dumps(first_calls(lambda: module.scaled(np.array([0.5, 2.0]))).tolist()))
"""


@pytest.mark.slow
def test_two_processes_compiling_the_same_kernel_into_a_fresh_cache_both_succeed(tmp_path):
    """Both write the same module (atomically) and compile into one numba cache at once;
    each gets the right numbers, and a third process finds one module and loads it."""
    env = {**os.environ, "CVDRAKE_KERNEL_CACHE": str(tmp_path / "cache")}
    script = tmp_path / "racer.py"
    script.write_text(_RACER)
    racers = [subprocess.Popen([sys.executable, str(script)], env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outputs = [racer.communicate(timeout=300) for racer in racers]
    expected = [3.0 * np.sin(0.5) * 2.0, 3.0 * 2.5]
    for racer, (out, err) in zip(racers, outputs):
        assert racer.returncode == 0, err[-2000:]
        assert np.allclose(json.loads(out), expected, rtol=1e-15)
    assert len(list((tmp_path / "cache").glob("cvdrake_kernel_racer_*.py"))) == 1
    third = subprocess.run([sys.executable, str(script)], env=env, capture_output=True,
                           text=True, timeout=300)
    assert third.returncode == 0 and np.allclose(json.loads(third.stdout), expected)


# the start of a script run in a process of its own: `compiled` collects the names of
# the functions numba compiles there
_COUNTING = """
import json
import sys
import numpy as np
from pydrake.symbolic import Variable, sin, cos
from numba.core import event
from cvdrake.kernels import kernel_module, warm_up

x, y = Variable("x"), Variable("y")
compiled = []

class Count(event.Listener):
    def on_start(self, ev):
        compiled.append(ev.data["dispatcher"].py_func.__name__)
    def on_end(self, ev):
        pass

event.register("numba:compile", Count())
"""


def _run_script(directory, text, *args) -> dict:
    """The JSON last printed by the script `text` (after `_COUNTING`) run with `args` in
    a process whose kernel cache is `directory`."""
    script = directory / "script.py"
    script.write_text(_COUNTING + text)
    done = subprocess.run([sys.executable, str(script), *args], capture_output=True,
                          text=True, timeout=600,
                          env={**os.environ, "CVDRAKE_KERNEL_CACHE": str(directory)})
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


_FORMULAS = """
functions = [(f"f{k}", np.array([sin(x) * (k + 1) + cos(y) ** (k + 2), x * y + k]), [x, y])
             for k in range(4)]

def use(z):
    return f0(z) + f1(z) + f2(z) + f3(z)

module = kernel_module("formulas", functions, glue=[use])
out = module.use(np.array([0.3, -0.7]))
print(json.dumps({"out": out.tolist(), "here": sorted(set(compiled) - {"use"})}))
"""


@pytest.mark.slow
def test_the_formulas_of_a_kernel_compile_on_two_cores_each_once(tmp_path):
    """A fresh cache: this process compiles some of the four formulas, a helper the
    others into the same cache; none is compiled twice and the glue gets them all right.
    The next process compiles none of them."""
    first = _run_script(tmp_path, _FORMULAS)
    a, b = 0.3, -0.7
    expected = sum(np.array([np.sin(a) * (k + 1) + np.cos(b) ** (k + 2), a * b + k])
                   for k in range(4))
    np.testing.assert_allclose(first["out"], expected, rtol=1e-14)
    if (os.cpu_count() or 1) > 1:  # a helper took its share: not all compiled here
        assert 0 < len(first["here"]) < 4, first["here"]
    for k in range(4):  # every formula in the cache
        assert list(tmp_path.glob(f"__pycache__/cvdrake_kernel_f_f{k}_*.f{k}-*.nbi"))
    again = _run_script(tmp_path, _FORMULAS)
    assert again["here"] == [] and again["out"] == first["out"]


_SHARED_FORMULAS = """
functions = [(f"f{k}", np.array([sin(x) * (k + 1) + cos(y) ** (k + 2), x * y + k]), [x, y])
             for k in range(2)]

def use(z):
    return f0(z) + SCALE * f1(z)

module = kernel_module("shared_formulas", functions, [use], {"SCALE": 2.0},
                       specialise=False)
point = np.array([0.3, -0.7])
if sys.argv[1] == "warm":
    warm_up(module, [("use", (point,))])
out = module.use(point)
print(json.dumps({"out": out.tolist(), "here": sorted(set(compiled))}))
"""


@pytest.mark.parametrize("first", ["warm", "call"])
@pytest.mark.slow
def test_shared_glue_compiles_while_a_helper_compiles_its_formulas(tmp_path, first):
    """A fresh cache: the glue (compiled by `warm_up` or by a first call) is compiled in
    this process, every formula by the helper meanwhile; the answers are right."""
    result = _run_script(tmp_path, _SHARED_FORMULAS, first)
    a, b = 0.3, -0.7
    expected = [np.sin(a) + np.cos(b) ** 2 + 2.0 * (2.0 * np.sin(a) + np.cos(b) ** 3),
                a * b + 2.0 * (a * b + 1.0)]
    np.testing.assert_allclose(result["out"], expected, rtol=1e-14)
    if (os.cpu_count() or 1) > 1:  # no formula compiled here
        assert "use" in result["here"] and not {"f0", "f1"} & set(result["here"])
    for k in range(2):
        assert list(tmp_path.glob(f"__pycache__/cvdrake_kernel_f_f{k}_*.f{k}-*.nbi"))


# glue for the shared mode: `rate` is both a glue function and a local name of `scaled`
def rate(x):
    return SCALE * f(x)


def scaled(x):
    rate = 2.0
    out = f(x) * rate
    if USE_RATE:
        out = out + rate_of(x)
    return out


def rate_of(x):
    return rate(x) + OFFSET + GAINS[0, 1] * WEIGHTS[1]


@pytest.mark.slow
def test_shared_glue_is_compiled_once_for_every_formula_and_constant(tmp_path, monkeypatch):
    """Two structures (another formula, other constants): the same glue module, whose
    answers are the specialised module's; the second adds only its formula."""
    from cvdrake.kernels import loaded_kernels

    monkeypatch.setenv("CVDRAKE_KERNEL_CACHE", str(tmp_path))
    x, y = Variable("x"), Variable("y")
    point = np.array([0.3, -0.7])
    structures = [([sin(x) * y, x + y], {"SCALE": 3.0, "OFFSET": 0.5, "USE_RATE": 1,
                                         "GAINS": np.eye(2) + 0.5, "WEIGHTS": [1.0, 2.0]}),
                  ([cos(x), x * y, y], {"SCALE": -1.5, "OFFSET": 2.0, "USE_RATE": 0,
                                        "GAINS": np.ones((3, 2)), "WEIGHTS": [4.0, -1.0, 3.0]})]
    made = []
    for formula, constants in structures:
        before = loaded_kernels()
        shared = kernel_module("shared_test", [("f", formula, [x, y])],
                               [rate, scaled, rate_of], constants, specialise=False)
        made.append(loaded_kernels() - before)
        plain = kernel_module("plain_test", [("f", formula, [x, y])],
                              [rate, scaled, rate_of], constants)
        for name in ("rate", "scaled", "rate_of"):
            np.testing.assert_array_equal(getattr(shared, name)(point),
                                          getattr(plain, name)(point))
    assert any("shared_test" in m for m in made[0])
    assert [m.split("_")[2] for m in made[1]] == ["f"]  # only the new formula's module
    # a constant of the structure is compiled in: another value, another module
    before = loaded_kernels()
    kernel_module("shared_test", [("f", structures[1][0], [x, y])], [rate, scaled, rate_of],
                  {**structures[1][1], "USE_RATE": 1}, specialise=False,
                  structure=("USE_RATE",))
    assert [m.split("_")[2] for m in loaded_kernels() - before] == ["shared"]


def test_shared_glue_names_a_constant_it_reads_and_is_not_given(tmp_path, monkeypatch):
    monkeypatch.setenv("CVDRAKE_KERNEL_CACHE", str(tmp_path))
    x = Variable("x")
    with pytest.raises(ValueError,
                       match="GAINS, OFFSET, SCALE, USE_RATE, WEIGHTS.*constants lack"):
        kernel_module("shared_test", [("f", [x], [x])], [rate, scaled, rate_of], {},
                      specialise=False)


def test_a_function_without_machine_code_has_no_address_and_says_so():
    from cvdrake.first_class import address_of

    with pytest.raises(RuntimeError, match="no machine code of plain"):
        def plain(x):
            return x
        address_of(plain)


_CHAIN = """

def inner(z):
    return 2.0 * f(z)

def middle(z):
    out = np.empty(2)
    for k in range(2):
        out[k] = inner(z)[k] + z[k]
    return out

def outer(z):
    return middle(z) - inner(z)

module = kernel_module("chain", [("f", np.array([sin(x) * y, x + y]), [x, y])],
                       [inner, middle, outer], specialise=sys.argv[1] == "specialised")
point = np.array([0.3, -0.7])
values = [module.outer(point).tolist()]
outer_compiled = sorted(set(compiled))
values.append(module.middle(point).tolist())  # a callee called from Python as well
print(json.dumps({"values": values, "outer": outer_compiled}))
"""


@pytest.mark.parametrize("mode", ["specialised", "shared"])
@pytest.mark.slow
def test_glue_called_by_glue_compiles_into_its_callers_and_is_cached_with_them(tmp_path,
                                                                              mode):
    """A chain of glue functions: the callees compile as twins that numba turns into IR
    only (`cvdrake.callees`); the entry point and a callee called from Python give the
    plain answers; the next process loads the entry point from the cache, compiling
    nothing of it."""
    a, b = 0.3, -0.7
    f = np.array([np.sin(a) * b, a + b])
    expected = [(2.0 * f + [a, b] - 2.0 * f).tolist(), (2.0 * f + [a, b]).tolist()]
    first = _run_script(tmp_path, _CHAIN, mode)
    np.testing.assert_allclose(first["values"], expected, rtol=1e-15)
    assert {"outer", "middle__callee", "inner__callee"} <= set(first["outer"])
    assert not {"middle", "inner"} & set(first["outer"])  # compiled only as twins
    again = _run_script(tmp_path, _CHAIN, mode)
    assert again["values"] == first["values"]
    assert not {"outer", "middle__callee", "inner__callee"} & set(again["outer"])


def twice(z):
    return 2.0 * f(z)


def use_twice(z):
    return twice(z) + 1.0


def test_a_callee_twin_has_no_machine_code_of_its_own(tmp_path, monkeypatch):
    """Its callers hold its code; it would never run from Python (a null entry point)."""
    from cvdrake import callees

    monkeypatch.setenv("CVDRAKE_KERNEL_CACHE", str(tmp_path))
    if not callees.install():
        pytest.skip("this numba's code library is not the one cvdrake.callees knows")
    x = Variable("x")
    module = kernel_module("twin_test", [("f", [x * x], [x])], [twice, use_twice])
    assert module.use_twice(np.array([3.0]))[0] == 19.0
    twin = module.twice__callee
    (result,) = twin.overloads.values()
    assert result.library.get_pointer_to_function(result.fndesc.llvm_func_name) == 0
