"""The naive baseline of the lobe-fit benchmarks: what a straightforward fitting script does.

Per cell, exactly this (the timed part is all of it):

1. the point set, in plain numpy: the engine's own recipe (90 % VNDF directions, 10 % uniform on
   the sphere, scrambled Sobol with the cell's seed, half of each plus their y-mirror images
   when the problem mirrors, balance-heuristic weights), drawn with the array samplers
   ``sample_vndf``/``pdf_vndf`` of ``references.sampling``, so both fitters integrate over the
   same directions and their errors are comparable cell by cell (the baseline evaluates every
   one of them: it does not fold the mirror pairs);
2. the objective, the pure Monte Carlo L2 sum sum_i w_i (g(l_i) - f(l_i))^2, where every call
   re-evaluates the GGX lobe f with ``references.ggx.lobe_reference`` (D G2 / (4 n.v) composed
   from the public numpy pieces) and the model g with the library's ``model.eval``;
3. ``scipy.optimize.minimize(method="Nelder-Mead", bounds=the model's box)`` with scipy's default
   options (xatol = fatol = 1e-4, at most 200 x (parameters) iterations) from the model's guess
   (a cold start: no scan, no continuation).

The reported error is the engine's relative L2 estimate on the same point set (the engine's
``relative_l2``, outside the timed part). ``variant="fused"`` swaps step 2's lobe for the fused
numba kernel (``GGX.eval``), the baseline of the earlier measurement, kept as a second figure.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import minimize

from approxlab.fitting.problem import LobeFitProblem
from approxlab.references.ggx import GGX, alpha_from_roughness, lobe_reference
from approxlab.references.sampling import pdf_vndf, sample_vndf
from approxlab.sphere import sobol_points, uniform_sphere, view_direction


def _stream_seeds(seed: int, count: int) -> list[int]:
    """The engine's per-strategy seeds (fitting.objectives), so the directions are the same."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(count)]


def naive_points(problem: LobeFitProblem, coords: dict[str, float], seed: int):
    """(view, alpha, dirs, weights) of the cell, built with the numpy array samplers."""
    v = view_direction(coords["cos_theta"])
    alpha = float(alpha_from_roughness(coords["roughness"]))
    n_uniform = problem.uniform_count()
    n_vndf = problem.samples - n_uniform
    drawn = 2 if problem.mirror else 1  # mirrored: half the points, then their mirror images
    s_vndf, s_uniform = _stream_seeds(seed, 2)
    dirs = np.concatenate(
        [
            sample_vndf(v, alpha, sobol_points(n_vndf // drawn, 2, seed=s_vndf)),
            uniform_sphere(sobol_points(n_uniform // drawn, 2, seed=s_uniform)),
        ]
    )
    if problem.mirror:
        dirs = np.concatenate([dirs, dirs * [1.0, -1.0, 1.0]])
    # every pdf evaluated at every direction (the naive way; the engine copies the mirrors')
    weights = 1.0 / (n_vndf * pdf_vndf(v, dirs, alpha) + n_uniform / (4.0 * np.pi))
    return v, alpha, dirs, weights


def naive_cell(
    problem: LobeFitProblem, coords: dict[str, float], seed: int, variant: str = "numpy"
) -> dict[str, float]:
    """Fit one cell the naive way; returns its wall time, evaluations and relative L2 error."""
    started = time.perf_counter()
    v, alpha, dirs, weights = naive_points(problem, coords, seed)
    if variant == "numpy":
        lobe = lambda: lobe_reference(v, dirs, alpha, g2=problem.g2)  # noqa: E731
    else:
        ggx = GGX(alpha=alpha, g2=problem.g2)
        lobe = lambda: ggx.eval(v, dirs)  # noqa: E731
    f1 = float(weights @ lobe())  # the albedo estimate the models' guess and bounds take
    model = problem.cell_model(f1)
    context = {"view": v, "alpha": alpha, "albedo": f1}
    if getattr(model, "amplitude", None) == "equal-energy":
        context.pop("albedo")  # the model carries it
    x0 = model.guess(**context)
    bounds = model.default_bounds(**context)
    lo, hi = (np.array(b) for b in zip(*bounds, strict=True))
    count = [0]

    def l2(x: np.ndarray) -> float:
        count[0] += 1
        f = lobe()  # the reference, again, at every call
        g = model.eval(np.clip(x, lo, hi), dirs)
        return float(weights @ (g - f) ** 2)

    res = minimize(l2, x0, method="Nelder-Mead", bounds=bounds)
    seconds = time.perf_counter() - started
    x = np.clip(res.x, lo, hi)
    return {
        "seconds": seconds,
        "nfev": count[0],
        "error": problem.objective(coords, seed).relative_l2(x),
    }


def subset(domain, count: int) -> list[tuple[int, dict[str, float]]]:
    """``count`` cells spread evenly over the domain (flat index, coordinates)."""
    cells = list(domain.cells())
    picks = np.linspace(0, len(cells) - 1, count).round().astype(int)
    return [(int(np.ravel_multi_index(cells[i][0], domain.shape)), cells[i][1]) for i in picks]
