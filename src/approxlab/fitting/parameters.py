"""Parameters with bounds, fixed values and ties (lmfit style), and their map to an optimizer.

A model sees one flat float64 vector in ``model.param_names`` order. An optimizer sees a shorter
*internal* vector ``z`` holding only the free parameters. :class:`ParameterMap` converts between the
two. In ``transform`` mode each bounded free parameter becomes an unconstrained variable (the MINUIT
and lmfit transforms), so methods without native bounds still respect them:

    two-sided [lo, hi]:    x = lo + (hi - lo) (sin z + 1) / 2,  z = arcsin(2 (x - lo)/(hi - lo) - 1)
    lower only [lo, inf):  x = lo - 1 + sqrt(z^2 + 1),          z = sqrt((x - lo + 1)^2 - 1)
    upper only (-inf, hi]: x = hi + 1 - sqrt(z^2 + 1),          z = sqrt((hi - x + 1)^2 - 1)

A start exactly on a bound maps to a stationary point of the transform (dx/dz = 0); gradient
methods may then not move that parameter, as in lmfit. In ``native`` mode z is the free values
themselves and the bounds are handed to the method.

Ties: a tied parameter is computed from the others, either by an arithmetic expression string such
as ``"2 * amp_0 - 1"`` (parsed with :mod:`ast`; only numbers, parameter names, + - * / **, unary
minus and the functions in ``TIE_FUNCTIONS`` are accepted; nothing is ``eval``-ed) or by a callable
``f(values: dict[str, float]) -> float`` that receives the free and fixed values. Expression ties
have exact derivatives (forward mode on the parsed tree); callable ties are differentiated by
central differences of the map, which is cheap because it never touches the model.
"""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..errors import ApproxlabError

# name -> (function, derivative)
TIE_FUNCTIONS: dict[str, tuple[Callable[[float], float], Callable[[float], float]]] = {
    "sqrt": (math.sqrt, lambda x: 0.5 / math.sqrt(x)),
    "exp": (math.exp, math.exp),
    "log": (math.log, lambda x: 1.0 / x),
    "sin": (math.sin, math.cos),
    "cos": (math.cos, lambda x: -math.sin(x)),
    "tan": (math.tan, lambda x: 1.0 / math.cos(x) ** 2),
    "tanh": (math.tanh, lambda x: 1.0 - math.tanh(x) ** 2),
    "abs": (abs, lambda x: math.copysign(1.0, x)),
}
TIE_CONSTANTS = {"pi": math.pi, "e": math.e}

_BINOPS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
}

# A value with its derivatives with respect to named parameters.
_Dual = tuple[float, dict[str, float]]


def _combine(a: dict[str, float], ca: float, b: dict[str, float], cb: float) -> dict[str, float]:
    out = {k: ca * v for k, v in a.items()}
    for k, v in b.items():
        out[k] = out.get(k, 0.0) + cb * v
    return out


