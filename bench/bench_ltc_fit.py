"""The full 64x64 GGX LTC fit: the published procedure and approxlab's choices, on 2 workers.

Figures: wall time of each full table (the published procedure's target is < 15 s on 2 cores; the
authors' C++ fitter takes 76.7 s on one core of a comparable machine, measured once, not here),
the per-evaluation cost of the fused numba objective against the plain numpy reference path
measured in this run (the baseline), and the quality figures of docs/ltc.md: agreement with the
published table and the independent L3 comparison.
"""

from __future__ import annotations

import time

import numpy as np

from approxlab.cases import ltc as C
from approxlab.cases import ltc_kernels as K

CPP_SECONDS = 76.7  # the authors' fitter, one core (shared/reference/ltc_ggx/README.md)
TARGET_SECONDS = 15.0


def _eval_rates() -> dict[str, float]:
    # One mid-table cell, the published objective at fixed parameters: numba vs numpy.
    coords = {"roughness": 0.5, "cos_theta": 0.6}
    v, alpha = C.cell_view(**coords)
    u = C.uniforms(32)
    base = C.cosine_directions(u)
    d, f, p = K.brdf_samples(v[0], v[2], alpha, u)
    mag, _fres, avg = K.average_terms(v[0], v[2], d, f, p)
    params = np.array([0.3, 0.28, 0.05])
    m = K.ltc_matrix(*params, avg[0], avg[2])
    K.error_resampled(m, mag, base, d, f, p, v[0], v[2], alpha, 3)
    reps = 2000
    t0 = time.perf_counter()
    for _ in range(reps):
        K.error_resampled(m, mag, base, d, f, p, v[0], v[2], alpha, 3)
    numba_s = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(20):
        C.mis_error_numpy(params, **coords, average_dir=avg, magnitude=mag)
    numpy_s = (time.perf_counter() - t0) / 20
    return {"eval_us_numba": numba_s * 1e6, "eval_us_numpy": numpy_s * 1e6}


def main() -> dict:
    out: dict[str, float | str] = {}
    rates = _eval_rates()
    out.update({k: round(v, 2) for k, v in rates.items()})
    out["numpy_over_numba_eval"] = round(rates["eval_us_numpy"] / rates["eval_us_numba"], 1)

    published = C.load_published()
    tables = {}
    for name in ("published", "approxlab"):
        t0 = time.perf_counter()
        tables[name] = C.fit_table(C.VARIANTS[name], workers=2)
        wall = time.perf_counter() - t0
        out[f"{name}_wall_s"] = round(wall, 2)
        out[f"{name}_nfev_per_cell"] = round(float(tables[name]["nfev"].mean()), 1)
        out[f"{name}_ms_per_cell_2_workers"] = round(1e3 * wall / tables[name]["nfev"].size, 3)
    out["published_wall_over_target"] = round(out["published_wall_s"] / TARGET_SECONDS, 3)
    out["cpp_over_published_wall"] = round(CPP_SECONDS / out["published_wall_s"], 2)
    out["cpp_over_approxlab_wall"] = round(CPP_SECONDS / out["approxlab_wall_s"], 2)
    out["approxlab_over_published_wall"] = round(
        out["approxlab_wall_s"] / out["published_wall_s"], 2
    )

    cmp = C.compare_matrices(tables["published"]["M"].values, published["M"].values)
    out["reproduction_rel_diff_median"] = float(f"{cmp['median']:.3g}")
    out["reproduction_rel_diff_p95"] = float(f"{cmp['p95']:.3g}")
    out["reproduction_worst_cells"] = str(cmp["worst"][:5])
    diff = np.abs(tables["published"]["magnitude"].values - published["magnitude"].values)
    out["magnitude_max_abs_diff"] = float(f"{diff.max():.3g}")

    errors = C.independent_errors(
        [
            (published["M"].values, published["magnitude"].values),
            (tables["published"]["M"].values, tables["published"]["magnitude"].values),
            (tables["approxlab"]["M"].values, tables["approxlab"]["magnitude"].values),
        ],
        samples=4096,
    )
    rel = errors["relative"]
    out["rel_l3_mean_published_table"] = float(f"{rel[0].mean():.5g}")
    out["rel_l3_mean_published_procedure"] = float(f"{rel[1].mean():.5g}")
    out["rel_l3_mean_approxlab"] = float(f"{rel[2].mean():.5g}")
    out["approxlab_no_worse_fraction"] = float(f"{C.no_worse(errors, 2).mean():.4f}")
    out["procedure_no_worse_fraction"] = float(f"{C.no_worse(errors, 1).mean():.4f}")
    # The fitted shapes alone: every table judged with approxlab's (96^2) magnitude.
    mag = tables["approxlab"]["magnitude"].values
    common = C.independent_errors(
        [(published["M"].values, mag), (tables["approxlab"]["M"].values, mag)], samples=4096
    )
    out["common_magnitude_rel_l3_mean_published"] = float(f"{common['relative'][0].mean():.5g}")
    out["common_magnitude_rel_l3_mean_approxlab"] = float(f"{common['relative'][1].mean():.5g}")
    out["common_magnitude_approxlab_no_worse_fraction"] = float(
        f"{C.no_worse(common, 1).mean():.4f}"
    )
    return out


if __name__ == "__main__":
    for key, value in main().items():
        print(f"{key}: {value}")
