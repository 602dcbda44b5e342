"""Expression models: safe parsing, numpy evaluation, op count, text and GLSL round trips."""

import re

import numpy as np
import pytest

from approxlab.errors import ApproxlabError
from approxlab.models.expression import (
    ExpressionModel,
    fold_constants,
    op_count,
    parametrize,
    parse,
    to_text,
)

RNG = np.random.default_rng(7)
X = RNG.uniform(0.1, 2.0, 50)
Y = RNG.uniform(0.1, 2.0, 50)


@pytest.mark.parametrize(
    "text",
    [
        '__import__("os").system("true")',
        "x.real",
        "lambda: 1",
        "open(x)",
        "x if y else x",
        "[x]",
        "x == y",
        "x and y",
        "True",
        "'s'",
        "1j",
        "x % 2",
        "x // 2",
        "min(x)",
        "exp(x, y)",
        "exp(x=1)",
        "exp",
        "import os",
        "x[0]",
        "f'{x}'",
    ],
)
def test_anything_outside_the_whitelist_is_rejected(text):
    with pytest.raises(ApproxlabError, match="not allowed"):
        parse(text)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("x + y * 2 - x / y", X + Y * 2 - X / Y),
        ("-x ** 2", -(X**2)),
        ("(-x) ** 2", X**2),
        ("min(x, y, 1)", np.minimum(np.minimum(X, Y), 1)),
        ("max(x, y)", np.maximum(X, Y)),
        ("exp(x) + exp2(y) + log(x) + log2(y)", np.exp(X) + 2**Y + np.log(X) + np.log2(Y)),
        ("sqrt(x) * rcp(y)", np.sqrt(X) / Y),
        ("sat(x - 1) + saturate(y)", np.clip(X - 1, 0, 1) + np.clip(Y, 0, 1)),
        ("clamp(x, 0.5, 1.5)", np.clip(X, 0.5, 1.5)),
        ("lerp(x, y, 0.25) + mix(x, y, 0.5)", 0.75 * X + 0.25 * Y + 0.5 * (X + Y)),
        ("abs(x - 1) + pow(x, y)", np.abs(X - 1) + X**Y),
    ],
)
def test_evaluation_matches_numpy_written_by_hand(text, expected):
    model = ExpressionModel(text, ("x", "y"))
    assert np.allclose(model.eval([], {"x": X, "y": Y}), expected, rtol=1e-14, atol=0)


@pytest.mark.parametrize(
    ("text", "ops"),
    [
        ("x", 0),
        ("2 * 3 + 1", 0),  # constants fold
        ("x + 1", 1),
        ("x * y + 1", 2),
        ("x / y", 2),  # rcp + mul
        ("x ** 2", 1),  # one multiplication
        ("x ** 4", 3),
        ("x ** y", 3),  # log2, mul, exp2
        ("min(x, y, 1)", 2),
        ("exp2(-(7 * x + 4 * y))", 5),
        ("lerp(x, y, 0.5)", 2),
        ("clamp(x, 0, 1) + sat(y)", 4),
        ("exp(x) + 2 ** 3", 3),
    ],
)
def test_op_count_by_hand(text, ops):
    assert op_count(parse(text)) == ops


def test_multi_statement_model_shares_locals_and_counts_them_once():
    model = ExpressionModel(
        "t = x * k; a = t + 1; b = t * t", ("x",), outputs=("a", "b"), start={"k": 3.0}
    )
    assert model.param_names == ("k",)
    values = model.evaluate([2.0], {"x": X})
    assert np.allclose(values["a"], 2 * X + 1) and np.allclose(values["b"], 4 * X * X)
    assert model.op_count("a") == 2 and model.op_count("b") == 2 and model.op_count() == 3
    assert model.eval([2.0], {"x": X}).shape == (2, X.size)


def test_text_round_trip_keeps_the_tree():
    texts = [
        "x - (y - 1)",
        "x / (y * 2)",
        "-(x * y)",
        "(-x) ** 2 - -y",
        "2 ** -x",
        "x ** y ** 2",
        "(x ** y) ** 2",
        "min(x, -0.5) - (-0.25)",
        "-exp2(-(x + y)) / -y",
    ]
    for text in texts:
        tree = parse(text)
        assert parse(to_text(tree)) == tree, text


def _glsl_to_formula(code: str) -> str:
    """The GLSL return expression in formula syntax (mix -> lerp; the rest is shared syntax)."""
    body = re.search(r"return (.*);", code).group(1)
    return body.replace("mix(", "lerp(")


def test_glsl_evaluates_to_the_same_values():
    text = "lerp(sat(x * k - 1), rcp(y) ** 3, 0.5) + min(x, y, exp2(-k * y)) - x / y ** 2"
    model = ExpressionModel(text, ("x", "y"), start={"k": 1.5})
    code = model.glsl(model.start, function="f")
    assert code.splitlines()[1] == "float f(float x, float y)"
    # GLSL has no rcp/sat/**: the emitter must have rewritten them
    assert "rcp(" not in code and "sat(" not in code and "**" not in code
    back = ExpressionModel(_glsl_to_formula(code), ("x", "y"))
    assert np.allclose(back.eval([], {"x": X, "y": Y}), model.eval(model.start, {"x": X, "y": Y}))


def test_parametrize_turns_literals_into_parameters_but_keeps_integer_powers():
    model = parametrize("exp2(-(7 * mu + 4 * r)) * r ** 2 - 0.5", ("r", "mu"))
    assert model.param_names == ("c0", "c1", "c2")
    assert np.allclose(model.start, [-7.0, 4.0, 0.5]) or np.allclose(model.start, [7.0, 4.0, 0.5])
    assert model.op_count() == op_count(parse("exp2(-(7 * mu + 4 * r)) * r ** 2 - 0.5"))
    r, mu = X / 2, Y / 2
    assert np.allclose(
        model.eval(model.start, {"r": r, "mu": mu}), 2 ** -(7 * mu + 4 * r) * r**2 - 0.5
    )


def test_fold_constants():
    assert fold_constants(parse("x * (2 + 3)")) == parse("x * 5")


def test_bad_arguments_are_reported():
    with pytest.raises(ApproxlabError, match="must have 1 values"):
        ExpressionModel("x * k", ("x",)).eval([1.0, 2.0], {"x": X})
    with pytest.raises(ApproxlabError, match="missing"):
        ExpressionModel("x * k", ("x",)).eval([1.0], {"y": X})
    with pytest.raises(ApproxlabError, match="'outputs' parameter"):
        ExpressionModel("a = x", ("x",), outputs=("b",))
    with pytest.raises(ApproxlabError, match="used before it is assigned"):
        ExpressionModel("a = b; b = x", ("x",))
    with pytest.raises(ApproxlabError, match="not a parameter"):
        ExpressionModel("x * k", ("x",), start={"q": 1.0})