class TieExpression:
    """A safely parsed arithmetic expression of parameter names, with exact derivatives."""

    def __init__(self, text: str) -> None:
        self.text = text
        try:
            tree = ast.parse(text, mode="eval")
        except SyntaxError as exc:
            raise ApproxlabError(f"The tie expression {text!r} is not valid: {exc.msg}.") from None
        self._tree = tree.body
        self.names: frozenset[str] = frozenset(self._check(self._tree))

    def _check(self, node: ast.AST) -> set[str]:
        if isinstance(node, ast.Constant) and isinstance(node.value, int | float):
            return set()
        if isinstance(node, ast.Name):
            return set() if node.id in TIE_CONSTANTS else {node.id}
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return self._check(node.left) | self._check(node.right)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            return self._check(node.operand)
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in TIE_FUNCTIONS
            and len(node.args) == 1
            and not node.keywords
        ):
            return self._check(node.args[0])
        allowed = ", ".join(sorted(TIE_FUNCTIONS))
        raise ApproxlabError(
            f"The tie expression {self.text!r} may only contain numbers, parameter names, "
            f"+ - * / ** and the functions {allowed}; got {ast.unparse(node)!r}."
        )

    def __call__(self, values: Mapping[str, float]) -> float:
        return self.evaluate(values)[0]

    def evaluate(self, values: Mapping[str, float]) -> _Dual:
        """Value and derivatives {name: d expr / d name} at ``values``."""
        return self._eval(self._tree, values)

    def _eval(self, node: ast.AST, values: Mapping[str, float]) -> _Dual:
        if isinstance(node, ast.Constant):
            return float(node.value), {}
        if isinstance(node, ast.Name):
            if node.id in TIE_CONSTANTS:
                return TIE_CONSTANTS[node.id], {}
            return float(values[node.id]), {node.id: 1.0}
        if isinstance(node, ast.UnaryOp):
            v, d = self._eval(node.operand, values)
            return (-v, {k: -x for k, x in d.items()}) if isinstance(node.op, ast.USub) else (v, d)
        if isinstance(node, ast.Call):
            fn, dfn = TIE_FUNCTIONS[node.func.id]
            v, d = self._eval(node.args[0], values)
            slope = dfn(v)
            return fn(v), {k: slope * x for k, x in d.items()}
        assert isinstance(node, ast.BinOp)
        a, da = self._eval(node.left, values)
        b, db = self._eval(node.right, values)
        op = type(node.op)
        value = _BINOPS[op](a, b)
        if op is ast.Add:
            return value, _combine(da, 1.0, db, 1.0)
        if op is ast.Sub:
            return value, _combine(da, 1.0, db, -1.0)
        if op is ast.Mult:
            return value, _combine(da, b, db, a)
        if op is ast.Div:
            return value, _combine(da, 1.0 / b, db, -a / (b * b))
        # d(a^b) = b a^(b-1) da + a^b log(a) db  (the second term only where b varies)
        log_a = math.log(a) if db and a > 0 else 0.0
        return value, _combine(da, b * a ** (b - 1) if da else 0.0, db, value * log_a)


Tie = str | Callable[[Mapping[str, float]], float]


@dataclass(frozen=True)
class Parameter:
    """One named parameter: a value, bounds [min, max], whether it varies, and an optional tie."""

    name: str
    value: float
    min: float = -math.inf
    max: float = math.inf
    vary: bool = True
    tie: Tie | None = None

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ApproxlabError(
                f"The 'name' parameter of Parameter must be an identifier; got {self.name!r}."
            )
        lo, hi, value = float(self.min), float(self.max), float(self.value)
        object.__setattr__(self, "min", lo)
        object.__setattr__(self, "max", hi)
        object.__setattr__(self, "value", value)
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise ApproxlabError(
                f"The bounds of parameter '{self.name}' must satisfy min <= max; "
                f"got min={lo:g}, max={hi:g}."
            )
        if isinstance(self.tie, str):
            object.__setattr__(self, "tie", TieExpression(self.tie))
        if self.tie is not None:
            if math.isfinite(lo) or math.isfinite(hi):
                raise ApproxlabError(
                    f"The tied parameter '{self.name}' cannot have bounds (they would not be "
                    f"enforced); got [{lo:g}, {hi:g}]."
                )
            return
        if not math.isfinite(value) or not lo <= value <= hi:
            raise ApproxlabError(
                f"The value of parameter '{self.name}' must be in [{lo:g}, {hi:g}]; got {value:g}."
            )
        if self.vary and lo == hi:
            raise ApproxlabError(
                f"The parameter '{self.name}' has min == max ({lo:g}); give vary=False to fix it."
            )

    @property
    def is_free(self) -> bool:
        return self.vary and self.tie is None


