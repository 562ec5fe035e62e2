"""Linearisation of closed loops by automatic differentiation, with the rotation matrices
of the state reduced to the tangent space of SO(3).

Two treatments of a loop:

* `linearize(system, context)`: the continuous-time Jacobians (Drake's `Linearize`, i.e.
  AutoDiffXd) of a loop without sampled parts, e.g. a controller evaluated continuously
  around the bare plant: the *continuous counterpart* of a sampled loop.
* `period_map(system, context, period)`: the Jacobian of the state after one `period`
  with respect to the state at its start (and to an input held over it), for loops with
  sample-and-hold parts and discrete controllers (a simulation on AutoDiffXd): the
  discrete map over one period. Its eigenvalues mu give continuous equivalents
  `log(mu) / period`.

`Linearization.to_control()` gives either as a python-control `StateSpace` (discrete with
its `dt` for a period map).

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

__all__ = ["Linearization", "tangent_basis", "linearize", "period_map", "modes",
           "eigenvalue_sensitivity", "parameter_group", "discrete_state_offset", "full_state"]


@dataclass
class Linearization:
    """Reduced linear model `x' = A x + B u, y = C x + D u` (continuous time) or the
    period map `x+ = A x + B u` (`period` set; B empty without an input). `basis`
    (n_full, n) maps reduced coordinates to full-state perturbations; `names` labels the
    reduced coordinates."""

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
        """Per eigenvalue: (eigenvalue, damping ratio, time constant [s]), as `modes` gives."""
        return modes(self.eigenvalues)

    def to_control(self):
        """This model as a python-control `StateSpace`: continuous time, or discrete with
        `dt` = `period` for a period map (the optional extra "control": ImportError saying
        how to install it)."""
        try:
            import control
        except ImportError:
            raise ImportError("Linearization.to_control needs python-control: pip install "
                              "'cvdrake[control]'") from None
        dt = 0 if self.period is None else self.period
        return control.ss(self.A, self.B, self.C, self.D, dt)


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


def full_state(context):
    """The state a period map reads: the continuous state followed by the discrete state
    groups, one vector."""
    return np.concatenate([context.get_continuous_state_vector().CopyToVector()] + [
        context.get_discrete_state(i).CopyToVector()
        for i in range(context.num_discrete_state_groups())])


def _flow(ad, context, x0, period, parameter=None, held=None):
    """The state (AutoDiffXd) after `period` s of the AutoDiffXd twin `ad` from `context`'s
    time and parameters at the state `x0` (AutoDiffXd entries), with the numeric parameter
    entry `parameter` = (group, index, its AutoDiffXd value) set in it and the input
    `held` = (port index, its AutoDiffXd value) fixed over the period."""
    ctx = ad.CreateDefaultContext()
    ctx.SetTimeStateAndParametersFrom(context)
    if parameter is not None:
        group, index, value = parameter
        ctx.get_mutable_numeric_parameter(group).SetAtIndex(index, value)
    if held is not None:
        port, value = held
        ad.get_input_port(port).FixValue(ctx, value)
    k = context.get_continuous_state_vector().size()
    ctx.SetContinuousState(x0[:k])
    for i in range(context.num_discrete_state_groups()):
        n = context.get_discrete_state(i).size()
        ctx.SetDiscreteState(i, x0[k:k + n])
        k += n
    sim = Simulator_[AutoDiffXd](ad, ctx)
    sim.Initialize()
    sim.AdvanceTo(context.get_time() + period)
    return full_state(sim.get_context())


def period_map(system, context, period, *, so3_offsets=(), names=None, input_port=None):
    """The discrete map over one `period` of a loop with continuous and discrete state
    (module doc), by simulating `system` on AutoDiffXd from `context`. The state is the
    continuous state followed by the discrete state groups. With `input_port` (an input
    port of `system`, its value fixed in `context`) also `B`: the derivative of the state
    after the period with respect to that input held over it, `x+ = A x + B w`."""
    x0 = full_state(context)
    n = len(x0)
    w0 = np.zeros(0) if input_port is None else \
        np.asarray(input_port.Eval(context), float).reshape(-1)
    seeds = InitializeAutoDiff(np.concatenate([x0, w0])).reshape(-1)
    held = None if input_port is None else (input_port.get_index(), seeds[n:])
    x1 = _flow(system.ToAutoDiffXd(), context, seeds[:n], period, held=held)
    m = n + len(w0)
    jac = np.array([e.derivatives() if e.derivatives().size else np.zeros(m)
                    for e in x1]).reshape(n, m)
    E, labels = tangent_basis(x0, so3_offsets, names)
    E_plus = np.linalg.pinv(E)
    A = E_plus @ jac[:, :n] @ E
    B = E_plus @ jac[:, n:]
    return Linearization(A, B, np.zeros((0, len(A))), np.zeros((0, len(w0))), E, labels,
                         period=float(period),
                         extra={"drift": float(np.max(np.abs(ExtractValue(x1).reshape(-1)
                                                             - x0)))})


def _groups_before(diagram, system, groups_of, who: str) -> int:
    """How many groups (`groups_of(leaf)` each) the leaves of `diagram` before its
    subsystem `system` (at any depth) have: Drake numbers a root context's groups leaf by
    leaf in the order of the subsystems. ValueError naming `who` if `system` is not inside
    `diagram`."""
    from pydrake.systems.framework import Diagram

    count = 0

    def walk(parent):
        nonlocal count
        for child in parent.GetSystems():
            if child is system:
                return True
            if isinstance(child, Diagram):
                if walk(child):
                    return True
            else:
                count += groups_of(child)
        return False

    if not walk(diagram):
        raise ValueError(f"{who}: {system.get_name()!r} is not inside {diagram.get_name()!r}")
    return count


def parameter_group(diagram, system) -> int:
    """The number, among the numeric parameter groups of `diagram`'s root context, of the
    first group of its subsystem `system` (at any depth). ValueError if `system` is not
    inside `diagram`."""
    return _groups_before(diagram, system, lambda leaf: leaf.num_numeric_parameter_groups(),
                          "parameter_group")


def discrete_state_offset(diagram, context, system) -> int:
    """The index, in the state a period map reads (`context`'s continuous state, then its
    discrete groups), of the first discrete state entry of the leaf `system` of
    `diagram`. ValueError if `system` is not inside `diagram`."""
    group = _groups_before(diagram, system, lambda leaf: leaf.num_discrete_state_groups(),
                           "discrete_state_offset")
    return context.get_continuous_state().size() + sum(
        context.get_discrete_state(k).size() for k in range(group))


def eigenvalue_sensitivity(system, context, period, parameter, lin=None, *, count=2,
                           so3_offsets=(), step=1e-6):
    """(mu, dmu/dp): the `count` eigenvalues of the period map (`period_map`, or `lin` if
    given) of largest modulus below 1 - 1e-9 (a state that only keeps time sits at 1) and
    their derivatives with respect to the numeric parameter entry `parameter` = (group,
    index) of `context` (the root context's groups, in Drake's order; e.g. a body's mass):
    dmu = w^T (dA/dp) v / (w^T v) with v, w mu's right and left eigenvectors (for a
    repeated eigenvalue, the eigenvalues of that matrix on its eigenspace), and
    (dA/dp) v from AutoDiffXd in p alone along a central difference of the state in the
    direction E v (`step` relative to the state's scale): four simulations per eigenvalue,
    a second derivative that AutoDiffXd's first order cannot give in one pass."""
    group, index = parameter
    if lin is None:
        lin = period_map(system, context, period, so3_offsets=so3_offsets)
    A, E = lin.A, lin.basis
    mu, V = np.linalg.eig(A)
    order = [i for i in np.argsort(-np.abs(mu)) if abs(mu[i]) < 1.0 - 1e-9][:count]
    left_mu, W = np.linalg.eig(A.T)
    ad = system.ToAutoDiffXd()
    x0 = full_state(context)
    p = float(context.get_numeric_parameter(group).GetAtIndex(index))
    seeded = (group, index, AutoDiffXd(p, np.ones(1)))
    h = step * max(1.0, float(np.max(np.abs(x0))))
    E_plus = np.linalg.pinv(E)

    def dA_along(direction):  # (dA/dp) applied to a real reduced direction
        sides = []
        for sign in (1.0, -1.0):
            x = np.array([AutoDiffXd(v, np.zeros(1)) for v in x0 + sign * h * (E @ direction)])
            x1 = _flow(ad, context, x, period, seeded)
            sides.append(np.array([e.derivatives()[0] if e.derivatives().size else 0.0
                                   for e in x1]))
        return E_plus @ ((sides[0] - sides[1]) / (2.0 * h))

    values, rates, done = [], [], {}
    for i in order:
        # a repeated eigenvalue (a symmetry: two axes alike) has an eigenspace, not a
        # vector: its derivatives are the eigenvalues of (W^T V)^-1 W^T (dA/dp) V there
        tol = 1e-7 * max(1.0, abs(mu[i]))
        right = [j for j in range(len(mu)) if abs(mu[j] - mu[i]) < tol]
        key = right[0]
        if key not in done:
            left = [j for j in range(len(left_mu)) if abs(left_mu[j] - mu[i]) < tol]
            if len(left) != len(right):
                raise ValueError(f"eigenvalue_sensitivity: the eigenvalue {mu[i]:.6g} is "
                                 "defective (fewer eigenvectors than its multiplicity)")
            Vc, Wc = V[:, right], W[:, left]
            dAV = np.column_stack([dA_along(v.real) + 1j * dA_along(v.imag)
                                   if np.any(v.imag) else dA_along(v.real).astype(complex)
                                   for v in Vc.T])
            D = np.linalg.solve(Wc.T @ Vc, Wc.T @ dAV)
            done[key] = list(np.sort_complex(np.linalg.eigvals(D)))
        values.append(mu[i])
        rates.append(complex(done[key].pop(0)))
    return np.array(values), np.array(rates)
