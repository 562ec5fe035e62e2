"""The registry of attitude laws of the class C_R: one `AttitudeLaw` per name.

A law is registered next to the code that defines it:

    register_law(AttitudeLaw("6.19", build=lambda *, J, K1, K2, error_function:
                             AlmostGlobalController(J=J, K1=K1, K2=K2),
                             summary="(6.19) as printed, f = log(R_d^T R)"))

`law_names()` lists them (registration order), `law_spec(name)` gives one,
`attitude_law(name, J=, K1=, K2=, error_function=)` builds the controller system (ports
``R``, ``Omega``, ``reference`` in; ``torque``, ``lyapunov``, ``attitude_error``, ``f``,
``f_dot`` out, see `cvdrake.controllers.attitude`), `unregister_law(name)` removes one.
Gains K1, K2: a positive number, a diagonal (3 numbers) or a symmetric positive definite
3x3 matrix (`gain_matrix`). Every module of the `cvdrake.controllers` package is imported
before the first look-up, so a law defined and registered in a new module of the package
needs no other edit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from cvdrake.registry import Registry

__all__ = ["AttitudeLaw", "register_law", "unregister_law", "law_names", "law_spec",
           "attitude_law", "evaluate_once"]


def evaluate_once(system, context, compute):
    """`compute(R (3 x 3), Omega, R_d, Omega_d, u_d)` at the inputs of an attitude law
    `system` (its ports ``R``, ``Omega``, ``reference``: `R_port`, `Omega_port`,
    `reference_port`); for float inputs kept in `system._memo`, so that all the outputs
    of one evaluation share it."""
    R = np.asarray(system.R_port.Eval(context)).reshape(3, 3)
    Omega = np.asarray(system.Omega_port.Eval(context))
    ref = np.asarray(system.reference_port.Eval(context))
    key = None
    if R.dtype != object:
        key = (R.tobytes(), Omega.tobytes(), ref.tobytes())
        if system._memo[0] == key:
            return system._memo[1]
    result = compute(R, Omega, ref[0:9].reshape(3, 3), ref[9:12], ref[12:15])
    if key is not None:
        system._memo = (key, result)
    return result


@dataclass(frozen=True)
class AttitudeLaw:
    """A registered law: `name`, `build(*, J, K1, K2, error_function)` returning the
    controller system, a one-line `summary`, and whether it uses `error_function` (the
    others ignore it)."""

    name: str
    build: Callable
    summary: str
    uses_error_function: bool = False

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"AttitudeLaw: name must be a non-empty string, got {self.name!r}")
        if not callable(self.build):
            raise ValueError(f"AttitudeLaw {self.name!r}: build must be callable")


_LAWS = Registry("attitude law", AttitudeLaw, "cvdrake.controllers")


def register_law(law: AttitudeLaw) -> AttitudeLaw:
    """Add `law` under its name; ValueError if the name is taken."""
    return _LAWS.register(law)


def unregister_law(name: str) -> None:
    """Remove the law `name`; ValueError if it is not registered."""
    _LAWS.unregister(name)


def law_names() -> tuple:
    """Names of the registered laws, in registration order."""
    return _LAWS.names()


def law_spec(name: str) -> AttitudeLaw:
    """The AttitudeLaw called `name`; ValueError listing the known ones otherwise."""
    return _LAWS.get(name)


def attitude_law(name: str, *, J, K1=9.0, K2=6.0, error_function="6.4.2"):
    """The controller system of law `name` for inertia `J` (3x3, its diagonal or a
    RigidBodyParams) with gains K1, K2 (numbers, diagonals or SPD 3x3 matrices) and, for
    the laws that use one, `error_function` (an example name such as "6.4.2", an
    ErrorFunction or fn(R, R_d))."""
    return law_spec(name).build(J=J, K1=K1, K2=K2, error_function=error_function)
