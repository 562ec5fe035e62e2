"""The compiled path: a Python system rebuilt as C++-evaluated `SymbolicVectorSystem`.

Every plant and smooth controller of the project also runs on `symbolic.Expression`. Its
symbolic form (time derivatives and outputs as formulas of time, state and inputs) is
handed to Drake's `SymbolicVectorSystem`, which evaluates in C++ with no Python callback.
The Python original stays the reference for analysis; tests check that both agree.
`compile_expressions` turns formulas into a plain Python function for float evaluation
(the path-following controllers derived symbolically use it).
"""

import math

import numpy as np
from pydrake.symbolic import Expression, ExpressionKind, MakeVectorVariable, Variable
from pydrake.systems.framework import DiagramBuilder, PortDataType
from pydrake.systems.primitives import Demultiplexer, Multiplexer, SymbolicVectorSystem

__all__ = ["compile_system", "compile_expressions"]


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


_UNARY = {
    ExpressionKind.Sin: "sin", ExpressionKind.Cos: "cos", ExpressionKind.Tan: "tan",
    ExpressionKind.Asin: "asin", ExpressionKind.Acos: "acos", ExpressionKind.Atan: "atan",
    ExpressionKind.Sinh: "sinh", ExpressionKind.Cosh: "cosh", ExpressionKind.Tanh: "tanh",
    ExpressionKind.Exp: "exp", ExpressionKind.Log: "log", ExpressionKind.Sqrt: "sqrt",
    ExpressionKind.Abs: "fabs", ExpressionKind.Ceil: "ceil", ExpressionKind.Floor: "floor",
}
_BINARY = {ExpressionKind.Div: "({} / {})", ExpressionKind.Pow: "pow({}, {})",
           ExpressionKind.Atan2: "atan2({}, {})", ExpressionKind.Min: "min({}, {})",
           ExpressionKind.Max: "max({}, {})"}


def compile_expressions(expressions, variables, *, name="compiled"):
    """A plain Python function `fn(values) -> float ndarray` evaluating the symbolic
    `expressions` (any shape) at `values` of `variables` (same order), for floats.

    The expression trees are turned into straight-line Python code over `math` with common
    subexpressions shared (hash-consing on the tree), so a call costs a few microseconds
    per hundred operations, far less than `Expression.Evaluate`. Raises ValueError for a
    variable that is not in `variables` or an operation it cannot translate.
    """
    exprs = np.asarray(expressions, dtype=object)
    index = {v.get_id(): k for k, v in enumerate(variables)}
    lines, memo = [], {}

    def emit(code):
        if code not in memo:
            memo[code] = f"t{len(memo)}"
            lines.append(f"    {memo[code]} = {code}")
        return memo[code]

    def visit(e):
        if not isinstance(e, Expression):
            return repr(float(e))
        kind = e.get_kind()
        _, args = e.Unapply()
        if kind == ExpressionKind.Constant:
            return repr(float(args[0]))
        if kind == ExpressionKind.Var:
            k = index.get(args[0].get_id())
            if k is None:
                raise ValueError(f"compile_expressions: variable {args[0]} is not among the "
                                 f"inputs {', '.join(str(v) for v in variables)}")
            return f"x[{k}]"
        if kind in (ExpressionKind.Add, ExpressionKind.Mul):
            op = " + " if kind == ExpressionKind.Add else " * "
            return emit("(" + op.join(visit(a) for a in args) + ")")
        if kind in _UNARY:
            return emit(f"{_UNARY[kind]}({visit(args[0])})")
        if kind in _BINARY:
            return emit(_BINARY[kind].format(visit(args[0]), visit(args[1])))
        raise ValueError(f"compile_expressions: cannot translate {kind.name} ({e})")

    outputs = [visit(e) for e in exprs.ravel()]
    source = (f"def {name}(x):\n" + "\n".join(lines)
              + f"\n    return array([{', '.join(outputs)}], dtype=float)\n")
    namespace = {k: getattr(math, k) for k in set(_UNARY.values()) | {"pow", "atan2"}}
    namespace["array"] = np.array
    exec(compile(source, f"<{name}>", "exec"), namespace)
    fn, shape = namespace[name], exprs.shape

    def evaluate(values):
        return fn(np.asarray(values, dtype=float).tolist()).reshape(shape)

    evaluate.source = source
    return evaluate
