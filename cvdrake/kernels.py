"""Straight-line code from symbolic formulas, and numba kernels built from it.

The scalar-generic systems of the project evaluate on `pydrake.symbolic.Expression`; their
formulas are the one source of truth. This module turns them into code:

* `function_source(name, expressions, variables)`: the source of `def name(x)` returning
  the formulas at `x` (a float array ordered like `variables`) as a flat float array,
  over `math`, with every shared subexpression computed once;
* `kernel_module(name, functions, glue=(), constants={}, imports={})`: a module holding
  those functions and the Python functions `glue` (their own source, which calls the
  generated ones by name), every one compiled by `numba.njit`. Each module is written to
  the kernel cache (`kernel_cache_dir()`) under a name made from a hash of its source, so
  numba's on-disk cache of the compiled machine code is found again by the next process
  and a changed formula never meets a stale kernel; each generated function sits in a
  module of its own, so kernels that share a formula share its compiled code. With
  `NUMBA_DISABLE_JIT=1` the same modules run as plain Python (slowly). The cache is
  bounded (`CVDRAKE_KERNEL_CACHE_MB`, default 1024): a process that adds to it first
  removes the modules used least recently beyond the bound (`prune_cache`), never one used
  in the last hour;
* `kernel_module(..., specialise=False)`: shared glue (`SharedGlue`, `BoundGlue`), one
  compiled module per kernel family rather than per structure: the glue takes the
  generated functions (all of one signature, `FORMULA_SIGNATURE`, as the addresses of
  their machine code: `cvdrake.first_class`) and the constants as arguments, so a
  structure met for the first time compiles only its new formulas; the glue compiles
  while a helper process compiles those formulas.

A glue function that another one calls is compiled a second time under the name of its
callee twin (`cvdrake.callees`), to LLVM IR alone, and the glue calls the twin: numba then
optimises and makes machine code of a chain of calls once, in the entry point.

The walk is linear in the number of distinct nodes: pydrake shares nodes (a formula built
from Jets shares its subexpressions many times over, its tree can be 1e6 times its graph),
and a node met before is recognised by `EqualTo`, immediate for the same node.
"""

from __future__ import annotations

import ast
import builtins
import copy
import functools
import hashlib
import importlib.util
import inspect
import math
import os
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
from pydrake.symbolic import Expression, ExpressionKind, Formula, FormulaKind, Variable

from cvdrake import callees

__all__ = ["function_source", "kernel_module", "formula_module", "SharedGlue", "BoundGlue",
           "FORMULA_SIGNATURE", "kernel_cache_dir", "glue_sources",
           "first_calls", "warm_up", "loaded_kernels", "on_compile", "prune_cache",
           "cache_limit_bytes",
           "CACHE_LIMIT_MB", "ExpressionWriter"]

# the kinds as ints: comparing and hashing pybind's enums costs a microsecond each, and a
# formula's walk does it for every node
_E, _F = ExpressionKind, FormulaKind
_FUNCTIONS = {int(k): name for k, name in (
    (_E.Sin, "sin"), (_E.Cos, "cos"), (_E.Tan, "tan"), (_E.Asin, "arcsin"),
    (_E.Acos, "arccos"), (_E.Atan, "arctan"), (_E.Sinh, "sinh"), (_E.Cosh, "cosh"),
    (_E.Tanh, "tanh"), (_E.Exp, "exp"), (_E.Log, "log"), (_E.Sqrt, "sqrt"), (_E.Abs, "abs"),
    (_E.Ceil, "ceil"), (_E.Floor, "floor"))}
_MATH_NAMES = {"arcsin": "asin", "arccos": "acos", "arctan": "atan", "abs": "fabs"}
_BINARY = {int(_E.Div): "({} / {})", int(_E.Min): "min({}, {})", int(_E.Max): "max({}, {})"}
_CONSTANT, _VAR, _NAN, _ADD, _MUL, _POW, _ATAN2, _IF = (int(k) for k in (
    _E.Constant, _E.Var, _E.NaN, _E.Add, _E.Mul, _E.Pow, _E.Atan2, _E.IfThenElse))
_LEAVES = frozenset((_CONSTANT, _VAR, _NAN))
_COMPARE = {int(k): op for k, op in ((_F.Eq, "=="), (_F.Neq, "!="), (_F.Gt, ">"),
                                     (_F.Geq, ">="), (_F.Lt, "<"), (_F.Leq, "<="))}
_TRUE, _FALSE, _AND, _OR, _NOT = (int(k) for k in (_F.True_, _F.False_, _F.And, _F.Or,
                                                   _F.Not))