class Parameters(Sequence[Parameter]):
    """An ordered, immutable set of :class:`Parameter` in the model's ``param_names`` order."""

    def __init__(self, params: Iterable[Parameter]) -> None:
        self._params = tuple(params)
        names = [p.name for p in self._params]
        seen: set[str] = set()
        for n in names:
            if n in seen:
                raise ApproxlabError(f"The parameter name '{n}' appears more than once.")
            seen.add(n)
        self._index = {n: i for i, n in enumerate(names)}
        self.tie_order = self._order_ties()

    @classmethod
    def from_values(
        cls,
        names: Sequence[str],
        values: Sequence[float] | np.ndarray,
        bounds: Sequence[tuple[float, float]] | None = None,
        *,
        fixed: Iterable[str] = (),
        ties: Mapping[str, Tie] | None = None,
    ) -> Parameters:
        """Build from a model's names, a start vector, optional bounds, fixed names and ties."""
        values = np.asarray(values, dtype=np.float64).ravel()
        if values.size != len(names):
            raise ApproxlabError(
                f"The 'values' parameter of Parameters must have {len(names)} entries (one per "
                f"name); got {values.size}."
            )
        if bounds is not None and len(bounds) != len(names):
            raise ApproxlabError(
                f"The 'bounds' parameter of Parameters must have {len(names)} entries; "
                f"got {len(bounds)}."
            )
        fixed = set(fixed)
        ties = dict(ties or {})
        unknown = (fixed | set(ties)) - set(names)
        if unknown:
            raise ApproxlabError(
                f"Unknown parameter name(s) {sorted(unknown)}; known: {list(names)}."
            )
        out = []
        for i, name in enumerate(names):
            lo, hi = (-math.inf, math.inf) if bounds is None else bounds[i]
            if name in ties:
                lo, hi = -math.inf, math.inf
            out.append(Parameter(name, values[i], lo, hi, name not in fixed, ties.get(name)))
        return cls(out)

    def _order_ties(self) -> tuple[int, ...]:
        """Indices of tied parameters in an order where every tie's inputs come first."""
        deps: dict[str, set[str]] = {}
        for p in self._params:
            if isinstance(p.tie, TieExpression):
                unknown = p.tie.names - set(self._index)
                if unknown:
                    raise ApproxlabError(
                        f"The tie of parameter '{p.name}' uses unknown name(s) {sorted(unknown)}."
                    )
                deps[p.name] = {n for n in p.tie.names if self[n].tie is not None}
            elif p.tie is not None:
                deps[p.name] = set()  # callables see only free and fixed values
        order: list[int] = []
        done: set[str] = set()
        while deps:
            ready = [n for n, d in deps.items() if d <= done]
            if not ready:
                raise ApproxlabError(f"The ties of parameters {sorted(deps)} form a cycle.")
            for n in ready:
                order.append(self._index[n])
                done.add(n)
                del deps[n]
        return tuple(order)

    def __getitem__(self, key):  # type: ignore[override]
        if isinstance(key, str):
            if key not in self._index:
                raise ApproxlabError(f"Unknown parameter '{key}'; known: {list(self.names)}.")
            return self._params[self._index[key]]
        return self._params[key]

    def __len__(self) -> int:
        return len(self._params)

    def __repr__(self) -> str:
        return f"Parameters({list(self._params)!r})"

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self._params)

    @property
    def free_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self._params if p.is_free)

    @property
    def values(self) -> np.ndarray:
        """The full vector, with ties evaluated."""
        x = np.array([p.value for p in self._params], dtype=np.float64)
        if not self.tie_order:  # nothing to evaluate (building the map costs more than this)
            return x
        return ParameterMap(self, transform=False).full_from_values(x)

    @property
    def bounds(self) -> list[tuple[float, float]]:
        return [(p.min, p.max) for p in self._params]

    def position(self, name: str) -> int:
        """Index of ``name`` in the full vector."""
        return self._index[self[name].name]

    def with_values(self, x: Sequence[float] | np.ndarray, *, clip: bool = False) -> Parameters:
        """A copy whose values are ``x`` (a full vector); ``clip`` moves them into the bounds."""
        x = np.asarray(x, dtype=np.float64).ravel()
        if x.size != len(self):
            raise ApproxlabError(
                f"The 'x' parameter of Parameters.with_values must have {len(self)} entries; "
                f"got {x.size}."
            )
        out = []
        for p, v in zip(self._params, x, strict=True):
            out.append(replace(p, value=float(np.clip(v, p.min, p.max)) if clip else float(v)))
        return Parameters(out)

    def replaced(self, name: str, **changes) -> Parameters:
        """A copy with one parameter's fields changed (e.g. ``vary=False`` or ``tie="2*b"``)."""
        i = self.position(name)
        out = list(self._params)
        out[i] = replace(out[i], **changes)
        return Parameters(out)


