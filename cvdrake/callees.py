"""Kernel functions that only other kernel functions call, compiled once, where they are
used (`cvdrake.kernels`).

numba compiles a jitted function called from another one in full (LLVM optimisation and
machine code) although its callers only link its IR in and optimise it again, with their
own, into theirs: along a chain of calls the innermost function is optimised and turned
into machine code once per level. A function whose name ends in `SUFFIX` is compiled here
to LLVM IR alone (the function passes run, nothing more): its callers optimise it and make
its machine code, once each, and it is never called from Python (it has no machine code of
its own; its entry point is null). It cannot be cached (numba caches machine code); its
callers' cached machine code holds it.

`install()` teaches numba this, once per process; where numba's code library is not the
one this was written for, it does nothing and such functions compile as every other.
"""

from __future__ import annotations

__all__ = ["SUFFIX", "install"]

SUFFIX = "__callee"
_INSTALLED = []


def install() -> bool:
    """Make numba compile functions named `*SUFFIX` to IR alone (module doc); whether it
    does in this process."""
    if _INSTALLED:
        return _INSTALLED[0]
    from numba.core import codegen

    library, engine = codegen.JITCodeLibrary, codegen.JITCPUCodegen
    needed = [(library, "finalize"), (library, "get_pointer_to_function"),
              (library, "_ensure_finalized"), (library, "_optimize_final_module"),
              (library, "_finalize_final_module"), (library, "_finalize_dynamic_globals"),
              (library, "_verify_declare_only_symbols"), (engine, "set_env")]
    if not all(callable(getattr(cls, name, None)) for cls, name in needed):
        _INSTALLED.append(False)
        return False
    finalize, pointer, set_env = library.finalize, library.get_pointer_to_function, \
        engine.set_env

    def callee_finalize(self):
        if self.name.endswith(SUFFIX):
            # link its own callees in as numba does, then stop short of optimising the
            # module and of making machine code (its callers do both)
            self._optimize_final_module = _nothing
            self._finalize_final_module = lambda: _link_only(self)
        return finalize(self)

    def callee_pointer(self, name):
        if self.name.endswith(SUFFIX):
            self._ensure_finalized()
            return 0  # no machine code of its own: never called from Python
        return pointer(self, name)

    def callee_set_env(self, env_name, env):
        if SUFFIX not in env_name or self._engine.is_symbol_defined(env_name):
            set_env(self, env_name, env)  # (a callee's environment is in no module)

    library.finalize = callee_finalize
    library.get_pointer_to_function = callee_pointer
    engine.set_env = callee_set_env
    _INSTALLED.append(True)
    return True


def _nothing():
    pass


def _link_only(library):
    library._finalize_dynamic_globals()
    library._verify_declare_only_symbols()
    library._finalized = True
