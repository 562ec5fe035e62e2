"""The attitude loop at R = R_d: eigenvalues of the exact class-C_R law, (6.19) and (6.23)
against the roots of s^2 + k2 s + k1 of the designed error dynamics, per axis."""

from __future__ import annotations

import numpy as np

from cvdrake.analysis.linearize import linearize
from cvdrake.params import RigidBodyParams
from cvdrake.plants import RIGID_BODY_STATE_NAMES, rigid_body_state
from cvdrake.references import constant
from cvdrake.so3 import exp
from cvdrake.controllers import attitude_law
from cvdrake.diagrams.attitude import build_attitude_loop

__all__ = ["attitude_eigenvalues", "designed_roots"]


def designed_roots(K1, K2):
    """Roots of det(s^2 I + K2 s + K1) for diagonal gains, sorted like eigenvalues."""
    k1, k2 = np.broadcast_to(np.diag(np.atleast_2d(K1)) if np.ndim(K1) else K1, 3), \
        np.broadcast_to(np.diag(np.atleast_2d(K2)) if np.ndim(K2) else K2, 3)
    roots = np.concatenate([np.roots([1.0, b, a]) for a, b in zip(k1, k2)]).astype(complex)
    return roots[np.lexsort((roots.imag, roots.real))]


def attitude_eigenvalues(law, *, R_d=None, body=None, **parameters):
    """Eigenvalues of the continuous attitude loop of `law` (with its `parameters`, e.g. K1,
    K2; its defaults otherwise) around the bare rigid body at R = R_d, Omega = 0 (the
    attitude coordinates delta, Omega of the SO(3)-reduced linearisation; translation is
    decoupled from them and left out)."""
    body = RigidBodyParams() if body is None else body
    R_d = exp([0.3, -0.5, 0.8]) if R_d is None else np.asarray(R_d, float)
    ctrl = attitude_law(law, J=body.J, **parameters)
    loop = build_attitude_loop(ctrl, constant(R_d), vehicle=None, body=body)
    ctx = loop.diagram.CreateDefaultContext()
    loop.set_state(ctx, rigid_body_state(R=R_d))
    lin = linearize(loop.diagram, ctx, so3_offsets=(0,), names=RIGID_BODY_STATE_NAMES,
                    equilibrium=False)
    keep = [i for i, n in enumerate(lin.names) if n.startswith(("delta", "Omega"))]
    A = lin.A[np.ix_(keep, keep)]
    ev = np.linalg.eigvals(A)
    return ev[np.lexsort((ev.imag, ev.real))], A