class ExpressionWriter:
    """Turns Expressions into assignments `t<k> = ...` over the inputs `x[i]` (the
    `variables`, in order), one line per distinct node, calling the functions of
    `library` ("np" or "math"). `value(e)` returns the name (or literal) holding e;
    `lines` the assignments so far."""

    def __init__(self, variables, library="np"):
        if library not in ("np", "math"):
            raise ValueError(f"kernel: library must be 'np' or 'math', got {library!r}")
        self.index = {v.get_id(): k for k, v in enumerate(variables)}
        self.variables = list(variables)
        self.library = library
        self.lines = []
        self._by_code = {}
        self._seen = {}

    def _emit(self, code):
        name = self._by_code.get(code)
        if name is None:
            name = f"t{len(self._by_code)}"
            self._by_code[code] = name
            self.lines.append(f"    {name} = {code}")
        return name

    def _function(self, name: str) -> str:
        if self.library == "math":
            name = _MATH_NAMES.get(name, name)
            return {"power": "math.pow", "arctan2": "math.atan2"}.get(name, f"math.{name}")
        return f"np.{name}"

    def value(self, e) -> str:
        """The Python text of expression `e` (a Variable, an Expression, a Formula or a
        number), its common subexpressions as named temporaries."""
        if isinstance(e, Variable):
            e = Expression(e)
        if not isinstance(e, (Expression, Formula)):
            return _number(e)
        kind = int(e.get_kind())
        _, args = e.Unapply()
        formula = isinstance(e, Formula)
        if not formula and kind in _LEAVES:  # named by what they hold: nothing to look up
            return self._expression(e, kind, args)
        # a node met before (pydrake shares them) is found by EqualTo, which is immediate
        # for the same node: the walk is linear in the number of distinct nodes
        key = (formula, kind, len(args), tuple(
            int(a.get_kind()) if isinstance(a, (Expression, Formula)) else -1 for a in args))
        bucket = self._seen.setdefault(key, [])
        for known, name in bucket:
            if known.EqualTo(e):
                return name
        if formula:
            name = self._formula(e, kind, args)
        else:
            name = self._expression(e, kind, args)
        bucket.append((e, name))
        return name

    def _expression(self, e, kind, args) -> str:
        if kind == _CONSTANT:
            return _number(args[0])
        if kind == _VAR:
            k = self.index.get(args[0].get_id())
            if k is None:
                raise ValueError(f"kernel: variable {args[0]} is not among the inputs "
                                 f"{', '.join(str(v) for v in self.variables)}")
            return f"x[{k}]"
        if kind == _NAN:
            return "math.nan"
        if kind == _ADD:
            return self._emit("(" + " + ".join(self.value(a) for a in args) + ")")
        if kind == _MUL:
            # Drake's product c * f1 * f2 ... (left to right): a c of 1 or -1 written
            # as no factor or a sign, the same numbers to the bit (a third less code to
            # compile in the large laws)
            factors = [self.value(a) for a in args]
            sign = ""
            if len(factors) > 1 and factors[0] in ("1.0", "-1.0"):
                sign = "-" if factors.pop(0) == "-1.0" else ""
            return self._emit("(" + sign + " * ".join(factors) + ")")
        if kind in _FUNCTIONS:
            return self._emit(f"{self._function(_FUNCTIONS[kind])}({self.value(args[0])})")
        if kind == _POW:
            return self._emit(f"{self._function('power')}({self.value(args[0])}, "
                              f"{self.value(args[1])})")
        if kind == _ATAN2:
            return self._emit(f"{self._function('arctan2')}({self.value(args[0])}, "
                              f"{self.value(args[1])})")
        if kind in _BINARY:
            return self._emit(_BINARY[kind].format(self.value(args[0]), self.value(args[1])))
        if kind == _IF:
            # both branches are computed (they share most of their terms); with numpy
            # scalars the one not taken may overflow or divide by zero harmlessly
            cond, then, other = (self.value(a) for a in args)
            return self._emit(f"({then} if {cond} else {other})")
        raise ValueError(f"kernel: cannot translate {e.get_kind().name} ({e})")

    def _formula(self, f, kind, args) -> str:
        if kind == _TRUE:
            return "True"
        if kind == _FALSE:
            return "False"
        if kind in _COMPARE:
            return self._emit(f"({self.value(args[0])} {_COMPARE[kind]} "
                              f"{self.value(args[1])})")
        if kind == _AND or kind == _OR:
            op = " and " if kind == _AND else " or "
            return self._emit("(" + op.join(self.value(a) for a in args) + ")")
        if kind == _NOT:
            return self._emit(f"(not {self.value(args[0])})")
        raise ValueError(f"kernel: cannot translate the formula {f.get_kind().name} ({f})")


def _number(value) -> str:
    v = float(value)
    if math.isfinite(v):
        return repr(v)
    return "math.nan" if math.isnan(v) else ("math.inf" if v > 0 else "(-math.inf)")


