"""Generated functions as run-time data of compiled glue (`cvdrake.kernels.SharedGlue`).

`address_of(fn)`: an int naming the generated function `fn` (compiled with
`cvdrake.kernels.FORMULA_SIGNATURE`): the address of its machine code. `formula_at(a)`, in
glue: the function named by `a`, called like any other (numba's calling convention,
through the address; no Python in between). Without the JIT (`NUMBA_DISABLE_JIT=1`) the
int is a key of a table of the functions and `formula_at` looks it up.
"""

from __future__ import annotations

from numba.core import cgutils, config, types
from numba.extending import intrinsic

__all__ = ["address_of", "formula_at"]

_SIGNATURE = types.float64[::1](types.float64[::1])
_FUNCTION = types.FunctionType(_SIGNATURE)
_BY_KEY = {}  # without the JIT: key -> function


def address_of(fn) -> int:
    """The int `formula_at` turns back into the generated function `fn`."""
    if config.DISABLE_JIT:
        return _BY_KEY.setdefault(id(fn), (len(_BY_KEY) + 1, fn))[0]
    try:  # as numba finds a jitted function's address when it passes one as first-class
        result = fn.get_compile_result(_SIGNATURE)
        address = result.library.get_pointer_to_function(result.fndesc.llvm_func_name)
    except (AttributeError, KeyError, TypeError) as err:
        raise RuntimeError(f"no machine code of {getattr(fn, '__name__', fn)} for "
                           f"{_SIGNATURE} in this numba ({err})") from None
    if not address:
        raise RuntimeError(f"no machine code of {getattr(fn, '__name__', fn)} for "
                           f"{_SIGNATURE}")
    return address


if config.DISABLE_JIT:
    _FUNCTIONS = {}

    def formula_at(key):
        if not _FUNCTIONS or key not in _FUNCTIONS:
            _FUNCTIONS.update(_BY_KEY.values())
        return _FUNCTIONS[key]
else:
    @intrinsic
    def formula_at(typingctx, address):
        """The first-class function whose machine code is at `address` (int64)."""
        if not isinstance(address, types.Integer):
            return None

        def codegen(context, builder, signature, args):
            function = cgutils.create_struct_proxy(_FUNCTION)(context, builder)
            pointer = builder.inttoptr(args[0], cgutils.voidptr_t)
            function.jit_addr = pointer
            function.c_addr = cgutils.get_null_value(cgutils.voidptr_t)
            function.py_addr = cgutils.get_null_value(cgutils.voidptr_t)
            return function._getvalue()

        return _FUNCTION(address), codegen
