"""Path following by dynamic extension and transverse feedback linearisation (chapters 3-5).

The method, once for any control-affine plant `x' = f(x) + G(x) u`:

1. `ControlAffineForm.from_system(system)` reads f and G off a Drake system's symbolic form
   (refusing a system that is not affine in its input).
2. `DynamicExtension(chains, offsets)` puts chains of integrators in front of inputs
   (`u_i = offset_i + zeta_i1, zeta_i1' = zeta_i2, ..., zeta_ik' = w_i`); `extend(plant,
   ...)` wires it to a plant, giving the extended system with input w.
3. `TransverseFeedbackLinearization(form, output_map, outputs)` takes virtual outputs as
   formulas (for a path: `alpha = s o h` and the tangential function `pi`, see
   `cvdrake.paths.Path`), computes the Lie derivatives, the vector relative degree, the
   decoupling matrix D(x), the map T(x) to the chains (eta, xi) and the feedback
   `w = D^-1 (-L_f^r y + v)`, which turns every output into a chain of integrators
   `y_j^(r_j) = v_j`. The derivation is kept on disk (the relative degree and the
   generated code of its formulas, by the hash of what it starts from:
   `cvdrake.tfl_cache`): a rerun starts from it and derives the symbolic formulas only
   when they are asked for.
   Tangential functions without a closed form enter through
   coordinates z(y) (the closest-point parameter, the arc length) whose differentials are
   known: their rates `dz/dy . y'` extend the vector fields, so the derivation stays exact.
4. `cvdrake.tfl_law.TFLController` closes linear loops on the chains (`v_j = ref_j^(r_j) -
   sum_i k_ji (y_j^(i-1) - ref_j^(i-1))`, (3.12), (3.13)) as a Drake system, evaluated
   through code generated from the formulas (`cvdrake.compiled.compile_expressions`).

Where D is singular the controller stops the run with a one-line error naming the
condition (for the car: `v + x5 = 0`, the car stops) instead of dividing by zero.
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import dataclass, field

import numpy as np
from pydrake.symbolic import Expression, ExpressionKind, Jacobian, MakeVectorVariable, Variable
from pydrake.systems.framework import BasicVector_, DiagramBuilder, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from cvdrake.compiled import (compile_expressions, function_from_source,
                              lift_numeric_parameters)
from cvdrake.kernels import formula_module, function_source
from cvdrake.paths import CoordinateKernel, TangentialOutput
from cvdrake.signals import Concatenate
from cvdrake.tfl_cache import (
    DERIVATION_VERSION,
    GENERATOR,
    load_derivation,
    store_derivation,
)

__all__ = ["ControlAffineForm", "DynamicExtension", "DynamicExtension_", "extend",
           "VirtualOutput", "TransverseFeedbackLinearization", "NO_COORDINATES",
           "SINGULAR_TOLERANCE", "SINGULAR_RATIO"]


# the kernel glue of `coordinate_kernel`; NO_COORDINATES: the kernel form of no coordinates
NO_COORDINATES = CoordinateKernel(
    (), ("def tfl_coordinates(x, data):\n    return np.empty(0)\n",), {})
_PATH_COORDINATES = ("def tfl_coordinates(x, data):\n"
                     "    return path_coordinates(output_map(x), data)\n")

# D counts as singular at `at` where its smallest singular value is below this (in D's own
# units), and along a run where |det D| falls below SINGULAR_RATIO times |det D(at)| (its
# value at the design point, e.g. on the path at the nominal speed).
SINGULAR_TOLERANCE = 1e-9
SINGULAR_RATIO = 1e-4


def _expr(e):
    return e if isinstance(e, Expression) else Expression(e)


_CLEARLY_NONZERO = 1e-6  # a value no formula that vanishes takes at a probe point


def _is_zero(e):
    return _expr(e).Expand().EqualTo(Expression(0.0))


def _constant_factor(e, moving):
    """(c, y) with e = c y, c the product of the factors of `e` (a product) that hold none
    of the `moving` variables; (1, e) where there is none."""
    if e.get_kind() != ExpressionKind.Mul:
        return Expression(1.0), e
    ids = {v.get_id() for v in moving}
    constant, rest = Expression(1.0), Expression(1.0)
    for factor in e.Unapply()[1]:
        factor = _expr(factor)
        if any(v.get_id() in ids for v in factor.GetVariables()):
            rest = rest * factor
        else:
            constant = constant * factor
    return constant, rest


def _drop_zero(e, variables):
    """`e`, or the constant 0 where it vanishes identically but Drake's simplifier leaves
    it as a formula (e.g. `0 / cos(x)^2` from differentiating `tan`)."""
    e = _expr(e)
    if _is_zero(e):
        return Expression(0.0)
    fn = compile_expressions([e], list(variables), name="zero_test")
    rng = np.random.default_rng(1)
    if all(fn(rng.uniform(-1, 1, len(variables)))[0] == 0.0 for _ in range(5)):
        return Expression(0.0)
    return e


@dataclass
class ControlAffineForm:
    """x' = f(x, p) + G(x, p) u as formulas: `x` (n Variables), `f` (n), `G` (n, m); `p`
    the variables standing for the system's numeric parameters (none unless lifted) and
    `p_values` their values."""

    x: np.ndarray
    f: np.ndarray
    G: np.ndarray
    p: np.ndarray = field(default_factory=lambda: np.array([], dtype=object))
    p_values: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def from_system(cls, system, *, name="x", parameters: bool = False):
        """Read f and G from `system` (one vector input port, continuous state, supporting
        Expression), with state variables `x1..xn`; with `parameters` its non-zero numeric
        parameters (`cvdrake.compiled.lift_numeric_parameters`, zeros fixed: structure)
        stay variables `p`, so one derivation and one compiled law serve every value of
        them. ValueError if not input-affine."""
        if system.num_input_ports() != 1:
            raise ValueError(f"ControlAffineForm: {system.get_name()!r} must have exactly one "
                             f"input port, has {system.num_input_ports()}")
        try:
            sym = system.ToSymbolic()
        except RuntimeError as err:
            raise ValueError(f"ControlAffineForm: {system.get_name()!r} does not support "
                             f"symbolic Expression ({str(err).splitlines()[0]})") from None
        ctx = sym.CreateDefaultContext()
        n = ctx.num_continuous_states()
        if n == 0 or ctx.num_discrete_state_groups():
            raise ValueError("ControlAffineForm: the system needs continuous state only")
        p, p_values = lift_numeric_parameters(ctx, zeros_fixed=True) if parameters else \
            ([], [])
        p, p_values = np.array(p, dtype=object), np.array(p_values, float)
        x = np.array([Variable(f"{name}{k + 1}") for k in range(n)])
        m = sym.get_input_port(0).size()
        u = MakeVectorVariable(m, "u")
        ctx.SetContinuousState(x)
        sym.get_input_port(0).FixValue(ctx, u)
        xdot = np.array([_expr(e) for e in sym.EvalTimeDerivatives(ctx).CopyToVector()])
        f = np.array([e.Substitute({ui: 0.0 for ui in u}) for e in xdot])
        # dx'/du at u = 0 (the derivative may keep u in terms that vanish identically, such
        # as u 0 / J's determinant); affine: x' = f + G u at random states and inputs
        zero = {ui: 0.0 for ui in u}
        G = np.array([[_drop_zero(e.Substitute(zero), list(x) + list(p)) for e in row]
                      for row in Jacobian(xdot, u)])
        full = compile_expressions(xdot, list(x) + list(u) + list(p), name="xdot")
        fg = compile_expressions(np.concatenate([f, G.reshape(-1)]), list(x) + list(p),
                                 name="fg")
        rng = np.random.default_rng(0)
        for _ in range(5):
            xs, us = rng.uniform(-1, 1, n), rng.uniform(-2, 2, m)
            v = fg(np.concatenate([xs, p_values]))
            if not np.allclose(full(np.concatenate([xs, us, p_values])),
                               v[:n] + v[n:].reshape(n, m) @ us, rtol=1e-9, atol=1e-9):
                raise ValueError(f"ControlAffineForm: {system.get_name()!r} is not affine in "
                                 "its input")
        return cls(x, f, G, p, p_values)


# implements: (3.4) (4.12) -- chains of integrators before the inputs
@TemplateSystem.define("DynamicExtension_", scope=sys.modules[__name__])
def DynamicExtension_(T):
    class Impl(LeafSystem_[T]):
        """Chains of integrators in front of a plant's inputs (module doc, step 2).

        Input port ``w`` (m): the new inputs. Output ports ``u`` (m): the plant's inputs,
        `offset_i + zeta_i1` (or `offset_i + w_i` for a chain of length 0), and ``zeta``
        (sum of the chain lengths): the integrator states, chain after chain.
        Arguments: ``chains`` (length per input), ``offsets`` (per input, default 0; a
        numeric parameter, so a Context may set others).
        """

        def _construct(self, chains, offsets=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.chains = [int(k) for k in chains]
            if not self.chains or min(self.chains) < 0:
                raise ValueError(f"DynamicExtension: chain lengths must be >= 0, got {chains!r}")
            m = len(self.chains)
            self.offsets = np.zeros(m) if offsets is None else np.asarray(offsets, float)
            if self.offsets.shape != (m,):
                raise ValueError(f"DynamicExtension: need {m} offsets, got {offsets!r}")
            self._start = np.cumsum([0] + self.chains)[:-1]
            size = sum(self.chains)
            if size:
                self.DeclareContinuousState(BasicVector_[T](np.zeros(size)))
            self.DeclareVectorInputPort("w", m)
            self._offsets_index = self.DeclareNumericParameter(BasicVector_[T](self.offsets))
            feeds = {self.all_state_ticket(), self.all_parameters_ticket()}
            if 0 in self.chains:
                feeds.add(self.all_input_ports_ticket())
            self.DeclareVectorOutputPort("u", m, self._calc_u, prerequisites_of_calc=feeds)
            self.DeclareVectorOutputPort("zeta", max(size, 0), self._calc_zeta,
                                         prerequisites_of_calc={self.all_state_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.chains, other.offsets, converter=converter)

        def _zeta(self, context):
            if not sum(self.chains):
                return np.zeros(0)
            return context.get_continuous_state_vector().CopyToVector()

        def _calc_u(self, context, output):
            z = self._zeta(context)
            w = self.get_input_port(0).Eval(context) if 0 in self.chains else None
            offsets = context.get_numeric_parameter(self._offsets_index).CopyToVector()
            u = [offsets[i] + (z[self._start[i]] if k else w[i])
                 for i, k in enumerate(self.chains)]
            output.SetFromVector(np.array(u))

        def _calc_zeta(self, context, output):
            output.SetFromVector(self._zeta(context))

        def DoCalcTimeDerivatives(self, context, derivatives):
            z = self._zeta(context)
            w = self.get_input_port(0).Eval(context)
            dz = []
            for i, k in enumerate(self.chains):
                seg = z[self._start[i]:self._start[i] + k]
                dz.extend(list(seg[1:]) + ([w[i]] if k else []))
            derivatives.get_mutable_vector().SetFromVector(np.array(dz))

    return Impl


DynamicExtension = DynamicExtension_[None]


def extend(plant, chains, offsets=None, *, name=None):
    """The plant behind a `DynamicExtension`: a Diagram with input ``w``, output ``state``
    (plant state, then the integrator states) and the plant's other outputs unchanged.
    Its continuous state has the same order as ``state``."""
    builder = DiagramBuilder()
    p = builder.AddNamedSystem("plant", plant)
    ext = builder.AddNamedSystem("extension", DynamicExtension(chains, offsets))
    builder.Connect(ext.get_output_port(0), p.get_input_port(0))
    builder.ExportInput(ext.get_input_port(0), "w")
    n_p, n_z = plant.num_continuous_states(), sum(ext.chains)
    state_port = next(plant.get_output_port(i) for i in range(plant.num_output_ports())
                      if plant.get_output_port(i).size() == n_p)
    if n_z:
        cat = builder.AddNamedSystem("state", Concatenate([n_p, n_z]))
        builder.Connect(state_port, cat.get_input_port(0))
        builder.Connect(ext.GetOutputPort("zeta"), cat.get_input_port(1))
        builder.ExportOutput(cat.get_output_port(0), "state")
    else:
        builder.ExportOutput(state_port, "state")
    diagram = builder.Build()
    diagram.set_name(name or f"{plant.get_name() or 'plant'} (extended)")
    return diagram


@dataclass(frozen=True)
class VirtualOutput:
    """One virtual output: a `name` and its formula `expr` in the state and the symbols of
    `coordinates` (PathCoordinate, in order), or a `TangentialOutput`; `kernel`: the
    coordinates' CoordinateKernel, where they have one."""

    name: str
    expr: object
    coordinates: tuple = ()
    kernel: CoordinateKernel | None = None

    @classmethod
    def of(cls, name, value):
        """The output `name` from `value`: an expression, or a TangentialOutput with its
        coordinates and kernel."""
        if isinstance(value, TangentialOutput):
            return cls(name, value.expr, tuple(value.coordinates), value.kernel)
        return cls(name, value)


