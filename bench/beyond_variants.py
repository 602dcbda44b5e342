"""Which settings of the hybrid-4 table move its images (docs/beyond-split-sum.md, "What made the
difference"): the beyond-split-sum evaluation's hybrid-4 table (16 x 16 cells, 4096 directions,
seed 0) against variants of one setting each, on two reporting maps at the standard preset's
sizes (maps at 512 x 256, sphere 128 px, plane 256 x 128, references at 512 spp, seeds 0 and 1),
roughness 0.3 / 0.6 / 0.8 / 1, highlights at 10 / 40 / 70 / 85 degrees plus the plane:

- the LUT: 32 x 32 cells; a cos_theta axis with the ``square`` mapping (denser at grazing);
  16 roughness x 32 square-mapped cos_theta cells;
- the objective: the relative chi-square at floors 0.1, 0.01 (the default) and 0.001;
- the rows: the chi-square fit on texel-centre roughness rows instead of the evaluation's nodes
  (no row at r = 1).

Prints, per roughness and band, best split-sum FLIP / the table's FLIP (geometric means over
maps and angles, sphere), and per table the cases above the better split-sum variant (at all,
and by more than the case's noise floor). Writes variants.json (the FLIP records).

    python bench/beyond_variants.py --out out/variants

Not one of ``bench/run.py``'s benchmarks (it measures fidelity, not speed).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

ROUGHNESS = (0.3, 0.6, 0.8, 1.0)
HIGHLIGHTS = (10.0, 40.0, 70.0, 85.0)


def variants():
    """name -> (domain, norm, chi2 floor)."""
    from approxlab.cases.beyond_split_sum import ROUGHNESS_LOW
    from approxlab.domain import Axis, Domain

    def rows(n):  # the evaluation's roughness rows (nodes from ROUGHNESS_LOW to 1)
        return Axis("roughness", n, low=ROUGHNESS_LOW, sampling="node")

    square = {"mapping": "square"}
    grid16 = Domain([rows(16), Axis("cos_theta", 16)])
    return {
        "lut-32": (Domain([rows(32), Axis("cos_theta", 32)]), "relative-l2", None),
        "lut-16-square": (Domain([rows(16), Axis("cos_theta", 16, **square)]), "relative-l2", None),
        "lut-16x32-square": (
            Domain([rows(16), Axis("cos_theta", 32, **square)]), "relative-l2", None
        ),
        **{
            f"chi2-floor-{f:g}": (grid16, "relative-chi2", f) for f in (0.1, 0.01, 0.001)
        },
        # texel-centre roughness rows (the last at 0.969): what an r = 1 pixel reads without
        # a node row at 1; with the chi-square fit, to compare with chi2-floor-0.01
        "chi2-rows-centre": (
            Domain([Axis("roughness", 16), Axis("cos_theta", 16)]), "relative-chi2", None
        ),
    }  # fmt: skip


def fit(out: Path, name: str, domain, norm: str, floor, executor):
    from approxlab.cases.beyond_split_sum import SWEEP_ORDER
    from approxlab.fitting.problem import LobeFitProblem
    from approxlab.fitting.sweep import sweep
    from approxlab.fitting.table import read_table, with_albedo, write_table
    from approxlab.models.hybrid import HybridLobes

    path = out / f"{name}.nc"
    if path.exists():
        return read_table(path)
    model = HybridLobes(3, amplitude="equal-energy")
    problem = LobeFitProblem(model, norm=norm, chi2_floor=floor, samples=4096, method="lbfgsb")
    table = with_albedo(
        sweep(problem, domain, seed=0, executor=executor, **SWEEP_ORDER), samples=16384
    )
    write_table(table, path)
    return table


def main() -> None:
    from approxlab.cases.beyond_casewise import case_ratios
    from approxlab.cases.beyond_split_sum import fit_tables, shader_table
    from approxlab.fitting.executors import make_executor
    from approxlab.render.compare import compare, geometric_means, load_maps
    from approxlab.render.validate import BASELINES

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/variants"))
    parser.add_argument("--maps", default="sunset,city")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    base = fit_tables(args.out, names=["hybrid-4"], grid=16, samples=4096, workers=2)
    tables = {"hybrid-4": shader_table("hybrid-4", base["hybrid-4"])}
    with make_executor(2) as executor:
        for name, (domain, norm, floor) in variants().items():
            table = fit(args.out, name, domain, norm, floor, executor)
            tables[name] = shader_table("hybrid-4", table)
    maps = load_maps(args.maps.split(","), height=256)
    records, _ = compare(
        maps, tables, roughness=ROUGHNESS, highlights=HIGHLIGHTS, size=128, spp=512,
        seed=0, noise_seed=1, scenes=("sphere", "plane"),
    )  # fmt: skip
    (args.out / "variants.json").write_text(json.dumps(records))
    means = geometric_means(records)
    names = list(tables)
    print("| roughness | band | " + " | ".join(names) + " | noise floor |")
    print("| --- | --- |" + " --- |" * (len(names) + 1))
    for r in ROUGHNESS:
        for band in ("normal", "mid", "grazing"):
            best = min(means[(r, b, band)] for b in BASELINES)
            gains = " | ".join(f"{best / means[(r, m, band)]:.2f}" for m in names)
            print(f"| {r:g} | {band} | {gains} | {means[(r, 'reference-noise', band)]:.4f} |")
    cases = case_ratios(records)
    for m in names:
        mine = [c for c in cases if c["method"] == m]
        above = sum(c["above"] for c in mine)
        beyond = sum(c["above_noise"] for c in mine)
        print(
            f"{m}: {above} of {len(mine)} cases above the better split-sum, {beyond} beyond noise"
        )


if __name__ == "__main__":
    main()
