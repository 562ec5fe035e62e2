"""The path-following law (`cvdrake.tfl_law.TFLController`) inside the fast engine's kernels.

`law_kernel(controller)` gives what a kernel module needs to compute the sampled law's
command without Python: the engine's generated formulas (`tfl_all`: chains, b, D), the
references as formulas of t (`references`), and the law's algorithm itself,
`cvdrake.sampled.tfl_command(t, z, gains)`, which `TFLController.control` runs too. The law's
guards stay the reference's own functions: a kernel returns det D and whether b is finite,
the caller checks them with `TransverseFeedbackLinearization.check_decoupling`.
"""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Expression, Variable

from cvdrake.sampled import SOURCES
from cvdrake.tfl_law import Reference
from cvdrake.diagrams.fast import FastEngineUnavailable, note_line

__all__ = ["law_kernel", "coordinate_kernel", "guard_constants", "kernel_guard",
           "guard_disagreement"]


# The law's algorithm is `cvdrake.sampled.tfl_command` (with `matmul`, `lu_solve`, `wrap`),
# the reference's own; its slots here: tfl_all([x, coordinates]) -> [chains (TOTAL), b (M),
# D (M * M)], generated; references([t, the references' numbers]) -> per output r_j + 1
# values, generated.
_GLUE_SOURCES = tuple(SOURCES[n] for n in ("matmul", "lu_solve", "wrap", "tfl_command"))


def coordinate_kernel(tfl):
    """The `CoordinateKernel` of the TFL engine `tfl`'s path coordinates
    (`TransverseFeedbackLinearization.coordinate_kernel`); FastEngineUnavailable where a
    coordinate has none (a closest point found numerically)."""
    coordinates = tfl.coordinate_kernel()
    if coordinates is None:
        raise FastEngineUnavailable("the path's coordinates have no kernel form (a "
                                    "closest point found numerically)")
    return coordinates


def law_kernel(controller):
    """(functions, glue, constants, imports) for `cvdrake.kernels.kernel_module`: the law
    of the `TFLController` `controller` as the module doc says (`tfl_command`, with `matmul`
    and `lu_solve`); constants M, TOTAL, RELATIVE_DEGREE, NCOMMAND (the
    size of its numbers, `controller.command_numbers`, data of the kernel); `tfl_all`
    imported from the engine's compiled kernel (`TransverseFeedbackLinearization.
    compile_kernel`), or its source in the glue where there is none.
    FastEngineUnavailable where a reference has no symbolic form."""
    tfl = controller.tfl
    t = Variable("t")
    refs, numbers = [], []
    for j, (ref, r, output) in enumerate(zip(controller.references, tfl.relative_degree,
                                             tfl.outputs)):
        try:
            if isinstance(ref, Reference):
                own = [Variable(f"reference{j + 1}_{k + 1}") for k in range(ref.numbers.size)]
                numbers += own
                values = np.asarray(ref.of(t, np.array(own, dtype=object)), dtype=object)
            else:
                values = np.zeros(r + 1, dtype=object) if ref is None else \
                    np.asarray(ref(t), dtype=object)
            refs.extend(e if isinstance(e, Expression) else Expression(e) for e in values)
        except (TypeError, ValueError, RuntimeError) as err:
            raise FastEngineUnavailable(f"the reference of the output {output.name!r} has no "
                                        f"symbolic form ({note_line(err)})") from None
    # the references' numbers: inputs of the formulas, after t (`tfl_command`'s numbers)
    functions = [("references", np.array(refs, dtype=object), [t, *numbers])]
    constants = {"M": len(tfl.relative_degree), "TOTAL": sum(tfl.relative_degree),
                 "RELATIVE_DEGREE": np.array(tfl.relative_degree, float),
                 "NCOMMAND": len(controller.command_numbers)}
    if tfl.kernel is not None:
        return functions, _GLUE_SOURCES, constants, {"tfl_all": tfl.kernel}
    return functions, _GLUE_SOURCES + (tfl.kernel_source,), constants, {}


def guard_constants(controller) -> dict:
    """The kernel's copy of a `TFLController`'s guard bounds (NG, GUARD_INDEX, GUARD_LO,
    GUARD_HI: the entries of the law's input and their ranges, checked before the law
    computes); none for a guard without `bounds` (checked in Python)."""
    bounds = sorted((getattr(controller.guard, "bounds", None) or {}).items())
    return {"NG": len(bounds),
            "GUARD_INDEX": np.array([i for i, _ in bounds] or [0], float),
            "GUARD_LO": np.array([lo for _, (lo, _) in bounds] or [0.0], float),
            "GUARD_HI": np.array([hi for _, (_, hi) in bounds] or [0.0], float)}


def kernel_guard(controller):
    """The guard whose bounds a kernel holds (`guard_constants`): the `TFLController`'s
    where it has `bounds`, else None (any other guard, or one set after the build, is
    checked in Python sample by sample)."""
    guard = controller.guard
    return guard if getattr(guard, "bounds", None) is not None else None


def guard_disagreement(t: float, law: str = "the law's") -> RuntimeError:
    """The error of a sample at t [s] that a kernel stopped and whose reference checks
    (`law`'s own) pass: the guard's bounds the kernel holds disagree with the guard."""
    return RuntimeError(f"the fast engine stopped the sample at t = {t:.6g} s that {law} own "
                        "checks pass: its guard's bounds disagree with the guard")
