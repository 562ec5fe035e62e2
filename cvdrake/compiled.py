"""The compiled path: a Python system rebuilt as C++-evaluated `SymbolicVectorSystem`.

Every plant and smooth controller of the project also runs on `symbolic.Expression`. Its
symbolic form (time derivatives and outputs as formulas of time, state and inputs) is
handed to Drake's `SymbolicVectorSystem`, which evaluates in C++ with no Python callback.
The Python original stays the reference for analysis; tests check that both agree.
`compile_expressions` turns formulas into a plain Python function for float evaluation
(the path-following controllers derived symbolically use it).
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.symbolic import Expression, MakeVectorVariable, Variable
from pydrake.systems.framework import DiagramBuilder, PortDataType, System_
from pydrake.systems.primitives import Demultiplexer, Multiplexer, SymbolicVectorSystem

from cvdrake.kernels import function_source

__all__ = ["compile_system", "compile_expressions", "compile_batch", "function_from_source",
           "symbolic_form",
           "lift_numeric_parameters", "SymbolicForm"]


@dataclass(frozen=True)
class SymbolicForm:
    """A system's formulas: `time` (Variable), `state` (its state variables), `inputs`
    (one variable per input entry, ports in order, concatenated), `derivatives` (the
    continuous state's derivatives, or a discrete system's update) and `outputs` (port
    name -> formulas); `parameters` the variables that stand for the lifted attributes
    (their values in `parameter_values`, flattened in the order asked); `variables` is
    `[time, *state, *inputs, *parameters]`, the argument order of the generated code."""

    time: Variable
    state: np.ndarray
    inputs: np.ndarray
    derivatives: np.ndarray
    outputs: dict
    parameters: np.ndarray = field(default_factory=lambda: np.array([], dtype=object))
    parameter_values: np.ndarray = field(default_factory=lambda: np.array([]))

    @property
    def variables(self) -> list:
        """Every variable of the form, in the kernel's argument order: time, state, inputs,
        parameters."""
        return [self.time, *self.state, *self.inputs, *self.parameters]


def lift_numeric_parameters(context, *, zeros_fixed: bool = False) -> tuple:
    """(variables, their default values): every numeric parameter of the symbolic `context`
    (a Diagram's: those of all its systems, in Drake's order) replaced in it by a variable
    named "p<group>[<index>]". With `zeros_fixed` an entry that is 0 stays the constant 0:
    a term that is absent (an inertia's products about aligned axes, a drag of 0) is
    structure, not a value, which keeps formulas built from the parameters as small as
    the numeric ones (another zero pattern is another structure)."""
    names, values = [], []
    for group in range(context.num_numeric_parameter_groups()):
        value = [_constant(e) for e in context.get_numeric_parameter(group).CopyToVector()]
        entries = []
        for i, v in enumerate(value):
            if zeros_fixed and v == 0.0:
                entries.append(Expression(0.0))
                continue
            symbol = Variable(f"p{group}[{i}]")
            names.append(symbol)
            values.append(v)
            entries.append(Expression(symbol))
        context.get_mutable_numeric_parameter(group).SetFromVector(
            np.array(entries, dtype=object))
    return names, values


def symbolic_form(system, lift=(), *, parameters: bool = False) -> SymbolicForm:
    """The SymbolicForm of `system` (a System_[Expression] or one that converts with
    `ToSymbolic`); ValueError if it does not support Expression. Its `state` is the
    continuous state, or for a system with one discrete state group and a unique periodic
    discrete update, that group, and then `derivatives` holds the update's new values
    (`EvalUniquePeriodicDiscreteUpdate`).

    Numbers that stay variables in the formulas instead of being folded in, so that one
    generated function serves every value (`parameters`, their defaults in
    `parameter_values`, in this order): `lift`, names of numeric attributes of the system
    (arrays or numbers, e.g. a law's gains "K1", "K2"); then, with `parameters`, every
    numeric parameter of its Context (a Diagram's: those of all its systems, in Drake's
    order), named "p<group>[<index>]". Without `parameters` they are folded in at their
    defaults."""
    if not isinstance(system, System_[Expression]):
        try:
            system = system.ToSymbolic()
        except RuntimeError as err:
            raise ValueError(f"{system.get_name()!r} does not support symbolic Expression "
                             f"({err})") from None
    names, values = [], []
    for attribute in lift:
        value = np.asarray(getattr(system, attribute), dtype=float)
        symbols = np.array([Variable(f"{attribute}[{i}]") for i in range(value.size)],
                           dtype=object)
        setattr(system, attribute, symbols.reshape(value.shape) if value.shape else
                symbols[0])
        names.extend(symbols)
        values.extend(value.ravel())
    ctx = system.CreateDefaultContext()
    if parameters:
        symbols, defaults = lift_numeric_parameters(ctx)
        names.extend(symbols)
        values.extend(defaults)
    discrete = ctx.num_discrete_state_groups()
    if ctx.num_abstract_states() or discrete > 1 or (discrete and
                                                     ctx.num_continuous_states()):
        raise ValueError(f"{system.get_name()!r}: a symbolic form needs continuous state "
                         "only, or one discrete state group (found abstract state or more)")
    t = Variable("t")
    ctx.SetTime(t)
    n = ctx.get_discrete_state(0).size() if discrete else ctx.num_continuous_states()
    x = MakeVectorVariable(n, "x") if n else np.array([], dtype=object)
    if discrete:
        ctx.SetDiscreteState(0, x)
    elif n:
        ctx.SetContinuousState(x)
    inputs = []
    for i in range(system.num_input_ports()):
        port = system.get_input_port(i)
        u_i = MakeVectorVariable(port.size(), f"u{i}_")
        port.FixValue(ctx, u_i)
        inputs.append(u_i)
    u = np.concatenate(inputs) if inputs else np.array([], dtype=object)
    if discrete:
        f = system.EvalUniquePeriodicDiscreteUpdate(ctx).value()
    else:
        f = system.EvalTimeDerivatives(ctx).CopyToVector() if n else \
            np.array([], dtype=object)
    outputs = {system.get_output_port(j).get_name(): np.asarray(
        system.get_output_port(j).Eval(ctx), dtype=object)
        for j in range(system.num_output_ports())}
    return SymbolicForm(t, np.asarray(x, dtype=object), u, np.asarray(f, dtype=object),
                        outputs, np.array(names, dtype=object), np.array(values, dtype=float))


def compile_system(system, *, name=None):
    """Return a C++-evaluated system with the same ports (names, sizes, order) and state
    layout as `system`, which must be continuous-time and support Expression. (A stateless
    system is refused: Drake's `SymbolicVectorSystem` without state aborts the process when
    a Diagram around it computes its time derivatives.)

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
        raise ValueError("compile_system: only continuous-time systems can be compiled "
                         "(found discrete or abstract state)")
    if ctx.num_continuous_states() == 0:
        raise ValueError(f"compile_system: {label!r} has no state; Drake's "
                         "SymbolicVectorSystem needs one (evaluate a stateless system "
                         "directly, or through compile_expressions)")
    for port in [sym.get_input_port(i) for i in range(sym.num_input_ports())] + [
        sym.get_output_port(i) for i in range(sym.num_output_ports())
    ]:
        if port.get_data_type() != PortDataType.kVectorValued:
            raise ValueError(f"compile_system: port {port.get_name()!r} is not vector-valued")

    form = symbolic_form(sym)
    t, x, u, f = form.time, form.state, form.inputs, form.derivatives
    outputs = [form.outputs[sym.get_output_port(j).get_name()]
               for j in range(sym.num_output_ports())]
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


def _constant(e) -> float:
    """The number a default parameter entry (an Expression without variables) holds."""
    return float(e.Evaluate()) if isinstance(e, Expression) else float(e)


def _expression(e):
    return e if isinstance(e, Expression) else Expression(e)


def compile_expressions(expressions, variables, *, name="compiled"):
    """A plain Python function `fn(values) -> float ndarray` evaluating the symbolic
    `expressions` (any shape) at `values` of `variables` (same order), for floats.

    The formulas become straight-line Python code over `math` (`cvdrake.kernels`: every
    shared subexpression computed once), so a call costs a few microseconds per hundred
    operations, far less than `Expression.Evaluate`. Raises ValueError for a variable that
    is not in `variables` or an operation it cannot translate.
    """
    exprs = np.asarray(expressions, dtype=object)
    return function_from_source(function_source(name, exprs, variables, library="math"),
                                name, exprs.shape)


def compile_batch(expressions, variables, *, name="batch"):
    """`fn(values) -> (len(expressions), N)`: the flat `expressions` at N points at once,
    `values` (len(variables), N) a row per variable; numpy's functions, so a last digit
    can differ from `compile_expressions`' (which uses `math`'s)."""
    exprs = np.asarray(expressions, dtype=object).ravel()
    return function_from_source(function_source(name, exprs, variables, batch=True), name,
                                (len(exprs), -1))


def function_from_source(source, name, shape):
    """The plain Python function `fn(values) -> float ndarray of shape` defined as `name`
    in `source` (`cvdrake.kernels.function_source` output): what `compile_expressions`
    (and `compile_batch`) return, from a source kept earlier."""
    namespace = {"math": math, "np": np}
    exec(compile(source, f"<{name}>", "exec"), namespace)
    fn = namespace[name]

    def evaluate(values):
        return fn(np.asarray(values, dtype=float)).reshape(shape)

    evaluate.source = source
    return evaluate
