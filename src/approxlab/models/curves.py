"""Curve models for low-dimensional data: polynomials, rationals, piecewise segments, lerp.

Each is an :class:`~approxlab.models.expression.ExpressionModel` built from a generated formula,
so every curve model shares one evaluation path, one operation count and one GLSL emitter, and
models compose: a segment of a :class:`Piecewise` can be a :class:`Polynomial`, a
:class:`~approxlab.models.transforms.Transformed` rational, or any formula.

Polynomials are written in (recursive) Horner form, which is how a shader should evaluate them:
a total-degree-d polynomial in x and the other inputs is Q_0 + x (Q_1 + x (... + x Q_d)), with Q_i
a polynomial of degree d - i in the remaining inputs. Coefficient ``p2_1`` multiplies x^2 y^1.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from ..errors import ApproxlabError, check_choice, check_positive_int
from .expression import Call, ExpressionModel, Node, Num, Sym, substitute, to_text


def _horner(variables: Sequence[str], degree: int, prefix: str, exps: tuple[int, ...]) -> Node:
    """Horner tree of all monomials of total degree <= ``degree`` (coefficient names from exps)."""
    x, rest = variables[0], variables[1:]

    def coefficient(i: int) -> Node:  # Q_i: a polynomial in the other inputs, or a coefficient
        if rest:
            return _horner(rest, degree - i, prefix, (*exps, i))
        return Sym(prefix + "_".join(str(e) for e in (*exps, i)))

    tree = coefficient(degree)
    for i in range(degree - 1, -1, -1):
        tree = Call("add", (coefficient(i), Call("mul", (Sym(x), tree))))
    return tree


def _check_inputs(inputs: Sequence[str], owner: str) -> tuple[str, ...]:
    inputs = tuple(inputs)
    if not inputs or len(set(inputs)) != len(inputs):
        raise ApproxlabError(
            f"The 'inputs' parameter of {owner} must be distinct names, at least one; got {inputs}."
        )
    return inputs


def polynomial_tree(inputs: Sequence[str], degree: int, prefix: str) -> Node:
    """Horner-form tree of a total-degree polynomial with coefficients ``{prefix}{exponents}``."""
    return _horner(tuple(inputs), degree, prefix, ())


class Polynomial(ExpressionModel):
    """All monomials of total degree <= ``degree`` in ``inputs``; start: 0, constant 1."""

    def __init__(
        self, inputs: Sequence[str], degree: int, *, prefix: str = "p", name: str = "polynomial"
    ) -> None:
        inputs = _check_inputs(inputs, "Polynomial")
        check_positive_int("degree", degree, owner="Polynomial", minimum=0)
        tree = polynomial_tree(inputs, degree, prefix)
        constant = prefix + "_".join("0" * len(inputs))
        super().__init__(to_text(tree), inputs, start={constant: 1.0}, name=name)
        self.start[:] = [1.0 if p == constant else 0.0 for p in self.param_names]
        self.degree = degree


class Rational(ExpressionModel):
    """P(x) / (1 + Q(x)): numerator degree ``num_degree``, denominator without constant term.

    Fixing the denominator's constant at 1 removes the scale ambiguity of P/Q. Start: P = 1, Q = 0.
    """

    def __init__(
        self,
        inputs: Sequence[str],
        num_degree: int,
        den_degree: int,
        *,
        name: str = "rational",
    ) -> None:
        inputs = _check_inputs(inputs, "Rational")
        check_positive_int("num_degree", num_degree, owner="Rational", minimum=0)
        check_positive_int("den_degree", den_degree, owner="Rational", minimum=1)
        num = polynomial_tree(inputs, num_degree, "a")
        zero = "b" + "_".join("0" * len(inputs))
        den = substitute(polynomial_tree(inputs, den_degree, "b"), {zero: Num(1.0)})
        super().__init__(to_text(Call("div", (num, den))), inputs, name=name)
        const = "a" + "_".join("0" * len(inputs))
        self.start[:] = [1.0 if p == const else 0.0 for p in self.param_names]


def _combine(
    parts: Sequence[ExpressionModel], build: Callable[[list[Node]], Node], owner: str
) -> tuple[Node, tuple[str, ...], dict[str, float], dict[str, tuple[float, float]]]:
    """Join single-expression models into one tree; part i's parameters get prefix ``s{i}_``."""
    trees, inputs, start, bounds = [], [], {}, {}
    for i, part in enumerate(parts):
        if not isinstance(part, ExpressionModel) or len(part.statements) != 1:
            raise ApproxlabError(
                f"The parts of {owner} must be single-expression curve models; got {part!r}."
            )
        rename = {p: Sym(f"s{i}_{p}") for p in part.param_names}
        trees.append(substitute(part.statements[0][1], rename))
        for p, v, b in zip(part.param_names, part.start, part.bounds, strict=True):
            start[f"s{i}_{p}"] = float(v)
            bounds[f"s{i}_{p}"] = b
        inputs += [n for n in part.input_names if n not in inputs]
    return build(trees), tuple(inputs), start, bounds


