"""The path-following law (`cvdrake.tfl.TFLController`) inside the fast engine's kernels.

`law_kernel(controller)` gives what a kernel module needs to compute the sampled law's
command without Python: the engine's generated formulas (`tfl_all`: chains, b, D), the
references as formulas of t (`references`), and the glue `tfl_command(t, z, gains)`, which
closes the linear loops as `TFLController.control` does (errors of a closed path's output
wrapped into half a period) and solves D w = v - b by pivoted elimination. The law's
guards stay the reference's own functions: a kernel returns det D and whether b is finite,
the caller checks them with `TransverseFeedbackLinearization.check_decoupling`.
"""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Expression, Variable

from cvdrake.kernels import glue_sources
from cvdrake.diagrams.fast import FastEngineUnavailable, _first_line

__all__ = ["law_kernel"]


# --- kernel glue: numba-compatible, compiled together with the generated formulas ---------
# Generated: tfl_all([x, coordinates]) -> [chains (TOTAL), b (M), D (M * M)];
# references([t]) -> per output r_j + 1 values (the reference, its derivatives).

def matmul(A, B):
    C = np.zeros((A.shape[0], B.shape[1]))
    for i in range(A.shape[0]):
        for j in range(B.shape[1]):
            acc = 0.0
            for k in range(A.shape[1]):
                acc += A[i, k] * B[k, j]
            C[i, j] = acc
    return C


def lu_solve(A, B):
    """(X, det A) with A X = B (Gaussian elimination, partial pivoting); det 0 where a pivot
    vanishes (X is then meaningless)."""
    n, k = A.shape[0], B.shape[1]
    M_ = A.copy()
    X = B.copy()
    det = 1.0
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(M_[r, c]) > abs(M_[p, c]):
                p = r
        if p != c:
            det = -det
            for j in range(n):
                tmp = M_[c, j]
                M_[c, j] = M_[p, j]
                M_[p, j] = tmp
            for j in range(k):
                tmp = X[c, j]
                X[c, j] = X[p, j]
                X[p, j] = tmp
        pivot = M_[c, c]
        det *= pivot
        if pivot == 0.0:
            return X, 0.0
        for r in range(c + 1, n):
            f = M_[r, c] / pivot
            for j in range(c, n):
                M_[r, j] -= f * M_[c, j]
            for j in range(k):
                X[r, j] -= f * X[c, j]
    for c in range(n - 1, -1, -1):
        for j in range(k):
            acc = X[c, j]
            for q in range(c + 1, n):
                acc -= M_[c, q] * X[q, j]
            X[c, j] = acc / M_[c, c]
    return X, det


def tfl_command(t, z, gains):
    """(w, chains, v, det D (NaN where D is not finite), whether b is finite) of the law
    at time t for z = (state, coordinates) and the gains (TOTAL, output after output)."""
    values = tfl_all(z)
    tt = np.empty(1)
    tt[0] = t
    refs = references(tt)
    v = np.empty(M)
    k, r0 = 0, 0
    for j in range(M):
        r = int(RELATIVE_DEGREE[j])
        acc = refs[r0 + r]
        for i in range(r):
            e = values[k + i] - refs[r0 + i]
            if i == 0 and OUTPUT_PERIODS[j] > 0.0:
                e = (e + 0.5 * OUTPUT_PERIODS[j]) % OUTPUT_PERIODS[j] - 0.5 * OUTPUT_PERIODS[j]
            acc -= gains[k + i] * e
        v[j] = acc
        k += r
        r0 += r + 1
    D = values[TOTAL + M:].copy().reshape((M, M))
    rhs = np.empty((M, 1))
    for j in range(M):
        rhs[j, 0] = v[j] - values[TOTAL + j]
    solution, det = lu_solve(D, rhs)
    if not np.all(np.isfinite(D)):
        det = np.nan
    b_finite = bool(np.all(np.isfinite(values[TOTAL:TOTAL + M])))
    return solution[:, 0].copy(), values[:TOTAL].copy(), v, det, b_finite


_GLUE_SOURCES = glue_sources((matmul, lu_solve, tfl_command))


def law_kernel(controller):
    """(functions, glue, constants, imports) for `cvdrake.kernels.kernel_module`: the law
    of the `TFLController` `controller` as the module doc says (`tfl_command`, with `matmul`
    and `lu_solve`); constants M, TOTAL, RELATIVE_DEGREE, OUTPUT_PERIODS; `tfl_all` imported
    from the engine's compiled kernel (`TransverseFeedbackLinearization.compile_kernel`), or
    its source in the glue where there is none. FastEngineUnavailable where a reference has
    no symbolic form."""
    tfl = controller.tfl
    t = Variable("t")
    refs = []
    for ref, r, output in zip(controller.references, tfl.relative_degree, tfl.outputs):
        try:
            values = np.zeros(r + 1, dtype=object) if ref is None else \
                np.asarray(ref(t), dtype=object)
            refs.extend(e if isinstance(e, Expression) else Expression(e) for e in values)
        except (TypeError, ValueError, RuntimeError) as err:
            raise FastEngineUnavailable(f"the reference of the output {output.name!r} has no "
                                        f"symbolic form ({_first_line(err)})") from None
    functions = [("references", np.array(refs, dtype=object), [t])]
    constants = {"M": len(tfl.relative_degree), "TOTAL": sum(tfl.relative_degree),
                 "RELATIVE_DEGREE": np.array(tfl.relative_degree, float),
                 "OUTPUT_PERIODS": np.array([per or 0.0 for per in controller.periods], float)}
    if tfl.kernel is not None:
        return functions, _GLUE_SOURCES, constants, {"tfl_all": tfl.kernel}
    return functions, _GLUE_SOURCES + (tfl.kernel_source,), constants, {}
