"""Issue 3's benchmark: a 32 x 32 sweep of a 3-parameter SG lobe (SphericalGaussian(in_plane=True):
angle, sharpness, amplitude) fitted to the GGX lobe with 32768 directions per cell on 2 cores,
against the naive baseline (bench/_lobe_baseline.py) on a subset of cells in the same run.

The engine's fit: L-BFGS-B with the exact gradient of the closed-form relative L2 objective in
Gauss-Newton-scaled coordinates, from the guess and the neighbour's solution (continuation along
cos_theta). APPROXLAB_BENCH_GRID / _SUBSET shrink the run (the defaults are the issue's).
"""

from __future__ import annotations

import importlib.util
import os
import time
from pathlib import Path

import numpy as np

from approxlab.domain import Axis, Domain
from approxlab.fitting.executors import LocalExecutor
from approxlab.fitting.problem import LobeFitProblem
from approxlab.fitting.starts import StartPlan
from approxlab.fitting.sweep import cell_seed, sweep
from approxlab.models import SphericalGaussian

SAMPLES = 32768
WORKERS = 2


def _baseline():
    path = Path(__file__).with_name("_lobe_baseline.py")
    spec = importlib.util.spec_from_file_location("_lobe_baseline", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def compare(problem: LobeFitProblem, domain: Domain, subset_size: int, seed: int = 0) -> dict:
    """Sweep ``problem`` over ``domain`` on WORKERS processes and run the naive baseline on a
    subset of its cells (one process, so its cells/s is doubled for 2 cores: the baseline is
    embarrassingly parallel too). Figures are ratios measured in this run."""
    base = _baseline()
    with LocalExecutor(WORKERS) as executor:
        started = time.perf_counter()
        table = sweep(problem, domain, seed=seed, executor=executor, continuation="cos_theta",
                      direction="descending")  # fmt: skip
        wall = time.perf_counter() - started
    naive = []
    flat_errors = table["error"].values.ravel()
    ours = []
    for flat, coords in base.subset(domain, subset_size):
        naive.append(base.naive_cell(problem, coords, cell_seed(seed, flat)))
        ours.append(float(flat_errors[flat]))
    naive_seconds = sum(n["seconds"] for n in naive)
    naive_cells_per_s = WORKERS * len(naive) / naive_seconds
    cells_per_s = domain.size / wall
    nfev = int(table["nfev"].values.sum())
    naive_err = np.array([n["error"] for n in naive])
    return {
        "cells": domain.size,
        "samples": problem.samples,
        "wall_s": round(wall, 2),
        "cells_per_s": round(cells_per_s, 2),
        "evals_per_s": round(nfev / wall, 1),
        "nfev_per_cell": round(nfev / domain.size, 1),
        "naive_cells": len(naive),
        "naive_cells_per_s_2cores": round(naive_cells_per_s, 3),
        "naive_evals_per_s_2cores": round(
            WORKERS * sum(n["nfev"] for n in naive) / naive_seconds, 1
        ),
        "naive_nfev_per_cell": round(float(np.mean([n["nfev"] for n in naive])), 1),
        "speedup_cells_per_s": round(cells_per_s / naive_cells_per_s, 1),
        "error_median_ours_subset": round(float(np.median(ours)), 5),
        "error_median_naive_subset": round(float(np.median(naive_err)), 5),
        "cells_ours_not_worse": int(np.sum(np.array(ours) <= naive_err * (1 + 1e-3))),
        "error_worst_excess": round(float(np.max(np.array(ours) - naive_err)), 5),
    }


def main() -> dict:
    from threadpoolctl import threadpool_limits

    grid = int(os.environ.get("APPROXLAB_BENCH_GRID", 32))
    count = int(os.environ.get("APPROXLAB_BENCH_SUBSET", 16))
    domain = Domain([Axis("roughness", grid), Axis("cos_theta", grid)])
    problem = LobeFitProblem(
        SphericalGaussian(in_plane=True),
        samples=SAMPLES,
        norm="relative-l2",
        method="lbfgsb",
        starts=StartPlan(guess=True, continuation=True),
        max_nfev=2000,
    )
    with threadpool_limits(1):
        return compare(problem, domain, count)


if __name__ == "__main__":
    for key, value in main().items():
        print(f"{key}: {value}")