def function_source(name: str, expressions, variables, library: str = "np", *,
                    batch: bool = False) -> str:
    """Source of `def name(x)`: the `expressions` (any shape, flattened row-major) at the
    input `x` (a float64 array) ordered like `variables`, returned as a float64 array.
    `library`: "np" (numpy's functions: IEEE results where an untaken branch divides by
    zero or leaves a function's domain; numba compiles them to the same code) or "math"
    (faster in plain Python, for formulas that stay in their domain). `batch` (plain
    Python, "np"): `x` may hold a row of values per variable, the result a row per
    expression."""
    flat = np.asarray(expressions, dtype=object).ravel()
    writer = ExpressionWriter(variables, library)
    outputs = [writer.value(e) for e in flat]
    size = f"({len(outputs)},) + np.shape(x[0])" if batch else f"{len(outputs)}"
    body = writer.lines + [f"    out = np.empty({size})"]
    body += [f"    out[{k}] = {value}" for k, value in enumerate(outputs)]
    return f"def {name}(x):\n" + "\n".join(body) + "\n    return out\n"


def kernel_cache_dir() -> Path:
    """Where kernels and their compiled code live: `$CVDRAKE_KERNEL_CACHE`, else
    `$XDG_CACHE_HOME/cvdrake/kernels` (default `~/.cache/cvdrake/kernels`), else (no home,
    or not writable) a directory of this user's own in the system's temporary folder."""
    explicit = os.environ.get("CVDRAKE_KERNEL_CACHE")
    if explicit:
        path = Path(explicit)
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise OSError(f"CVDRAKE_KERNEL_CACHE={explicit}: {err.strerror}") from None
        if not os.access(path, os.W_OK):
            raise OSError(f"CVDRAKE_KERNEL_CACHE={explicit} is not writable")
        return path
    try:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        path = base / "cvdrake" / "kernels"
        path.mkdir(parents=True, exist_ok=True)
        if os.access(path, os.W_OK):
            return path
    except (OSError, RuntimeError):  # no home directory, or not writable
        pass
    # the kernels are code: only a directory this user owns and only this user can write
    path = Path(tempfile.gettempdir()) / f"cvdrake-kernels-{os.getuid()}"
    try:
        path.mkdir(mode=0o700, exist_ok=True)
        info = path.stat()
    except OSError as err:
        raise OSError(f"no writable directory for the kernel cache ({err}); set "
                      "CVDRAKE_KERNEL_CACHE") from None
    if info.st_uid != os.getuid() or info.st_mode & 0o022:
        raise OSError(f"{path} belongs to another user or others can write to it; set "
                      "CVDRAKE_KERNEL_CACHE")
    return path


CACHE_LIMIT_MB = 1024.0
"""Default bound of the kernel cache (`CVDRAKE_KERNEL_CACHE_MB` sets another): past it, the
kernels used least recently go (`prune_cache`), so the cache holds the structures in use."""
_IN_USE_S = 3600.0  # a kernel used this recently may be loading in another process: kept
_PRUNED = []  # whether this process has pruned its cache (once per process)


def cache_limit_bytes() -> float:
    """The kernel cache's bound in bytes (`CVDRAKE_KERNEL_CACHE_MB`, default
    CACHE_LIMIT_MB); ValueError naming the variable for a value that is not a number >= 0."""
    text = os.environ.get("CVDRAKE_KERNEL_CACHE_MB")
    if text is None:
        return CACHE_LIMIT_MB * 1e6
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"CVDRAKE_KERNEL_CACHE_MB must be a number of megabytes >= 0, got "
                         f"{text!r}")
    return value * 1e6


def prune_cache(directory: Path, limit: float, keep=frozenset(), now: float | None = None):
    """Remove the kernel modules of `directory` used least recently (each load touches the
    module's `.used` marker; its source keeps its time, which numba's cache checks) with
    their compiled code (`__pycache__/<module>.*`) until the cache is at most `limit`
    bytes, sparing the modules named in `keep` and those used in the last hour. Returns
    the names removed."""
    now = time.time() if now is None else now
    compiled = directory / "__pycache__"
    sizes = {}
    for path in directory.glob("cvdrake_kernel_*.py"):
        marker = path.with_suffix(".used")
        try:
            info = path.stat()
            used = marker.stat().st_mtime if marker.exists() else info.st_mtime
        except OSError:
            continue  # removed by another process meanwhile
        sizes[path.stem] = [used, info.st_size, [path, marker]]
    if compiled.is_dir():
        for path in compiled.iterdir():
            entry = sizes.get(path.name.split(".", 1)[0])
            if entry is not None:
                try:
                    entry[1] += path.stat().st_size
                except OSError:
                    continue
                entry[2].append(path)
    total = sum(size for _, size, _ in sizes.values())
    removed = []
    for name, (used, size, paths) in sorted(sizes.items(), key=lambda item: item[1][0]):
        if total <= limit:
            break
        if name in keep or now - used < _IN_USE_S:
            continue
        for path in paths:
            try:
                path.unlink()
            except OSError:  # gone already (another process pruned it, or no marker)
                pass
        total -= size
        removed.append(name)
    return removed


