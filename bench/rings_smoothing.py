"""Rings of the hybrid-4 table before and after smoothing (docs/beyond-split-sum.md, "Rings and
smooth tables"): the beyond-split-sum case's hybrid-4 table (16 x 16 cells, 4096 directions,
seed 0), the same sweep with ``smoothing``, their parameter jumps and lobe-space error, and
spheres at r = 0.6 on the five built-in maps with the highlight at 35 and 80 degrees (64 pixels,
128 spp, two reference seeds): the ring detector's statistic and HDR-FLIP per band.

    python bench/rings_smoothing.py --out out/rings --passes 4 --weight 3e-2

Not one of ``bench/run.py``'s benchmarks (it measures fidelity, not speed). Writes rings.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def fit(out: Path, passes: int, weight: float):
    """(unsmoothed, smoothed) hybrid-4 tables; the smoothed sweep resumes the first's cells."""
    from approxlab.cases.beyond_split_sum import (
        SWEEP_ORDER,
        TABLES,
        _problem,
        fit_tables,
        table_domain,
    )
    from approxlab.fitting.executors import make_executor
    from approxlab.fitting.sweep import sweep, sweep_config
    from approxlab.provenance import config_hash

    base = fit_tables(out, names=["hybrid-4"], grid=16, samples=4096, workers=2)["hybrid-4"]
    problem = _problem(TABLES["hybrid-4"], 4096)
    domain = table_domain(16)
    key = config_hash(sweep_config(problem, domain, seed=0, **SWEEP_ORDER))
    with make_executor(2) as executor:
        smooth = sweep(
            problem, domain, seed=0, executor=executor, resume=True,
            checkpoint=out / "checkpoints" / "hybrid-4" / key[:16],
            smoothing={"passes": passes, "weight": weight}, **SWEEP_ORDER,
        )  # fmt: skip
    smooth["albedo"] = base["albedo"]
    return base, smooth, problem


def table_figures(table, problem) -> dict:
    """Lobe-space error and the largest neighbour jumps (LUT encoding, log where smoothed so),
    over the whole table and over roughness >= 0.16 (the two lowest rows are near-mirror)."""
    from approxlab.fitting.smoothing import log_parameters, neighbour_jumps, table_values

    names = list(problem.param_names)
    values = table_values(table, names, problem.lut_layout)
    logs = log_parameters(values)
    values[..., logs] = np.log(values[..., logs])
    error = table["error"].values
    return {
        "error_median": float(np.median(error)),
        "error_mean": float(error.mean()),
        "jumps": neighbour_jumps(values, names),
        "jumps_r_ge_0.16": neighbour_jumps(values[2:], names),
        "log_parameters": [n for n, lg in zip(names, logs, strict=True) if lg],
    }


def spheres(tables: dict) -> dict:
    """Ring test (all ten renders together) and FLIP per band (geometric mean) per method."""
    from approxlab.cases.beyond_split_sum import shader_table
    from approxlab.render.compare import load_maps, render_highlight
    from approxlab.render.metrics import band_masks, flip_map
    from approxlab.render.prefilter import prefilter_gaussian, prefilter_ggx
    from approxlab.render.rings import detect_rings, ring_profile

    shaders = {name: shader_table("hybrid-4", t) for name, t in tables.items()}
    profiles: dict[str, list] = {}
    flips: dict[str, dict[str, list]] = {}
    for env in load_maps(height=128).values():
        chains = (prefilter_gaussian(env), prefilter_ggx(env))
        for theta in (35.0, 80.0):
            args = {"size": 64, "spp": 128}
            images, scene, _ = render_highlight(env, chains, shaders, 0.6, theta, **args, seed=0)
            second = render_highlight(env, chains, {}, 0.6, theta, **args, seed=1)[0]
            ref, ref2 = images.pop("reference"), second["reference"]
            images["reference-vs-reference"] = ref2
            bands = band_masks(scene.theta_v_deg, scene.mask)
            for method, image in images.items():
                noise = method == "reference-vs-reference"
                if not noise:
                    profile = ring_profile(ref, image, scene, reference2=ref2)
                    profiles.setdefault(method, []).append(profile)
                error = flip_map(ref if noise else 0.5 * (ref + ref2), image)
                for band in ("normal", "mid", "grazing"):
                    flips.setdefault(method, {}).setdefault(band, []).append(
                        float(error[bands[band]].mean())
                    )
    out = {}
    for method, bands in flips.items():
        out[method] = {"flip": {b: float(np.exp(np.mean(np.log(v)))) for b, v in bands.items()}}
        if method in profiles:
            test = detect_rings(profiles[method])
            out[method]["rings"] = test.to_dict()
            out[method]["max_statistic"] = float(np.nanmax(test.statistic))
    return out


def main() -> None:
    from approxlab.atomic import write_text

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--passes", type=int, default=4)
    parser.add_argument("--weight", type=float, default=3e-2)
    args = parser.parse_args()
    base, smooth, problem = fit(args.out, args.passes, args.weight)
    result = {
        "settings": {"passes": args.passes, "weight": args.weight},
        "tables": {"unsmoothed": table_figures(base, problem),
                   "smoothed": table_figures(smooth, problem)},
        "spheres": spheres({"unsmoothed": base, "smoothed": smooth}),
    }  # fmt: skip
    write_text(args.out / "rings.json", json.dumps(result, indent=1))
    print(json.dumps(result["spheres"], indent=1))


if __name__ == "__main__":
    main()
