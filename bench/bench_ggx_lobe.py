"""GGX lobe throughput: the library's fused lobe against a straightforward numpy composition.

The baseline is what one writes first: the textbook D, Lambda and G2 with their tan^2 theta, each
a separate array, then D G2 / (4 n.v). Both run in this process on the same 1M direction pairs;
the figures are evaluations per second and their ratio. Also reported: the library's brute-force
numpy path (``lobe_reference``), and the time of a 32 x 32 DFG table at 4096 samples per cell by
the fused kernel and by the numpy path.
"""

from __future__ import annotations

import time

import numpy as np

from approxlab.references.ggx import alpha_from_roughness, lobe, lobe_reference
from approxlab.references.integrals import dfg, dfg_reference
from approxlab.sphere import sobol_directions

N = 1 << 20
REPEATS = 5


def _naive_lobe(v: np.ndarray, l: np.ndarray, alpha: float) -> np.ndarray:
    h = v + l
    h = h / np.linalg.norm(h, axis=-1, keepdims=True)
    cos2_h = h[:, 2] ** 2
    d = alpha**2 / (np.pi * (cos2_h * (alpha**2 - 1.0) + 1.0) ** 2)
    tan2_v = (1.0 - v[:, 2] ** 2) / v[:, 2] ** 2
    tan2_l = (1.0 - l[:, 2] ** 2) / l[:, 2] ** 2
    lambda_v = (np.sqrt(1.0 + alpha**2 * tan2_v) - 1.0) / 2.0
    lambda_l = (np.sqrt(1.0 + alpha**2 * tan2_l) - 1.0) / 2.0
    g2 = 1.0 / (1.0 + lambda_v + lambda_l)
    f = d * g2 / (4.0 * v[:, 2])
    return np.where((v[:, 2] > 0) & (l[:, 2] > 0), f, 0.0)


def _best_rate(fn, *args) -> float:
    best = np.inf
    for _ in range(REPEATS):
        start = time.perf_counter()
        fn(*args)
        best = min(best, time.perf_counter() - start)
    return N / best


def main() -> dict:
    v, l = sobol_directions(N, seed=1), sobol_directions(N, seed=2)
    v[:, 2] = np.abs(v[:, 2]) + 1e-3  # views above the surface (the baseline divides by v_z)
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    alpha = 0.3
    lobe(v[:8], l[:8], alpha)  # compile (or load the cached kernel) outside the timing
    with np.errstate(all="ignore"):  # the naive form divides by zero at l_z = 0
        naive = _naive_lobe(v, l, alpha)
        err = np.max(np.abs(lobe(v, l, alpha) - naive) / np.maximum(naive, 1e-300))
        naive_rate = _best_rate(_naive_lobe, v, l, alpha)
    fused_rate = _best_rate(lobe, v, l, alpha)
    reference_rate = _best_rate(lobe_reference, v, l, alpha)

    roughness = (np.arange(32) + 0.5) / 32
    mu = (np.arange(32) + 0.5) / 32
    dfg(mu[:2], 0.5, samples=64)
    table = (mu[None, :], alpha_from_roughness(roughness)[:, None])
    table_s, table_numpy_s = np.inf, np.inf
    for _ in range(3):
        start = time.perf_counter()
        dfg(*table, samples=4096)
        table_s = min(table_s, time.perf_counter() - start)
        start = time.perf_counter()
        dfg_reference(*table, samples=4096)
        table_numpy_s = min(table_numpy_s, time.perf_counter() - start)
    return {
        "lobe_evals_per_s": round(fused_rate),
        "numpy_naive_evals_per_s": round(naive_rate),
        "lobe_reference_evals_per_s": round(reference_rate),
        "ratio_lobe_vs_naive": round(fused_rate / naive_rate, 2),
        "ratio_lobe_reference_vs_naive": round(reference_rate / naive_rate, 2),
        "max_rel_diff_lobe_vs_naive": float(f"{err:.3g}"),
        "dfg_table_32x32x4096_s": round(table_s, 3),
        "dfg_table_numpy_path_s": round(table_numpy_s, 3),
        "ratio_dfg_fused_vs_numpy": round(table_numpy_s / table_s, 2),
    }


if __name__ == "__main__":
    for key, value in main().items():
        print(f"{key}: {value}")
