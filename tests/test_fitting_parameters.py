"""Parameters: bounds transforms, pack/unpack, ties (safe parsing, exact derivatives), errors."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from approxlab.errors import ApproxlabError
from approxlab.fitting.parameters import Parameter, ParameterMap, Parameters, TieExpression

BOUNDED = Parameters(
    [
        Parameter("two", 0.3, -1.0, 2.0),
        Parameter("low", 5.0, 1.0),
        Parameter("up", -4.0, max=-2.0),
        Parameter("free", 7.0),
        Parameter("fixed", 1.5, vary=False),
        Parameter("tied", 0.0, tie="2 * two + sqrt(low) - fixed"),
    ]
)


def _fd_jacobian(pmap: ParameterMap, z: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for j in range(z.size):
        e = np.zeros_like(z)
        e[j] = h
        cols.append((pmap.full(z + e) - pmap.full(z - e)) / (2 * h))
    return np.stack(cols, axis=1)


@pytest.mark.parametrize("transform", [True, False])
def test_round_trip_and_values(transform):
    pmap = ParameterMap(BOUNDED, transform=transform)
    assert pmap.free_names == ("two", "low", "up", "free")
    x = pmap.full(pmap.internal(BOUNDED.values))
    # tied = 2 * 0.3 + sqrt(5) - 1.5, computed independently here.
    expected = [0.3, 5.0, -4.0, 7.0, 1.5, 0.6 + math.sqrt(5.0) - 1.5]
    np.testing.assert_allclose(x, expected, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(BOUNDED.values, expected, rtol=1e-15)


def test_transform_keeps_any_internal_value_in_bounds():
    pmap = ParameterMap(BOUNDED, transform=True)
    z = np.random.default_rng(3).normal(0.0, 50.0, size=(500, pmap.size))
    x = np.array([pmap.full(row) for row in z])
    assert np.all((x[:, 0] >= -1.0) & (x[:, 0] <= 2.0))
    assert np.all(x[:, 1] >= 1.0)
    assert np.all(x[:, 2] <= -2.0)
    assert pmap.bounds == [(-math.inf, math.inf)] * 4


def test_native_mode_hands_the_box_to_the_method():
    pmap = ParameterMap(BOUNDED, transform=False)
    assert pmap.bounds == [(-1.0, 2.0), (1.0, math.inf), (-math.inf, -2.0), (-math.inf, math.inf)]


@pytest.mark.parametrize("transform", [True, False])
def test_jacobian_is_exact(transform):
    pmap = ParameterMap(BOUNDED, transform=transform)
    z = pmap.internal(BOUNDED.values) + 0.1
    # Central differences with h = 1e-6 are accurate to ~1e-9 on these smooth maps.
    np.testing.assert_allclose(pmap.jacobian(z), _fd_jacobian(pmap, z), atol=1e-8)


def test_callable_tie_and_its_differenced_jacobian():
    params = Parameters(
        [
            Parameter("a", 2.0, 0.0, 5.0),
            Parameter("b", 1.0),
            Parameter("c", 0.0, tie=lambda v: v["a"] * v["b"] ** 2),
        ]
    )
    pmap = ParameterMap(params, transform=True)
    z = pmap.internal(np.array([2.0, 3.0, 0.0]))
    np.testing.assert_allclose(pmap.full(z), [2.0, 3.0, 18.0], rtol=1e-14)
    # d c / d b = 2 a b = 12 at (2, 3); the map is differenced with h = 1e-6 (error ~1e-9).
    np.testing.assert_allclose(pmap.jacobian(z)[2, 1], 12.0, rtol=1e-8)


def test_tie_expression_value_and_derivatives():
    tie = TieExpression("a ** b / (1 + c) - exp(-a) + pi")
    a, b, c = 1.7, 2.3, 0.4
    value, d = tie.evaluate({"a": a, "b": b, "c": c})
    assert value == pytest.approx(a**b / (1 + c) - math.exp(-a) + math.pi, rel=1e-15)
    assert d["a"] == pytest.approx(b * a ** (b - 1) / (1 + c) + math.exp(-a), rel=1e-14)
    assert d["b"] == pytest.approx(a**b * math.log(a) / (1 + c), rel=1e-14)
    assert d["c"] == pytest.approx(-(a**b) / (1 + c) ** 2, rel=1e-14)
    assert tie.names == {"a", "b", "c"}


@pytest.mark.parametrize(
    "text",
    ["__import__('os').system('true')", "a.real", "[a]", "a if b else c", "sqrt(a, b)", "f(a)"],
)
def test_tie_expression_rejects_anything_but_arithmetic(text):
    with pytest.raises(ApproxlabError, match="may only contain numbers, parameter names"):
        TieExpression(text)


def test_tie_errors():
    with pytest.raises(ApproxlabError, match=r"The tie expression '2 \*' is not valid"):
        TieExpression("2 *")
    with pytest.raises(ApproxlabError, match=r"uses unknown name\(s\) \['zz'\]"):
        Parameters([Parameter("a", 1.0), Parameter("b", 0.0, tie="2 * zz")])
    with pytest.raises(ApproxlabError, match=r"The ties of parameters \['b', 'c'\] form a cycle\."):
        Parameters(
            [Parameter("a", 1.0), Parameter("b", 0.0, tie="c + a"), Parameter("c", 0.0, tie="b")]
        )


def test_chained_ties_are_ordered():
    params = Parameters(
        [
            Parameter("c", 0.0, tie="b * 2"),
            Parameter("b", 0.0, tie="a + 1"),
            Parameter("a", 3.0),
        ]
    )
    np.testing.assert_array_equal(params.values, [8.0, 4.0, 3.0])


def test_exact_messages_for_bad_bounds_and_values():
    with pytest.raises(ApproxlabError) as err:
        Parameter("k", 1.0, 2.0, 1.0)
    assert (
        str(err.value) == "The bounds of parameter 'k' must satisfy min <= max; got min=2, max=1."
    )
    with pytest.raises(ApproxlabError) as err:
        Parameter("k", 3.0, 0.0, 1.0)
    assert str(err.value) == "The value of parameter 'k' must be in [0, 1]; got 3."
    with pytest.raises(ApproxlabError) as err:
        Parameter("k", 1.0, 1.0, 1.0)
    assert str(err.value) == "The parameter 'k' has min == max (1); give vary=False to fix it."
    with pytest.raises(ApproxlabError) as err:
        Parameter("k", 0.0, 0.0, 1.0, tie="2")
    assert str(err.value) == (
        "The tied parameter 'k' cannot have bounds (they would not be enforced); got [0, 1]."
    )
    with pytest.raises(ApproxlabError, match="must be an identifier; got 'a b'"):
        Parameter("a b", 1.0)
    with pytest.raises(ApproxlabError, match="appears more than once"):
        Parameters([Parameter("a", 1.0), Parameter("a", 2.0)])


def test_from_values_and_copies():
    params = Parameters.from_values(
        ("a", "b", "c"), [1.0, 2.0, 0.0], [(0, 3), (0, 3), (0, 9)], fixed=["b"], ties={"c": "a+b"}
    )
    assert params.free_names == ("a",)
    np.testing.assert_array_equal(params.values, [1.0, 2.0, 3.0])
    moved = params.with_values([5.0, 2.0, 0.0], clip=True)
    np.testing.assert_array_equal(moved.values, [3.0, 2.0, 5.0])
    with pytest.raises(ApproxlabError, match=r"The value of parameter 'a' must be in \[0, 3\]"):
        params.with_values([5.0, 2.0, 0.0])
    assert params.replaced("b", vary=True).free_names == ("a", "b")
    with pytest.raises(ApproxlabError) as err:
        Parameters.from_values(("a", "b"), [1.0])
    assert str(err.value) == (
        "The 'values' parameter of Parameters must have 2 entries (one per name); got 1."
    )
    with pytest.raises(ApproxlabError, match=r"Unknown parameter name\(s\) \['q'\]"):
        Parameters.from_values(("a",), [1.0], fixed=["q"])
    # Expression ties survive pickling (sweeps send problems to worker processes).
    assert pickle.loads(pickle.dumps(params)).values.tolist() == [1.0, 2.0, 3.0]


def test_start_on_a_bound_maps_to_the_bound():
    params = Parameters([Parameter("a", 2.0, -1.0, 2.0), Parameter("b", 1.0, 1.0)])
    pmap = ParameterMap(params, transform=True)
    np.testing.assert_allclose(pmap.full(pmap.internal(params.values)), [2.0, 1.0], rtol=1e-15)