_HEADER = "import math\n\nimport numpy as np\nfrom numba import njit\n\n"
_LOADED = {}


def kernel_module(name: str, functions=(), glue=(), constants=None, imports=None, *,
                  specialise: bool = True, structure=()):
    """A module of numba-compiled functions (module doc).

    `functions`: (function name, expressions, variables) triples for `function_source`;
    `glue`: plain Python functions (numba-compatible, module-level, no closures) copied by
    source, or their sources from `glue_sources`, which may call the generated functions
    and each other by name; `constants`:
    name -> float, int or float array, module globals the functions read (frozen into the
    compiled code); `imports`: function name -> a module made by `kernel_module` that
    holds it, called from this one as compiled there (a large formula is compiled once,
    not once per module that calls it). Returns the imported module; the same source in
    the same process returns the same module.

    `specialise=False`: the glue is compiled once for every structure (`SharedGlue`): the
    generated functions and the constants are its arguments, not its globals, so another
    formula or another layout compiles only the formulas not met before; the constants
    named in `structure` stay globals (a branch they select is compiled only where it is
    taken: one module per combination of their values). Returns the glue bound to them
    (`BoundGlue`)."""
    if not specialise:
        return _bound_glue(name, functions, glue, constants or {}, imports or {},
                           tuple(structure))
    imports = dict(imports or {})
    for fname, module in imports.items():
        if _LOADED.get(module.__name__) is not module or not hasattr(module, fname):
            raise ValueError(f"kernel_module: {fname} must come from a module made by "
                             "kernel_module in this process")
    # each generated function in a module of its own, named by its source: a formula that
    # several kernels share (a vehicle's dynamics, say) is compiled once for all of them
    modules, _ = _formula_modules(functions)
    parts = [_HEADER]
    for fname, module in sorted({**imports, **modules}.items()):
        parts.append(f"from {module.__name__} import {fname}\n")
    for key, value in sorted((constants or {}).items()):
        parts.append(f"{key} = {_literal(value)}\n")
    parts.append(_glue_text(glue if all(isinstance(g, str) for g in glue)
                            else glue_sources(glue)))
    return _module(name, "".join(parts))


_JIT = "\n\n@njit(cache=True, nogil=True, error_model=\"numpy\")\n"
_CALLEE_JIT = "\n\n@njit(error_model=\"numpy\")\n"


def _glue_text(sources) -> str:
    """The module text of the glue `sources`, each function jitted; where numba takes
    `cvdrake.callees`, with a callee twin of each glue function another one calls
    (named with `callees.SUFFIX`, compiled where it is used), which the glue calls
    instead, the functions under their own names staying for calls from Python."""
    from numba.core import config

    if config.DISABLE_JIT or not callees.install():
        return "".join(_JIT + source + "\n" for source in sources)
    trees = [ast.parse(source) for source in sources]
    glue = {fn.name: fn for tree in trees for fn in tree.body
            if isinstance(fn, ast.FunctionDef)}
    called = set()
    for fn in glue.values():
        for call in _glue_calls(fn, glue):
            called.add(call.func.id)
            call.func.id += callees.SUFFIX
    twins = []
    for n in sorted(called):
        twin = copy.deepcopy(glue[n])
        twin.name = n + callees.SUFFIX
        twins.append(twin)
    return ("".join(_JIT + ast.unparse(tree) + "\n" for tree in trees)
            + "".join(_CALLEE_JIT + ast.unparse(twin) + "\n" for twin in twins))


_COMPILE_LISTENERS = []


def on_compile(listener):
    """Call `listener(module_name)` whenever this process is about to compile a kernel
    module whose machine code numba's cache does not hold (a structure met for the first
    time: seconds to a minute); returns the function that removes the listener."""
    _COMPILE_LISTENERS.append(listener)
    return lambda: _COMPILE_LISTENERS.remove(listener) if listener in _COMPILE_LISTENERS \
        else None


def _announce(module_names, cached=None):
    """Tell the listeners (`on_compile`) of the modules of `module_names` that numba's
    cache (its index files `cached`, default read now) holds no machine code of."""
    from numba.core import config

    if not _COMPILE_LISTENERS or config.DISABLE_JIT:
        return
    cached = _numba_indexes() if cached is None else cached
    for module_name in module_names:
        if module_name not in _ANNOUNCED and \
                not any(n.startswith(f"{module_name}.") for n in cached):
            _ANNOUNCED.add(module_name)
            for listener in list(_COMPILE_LISTENERS):
                listener(module_name)


