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
    """(x^2 - 1)^2 + tilt x + offset: two basins, the one at x ~ -1 lower for tilt > 0."""

    has_gradient = True

    def __init__(self, tilt: float, offset: float = 0.0) -> None:
        self.tilt, self.offset, self.calls = tilt, offset, 0

    def value(self, x):
        self.calls += 1
        return float((x[0] ** 2 - 1.0) ** 2 + self.tilt * x[0] + self.offset)

    def value_and_grad(self, x):
        return self.value(x), self.grad(x)

    def grad(self, x):
        return np.array([4.0 * x[0] * (x[0] ** 2 - 1.0) + self.tilt])


WELL_PARAMS = Parameters.from_values(("x",), [0.0], [(-2.0, 2.0)])


def _coarse_fit(full, coarse, *xs):
    labels = ["guess", "continuation", "scan-1"][: len(xs)]
    starts = [Start(label, np.array([x])) for label, x in zip(labels, xs, strict=True)]
    best, results = fit_from_starts(full, WELL_PARAMS, starts, "lbfgsb", coarse=coarse)
    return best, results, full.calls  # the calls before the checks below evaluate full again


@pytest.mark.parametrize("guess, hint, winner", [(-0.8, 0.9, "guess"), (0.8, -0.9, "continuation")])
def test_coarse_first_refines_every_start_and_polishes_only_the_lowest(guess, hint, winner):
    full, coarse = _Wells(0.3), _Wells(0.31)  # the coarse estimate: a slightly other tilt
    best, results, full_calls = _coarse_fit(full, coarse, guess, hint)
    # The lower basin (x ~ -1.04, value ~ -0.30) wins either way, polished on the full objective.
    assert best.start == winner
    assert best.x[0] == pytest.approx(-1.0359, abs=1e-3)
    assert abs(full.grad(best.x)[0]) < 1e-6
    # The other start stays at its coarse minimum (the upper basin, ~0.6 higher: not polished)
    # and carries its full value.
    other = results[1 if winner == "guess" else 0]
    assert other.x[0] == pytest.approx(0.96, abs=0.02)
    assert abs(coarse.grad(other.x)[0]) < 1e-6 < abs(full.grad(other.x)[0])
    for r in results:
        assert r.fun == pytest.approx(full.value(r.x), rel=1e-15)
    # Every evaluation counted once: the coarse fits, one full check per start, one polish.
    assert best.nfev == sum(r.nfev for r in results) == coarse.calls + full_calls
    polished = results[0 if winner == "guess" else 1]
    assert full_calls == 2 + (polished.nfev - 1 - (coarse.calls - (other.nfev - 1)))


def test_coarse_minima_of_one_basin_are_polished_once():
    full, coarse = _Wells(0.3), _Wells(0.31)
    best, results, _ = _coarse_fit(full, coarse, -0.8, -1.3)
    # both reach the coarse minimum ~ -1.0367; the lower is polished to the full one, ~ -1.0359
    polished = [abs(full.grad(r.x)[0]) < 1e-6 for r in results]
    assert sorted(polished) == [False, True]
    assert abs(coarse.grad(results[polished.index(False)].x)[0]) < 1e-6
    assert best.x[0] == pytest.approx(-1.0359, abs=1e-3)


def test_distinct_coarse_minima_within_the_margin_are_both_polished():
    # Basins whose full values at the coarse minima are 4e-4 apart on a value ~1: within
    # POLISH_MARGIN (1e-3), so both get polished (the coarse estimate, of opposite tilt, even
    # ranks them the other way round); the lower full minimum wins.
    full, coarse = _Wells(2e-4, offset=1.0), _Wells(-2e-4, offset=1.0)
    best, results, _ = _coarse_fit(full, coarse, -0.9, 0.9)
    assert all(abs(full.grad(r.x)[0]) < 1e-6 for r in results)
    assert best.start == "guess" and best.x[0] == pytest.approx(-1.0, abs=1e-3)
    # 2 % apart (tilt 1e-2): the full values decide, and only the lower one is polished.
    full, coarse = _Wells(1e-2, offset=1.0), _Wells(-1e-2, offset=1.0)
    best, results, _ = _coarse_fit(full, coarse, -0.9, 0.9)
    assert [abs(full.grad(r.x)[0]) < 1e-6 for r in results] == [True, False]
    assert best.start == "guess" and best.x[0] == pytest.approx(-1.0, abs=1e-2)
