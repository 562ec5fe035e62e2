"""What every plant declares alike: its continuous state, its one input port and the output
port ``state`` that copies the state."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector_

__all__ = ["declare_state_ports"]


def declare_state_ports(system, T, x0, input_name: str, input_size: int) -> tuple:
    """Declare on `system` (a LeafSystem_[T]) the continuous state `x0`, the vector input
    port `input_name` (`input_size`) and the output port ``state`` (the state, copied);
    (input port, state port)."""
    x0 = np.asarray(x0, dtype=float)
    system.DeclareContinuousState(BasicVector_[T](x0))

    def copy_state(context, output):
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

    input_port = system.DeclareVectorInputPort(input_name, input_size)
    state_port = system.DeclareVectorOutputPort("state", len(x0), copy_state,
                                                prerequisites_of_calc={
                                                    system.all_state_ticket()})
    return input_port, state_port
