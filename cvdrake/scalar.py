"""Scalar-generic helpers shared by every system: float, AutoDiffXd, Expression, Jet.

The functions here never call `float()` on their arguments, so the same code runs on
numbers, on `AutoDiffXd` (first derivatives), on `symbolic.Expression` (formulas) and on
`Jet` (exact second derivatives along one direction, see below). The elementary functions
`sin`, `cos`, `sqrt`, `atan2` dispatch to `pydrake.math` or to `Jet`.
"""


import numbers

import numpy as np
import pydrake.math as _dm
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Formula, Variable, if_then_else
from pydrake.symbolic import max as _sym_max, min as _sym_min

__all__ = [
    "Jet",
    "is_symbolic",
    "value_of",
    "as_vector",
    "as_matrix3",
    "checked_number",
    "cross",
    "dot",
    "sin",
    "cos",
    "sqrt",
    "atan2",
    "select",
    "clip",
    "value_part",
]


class Jet:
    """Truncated Taylor polynomial `x(s) = v + d1 s + d2 s^2 / 2` in one parameter s.

    Arithmetic on Jets propagates the value and the first two derivatives with respect to
    s exactly (forward-mode differentiation of order two). The coefficients may themselves
    be floats or AutoDiffXd, so a Jet computation inside an AutoDiffXd system still gives
    exact gradients. Used for second derivatives along a flow (the class C_R controller,
    reference generators), which Drake's first-order AutoDiffXd cannot give.
    """

    __slots__ = ("v", "d1", "d2")

    def __init__(self, v, d1=0.0, d2=0.0):
        self.v, self.d1, self.d2 = v, d1, d2

    @staticmethod
    def variable(v, d1=1.0):
        """The jet of the parameter itself at value `v` (first derivative `d1`, second 0)."""
        return Jet(v, d1, 0.0 * d1)

    def __repr__(self):
        return f"Jet({self.v!r}, {self.d1!r}, {self.d2!r})"

    def __add__(self, o):
        if isinstance(o, np.ndarray):
            return NotImplemented
        if isinstance(o, Jet):
            return Jet(self.v + o.v, self.d1 + o.d1, self.d2 + o.d2)
        return Jet(self.v + o, self.d1, self.d2)

    __radd__ = __add__

    def __neg__(self):
        return Jet(-self.v, -self.d1, -self.d2)

    def __sub__(self, o):
        if isinstance(o, np.ndarray):
            return NotImplemented
        if isinstance(o, Jet):
            return Jet(self.v - o.v, self.d1 - o.d1, self.d2 - o.d2)
        return Jet(self.v - o, self.d1, self.d2)

    def __rsub__(self, o):
        if isinstance(o, np.ndarray):
            return NotImplemented
        return Jet(o - self.v, -self.d1, -self.d2)

    def __mul__(self, o):
        if isinstance(o, np.ndarray):
            return NotImplemented
        if isinstance(o, Jet):
            return Jet(self.v * o.v, self.d1 * o.v + self.v * o.d1,
                       self.d2 * o.v + 2.0 * self.d1 * o.d1 + self.v * o.d2)
        return Jet(self.v * o, self.d1 * o, self.d2 * o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if isinstance(o, np.ndarray):
            return NotImplemented
        if not isinstance(o, Jet):
            return Jet(self.v / o, self.d1 / o, self.d2 / o)
        h0 = self.v / o.v
        h1 = (self.d1 - h0 * o.d1) / o.v
        h2 = (self.d2 - 2.0 * h1 * o.d1 - h0 * o.d2) / o.v
        return Jet(h0, h1, h2)

    def __rtruediv__(self, o):
        if isinstance(o, np.ndarray):
            return NotImplemented
        return Jet(o) / self

    def __pow__(self, n):
        if n == 2:
            return self * self
        if n == 3:
            return self * self * self
        raise ValueError("Jet supports only the powers 2 and 3")

    def _chain(self, f0, f1, f2):
        return Jet(f0, f1 * self.d1, f2 * self.d1 * self.d1 + f1 * self.d2)

    def sin(self):
        """sin of the jet (chain rule to second order)."""
        s, c = _dm.sin(self.v), _dm.cos(self.v)
        return self._chain(s, c, -s)

    def cos(self):
        """cos of the jet (chain rule to second order)."""
        s, c = _dm.sin(self.v), _dm.cos(self.v)
        return self._chain(c, -s, -c)

    def sqrt(self):
        """sqrt of the jet (chain rule to second order; the value must be positive)."""
        r = _dm.sqrt(self.v)
        return self._chain(r, 0.5 / r, -0.25 / (r * self.v))

    @staticmethod
    def atan2(y, x):
        """atan2(y, x) of two jets (or a jet and a number), to second order."""
        y = y if isinstance(y, Jet) else Jet(y, 0.0 * x.d1, 0.0 * x.d1)
        x = x if isinstance(x, Jet) else Jet(x, 0.0 * y.d1, 0.0 * y.d1)
        h0 = _dm.atan2(y.v, x.v)
        num, den = x.v * y.d1 - y.v * x.d1, x.v * x.v + y.v * y.v
        h1 = num / den
        dnum = x.v * y.d2 - y.v * x.d2
        dden = 2.0 * (x.v * x.d1 + y.v * y.d1)
        return Jet(h0, h1, (dnum * den - num * dden) / (den * den))


def sin(x):
    """sin of a jet, or of any scalar Drake's math takes (float, AutoDiffXd, Expression)."""
    return x.sin() if isinstance(x, Jet) else _dm.sin(x)


def cos(x):
    """cos of a jet, or of any scalar Drake's math takes (float, AutoDiffXd, Expression)."""
    return x.cos() if isinstance(x, Jet) else _dm.cos(x)


def sqrt(x):
    """sqrt of a jet, or of any scalar Drake's math takes (float, AutoDiffXd, Expression)."""
    return x.sqrt() if isinstance(x, Jet) else _dm.sqrt(x)


def atan2(y, x):
    """atan2 of jets, or of any scalars Drake's math takes (float, AutoDiffXd, Expression)."""
    if isinstance(y, Jet) or isinstance(x, Jet):
        return Jet.atan2(y, x)
    return _dm.atan2(y, x)


def select(condition, a, b):
    """`if_then_else(condition, a, b)` for Expressions, entry by entry for Jets (a
    symbolic `condition`, a Formula on values)."""
    if isinstance(a, Jet) or isinstance(b, Jet):
        a = a if isinstance(a, Jet) else Jet(a, 0.0 * a, 0.0 * a)
        b = b if isinstance(b, Jet) else Jet(b, 0.0 * b, 0.0 * b)
        return Jet(select(condition, a.v, b.v), select(condition, a.d1, b.d1),
                   select(condition, a.d2, b.d2))
    return if_then_else(condition, a, b)


def clip(x, low, high):
    """`x` limited to [low, high] (`min`/`max` for Expressions, comparisons otherwise: the
    derivatives of an AutoDiffXd pass where it is inside, vanish where it is clipped)."""
    if is_symbolic(x, low, high):
        return _sym_min(_sym_max(x, low), high)
    if x < low:
        return low + 0.0 * x
    if x > high:
        return high + 0.0 * x
    return x


def value_part(x):
    """The value of a Jet (recursively), `x` itself otherwise (any scalar type)."""
    while isinstance(x, Jet):
        x = x.v
    return x


def is_symbolic(*xs) -> bool:
    """True if any element of the arguments (or of a Jet's coefficients) is a symbolic
    `Expression`, `Variable` or `Formula`."""
    for x in xs:
        if isinstance(x, (float, int)) or (isinstance(x, np.ndarray) and x.dtype != object):
            continue
        if isinstance(x, Jet):
            if is_symbolic(x.v, x.d1, x.d2):
                return True
            continue
        arr = np.asarray(x, dtype=object).ravel()
        for e in arr:
            if isinstance(e, (Expression, Variable, Formula)):
                return True
            if isinstance(e, Jet) and is_symbolic(e):
                return True
    return False


def value_of(x):
    """Numeric value of a float, AutoDiffXd or an array of them (float array out).

    Raises TypeError for symbolic input, which has no value.
    """
    if isinstance(x, float):
        return x
    if isinstance(x, np.ndarray) and x.dtype != object:
        return x.astype(float)
    arr = np.asarray(x, dtype=object)
    out = np.empty(arr.shape, dtype=float)
    for idx, e in np.ndenumerate(arr):
        while isinstance(e, Jet):
            e = e.v
        if isinstance(e, AutoDiffXd):
            out[idx] = e.value()
        elif isinstance(e, (Expression, Variable)):
            raise TypeError("value_of: a symbolic expression has no numeric value")
        else:
            out[idx] = e
    return out if out.shape else out[()]


def _numeric_array(x, name: str, what: str):
    """`np.asarray(x)`, float unless it holds objects (AutoDiffXd, Expression, Jet);
    ValueError naming `name` for ragged input or entries that are not numbers."""
    try:
        arr = np.asarray(x)
        if arr.dtype != object:
            arr = arr.astype(float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {what} of numbers, got {type(x).__name__} "
                         f"{str(x)[:60]!r}") from None
    return arr


def checked_number(value, name: str, where: str, *, positive: bool = False,
                   why: str = "") -> float:
    """`value` as a float if it is a finite real number (>= 0, or > 0 with `positive`),
    else a one-line ValueError: "`where`: `name` must be ... (`why`), got ..."."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and \
        np.isfinite(value) and (value > 0 if positive else value >= 0)
    if not ok:
        kind = "a positive number" if positive else "a number >= 0"
        reason = f" ({why})" if why else ""
        raise ValueError(f"{where}: {name} must be {kind}{reason}, got {value!r}")
    return float(value)


def as_vector(x, n: int, name: str):
    """`x` as a length-`n` 1-D array (dtype kept); ValueError naming `name` otherwise."""
    arr = _numeric_array(x, name, f"a vector of length {n}")
    if arr.shape == (n,):
        return arr
    if arr.size == n and arr.ndim == 2 and 1 in arr.shape:
        return arr.reshape(n)
    raise ValueError(f"{name}: expected a vector of length {n}, got shape {arr.shape}")


def as_matrix3(x, name: str):
    """`x` as a 3x3 array (a 9-vector is read row-major); ValueError naming `name`."""
    arr = _numeric_array(x, name, "a 3x3 matrix")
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
