"""The naive baseline of the lobe-fit benchmarks: what a first fitter does.

scipy Nelder-Mead (its default tolerances and budget) from a cold start (the model's guess), on
an objective that re-evaluates the GGX lobe at every call: the pure-MC L2 sum
sum_i w_i (g(l_i) - f(l_i))^2 on the cell's point set, f recomputed each time. The error of both
fitters is the same relative L2 estimate on the same point set, so the comparison is at equal
error.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import minimize

from approxlab.fitting.problem import LobeFitProblem
from approxlab.references.ggx import alpha_from_roughness
from approxlab.sphere import view_direction


def naive_cell(problem: LobeFitProblem, coords: dict[str, float], seed: int) -> dict[str, float]:
    """Fit one cell the naive way; returns its wall time, evaluations and relative L2 error."""
    started = time.perf_counter()
    objective = problem.objective(coords, seed)
    points, model = objective.points, objective.model
    lobe = points.reference
    mu = coords["cos_theta"]
    context = {
        "view": view_direction(mu),
        "alpha": float(alpha_from_roughness(coords["roughness"])),
        "albedo": points.f1,
    }
    x0 = model.guess(**context)
    bounds = model.default_bounds(**context)
    count = [0]

    def l2(x: np.ndarray) -> float:
        count[0] += 1
        f = lobe(points.dirs)  # the reference, again, at every call
        g = model.eval(np.clip(x, *zip(*bounds, strict=True)), points.dirs)
        return float(points.weights @ (g - f) ** 2)

    res = minimize(l2, x0, method="Nelder-Mead", bounds=bounds)
    x = np.clip(res.x, *zip(*bounds, strict=True))
    return {
        "seconds": time.perf_counter() - started,
        "nfev": count[0],
        "error": objective.relative_l2(x),
    }


def subset(domain, count: int) -> list[tuple[int, dict[str, float]]]:
    """``count`` cells spread evenly over the domain (flat index, coordinates)."""
    cells = list(domain.cells())
    picks = np.linspace(0, len(cells) - 1, count).round().astype(int)
    return [(int(np.ravel_multi_index(cells[i][0], domain.shape)), cells[i][1]) for i in picks]