_ANNOUNCED = set()  # the modules the listeners have been told of


def _module(name: str, source: str):
    """The module of `source`, written to the kernel cache under a name made from `name`
    and a hash of the source, and imported (once per process)."""
    module_name = _write_module(name, source)
    if module_name in _LOADED:
        return _LOADED[module_name]
    _announce([module_name])
    path = kernel_cache_dir() / f"{module_name}.py"
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except FileNotFoundError:  # pruned by another process just now: write it again
        write_atomically(path, source)
        spec.loader.exec_module(module)
    _LOADED[module_name] = module
    return module


def _write_module(name: str, source: str) -> str:
    """The module name of `source` (`_module`), its file written to the kernel cache
    where it is not there yet (not in this process: it was written then)."""
    module_name = _module_name(name, source)
    if module_name in _LOADED:
        return module_name
    directory = kernel_cache_dir()
    path = directory / f"{module_name}.py"
    try:
        path.with_suffix(".used").touch()  # first: a prune in another process spares it
    except OSError:
        pass  # a read-only cache still serves; it is only never pruned by use
    if _stored(path) != source:
        write_atomically(path, source)
        if not _PRUNED:  # the cache grew: bound it, once per process
            _PRUNED.append(True)
            prune_cache(directory, cache_limit_bytes(), keep=frozenset(_LOADED) | {module_name})
    return module_name


def _module_name(name: str, source: str) -> str:
    return f"cvdrake_kernel_{name}_{hashlib.sha256(source.encode()).hexdigest()[:16]}"


def _stored(path: Path) -> str | None:
    """The source stored at `path`, None if there is none."""
    try:
        return path.read_text()
    except FileNotFoundError:
        return None


def loaded_kernels() -> frozenset:
    """The names of the kernel modules this process has made (each a source of its own:
    a name not seen before is code to compile, or to load from numba's cache)."""
    return frozenset(_LOADED)


def first_calls(call):
    """`call()`: a kernel's first calls, which compile it or load numba's cached machine
    code of it. Where an entry of that cache cannot be read (cut short or corrupted: numba
    fails in reading it), numba's cache of every kernel of this process is removed and
    `call()` runs once more, compiling them afresh."""
    try:
        return call()
    except Exception as err:  # noqa: BLE001 - only numba's cache reader's failures are retried
        if not _raised_by_numba_cache(err):
            raise
    # every kernel module imported, loaded or not (one that failed in numba's cache reader)
    for module_name in [n for n in sys.modules if n.startswith("cvdrake_kernel_")]:
        for path in (kernel_cache_dir() / "__pycache__").glob(f"{module_name}.*.nb[ic]"):
            try:
                path.unlink()
            except FileNotFoundError:
                pass
    return call()


def warm_up(module, calls):
    """Compile (or load from the cache) the entry points of the kernel `module` by their
    first calls (`first_calls`): `calls`, (function name, arguments) pairs with the
    simulation's argument types, so a run's simulation time holds no compilation. Give
    every entry point its state with the same flags (read-only, as a Context hands it):
    the functions they share are then compiled once, for one signature."""

    if isinstance(module, BoundGlue):  # the glue first: a helper may compile formulas
        module.compile(calls)

    def run():
        with np.errstate(all="ignore"):
            for name, args in calls:
                getattr(module, name)(*args)

    first_calls(run)


def _raised_by_numba_cache(err: BaseException) -> bool:
    tb = err.__traceback__
    while tb is not None:
        name = tb.tb_frame.f_code.co_filename.replace(os.sep, "/")
        if name.endswith("numba/core/caching.py"):
            return True
        tb = tb.tb_next
    return False


