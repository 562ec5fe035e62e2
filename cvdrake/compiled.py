"""The compiled path: a Python system rebuilt as C++-evaluated `SymbolicVectorSystem`.

Every plant and smooth controller of the project also runs on `symbolic.Expression`. Its
symbolic form (time derivatives and outputs as formulas of time, state and inputs) is
handed to Drake's `SymbolicVectorSystem`, which evaluates in C++ with no Python callback.
The Python original stays the reference for analysis; tests check that both agree.
"""

import numpy as np
from pydrake.symbolic import Expression, MakeVectorVariable, Variable
from pydrake.systems.framework import DiagramBuilder, PortDataType
from pydrake.systems.primitives import Demultiplexer, Multiplexer, SymbolicVectorSystem

__all__ = ["compile_system"]


def compile_system(system, *, name=None):
    """Return a C++-evaluated system with the same ports (names, sizes, order) and state
    layout as `system`, which must be continuous-time or stateless and support Expression.

    Parameters are frozen at their default values. The compiled system's default state is
    zero (Drake's `SymbolicVectorSystem` has no other), so set the initial state explicitly.
    The result is a Diagram around one `SymbolicVectorSystem` (with a Multiplexer and a
    Demultiplexer where the original has several input or output ports).
    """
    label = name or f"{system.get_name() or type(system).__name__.split('_')[0]} (compiled)"
    try:
        sym = system.ToSymbolic()
    except RuntimeError as err:
        raise ValueError(f"compile_system: {system.get_name()!r} does not support "
                         f"symbolic Expression ({err})") from None
    ctx = sym.CreateDefaultContext()
    if ctx.num_discrete_state_groups() or ctx.num_abstract_states():
        raise ValueError("compile_system: only continuous-time or stateless systems can be "
                         "compiled (found discrete or abstract state)")
    for port in [sym.get_input_port(i) for i in range(sym.num_input_ports())] + [
        sym.get_output_port(i) for i in range(sym.num_output_ports())
    ]:
        if port.get_data_type() != PortDataType.kVectorValued:
            raise ValueError(f"compile_system: port {port.get_name()!r} is not vector-valued")

    t = Variable("t")
    ctx.SetTime(t)
    n = ctx.num_continuous_states()
    x = MakeVectorVariable(n, "x") if n else np.array([], dtype=object)
    if n:
        ctx.SetContinuousState(x)
    inputs = []
    for i in range(sym.num_input_ports()):
        port = sym.get_input_port(i)
        u_i = MakeVectorVariable(port.size(), f"u{i}_")
        port.FixValue(ctx, u_i)
        inputs.append(u_i)
    u = np.concatenate(inputs) if inputs else np.array([], dtype=object)
    f = sym.EvalTimeDerivatives(ctx).CopyToVector() if n else np.array([], dtype=object)
    outputs = [sym.get_output_port(j).Eval(ctx) for j in range(sym.num_output_ports())]
    y = np.concatenate(outputs) if outputs else np.array([], dtype=object)
    core = SymbolicVectorSystem(
        time=t,
        state=x,
        input=u,
        dynamics=np.array([_expression(e) for e in f]),
        output=np.array([_expression(e) for e in y]),
    )
    in_sizes = [sym.get_input_port(i).size() for i in range(sym.num_input_ports())]
    out_sizes = [sym.get_output_port(j).size() for j in range(sym.num_output_ports())]

    builder = DiagramBuilder()
    builder.AddNamedSystem("symbolic", core)
    if len(in_sizes) == 1:
        builder.ExportInput(core.get_input_port(), sym.get_input_port(0).get_name())
    elif len(in_sizes) > 1:
        mux = builder.AddNamedSystem("inputs", Multiplexer(in_sizes))
        builder.Connect(mux.get_output_port(0), core.get_input_port())
        for i in range(len(in_sizes)):
            builder.ExportInput(mux.get_input_port(i), sym.get_input_port(i).get_name())
    if len(out_sizes) == 1:
        builder.ExportOutput(core.get_output_port(), sym.get_output_port(0).get_name())
    elif len(out_sizes) > 1:
        demux = builder.AddNamedSystem("outputs", Demultiplexer(out_sizes))
        builder.Connect(core.get_output_port(), demux.get_input_port(0))
        for j in range(len(out_sizes)):
            builder.ExportOutput(demux.get_output_port(j), sym.get_output_port(j).get_name())
    diagram = builder.Build()
    diagram.set_name(label)
    return diagram


def _expression(e):
    return e if isinstance(e, Expression) else Expression(e)
