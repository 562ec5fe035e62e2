"""Linearisation of closed loops by automatic differentiation, with the rotation matrices
of the state reduced to the tangent space of SO(3).

Two treatments of a loop:

* `linearize(system, context)`: the continuous-time Jacobians (Drake's `Linearize`, i.e.
  AutoDiffXd) of a loop without sampled parts, e.g. a controller evaluated continuously
  around the bare plant: the *continuous counterpart* of a sampled loop.
* `period_map(system, context, period)`: the Jacobian of the state after one `period`
  with respect to the state at its start, for loops with sample-and-hold parts and
  discrete controllers (a simulation on AutoDiffXd): the discrete map over one period.
  Its eigenvalues mu give continuous equivalents `log(mu) / period`.

SO(3) reduction: a rotation stored row-major as 9 entries at `offset` is perturbed as
`R exp(hat(delta))`, delta in body axes; the basis columns are vec(R hat(e_i)), i = 1..3,
and the reduced matrices are `E^+ A E` (E the basis, E^+ its left inverse). The six
directions normal to SO(3) (where the plants' restoring term acts) are removed; for a
vector field tangent to SO(3) this is exact.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractValue, InitializeAutoDiff
from pydrake.systems.analysis import Simulator_
from pydrake.systems.framework import InputPortSelection, OutputPortSelection
from pydrake.systems.primitives import FirstOrderTaylorApproximation, Linearize

from cvdrake.so3 import hat

__all__ = ["Linearization", "tangent_basis", "linearize", "period_map", "modes"]


@dataclass
class Linearization:
    """Reduced linear model `x' = A x + B u, y = C x + D u` (continuous time) or the
    period map `x+ = A x` (`period` set). `basis` (n_full, n) maps reduced coordinates
    to full-state perturbations; `names` labels the reduced coordinates."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    basis: np.ndarray
    names: list
    period: float | None = None
    extra: dict = field(default_factory=dict)

    @property
    def eigenvalues(self):
        """Continuous-time eigenvalues (for a period map: log(mu) / period)."""
        ev = np.linalg.eigvals(self.A) if self.A.size else np.zeros(0, complex)
        if self.period is not None:
            ev = np.log(ev.astype(complex)) / self.period
        return ev[np.lexsort((ev.imag, ev.real))]

    def modes(self):
        return modes(self.eigenvalues)


def modes(eigenvalues):
    """Per eigenvalue: (eigenvalue, damping ratio -Re/|lambda|, time constant -1/Re [s];
    inf for Re = 0)."""
    out = []
    for ev in eigenvalues:
        mag = abs(ev)
        damping = -ev.real / mag if mag > 0 else 1.0
        tau = -1.0 / ev.real if ev.real != 0 else float("inf")
        out.append((complex(ev), float(damping), float(tau)))
    return out


def tangent_basis(x, so3_offsets=(), names=None):
    """The basis E of the module doc for a state x with rotations at `so3_offsets`, and the
    names of the reduced coordinates."""
    x = np.asarray(x, float)
    n = len(x)
    names = list(names) if names is not None else [f"x{i}" for i in range(n)]
    cols, labels = [], []
    skip = set()
    for off in so3_offsets:
        skip.update(range(off, off + 9))
    i = 0
    while i < n:
        if i in so3_offsets:
            R = x[i:i + 9].reshape(3, 3)
            for k in range(3):
                col = np.zeros(n)
                col[i:i + 9] = (R @ hat(np.eye(3)[k])).reshape(9)
                cols.append(col)
                labels.append(f"delta{k + 1}@{names[i]}")
            i += 9
            continue
        if i not in skip:
            col = np.zeros(n)
            col[i] = 1.0
            cols.append(col)
            labels.append(names[i])
        i += 1
    return np.array(cols).T, labels


def _reduce(A, B, C, D, E):
    Einv = np.linalg.pinv(E)
    return Einv @ A @ E, Einv @ B, C @ E, D


def linearize(system, context, *, so3_offsets=(), names=None, input_port=None,
              output_port=None, equilibrium=True):
    """Continuous-time linearisation of `system` at `context` (module doc). With
    `equilibrium=False` the first-order Taylor model at a non-equilibrium point."""
    u_sel = InputPortSelection.kNoInput if input_port is None else input_port
    y_sel = OutputPortSelection.kNoOutput if output_port is None else output_port
    if equilibrium:
        lin = Linearize(system, context, u_sel, y_sel, equilibrium_check_tolerance=1e-6)
    else:
        lin = FirstOrderTaylorApproximation(system, context, u_sel, y_sel)
    x = context.get_continuous_state_vector().CopyToVector()
    E, labels = tangent_basis(x, so3_offsets, names)
    A, B, C, D = _reduce(lin.A(), lin.B(), lin.C(), lin.D(), E)
    return Linearization(A, B, C, D, E, labels)


def period_map(system, context, period, *, so3_offsets=(), names=None):
    """The discrete map over one `period` of a loop with continuous and discrete state
    (module doc), by simulating `system` on AutoDiffXd from `context`. The state is the
    continuous state followed by the discrete state groups."""
    ad = system.ToAutoDiffXd()
    ctx = ad.CreateDefaultContext()
    ctx.SetTimeStateAndParametersFrom(context)
    xc = context.get_continuous_state_vector().CopyToVector()
    groups = [context.get_discrete_state(i).CopyToVector()
              for i in range(context.num_discrete_state_groups())]
    x0 = np.concatenate([xc] + groups)
    n = len(x0)
    seeded = InitializeAutoDiff(x0).reshape(-1)
    ctx.SetContinuousState(seeded[:len(xc)])
    k = len(xc)
    for i, g in enumerate(groups):
        ctx.SetDiscreteState(i, seeded[k:k + len(g)])
        k += len(g)
    sim = Simulator_[AutoDiffXd](ad, ctx)
    sim.Initialize()
    sim.AdvanceTo(context.get_time() + period)
    end = sim.get_context()
    xs = [end.get_continuous_state_vector().CopyToVector()] + [
        end.get_discrete_state(i).CopyToVector() for i in range(len(groups))]
    x1 = np.concatenate(xs)
    Phi = np.array([e.derivatives() if e.derivatives().size else np.zeros(n)
                    for e in x1]).reshape(n, n)
    E, labels = tangent_basis(x0, so3_offsets, names)
    A = np.linalg.pinv(E) @ Phi @ E
    z = np.zeros((len(A), 0))
    return Linearization(A, z, np.zeros((0, len(A))), np.zeros((0, 0)), E, labels,
                         period=float(period),
                         extra={"drift": float(np.max(np.abs(ExtractValue(x1).reshape(-1)
                                                             - x0)))})
