"""Small signal blocks whose outputs depend on their inputs only.

Drake's stateless primitives (Multiplexer, Gain, Adder, ...) declare their outputs as
depending on time too, so a Python system fed by them is re-evaluated at every integrator
stage even when its inputs hold still between samples. `Concatenate` passes a held command
on without that dependency, so the system it feeds computes once per sample;
`ConstantSignal` is a constant without it.
"""

import sys

import numpy as np
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

__all__ = ["Concatenate", "Concatenate_", "ConstantSignal", "ConstantSignal_"]


@TemplateSystem.define("Concatenate_", scope=sys.modules[__name__])
def Concatenate_(T):
    class Impl(LeafSystem_[T]):
        """Input ports ``u0``, ``u1``, ... of the given sizes; output port ``y``: their
        concatenation, recomputed only when an input changes."""

        def _construct(self, sizes, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.sizes = [int(n) for n in sizes]
            if not self.sizes or min(self.sizes) <= 0:
                raise ValueError(f"Concatenate: sizes must be positive, got {sizes!r}")
            for i, n in enumerate(self.sizes):
                self.DeclareVectorInputPort(f"u{i}", n)
            self.DeclareVectorOutputPort("y", sum(self.sizes), self._calc,
                                         prerequisites_of_calc={self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.sizes, converter=converter)

        def _calc(self, context, output):
            output.SetFromVector(np.concatenate(
                [self.get_input_port(i).Eval(context) for i in range(len(self.sizes))]))

    return Impl


Concatenate = Concatenate_[None]


@TemplateSystem.define("ConstantSignal_", scope=sys.modules[__name__])
def ConstantSignal_(T):
    class Impl(LeafSystem_[T]):
        """Output port ``y``: a constant vector that never needs recomputing (unlike Drake's
        ConstantVectorSource, whose output is declared time dependent)."""

        def _construct(self, value, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.value = np.asarray(value, dtype=float).reshape(-1)
            self.DeclareVectorOutputPort("y", self.value.size, self._calc,
                                         prerequisites_of_calc={self.nothing_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.value, converter=converter)

        def _calc(self, context, output):
            output.SetFromVector(self.value)

    return Impl


ConstantSignal = ConstantSignal_[None]