#: Joins of :class:`Piecewise`. The smooth ones are log-sum-exp with sharpness k (a parameter):
#: smooth-min(a, b) = -log2(2^(-k a) + 2^(-k b)) / k, which tends to min(a, b) as k -> inf and
#: never exceeds it by more than 1/k.
JOINS = ("min", "max", "smooth-min", "smooth-max")


def _smooth(trees: list[Node], is_min: bool) -> Node:
    k = Sym("k")

    def signed(t: Node) -> Node:
        return Call("neg", (t,)) if is_min else t

    total: Node | None = None
    for t in trees:
        term = Call("exp2", (signed(Call("mul", (k, t))),))
        total = term if total is None else Call("add", (total, term))
    return signed(Call("div", (Call("log2", (total,)), k)))


class Piecewise(ExpressionModel):
    """Segments joined by min or max (sharp corners) or by a smooth log-sum-exp blend."""

    def __init__(
        self,
        segments: Sequence[ExpressionModel],
        *,
        join: str = "min",
        sharpness: float = 16.0,
        name: str = "piecewise",
    ) -> None:
        check_choice("join", join, JOINS, owner="Piecewise")
        if len(segments) < 2:
            raise ApproxlabError(
                f"The 'segments' parameter of Piecewise must hold at least 2 models; got "
                f"{len(segments)}."
            )
        if join in ("min", "max"):
            tree, inputs, start, bounds = _combine(segments, lambda t: Call(join, tuple(t)), name)
        else:
            is_min = join == "smooth-min"
            tree, inputs, start, bounds = _combine(segments, lambda t: _smooth(t, is_min), name)
            start["k"] = float(sharpness)
            bounds["k"] = (1e-3, float("inf"))
        super().__init__(to_text(tree), inputs, start=start, bounds=bounds, name=name)
        self.join = join


class Lerp(ExpressionModel):
    """lerp(f(x), g(x), t) = f + (g - f) t, t an input name or a third curve model."""

    def __init__(
        self,
        first: ExpressionModel,
        second: ExpressionModel,
        t: str | ExpressionModel,
        *,
        name: str = "lerp",
    ) -> None:
        parts = [first, second]
        if isinstance(t, str):
            if not t.isidentifier():
                raise ApproxlabError(f"The 't' parameter of Lerp must be a name; got {t!r}.")
            tree, inputs, start, bounds = _combine(
                parts, lambda ts: Call("lerp", (ts[0], ts[1], Sym(t))), name
            )
            inputs = (*inputs, t) if t not in inputs else inputs
        else:
            tree, inputs, start, bounds = _combine(
                [*parts, t], lambda ts: Call("lerp", tuple(ts)), name
            )
        super().__init__(to_text(tree), inputs, start=start, bounds=bounds, name=name)
