"""Starting points: the Sobol domain scan, labels, continuation vs cold starts, budgets."""

from __future__ import annotations

import numpy as np
import pytest

from approxlab.errors import ApproxlabError
from approxlab.fitting.objectives import Objective
from approxlab.fitting.parameters import Parameters
from approxlab.fitting.starts import Start, StartPlan, fit_from_starts, scan
from approxlab.sphere import sobol_points
from tests._fitting_models import _one_blas_thread

__all__ = ["_one_blas_thread"]  # the autouse fixture


class DoubleWell(Objective):
    """f(x) = (x^2 - 1)^2 + 0.3 x: minima near x = -1 (the global one) and x = +1."""

    has_gradient = True

    def value(self, x):
        return float((x[0] ** 2 - 1.0) ** 2 + 0.3 * x[0])

    def value_and_grad(self, x):
        return self.value(x), np.array([4.0 * x[0] * (x[0] ** 2 - 1.0) + 0.3])


PARAMS = Parameters.from_values(("x",), [0.0], [(-2.0, 2.0)])


def test_scan_keeps_the_lowest_sobol_candidates():
    starts = scan(DoubleWell(), PARAMS, candidates=32, keep=3, seed=5)
    # The same candidates by hand: the scan is a seeded Sobol set over the box.
    xs = -2.0 + 4.0 * sobol_points(32, 1, seed=5)[:, 0]
    values = (xs**2 - 1.0) ** 2 + 0.3 * xs
    best = xs[np.argsort(values)[:3]]
    assert [s.label for s in starts] == ["scan-1", "scan-2", "scan-3"]
    np.testing.assert_array_equal([s.x[0] for s in starts], best)
    with pytest.raises(ApproxlabError, match="needs finite bounds on every free parameter"):
        scan(DoubleWell(), Parameters.from_values(("x",), [0.0]))

    class Broken(DoubleWell):
        def value(self, x):
            return np.nan if x[0] > 1.5 else super().value(x)

    with pytest.raises(ApproxlabError, match="non-finite value at the scan point"):
        scan(Broken(), PARAMS, candidates=32)


def test_plan_labels_and_scan_cost():
    plan = StartPlan(scan=2, scan_candidates=16)
    starts, spent = plan.starts(DoubleWell(), PARAMS, guess=np.array([0.5]), hint=np.array([1.0]))
    assert [s.label for s in starts] == ["guess", "scan-1", "scan-2", "continuation"]
    assert spent == 16
    starts, spent = StartPlan().starts(DoubleWell(), PARAMS)
    assert [s.label for s in starts] == ["given"] and spent == 0
    no_hint = StartPlan(continuation=True).starts(DoubleWell(), PARAMS, guess=np.array([0.5]))[0]
    assert [s.label for s in no_hint] == ["guess"]


@pytest.mark.parametrize(
    ("guess", "hint", "winner", "x_star"),
    [(-0.9, 0.9, "guess", -1.0), (0.9, -0.9, "continuation", -1.0)],
)
def test_continuation_only_wins_when_it_is_better(guess, hint, winner, x_star):
    starts = [Start("guess", np.array([guess])), Start("continuation", np.array([hint]))]
    best, runs = fit_from_starts(DoubleWell(), PARAMS, starts, "lbfgsb", extra_nfev=5)
    assert best.start == winner
    assert best.x[0] == pytest.approx(x_star, abs=0.05)  # the global minimum is near -1
    assert best.fun == min(r.fun for r in runs)
    assert best.nfev == sum(r.nfev for r in runs) + 5
    assert [r.start for r in runs] == ["guess", "continuation"]


def test_starts_are_clipped_into_the_box_and_budgets_apply_per_start():
    starts = [Start("continuation", np.array([7.0])), Start("guess", np.array([-0.5]))]
    best, runs = fit_from_starts(DoubleWell(), PARAMS, starts, "nelder-mead", max_nfev=5)
    np.testing.assert_array_equal(runs[0].x_start, [2.0])
    assert all(r.nfev <= 5 for r in runs) and best.nfev == sum(r.nfev for r in runs)


def test_plan_errors():
    with pytest.raises(ApproxlabError) as err:
        StartPlan(scan=10, scan_candidates=8)
    assert str(err.value) == (
        "The 'scan' parameter of StartPlan must be <= scan_candidates (8); got 10."
    )
    with pytest.raises(ApproxlabError, match="gives no start"):
        StartPlan(guess=False).starts(DoubleWell(), PARAMS)
    with pytest.raises(ApproxlabError, match="must not be empty"):
        fit_from_starts(DoubleWell(), PARAMS, [], "lbfgsb")


class _Wells(Objective):
    """(x^2 - 1)^2 + tilt x: two basins, the one at x ~ -1 lower for tilt > 0."""

    has_gradient = True

    def __init__(self, tilt: float) -> None:
        self.tilt, self.calls = tilt, 0

    def value(self, x):
        self.calls += 1
        return float((x[0] ** 2 - 1.0) ** 2 + self.tilt * x[0])

    def value_and_grad(self, x):
        return self.value(x), np.array([4.0 * x[0] * (x[0] ** 2 - 1.0) + self.tilt])


@pytest.mark.parametrize("guess, hint, polished", [(-0.8, 0.9, True), (0.8, -0.9, False)])
def test_coarse_cold_starts_are_polished_only_where_they_can_win(guess, hint, polished):
    full, coarse = _Wells(0.3), _Wells(0.31)  # the coarse estimate: a slightly other tilt
    params = Parameters.from_values(("x",), [0.0], [(-2.0, 2.0)])
    starts = [Start("guess", np.array([guess])), Start("continuation", np.array([hint]))]
    best, results = fit_from_starts(full, params, starts, "lbfgsb", coarse=coarse)
    # The lower basin (x ~ -1.04, value ~ -0.30) wins either way, on the full objective.
    assert best.x[0] == pytest.approx(-1.0359, abs=1e-3) and best.fun == pytest.approx(
        full.value(best.x)
    )
    assert best.start == ("guess" if polished else "continuation")
    guess_result = results[0]
    assert guess_result.fun == pytest.approx(full.value(guess_result.x))  # a full-set value
    # The full objective ran for the continuation, the one check and (if polished) the polish.
    assert best.nfev == sum(r.nfev for r in results) and coarse.calls > 0
    assert full.calls == results[1].nfev + 1 + (guess_result.nfev - coarse.calls - 1) + 2
