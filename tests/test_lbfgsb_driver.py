"""The lean L-BFGS-B driver (fitting/methods/lbfgsb.py) against scipy.optimize.minimize: the same
points evaluated in the same order, bit for bit, and the same result, on bounded, one-sided and
unbounded problems, a start outside the box, and the iteration limit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize as scipy_minimize

from approxlab.fitting.objectives import Objective
from approxlab.fitting.optimizers import minimize
from approxlab.fitting.parameters import Parameters


class Rosenbrock(Objective):
    """The n-dimensional Rosenbrock function with its gradient; ``seen`` logs every point."""

    has_gradient = True

    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    @staticmethod
    def fg(x: np.ndarray) -> tuple[float, np.ndarray]:
        a, b = x[:-1], x[1:]
        f = float(np.sum(100.0 * (b - a * a) ** 2 + (1.0 - a) ** 2))
        g = np.zeros_like(x)
        g[:-1] = -400.0 * a * (b - a * a) - 2.0 * (1.0 - a)
        g[1:] += 200.0 * (b - a * a)
        return f, g

    def value(self, x: np.ndarray) -> float:
        self.seen.append(np.array(x))
        return self.fg(x)[0]

    def value_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        self.seen.append(np.array(x))
        return self.fg(x)


CASES = {
    # name: (start, bounds, options)
    "box, active bound": ([-1.2, 0.7, 0.5, 0.3], [(-2.0, 0.8)] * 4, {}),
    "one-sided and free": (
        [-1.2, 1.0, 0.5],
        [(-np.inf, 0.9), (0.0, np.inf), (-np.inf, np.inf)],
        {},
    ),
    "unbounded": ([-1.2, 1.0], [(-np.inf, np.inf)] * 2, {"maxcor": 3}),
    "iteration limit": ([-1.2, 1.0, 0.5], [(-5.0, 5.0)] * 3, {"maxiter": 7}),
    "loose tolerances": ([0.3, -0.4], [(-1.0, 1.0)] * 2, {"ftol": 1e-6, "gtol": 1e-4, "maxls": 5}),
    "scipy defaults": (
        [-1.2, 1.0],
        [(-2.0, 2.0)] * 2,
        {"ftol": None, "gtol": None, "maxcor": None},
    ),
}


@pytest.mark.parametrize("case", CASES)
def test_driver_repeats_scipy_bit_for_bit(case):
    start, bounds, options = CASES[case]
    objective = Rosenbrock()
    params = Parameters.from_values([f"p{i}" for i in range(len(start))], start, bounds)
    ours = minimize(objective, params, "lbfgsb", options=options)

    opts = {"gtol": 1e-10, "ftol": 1e-13, "maxiter": 15000, "maxcor": 10, "maxls": 20, **options}
    opts = {k: v for k, v in opts.items() if v is not None}  # None: scipy's default
    seen: list[np.ndarray] = []

    def fg(x):
        seen.append(np.array(x))
        return Rosenbrock.fg(x)

    ref = scipy_minimize(fg, np.array(start, float), jac=True, method="L-BFGS-B",
                         bounds=bounds, options=opts)  # fmt: skip
    # scipy evaluates its (clipped) start once; minimize evaluates the start once: the same list
    assert len(objective.seen) == len(seen) == ours.nfev == ref.nfev
    for a, b in zip(objective.seen, seen, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ours.x, ref.x)
    assert ours.fun == ref.fun
    assert ours.nit == ref.nit
    assert ours.success == ref.success
    assert ours.message == ref.message


def test_start_outside_the_box_is_clipped_then_evaluated():
    """Parameters clip a start into its box; the first evaluated point is the clipped start."""
    objective = Rosenbrock()
    params = Parameters.from_values(["a", "b"], [1.5, 0.5], [(0.6, 2.0), (0.0, 2.0)])
    params = params.with_values([0.5, 0.5], clip=True)
    result = minimize(objective, params, "lbfgsb")
    np.testing.assert_array_equal(objective.seen[0], [0.6, 0.5])
    assert result.success
    np.testing.assert_allclose(result.x, [1.0, 1.0], atol=1e-6)


class NoGradient(Objective):
    def value(self, x: np.ndarray) -> float:
        return float(np.sum((x - 0.25) ** 2))


def test_objectives_without_a_gradient_use_scipys_differencing_driver():
    params = Parameters.from_values(["a", "b"], [0.0, 1.0], [(-1.0, 1.0)] * 2)
    result = minimize(NoGradient(), params, "lbfgsb")
    assert result.success
    np.testing.assert_allclose(result.x, [0.25, 0.25], atol=1e-6)