def write_atomically(path: Path, text: str):
    """Write `text` to `path` through a temporary file in the same directory, so a reader
    never sees a half-written file; the temporary file is removed if anything fails."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


FORMULA_SIGNATURE = "float64[::1](float64[::1])"
"""The one signature of every generated function (a float vector in, a float vector out),
compiled eagerly, so that shared glue calls any of them through its address."""
_SHARED_JIT = f"\n\n@njit({FORMULA_SIGNATURE!r}, cache=True, error_model=\"numpy\")\n"
_ARGS = ("I_", "X_")  # the shared glue's leading arguments: ints, floats


class SharedGlue:
    """Glue sources rewritten to take what they would read as globals as arguments: each
    function gains the leading arguments (I_, X_) and passes them on to the other glue
    functions; on entry it binds each generated function it calls by name to
    formula_at(I_[k]) (its machine code's address, `cvdrake.first_class`), each constant
    it reads to I_[k] (ints and flags), X_[k] (floats) or X_[I_[k]:I_[k + 1]] (float
    arrays, after the floats; reshaped to I_[k + 2], ... where they have more than one
    dimension: `arrays`, name -> number of dimensions). `formulas`, `ints`, `floats` and
    `arrays` name the slots in that order; the constants in `structure` stay globals.
    The rewritten source depends only on the glue, on which constants are floats and
    arrays and on the structure's, so every other structure of a kernel family shares
    its compiled code."""

    def __init__(self, sources, floats=frozenset(), arrays=None, structure=()):
        arrays = arrays or {}
        trees = [ast.parse(source) for source in sources]
        glue = {node.name for tree in trees for node in tree.body
                if isinstance(node, ast.FunctionDef)}
        known = set(dir(builtins)) | glue | {"np", "math"} | set(structure)
        called, read = set(), set()
        for tree in trees:
            for fn in tree.body:
                local = _locals(fn)
                for node in ast.walk(fn):
                    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                        if node.func.id not in known and node.func.id not in local:
                            called.add(node.func.id)
                    elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load):
                        if node.id not in known and node.id not in local:
                            read.add(node.id)
        self.formulas = tuple(sorted(called))
        read -= called
        self.arrays = tuple(sorted(read & set(arrays)))
        self.floats = tuple(sorted(read & set(floats) - set(arrays)))
        self.ints = tuple(sorted(read - set(floats) - set(arrays)))
        nf = len(self.formulas)
        slots = {**{n: ast.Call(ast.Name("formula_at", ast.Load()), [_slot("I_", k)], [])
                    for k, n in enumerate(self.formulas)},
                 **{n: _slot("I_", nf + k) for k, n in enumerate(self.ints)},
                 **{n: _slot("X_", k) for k, n in enumerate(self.floats)}}
        at = nf + len(self.ints)
        self.ndim = {n: int(arrays[n]) for n in self.arrays}
        for n in self.arrays:  # its bounds in X_ and its shape are I_ after the ints
            slot = ast.Subscript(ast.Name("X_", ast.Load()), ast.Slice(
                _slot("I_", at), _slot("I_", at + 1)), ast.Load())
            if self.ndim[n] != 1:
                slot = ast.Call(ast.Attribute(slot, "reshape", ast.Load()), [ast.Tuple(
                    [_slot("I_", at + 2 + d) for d in range(self.ndim[n])], ast.Load())], [])
            slots[n] = slot
            at += 2 + (self.ndim[n] if self.ndim[n] != 1 else 0)
        for tree in trees:
            for fn in tree.body:
                local = _locals(fn)
                for call in _glue_calls(fn, glue):  # passing (I_, X_) on
                    call.args[:0] = [ast.Name(a, ast.Load()) for a in _ARGS]
                # each slot it reads bound once, on entry (not an item read at every use)
                used = sorted({node.id for node in ast.walk(fn) if isinstance(node, ast.Name)
                               and node.id in slots and node.id not in local})
                first = 1 if ast.get_docstring(fn) is not None else 0
                fn.body[first:first] = [ast.Assign([ast.Name(n, ast.Store())], slots[n])
                                        for n in used]
                fn.args.args[:0] = [ast.arg(a) for a in _ARGS]
                ast.fix_missing_locations(fn)
        self.sources = tuple(ast.unparse(tree) + "\n" for tree in trees)
        self.glue = tuple(sorted(glue))

    def arguments(self, formulas: dict, constants: dict):
        """(I_, X_) for the generated functions `formulas` (`addresses`) and the
        `constants` (name -> number or float array)."""
        missing = [n for n in self.ints + self.floats + self.arrays if n not in constants]
        if missing:
            raise ValueError(f"kernel_module: the glue reads {', '.join(missing)}, which "
                             "the constants lack")
        ints = self.addresses(formulas) + [int(constants[n]) for n in self.ints]
        floats = [float(constants[n]) for n in self.floats]
        for n in self.arrays:
            values = np.asarray(constants[n], dtype=float)
            if values.ndim != self.ndim[n]:
                raise ValueError(f"kernel_module: the constant {n} has {values.ndim} "
                                 f"dimensions, the glue was made for {self.ndim[n]}")
            ints += [len(floats), len(floats) + values.size]
            ints += list(values.shape) if values.ndim != 1 else []
            floats += values.ravel().tolist()
        return np.array(ints, dtype=np.int64), np.array(floats)

    def addresses(self, formulas: dict) -> list:
        """The formula slots of I_: the address of each generated function in `formulas`
        (name -> function of `FORMULA_SIGNATURE`); a slot the structure has no function
        for gets one that is never called."""
        from cvdrake.first_class import address_of

        return [address_of(formulas[n] if n in formulas else _absent_formula())
                for n in self.formulas]


def _slot(name: str, k: int):
    return ast.Subscript(ast.Name(name, ast.Load()), ast.Constant(k), ast.Load())


def _locals(fn) -> set:
    """The names a glue function binds itself: its arguments and what it assigns."""
    names = {a.arg for a in fn.args.args}
    for node in ast.walk(fn):
        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
    return names


def _glue_calls(fn, glue) -> list:
    """The calls in the glue function `fn` of the glue functions named in `glue` (not of
    a name it binds itself)."""
    local = _locals(fn)
    return [node for node in ast.walk(fn) if isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name) and node.func.id in glue
            and node.func.id not in local]


class BoundGlue:
    """A shared glue module bound to one structure: each glue function under its name
    with the structure's (I_, X_) given, each generated function under its own (held
    here, so the machine code the addresses in I_ point to stays loaded).

    Where a helper process still compiles some of the generated functions (`pending`:
    it waits for them and returns the rest), `warm_up` compiles the glue meanwhile; the
    functions are bound on first use."""

    def __init__(self, module, shared: SharedGlue, arguments, formulas: dict, pending=None):
        self._module, self._shared, self._arguments = module, shared, arguments
        self._formulas, self._pending = dict(formulas), pending
        if pending is None:
            self._bind()

    def __getattr__(self, name):  # an attribute not bound yet: bind every one, once
        if name.startswith("_") or self.__dict__.get("_pending") is None:
            raise AttributeError(name)
        self._formulas.update(self._pending())
        self._pending = None
        self._arguments[0][:len(self._shared.formulas)] = self._shared.addresses(
            self._formulas)
        self._bind()
        return getattr(self, name)

    def _bind(self):
        for n in self._shared.glue:
            setattr(self, n, functools.partial(getattr(self._module, n), *self._arguments))
        for n, fn in self._formulas.items():
            setattr(self, n, fn)

    def compile(self, calls):
        """Compile (or load from numba's cache) the glue functions of `calls` ((name,
        arguments) pairs) for their argument types, without calling them."""
        from numba.core import config

        if config.DISABLE_JIT:
            return
        import numba

        for name, args in calls:
            dispatcher = getattr(self._module, name)
            signature = tuple(numba.typeof(a) for a in (*self._arguments, *args))
            first_calls(lambda: dispatcher.compile(signature))


def formula_module(name: str, source: str):
    """The module of the generated function `source` (`def f(x): ... return out`, numba
    ready), compiled now with `FORMULA_SIGNATURE`: shared glue takes it from `imports`."""
    return first_calls(lambda: _module(name, _HEADER + _SHARED_JIT + source))


def _absent_formula():
    """The function a structure without some generated function binds in its slot."""
    source = "def absent(x):\n    return np.empty(0)\n"
    return _module("f_absent", _HEADER + _SHARED_JIT + source).absent


@functools.lru_cache(maxsize=64)
def _shared_glue(sources, floats, arrays, structure):
    """(SharedGlue, its module text): made once per process for each glue and layout of
    constants (every build of a loop of one structure asks for the same)."""
    shared = SharedGlue(sources, floats, dict(arrays), structure)
    return shared, _glue_text(shared.sources)


def _bound_glue(name, functions, glue, constants, imports, structure):
    from numba.core import config

    for fname, module in imports.items():
        fn = getattr(module, fname, None) if _LOADED.get(module.__name__) is module else None
        if fn is None or not (config.DISABLE_JIT or len(getattr(fn, "signatures", ())) == 1
                              and not fn._can_compile):
            raise ValueError(f"kernel_module: shared glue imports {fname} only from a module "
                             "made by formula_module in this process")
    import warnings

    # numba's first-class functions (`cvdrake.first_class`) work as documented; it calls
    # them experimental at every compile
    warnings.filterwarnings("ignore", "First-class function type feature is experimental")
    sources = glue if all(isinstance(g, str) for g in glue) else glue_sources(glue)
    floats = {n for n, v in constants.items() if isinstance(v, (float, np.floating))}
    arrays = {n: np.ndim(v) for n, v in constants.items()
              if not isinstance(v, (bool, int, float, np.integer, np.floating))}
    for v in constants.values():
        _literal(v)  # finite
    missing = [n for n in structure if n not in constants]
    if missing:
        raise ValueError(f"kernel_module: the structure names {', '.join(missing)}, which "
                         "the constants lack")
    shared, text = _shared_glue(tuple(sources), frozenset(floats),
                                tuple(sorted(arrays.items())), tuple(structure))
    fixed = "".join(f"{n} = {_literal(constants[n])}\n" for n in sorted(structure))
    source = _HEADER + "from cvdrake.first_class import formula_at\n" + fixed + text
    glue_name = _module_name(name, source)
    # glue to compile: a helper compiles the formulas meanwhile (`BoundGlue`)
    compile_glue = glue_name not in _LOADED and not any(
        n.startswith(f"{glue_name}.") for n in _numba_indexes())
    module = _module(name, source)
    modules, pending = _formula_modules(functions, defer=compile_glue)

    def functions_of(modules):
        return {fname: getattr(m, fname) for fname, m in modules.items()}

    formulas = functions_of({**imports, **modules})
    arguments = shared.arguments(formulas, constants)
    return BoundGlue(module, shared, arguments, formulas,
                     None if pending is None else lambda: functions_of(pending()))


def _formula_modules(functions, defer: bool = False):
    """The modules of the generated functions `functions` ((name, expressions, variables)
    triples), each of its own (named by its source: a formula that several kernels share,
    a vehicle's dynamics say, is compiled once for all of them), compiled or loaded now
    (an explicit signature, `FORMULA_SIGNATURE`: at import). They share nothing, so where
    numba's cache holds none of several yet and the machine has a second core, a helper
    process compiles about half of them (by their source's length) into the same cache
    while this one compiles the rest, and this one then loads the helper's; a helper that
    fails or cannot start costs only the time of compiling them here.

    Returns (name -> module, None); with `defer` (this process has other code to compile
    meanwhile) the helper takes every one not cached and the second item waits for it
    and returns name -> module of those."""
    from numba.core import config

    pending = []
    for fname, expressions, variables in functions:
        source = _HEADER + _SHARED_JIT + function_source(fname, expressions, variables)
        pending.append((fname, source, _write_module(f"f_{fname}", source)))
    todo = [item for item in pending if item[2] not in _LOADED]
    if todo:
        cached = _numba_indexes()
        todo = [item for item in todo
                if not any(n.startswith(f"{item[2]}.{item[0]}-") for n in cached)]
        _announce([module_name for _, _, module_name in todo], cached)
    theirs, helper = [], None
    if len(todo) > (0 if defer else 1) and not config.DISABLE_JIT \
            and (os.cpu_count() or 1) > 1:
        # the longest first, each to the side with less so far
        todo.sort(key=lambda item: -len(item[1]))
        loads = [0, 0]
        for item in todo:
            side = 1 if defer or loads[0] > loads[1] else 0
            if side:
                theirs.append(item)
            loads[side] += len(item[1])
        helper = _start_helper([module_name for _, _, module_name in theirs])
        if helper is None:
            theirs = []

    def load(items):
        with np.errstate(all="ignore"):
            return {fname: first_calls(lambda: _module(f"f_{fname}", source))
                    for fname, source, _ in items}

    def finish():
        _finish(helper)
        return load(theirs)

    later = {fname for fname, _, _ in theirs}
    out = load([item for item in pending if item[0] not in later])
    if helper is None:
        return out, None
    if defer:
        return out, finish
    return {**out, **finish()}, None


def _numba_indexes() -> list:
    """The index files in numba's cache of the kernels (one listing: a glob per module
    scans the directory each time)."""
    try:
        return [n for n in os.listdir(kernel_cache_dir() / "__pycache__") if n.endswith(".nbi")]
    except FileNotFoundError:
        return []


# the helper: import (so compile) each module from the cache directory
_HELPER = """
import importlib, sys
sys.path.insert(0, sys.argv[1])
for module_name in sys.argv[2:]:
    importlib.import_module(module_name)
"""


def _start_helper(module_names):
    """A process importing (so compiling) the generated modules `module_names`
    (`_formula_modules`), or None where none starts."""
    import subprocess

    try:
        return subprocess.Popen([sys.executable, "-c", _HELPER,
                                 str(kernel_cache_dir()), *module_names],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None


_HELPER_TIMEOUT_S = 600.0


def _finish(helper):
    """Wait for the helper; one past `_HELPER_TIMEOUT_S` is killed."""
    import subprocess

    try:
        helper.wait(timeout=_HELPER_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        helper.kill()
        helper.wait()


def glue_sources(functions) -> tuple:
    """The source of each plain Python function in `functions` (module-level, no
    closures), without decorators: call it when their module is imported, so the kernels
    are built from the code that was imported even if the file changes later."""
    out = []
    for fn in functions:
        if fn.__code__.co_freevars:
            raise ValueError(f"kernel_module: {fn.__name__} is a closure; glue must be a "
                             f"module-level function")
        source = textwrap.dedent(inspect.getsource(fn))
        out.append("\n".join(line for line in source.splitlines()
                             if not line.startswith("@")))
    return tuple(out)


def _literal(value) -> str:
    if isinstance(value, (bool, int, np.integer)):
        return repr(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"kernel_module: constant {v} is not finite")
        return repr(v)
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError("kernel_module: constant arrays must be finite")
    return f"np.array({arr.tolist()!r})"
