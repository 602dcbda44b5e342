"""Transforms of a curve model's inputs and output (the talk's "make part of it linear" advice).

A transform has a forward formula and its inverse, both as expression trees, so a transformed
model stays an :class:`~approxlab.models.expression.ExpressionModel` (with an op count and GLSL):
``Transformed(poly, output="exp2")`` is 2^poly, whose log2 is linear in the coefficients; an input
transform ``{"mu": "sqrt"}`` replaces every use of mu by sqrt(mu).

=========  ============  ============
name       forward f(x)  inverse
=========  ============  ============
identity   x             x
log        log(x)        exp(x)
log2       log2(x)       exp2(x)
exp        exp(x)        log(x)
exp2       exp2(x)       log2(x)
sqrt       sqrt(x)       x ** 2
square     x ** 2        sqrt(x)
rcp        1 / x         1 / x
=========  ============  ============
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import ApproxlabError, check_choice
from .expression import Call, ExpressionModel, Node, Num, Sym, evaluate_node, substitute, to_text

_X = Sym("x")

#: name -> (forward tree in x, inverse tree in x)
TRANSFORMS: dict[str, tuple[Node, Node]] = {
    "identity": (_X, _X),
    "log": (Call("log", (_X,)), Call("exp", (_X,))),
    "log2": (Call("log2", (_X,)), Call("exp2", (_X,))),
    "exp": (Call("exp", (_X,)), Call("log", (_X,))),
    "exp2": (Call("exp2", (_X,)), Call("log2", (_X,))),
    "sqrt": (Call("sqrt", (_X,)), Call("pow", (_X, Num(2.0)))),
    "square": (Call("pow", (_X, Num(2.0))), Call("sqrt", (_X,))),
    "rcp": (Call("rcp", (_X,)), Call("rcp", (_X,))),
}


def transform_node(name: str, node: Node, *, inverse: bool = False) -> Node:
    """The tree of transform ``name`` (or its inverse) applied to ``node``."""
    check_choice("transform", name, TRANSFORMS)
    tree = TRANSFORMS[name][1 if inverse else 0]
    return substitute(tree, {"x": node})


def forward(name: str, values: Any) -> np.ndarray:
    """Apply transform ``name`` to data (e.g. to fit log2 of a target linearly)."""
    check_choice("transform", name, TRANSFORMS)
    with np.errstate(all="ignore"):
        return np.asarray(evaluate_node(TRANSFORMS[name][0], {"x": np.asarray(values, float)}))


def inverse(name: str, values: Any) -> np.ndarray:
    """Undo transform ``name`` on data."""
    check_choice("transform", name, TRANSFORMS)
    with np.errstate(all="ignore"):
        return np.asarray(evaluate_node(TRANSFORMS[name][1], {"x": np.asarray(values, float)}))


class Transformed(ExpressionModel):
    """``output(model(input transforms applied to its inputs))`` for a single-output model."""

    def __init__(
        self,
        model: ExpressionModel,
        *,
        inputs: Mapping[str, str] | None = None,
        output: str = "identity",
        name: str | None = None,
    ) -> None:
        inputs = dict(inputs or {})
        for key, value in inputs.items():
            if key not in model.input_names:
                raise ApproxlabError(
                    f"The 'inputs' parameter of Transformed names {key!r}, which is not an input "
                    f"of the model {list(model.input_names)}."
                )
            check_choice(f"inputs[{key!r}]", value, TRANSFORMS, owner="Transformed")
        check_choice("output", output, TRANSFORMS, owner="Transformed")
        if len(model.statements) != 1:
            raise ApproxlabError(
                "The 'model' parameter of Transformed must be a single-expression model; got "
                f"{len(model.statements)} statements."
            )
        (target, tree) = model.statements[0]
        tree = substitute(tree, {k: transform_node(v, Sym(k)) for k, v in inputs.items()})
        tree = transform_node(output, tree)
        start = dict(zip(model.param_names, model.start, strict=True))
        bounds = dict(zip(model.param_names, model.bounds, strict=True))
        super().__init__(
            to_text(tree),
            model.input_names,
            output=target,
            start=start,
            bounds=bounds,
            name=name or f"{output}({model.name})",
        )
        self.input_transforms = inputs
        self.output_transform = output