class ParameterMap:
    """Map between an optimizer's internal vector z (free parameters) and the model's full vector.

    ``transform``: bounded free parameters go through the MINUIT transforms (see the module
    docstring) and the internal problem is unbounded; otherwise z holds the free values and
    :attr:`bounds` gives the box for methods with native bounds. ``solved`` maps a free parameter
    name to a function ``solve(assemble) -> value`` that fixes it from the others (constraint
    elimination, see :mod:`approxlab.fitting.constraints`); such a parameter leaves z.
    """

    def __init__(
        self,
        parameters: Parameters,
        *,
        transform: bool,
        solved: Mapping[str, Callable[[Callable[[float], np.ndarray]], float]] | None = None,
    ) -> None:
        self.parameters = parameters
        self.transform = transform
        self.solved = dict(solved or {})
        for name in self.solved:
            if not parameters[name].is_free:
                raise ApproxlabError(
                    f"The parameter '{name}' to solve for must be free (vary=True, no tie)."
                )
        self.free = np.array(
            [i for i, p in enumerate(parameters) if p.is_free and p.name not in self.solved],
            dtype=np.intp,
        )
        self.base = np.array([p.value for p in parameters], dtype=np.float64)
        lo = np.array([parameters[i].min for i in self.free], dtype=np.float64)
        hi = np.array([parameters[i].max for i in self.free], dtype=np.float64)
        self.lower, self.upper = lo, hi
        self._two = np.isfinite(lo) & np.isfinite(hi)
        self._low = np.isfinite(lo) & ~np.isfinite(hi)
        self._up = ~np.isfinite(lo) & np.isfinite(hi)
        self._ties = [parameters[i] for i in parameters.tie_order]
        self._exact = not self.solved and all(isinstance(p.tie, TieExpression) for p in self._ties)
        # Hot-path constants (the map is evaluated once or twice per objective call): the
        # Jacobian's free-entry positions and the unit derivative of the untransformed map.
        self._diag = (self.free, np.arange(self.size))
        self._ones = np.ones(self.size)
        self._ones.flags.writeable = False
        #: z is the full vector itself (every parameter free, untied, not transformed): the
        #: map is a copy and its Jacobian the identity, which callers may skip.
        self.identity = (
            not transform
            and not self.solved
            and not self._ties
            and np.array_equal(self.free, np.arange(self.base.size))
        )

    @property
    def size(self) -> int:
        return int(self.free.size)

    @property
    def free_names(self) -> tuple[str, ...]:
        return tuple(self.parameters[i].name for i in self.free)

    @property
    def bounds(self) -> list[tuple[float, float]]:
        """Bounds on z: the parameter box in native mode, unbounded in transform mode."""
        if self.transform:
            return [(-math.inf, math.inf)] * self.size
        return list(zip(self.lower.tolist(), self.upper.tolist(), strict=True))

    # -- free values <-> internal z -------------------------------------------------------------
    def _values(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Free values and d(value)/dz (diagonal) at internal z."""
        z = np.asarray(z, dtype=np.float64)
        if not self.transform:  # callers copy v into the full vector and only read d
            return z, self._ones
        v, d = z.copy(), np.ones_like(z)
        lo, hi, m = self.lower, self.upper, self._two
        v[m] = lo[m] + (hi[m] - lo[m]) * (np.sin(z[m]) + 1.0) / 2.0
        d[m] = (hi[m] - lo[m]) / 2.0 * np.cos(z[m])
        m = self._low
        root = np.sqrt(z[m] ** 2 + 1.0)
        v[m], d[m] = lo[m] - 1.0 + root, z[m] / root
        m = self._up
        root = np.sqrt(z[m] ** 2 + 1.0)
        v[m], d[m] = hi[m] + 1.0 - root, -z[m] / root
        # Round-off (e.g. (lo - 1) + 1 != lo) must not put a value one ulp outside its bounds.
        return np.clip(v, self.lower, self.upper), d

    def internal(self, x: np.ndarray) -> np.ndarray:
        """Internal z of a full vector x (free entries clipped into their bounds first)."""
        v = np.clip(np.asarray(x, dtype=np.float64)[self.free], self.lower, self.upper)
        if not self.transform:
            return v
        z = v.copy()
        lo, hi, m = self.lower, self.upper, self._two
        z[m] = np.arcsin(np.clip(2.0 * (v[m] - lo[m]) / (hi[m] - lo[m]) - 1.0, -1.0, 1.0))
        m = self._low
        z[m] = np.sqrt(np.maximum((v[m] - lo[m] + 1.0) ** 2 - 1.0, 0.0))
        m = self._up
        z[m] = np.sqrt(np.maximum((hi[m] - v[m] + 1.0) ** 2 - 1.0, 0.0))
        return z

    # -- full vector -----------------------------------------------------------------------------
    def _apply_ties(self, x: np.ndarray, jac: np.ndarray | None) -> None:
        """Fill tied entries of x in place (and their Jacobian rows when ``jac`` is given)."""
        if not self._ties:
            return
        names = self.parameters.names
        index = {n: i for i, n in enumerate(names)}
        values = dict(zip(names, x.tolist(), strict=True))
        for p in self._ties:
            i = index[p.name]
            if isinstance(p.tie, TieExpression):
                value, deriv = p.tie.evaluate(values)
                if jac is not None:
                    jac[i] = sum(d * jac[index[n]] for n, d in deriv.items()) if deriv else 0.0
            else:
                untied = {n: v for n, v in values.items() if self.parameters[n].tie is None}
                value = float(p.tie(untied))
            x[i] = value
            values[p.name] = value

    def full_from_values(self, x: np.ndarray) -> np.ndarray:
        """Recompute the tied and solved entries of a full vector."""
        x = np.array(x, dtype=np.float64)
        return self._assemble(x)

    def _assemble(self, x: np.ndarray) -> np.ndarray:
        self._apply_ties(x, None)
        for name, solve in self.solved.items():
            i = self.parameters.position(name)

            def with_value(s: float, i: int = i, x: np.ndarray = x) -> np.ndarray:
                y = x.copy()
                y[i] = s
                self._apply_ties(y, None)
                return y

            x[i] = solve(with_value)
            self._apply_ties(x, None)
        return x

    def full(self, z: np.ndarray) -> np.ndarray:
        """The model's full vector at internal z."""
        x = self.base.copy()
        x[self.free] = self._values(z)[0]
        return self._assemble(x)

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """d full / d z, shape (P, F): exact for transforms and expression ties, else central
        differences of the map (cheap: the map never evaluates the model)."""
        z = np.asarray(z, dtype=np.float64)
        if not self._exact:
            jac = np.empty((self.base.size, self.size))
            for j in range(self.size):
                h = 1e-6 * max(1.0, abs(z[j]))
                e = np.zeros_like(z)
                e[j] = h
                jac[:, j] = (self.full(z + e) - self.full(z - e)) / (2.0 * h)
            return jac
        return self.full_and_jacobian(z)[1]

    def full_and_jacobian(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(full(z), jacobian(z))`` with the transforms evaluated once (what a value-and-gradient
        call needs). With exact ties the tie pass that fills the Jacobian rows also fills x, with
        the same arithmetic as :meth:`full`, so both are bit-identical to the separate calls."""
        if not self._exact:
            return self.full(z), self.jacobian(z)
        x = self.base.copy()
        v, d = self._values(z)
        x[self.free] = v
        jac = np.zeros((self.base.size, self.size))
        jac[self._diag] = d
        self._apply_ties(x, jac)
        return x, jac
