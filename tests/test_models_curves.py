"""Curve models against numpy written independently: Horner polynomials, rationals, joins, lerp."""

import numpy as np
import pytest

from approxlab.errors import ApproxlabError
from approxlab.models.curves import Lerp, Piecewise, Polynomial, Rational
from approxlab.models.transforms import Transformed, forward, inverse

RNG = np.random.default_rng(3)
X = RNG.uniform(-1, 1, 40)
Y = RNG.uniform(-1, 1, 40)


def test_polynomial_is_the_sum_of_its_monomials():
    model = Polynomial(("x", "y"), 3)
    assert len(model.param_names) == 10  # (3 + 2 choose 2) monomials of total degree <= 3
    p = RNG.normal(size=10)
    expected = np.zeros_like(X)
    for name, c in zip(model.param_names, p, strict=True):
        i, j = (int(e) for e in name[1:].split("_"))  # p{i}_{j} multiplies x^i y^j
        expected += c * X**i * Y**j
    assert np.allclose(model.eval(p, {"x": X, "y": Y}), expected, rtol=1e-12, atol=1e-12)
    # Horner form: one multiply-add per coefficient beyond the constant
    assert Polynomial(("x",), 4).op_count() == 8


def test_polynomial_start_is_the_constant_one():
    model = Polynomial(("x",), 2)
    assert np.array_equal(model.eval(model.start, {"x": X}), np.ones_like(X))


def test_rational_has_unit_denominator_constant():
    model = Rational(("x",), 1, 2)
    assert model.param_names == ("a0", "a1", "b1", "b2")
    p = np.array([0.5, 2.0, 0.1, 0.3])
    expected = (0.5 + 2.0 * X) / (1 + 0.1 * X + 0.3 * X**2)
    assert np.allclose(model.eval(p, {"x": X}), expected, rtol=1e-13)


@pytest.mark.parametrize("join", ["min", "max"])
def test_sharp_joins(join):
    model = Piecewise([Polynomial(("x",), 1), Polynomial(("y",), 1)], join=join)
    p = dict(zip(model.param_names, [0.2, 1.0, -0.1, 2.0], strict=True))
    a = p["s0_p0"] + p["s0_p1"] * X
    b = p["s1_p0"] + p["s1_p1"] * Y
    expected = np.minimum(a, b) if join == "min" else np.maximum(a, b)
    assert np.allclose(model.eval(list(p.values()), {"x": X, "y": Y}), expected)


def test_smooth_min_is_below_min_by_at_most_one_over_k():
    # -log2(2^-ka + 2^-kb)/k lies in [min - 1/k, min] (log2 of a sum of two terms <= 1 + max)
    model = Piecewise([Polynomial(("x",), 1), Polynomial(("y",), 1)], join="smooth-min")
    names = model.param_names
    for k in (2.0, 16.0, 128.0):
        p = [dict(k=k, s0_p0=0.0, s0_p1=1.0, s1_p0=0.0, s1_p1=1.0)[n] for n in names]
        out = model.eval(p, {"x": X, "y": Y})
        low = np.minimum(X, Y)
        assert np.all(out <= low + 1e-12) and np.all(out >= low - 1.0 / k - 1e-12)


def test_lerp_between_two_behaviours():
    model = Lerp(Polynomial(("x",), 1), Polynomial(("x",), 2), "t")
    assert model.input_names == ("x", "t")
    p = dict(zip(model.param_names, RNG.normal(size=len(model.param_names)), strict=True))
    f = p["s0_p0"] + p["s0_p1"] * X
    g = p["s1_p0"] + p["s1_p1"] * X + p["s1_p2"] * X**2
    t = np.abs(Y)
    assert np.allclose(model.eval(list(p.values()), {"x": X, "t": t}), f + (g - f) * t)


def test_transforms_make_an_exponential_linear():
    # y = 2^(1.5 - 3 x): log2 y is linear in the coefficients, so a linear solve recovers them
    x = np.linspace(0, 1, 30)
    y = 2 ** (1.5 - 3 * x)
    model = Transformed(Polynomial(("x",), 1), output="exp2")
    coef = np.polyfit(x, forward("log2", y), 1)[::-1]  # p0, p1
    assert np.allclose(coef, [1.5, -3.0])
    assert np.allclose(model.eval(coef, {"x": x}), y)
    assert np.allclose(inverse("log2", forward("log2", y)), y)


def test_input_transform_substitutes_every_use():
    model = Transformed(Polynomial(("x",), 2), inputs={"x": "sqrt"})
    x = np.linspace(0.1, 1, 9)
    assert np.allclose(model.eval([1.0, 2.0, 3.0], {"x": x}), 1 + 2 * np.sqrt(x) + 3 * x)


def test_bad_arguments():
    with pytest.raises(ApproxlabError, match="'join' parameter of Piecewise"):
        Piecewise([Polynomial(("x",), 1)] * 2, join="blend")
    with pytest.raises(ApproxlabError, match="at least 2"):
        Piecewise([Polynomial(("x",), 1)])
    with pytest.raises(ApproxlabError, match="not an input"):
        Transformed(Polynomial(("x",), 1), inputs={"y": "log"})
    with pytest.raises(ApproxlabError, match="'degree' parameter of Polynomial"):
        Polynomial(("x",), -1)
