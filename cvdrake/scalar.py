"""Scalar-generic helpers shared by every system: float, AutoDiffXd and Expression.

The functions here never call `float()` on their arguments, so the same code runs on
numbers, on `AutoDiffXd` (derivatives) and on `symbolic.Expression` (formulas).
"""

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Formula, Variable

__all__ = [
    "is_symbolic",
    "value_of",
    "as_vector",
    "as_matrix3",
    "cross",
    "dot",
]


def is_symbolic(*xs) -> bool:
    """True if any element of the arguments is a symbolic `Expression` or `Variable`."""
    for x in xs:
        arr = np.asarray(x, dtype=object).ravel()
        for e in arr:
            if isinstance(e, (Expression, Variable, Formula)):
                return True
    return False


def value_of(x):
    """Numeric value of a float, AutoDiffXd or an array of them (float array out).

    Raises TypeError for symbolic input, which has no value.
    """
    arr = np.asarray(x, dtype=object)
    out = np.empty(arr.shape, dtype=float)
    for idx, e in np.ndenumerate(arr):
        if isinstance(e, AutoDiffXd):
            out[idx] = e.value()
        elif isinstance(e, (Expression, Variable)):
            raise TypeError("value_of: a symbolic expression has no numeric value")
        else:
            out[idx] = e
    return out if out.shape else out[()]


def as_vector(x, n: int, name: str):
    """`x` as a length-`n` 1-D array (dtype kept); ValueError naming `name` otherwise."""
    arr = np.asarray(x)
    if arr.dtype != object:
        arr = arr.astype(float)
    if arr.shape == (n,):
        return arr
    if arr.size == n and arr.ndim == 2 and 1 in arr.shape:
        return arr.reshape(n)
    raise ValueError(f"{name}: expected a vector of length {n}, got shape {arr.shape}")


def as_matrix3(x, name: str):
    """`x` as a 3x3 array (a 9-vector is read row-major); ValueError naming `name`."""
    arr = np.asarray(x)
    if arr.dtype != object:
        arr = arr.astype(float)
    if arr.shape == (3, 3):
        return arr
    if arr.shape == (9,):
        return arr.reshape(3, 3)
    raise ValueError(f"{name}: expected a 3x3 matrix, got shape {arr.shape}")


def cross(a, b):
    """Cross product of two 3-vectors, written out (faster than np.cross on small arrays)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def dot(a, b):
    """Dot product of two 3-vectors, written out."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