def _derived(attribute: str, doc: str) -> property:
    """A property whose value the derivation sets (`_derive`, run on first use)."""
    def get(self):
        self._derive()
        return getattr(self, attribute)
    return property(get, doc=doc)


class TransverseFeedbackLinearization:
    """Relative degree, decoupling matrix, T(x) and the linearising feedback of a
    control-affine `form` for virtual `outputs` (module doc, step 3).

    `output_map`: y = h(x), the formulas the path coordinates' gradients are written in
    (e.g. `form.x[:2]` for the car). `outputs`: VirtualOutput list (as many as inputs).
    `at`: a state where the relative degree is computed (on the path, away from the
    singular set); a Lie derivative counts as zero there if it vanishes identically or
    at `at` and 8 states around it. `singular_hint`: how the singular set reads for this
    plant (used in the error message). `numbers`: (variables, values) that the outputs'
    formulas are written in besides the state, e.g. a path's `number_variables` and
    `numbers`; like the model's parameters they stay variables of the formulas, whose
    values are data (`parameter_values`), so one derivation and one kernel serve every
    path of a kind.

    Attributes: `relative_degree` (per output), `D` (m, m) and `b` (m) formulas
    (`y_j^(r_j) = b_j + D_j w`), `chains` (per output the formulas y_j, L_f y_j, ...,
    L_f^(r_j - 1) y_j), `internal_dimension` (n - sum r: the dimension of the internal
    dynamics), `variables` (state then coordinate symbols), `formulas` (what `evaluate`
    computes, in `variables`: the chains flattened, then b, then D row-major),
    `kernel_source` (those formulas as the source of a numba-ready function `tfl_all(x)`),
    `kernel` (the module holding it compiled, after `compile_kernel`; else None).
    `D`, `b`, `chains` and `formulas` are derived on first use when the derivation came
    from disk.
    """

    def __init__(self, form: ControlAffineForm, output_map, outputs, *, at,
                 singular_hint="", max_order=None, numbers=None):
        self.form = form
        self.outputs = [o if isinstance(o, VirtualOutput) else VirtualOutput.of(*o)
                        for o in outputs]
        n, m = len(form.x), form.G.shape[1]
        if len(self.outputs) != m:
            raise ValueError(f"TransverseFeedbackLinearization: {len(self.outputs)} virtual "
                             f"outputs for {m} inputs; the decoupling matrix must be square")
        self.singular_hint = singular_hint
        h = np.array([_expr(e) for e in output_map])
        self._output_map = h
        self._h = compile_expressions(h, list(form.x), name="output_map")
        coords = []
        for o in self.outputs:
            for c in o.coordinates:
                if all(c.symbol.get_id() != k.symbol.get_id() for k in coords):
                    coords.append(c)
        self.coordinates = coords
        # the model's numeric parameters and the outputs' numbers last: the formulas take
        # their values as data
        own, own_values = ((), ()) if numbers is None else numbers
        if len(own) != len(own_values):
            raise ValueError(f"TransverseFeedbackLinearization: {len(own)} number variables "
                             f"for {len(own_values)} values")
        self.variables = list(form.x) + [c.symbol for c in coords] + list(form.p) + list(own)
        self.parameter_values = np.concatenate([np.asarray(form.p_values, float),
                                                np.asarray(own_values, float)])
        # vector fields on (x, z): z' = dz/dy . (dh/dx) x'
        dh = Jacobian(h, form.x)
        hf, hG = dh @ form.f, dh @ form.G
        F, Gz = list(form.f), [list(row) for row in form.G]
        for c in coords:
            grad = np.array([_expr(e) for e in c.gradient(h)])
            F.append(grad @ hf)
            Gz.append(list(grad @ hG))
        self.F = np.array([_expr(e) for e in F])
        self.GG = np.array([[_expr(e) for e in row] for row in Gz])
        at = np.asarray(at, float)
        if at.shape != (n,):
            raise ValueError(f"TransverseFeedbackLinearization: `at` must have {n} entries")
        probes = [at] + [at + 1e-2 * (1 + np.abs(at)) * np.random.default_rng(k).normal(size=n)
                         for k in range(8)]
        self._probe_values = [self.point(p) for p in probes]
        self._max_order = max_order or n + len(coords)
        self._derived = False
        # the derivation's results, kept on disk by the formulas it starts from (module doc)
        key = self._cache_key(h)
        record = load_derivation(key)
        if record is not None:
            try:
                self._use(record, n, m)
            except (TypeError, ValueError, SyntaxError, IndexError, KeyError):
                record = None  # a damaged record: derived again below, and replaced
        if record is None:
            self._derive()
            flat = self.formulas
            record = {"relative_degree": list(self.relative_degree),
                      "python": function_source("tfl", flat, self.variables, library="math"),
                      "kernel": function_source("tfl_all", flat, self.variables)}
            self._use(record, n, m)
            store_derivation(key, record)
        self.internal_dimension = n - sum(self.relative_degree)
        if self.internal_dimension < 0:
            raise ValueError("TransverseFeedbackLinearization: relative degrees sum to more "
                             f"than the state dimension {n}")
        smallest = np.linalg.svd(self.decoupling_matrix(at), compute_uv=False).min()
        if not smallest > SINGULAR_TOLERANCE:
            raise ValueError(f"the decoupling matrix is singular at `at` (smallest singular "
                             f"value {smallest:.3g})"
                             + (f"; singular where {singular_hint}" if singular_hint else ""))
        self.det_scale = abs(float(np.linalg.det(self.decoupling_matrix(at))))

    def _use(self, record, n, m):
        """Take the relative degree and the evaluators from a derivation record."""
        relative_degree = [int(r) for r in record["relative_degree"]]
        if len(relative_degree) != m or not all(1 <= r <= n + len(self.coordinates)
                                                for r in relative_degree):
            raise ValueError("a derivation record with another shape")
        total = sum(relative_degree)
        fn = function_from_source(record["python"], "tfl", (total + m + m * m,))
        fn(self._probe_values[0])  # the right number of inputs and outputs
        self.relative_degree, self._all, self._sizes = relative_degree, fn, (total, m)
        self.kernel_source = str(record["kernel"])
        self.kernel = None  # the compiled module, once `compile_kernel` made it

    def _cache_key(self, h):
        """The derivation's key: the formulas it starts from, not the numbers of the point
        `at` (nor the model's parameters, which are variables): a new design point or body
        reuses it. A relative degree that would differ at the new `at` shows as a singular
        D there, which the constructor refuses."""
        text = json.dumps({
            "version": DERIVATION_VERSION, "generator": GENERATOR,
            "F": [str(e) for e in self.F], "G": [[str(e) for e in row] for row in self.GG],
            "h": [str(e) for e in h], "outputs": [str(_expr(o.expr)) for o in self.outputs],
            "variables": [v.get_name() for v in self.variables],
            "max_order": self._max_order})
        return hashlib.sha256(text.encode()).hexdigest()[:24]

    # implements: (3.9) -- b and D of y^(r) = b + D w
    def _derive(self):
        """The Lie derivatives up to the relative degree: `chains`, `D`, `b`, `formulas`
        (symbolic; done at construction, or on first use when the derivation was on disk)."""
        if self._derived:
            return
        relative_degree, chains, D, b = [], [], [], []
        moving = self.variables[:len(self.F)]
        for o in self.outputs:
            # a factor constant in time (a path's radius as a variable, say) is kept out of
            # the derivatives: L_f^k (c y) = c L_f^k y, far smaller formulas than the
            # product rule's once c is a variable
            scale, L = _constant_factor(_expr(o.expr), moving)
            chain = []
            for order in range(1, self._max_order + 1):
                chain.append(scale * L)
                grad = Jacobian(np.array([L]), moving)[0]
                row = grad @ self.GG
                if not self._vanishes(row, self._probe_values):
                    relative_degree.append(order)
                    D.append(scale * row)
                    b.append(scale * (grad @ self.F))
                    break
                L = grad @ self.F
            else:
                raise ValueError(f"virtual output {o.name!r}: no input appears in its first "
                                 f"{self._max_order} derivatives (no relative degree at `at`)")
            chains.append(chain)
        if getattr(self, "relative_degree", relative_degree) != relative_degree:
            raise RuntimeError("TransverseFeedbackLinearization: the derivation kept on disk "
                               "disagrees with the one just done")
        self.relative_degree = relative_degree
        self._chains, self._D, self._b = chains, np.array(D), np.array(b)
        flat = [e for chain in chains for e in chain]
        self._formulas = np.concatenate([flat, self._b, self._D.reshape(-1)])
        self._derived = True

    chains = _derived("_chains", "the chains of derivatives of the virtual outputs")
    D = _derived("_D", "the decoupling matrix (symbolic)")
    b = _derived("_b", "the drift terms of the chains' last derivatives (symbolic)")
    formulas = _derived("_formulas", "every formula the law evaluates, flat")

    def compile_kernel(self) -> bool:
        """Evaluate the formulas through a numba kernel (`cvdrake.kernels`: compiled once per
        formula set, cached on disk) instead of generated Python code: about 200 times
        faster for chapter 4's formulas, at a first compilation of seconds. Returns whether
        it could (with an unusable kernel cache the Python code stays)."""
        try:
            module = formula_module("tfl", self.kernel_source)  # compiled or loaded now
            fn = module.tfl_all
        except (OSError, RuntimeError, ValueError):
            return False
        self._all = lambda values: fn(np.ascontiguousarray(values, dtype=float))
        self.kernel = module
        return True

    def coordinate_kernel(self) -> CoordinateKernel | None:
        """How a numba kernel computes the coordinates z(x) without Python: a
        CoordinateKernel defining `tfl_coordinates(x, data)` -> z (the values
        `with_coordinates` appends; `data` its `data`), or None where a coordinate has no
        kernel form (e.g. a closest point found by Newton's method)."""
        if not self.coordinates:
            return NO_COORDINATES
        owners = [o for o in self.outputs if o.coordinates]
        if len(owners) != 1 or owners[0].kernel is None or \
                len(owners[0].coordinates) != len(self.coordinates):
            return None
        own = owners[0].kernel
        return CoordinateKernel(
            (("output_map", self._output_map, list(self.form.x)), *own.functions),
            (*own.glue, _PATH_COORDINATES), dict(own.constants), own.data)

    def with_coordinates(self, x):
        """(x, z(x)): the state with the path coordinates' values appended."""
        x = np.asarray(x, float)
        y = self._h(x)
        known = []
        for c in self.coordinates:
            known.append(float(c.value(y, known)))
        return np.concatenate([x, known])

    def point(self, x):
        """(x, z(x), p): the state, the path coordinates and the model's parameters
        (`parameter_values`): the values of `variables`, where the formulas are evaluated."""
        return np.concatenate([self.with_coordinates(x), self.parameter_values])

    def _vanishes(self, row, probe_values):
        """Whether the formulas `row` vanish: below 1e-10 at every probe point, or each
        expanding to 0. A row clearly away from 0 at a probe (above 1e-6, finite) is not
        expanded (Drake's expansion of a large formula takes up to minutes)."""
        fn = compile_expressions(row, self.variables, name="probe")
        values = np.array([np.max(np.abs(fn(p))) for p in probe_values])
        if np.all(np.isfinite(values)):
            if values.max() < 1e-10:
                return True
            if values.max() > _CLEARLY_NONZERO:
                return False
        return all(_is_zero(e) for e in row)

    def evaluate(self, x):
        """(chains, b, D) at state x: the per-output lists of y_j, ..., y_j^(r_j - 1)
        (the transformed coordinates (eta, xi) of (3.8)), then b (m) and D (m, m)."""
        k, m = self._sizes
        v = self._all(self.point(x))
        flat, b, D = v[:k], v[k:k + m], v[k + m:].reshape(m, m)
        chains, i = [], 0
        for r in self.relative_degree:
            chains.append(flat[i:i + r])
            i += r
        return chains, b, D

    # implements: (3.8) -- T(x)
    def transform(self, x):
        """T(x): the transformed coordinates, output after output (3.8)."""
        return np.concatenate(self.evaluate(x)[0])

    def decoupling_matrix(self, x):
        """The decoupling matrix D (m, m) at state `x`."""
        return self.evaluate(x)[2]

    def check_decoupling(self, det, b_finite=True, *, t=None):
        """ValueError naming the condition where D counts as singular along a run: |det D|
        = |`det`| below SINGULAR_RATIO times its value at the design point, or b not
        finite (`b_finite` False)."""
        if not (abs(det) > SINGULAR_RATIO * self.det_scale and b_finite):
            when = "" if t is None else f" at t = {t:.6g} s"
            raise ValueError(f"decoupling matrix singular{when} (|det D| = {abs(det):.2g}, "
                             f"{abs(det) / self.det_scale:.2g} of its value at the design "
                             "point)" + (f": {self.singular_hint}" if self.singular_hint
                                         else ""))
