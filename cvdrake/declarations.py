"""The declaration of a configurable number or name, shared by the config grammar
(`cvdrake.diagrams.glossary`) and the parts that own their parameters (an attitude law's
table, `cvdrake.controllers.laws`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

__all__ = ["Key", "choice_values"]


@dataclass(frozen=True)
class Key:
    """A declared value: its `unit` ("" for none), `meaning`, what a value may be and, where
    its owner has one, its `default`.

    - `range`: inclusive (low, high) for a number or every entry of a list; for a matrix
      key, bounds on its eigenvalues;
    - `choices`: the allowed strings, or a function returning them (called when a value is
      checked, so that a vehicle or law registered later is accepted);
    - `matrix`: n for a gain or inertia given as a number, a diagonal or an n x n matrix.
    """

    unit: str
    meaning: str
    range: tuple | None = None
    choices: tuple | Callable | None = None
    matrix: int | None = None
    default: object = None


def choice_values(choices) -> tuple | None:
    """The allowed strings of a `choices` declaration: a list, or a function returning one
    (called now, so that a vehicle or law registered later is among them)."""
    if choices is None:
        return None
    return tuple(choices() if callable(choices) else choices)
