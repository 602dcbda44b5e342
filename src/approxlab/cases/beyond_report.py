"""The beyond-split-sum report: report.md and the per-case ratio heat map.

The page says which maps chose and which report, the noise floor per band next to every table,
the counts of cases where each method is above the better split-sum variant (at all, and by more
than the noise floor), the geometric means on the reporting maps, and the chosen model's ratio
for every case (``*`` above 1, ``**`` above 1 + noise), and per method and roughness whether the
ring detector finds a ring on its spheres (cases/beyond_rings.py).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_path, write_text
from ..render.compare import BANDS, NOISE_METHOD
from .beyond_budget import GAIN_TARGETS, budget_table
from .beyond_rings import ring_table

HEATMAP = "ratios.png"
#: Each method's worst reporting case: the reference, both split-sum variants, every method.
WORST_FIGURE = "worst.png"


def _rows(cases: Sequence[Mapping[str, Any]], maps: Sequence[str]) -> list[tuple]:
    seen = {(c["env"], c["scene"], c["highlight_deg"]) for c in cases}
    order = {m: i for i, m in enumerate(maps)}
    return sorted(seen, key=lambda k: (order.get(k[0], len(order)), k[1] != "sphere", k[2]))


def _cols(cases: Sequence[Mapping[str, Any]]) -> list[tuple[str, float]]:
    rough = sorted({c["roughness"] for c in cases})
    return [(b, r) for b in BANDS for r in rough]


def heatmap(
    cases: Sequence[Mapping[str, Any]], maps: Sequence[str], path: str | os.PathLike[str]
) -> Path:
    """One panel per method: rows (map, scene, highlight), columns (band, roughness), colour
    log2(ratio) (blue: better than the better split-sum variant); a cross marks a case above it by
    more than the noise floor, a dot one above it within the noise."""
    import matplotlib.figure

    methods = sorted({c["method"] for c in cases})
    rows, cols = _rows(cases, maps), _cols(cases)
    ncol = min(5, len(methods))
    nrow = -(-len(methods) // ncol)
    fig = matplotlib.figure.Figure(
        figsize=(0.25 * len(cols) * ncol + 2, 0.16 * len(rows) * nrow + 1.5), layout="constrained"
    )
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    index = {
        (c["method"], (c["env"], c["scene"], c["highlight_deg"]), (c["band"], c["roughness"])): c
        for c in cases
    }
    image = None
    for ax, method in zip(axes, methods, strict=False):
        grid = np.full((len(rows), len(cols)), np.nan)
        for i, row in enumerate(rows):
            for j, col in enumerate(cols):
                c = index.get((method, row, col))
                if c is None:
                    continue
                grid[i, j] = np.log2(c["value"])
                if c["above"]:
                    ax.plot(
                        j, i, "kx" if c["above_noise"] else "k.", ms=4 if c["above_noise"] else 2
                    )
        image = ax.imshow(
            grid, cmap="RdBu_r", vmin=-2, vmax=2, aspect="auto", interpolation="nearest"
        )
        ax.set_title(method, fontsize=8)
        ax.set_xticks(range(len(cols)), [f"{b[0]}{r:g}" for b, r in cols], fontsize=5, rotation=90)
        ax.set_yticks(
            range(len(rows)),
            [f"{e} {'plane' if s == 'plane' else ''}{t:g}" for e, s, t in rows],
            fontsize=5,
        )
    for ax in axes[len(methods) :]:
        ax.set_visible(False)
    if image is not None:
        fig.colorbar(
            image,
            ax=list(axes[: len(methods)]),
            label="log2(FLIP / best split-sum FLIP)",
            shrink=0.6,
        )
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return Path(path)


def _noise_table(noise: Mapping[str, Mapping[str, Mapping[str, float]]]) -> list[str]:
    lines = ["| maps | " + " | ".join(f"{b} median / max" for b in BANDS) + " |",
             "| --- |" + " --- |" * len(BANDS)]  # fmt: skip
    for side, per_band in noise.items():
        cells = [
            f"{per_band[b]['median']:.4f} / {per_band[b]['max']:.4f}" if b in per_band else "-"
            for b in BANDS
        ]
        lines.append(f"| {side} | " + " | ".join(cells) + " |")
    return lines


def _count_table(counts: Mapping[str, Mapping[str, Any]], taps) -> list[str]:
    head = "| method | taps | cases | above split-sum | above by more than the noise floor |"
    lines = [head + " worst ratio (case) |", "| --- | --- | --- | --- | --- | --- |"]
    for m, c in sorted(
        counts.items(), key=lambda kv: (kv[1]["above_noise"], kv[1]["above"], kv[0])
    ):
        w = c["worst"]
        where = (
            f"{w['env']} {w['scene']} {w['highlight_deg']:g} deg r={w['roughness']:g} {w['band']}"
        )
        flips = f"{w['flip']:.4f} vs {w['split_sum_flip']:.4f}, noise {w['noise_floor']:.4f}"
        lines.append(
            f"| {m} | {taps(m)} | {c['cases']} | {c['above']} | {c['above_noise']} | "
            f"{w['value']:.2f} ({where}: {flips}) |"
        )
    return lines


def _means_table(summary: Mapping[tuple, float], methods: Sequence[str]) -> list[str]:
    rough = sorted({k[0] for k in summary})
    head = [f"r={r:g} {b}" for r in rough for b in BANDS]
    lines = ["| method | " + " | ".join(head) + " |", "| --- |" + " --- |" * len(head)]
    for m in [*methods, NOISE_METHOD]:
        cells = [
            f"{summary[(r, m, b)]:.4f}" if (r, m, b) in summary else "-"
            for r in rough
            for b in BANDS
        ]
        label = "noise floor (reference vs reference)" if m == NOISE_METHOD else m
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def _case_table(cases: Sequence[Mapping[str, Any]], method: str, maps: Sequence[str]) -> list[str]:
    mine = [c for c in cases if c["method"] == method]
    rows, cols = _rows(mine, maps), _cols(mine)
    index = {
        ((c["env"], c["scene"], c["highlight_deg"]), (c["band"], c["roughness"])): c for c in mine
    }
    lines = ["| map | scene | highlight | " + " | ".join(f"{b} r={r:g}" for b, r in cols) + " |",
             "| --- | --- | --- |" + " --- |" * len(cols)]  # fmt: skip
    for row in rows:
        cells = []
        for col in cols:
            c = index.get((row, col))
            mark = "" if c is None or not c["above"] else ("**" if c["above_noise"] else "*")
            cells.append("-" if c is None else f"{c['value']:.2f}{mark}")
        lines.append(f"| {row[0]} | {row[1]} | {row[2]:g} | " + " | ".join(cells) + " |")
    return lines


def _settings_line(s: Mapping[str, Any]) -> str:
    size, rough = s["size"], ", ".join(f"{r:g}" for r in s["roughness"])
    return (
        f"Preset `{s.get('preset', '-')}`: sphere {size} px, plane {2 * size} x {size} px "
        f"(scenes {', '.join(s['scenes'])}), references at {s['spp']} spp (seeds {s['seed']} and "
        f"{s['noise_seed']}), maps at height {s['env_height'] or 'full'}, tables {s['grid']} x "
        f"{s['grid']} cells x {s['samples']} directions; roughness {rough}; highlight angles "
        f"{', '.join(f'{h:g}' for h in s['highlights_deg'])} degrees."
    )


def _budget_section(budget: Mapping[str, Any] | None) -> list[str]:
    if not budget:
        return []
    need = ", ".join(f"{b} >= {v:g}x" for b, v in GAIN_TARGETS.items())
    return [
        "## The best model per budget (at most 4 taps, reporting maps)",
        "",
        "Targets: no case above the better split-sum variant by more than its noise floor",
        f"(`per-case`); geometric-mean gain over it at every roughness {need}; no ring",
        "(`no-ring`, where the split-sum control is not flagged). Cheapest: fewest taps, then",
        "fewest LUT values.",
        "",
        *budget_table(budget["assessment"], budget["cheapest"]),
        "",
    ]


def write_report(out: Path, result: Mapping[str, Any], taps: Callable[[str], int]) -> Path:
    """report.md beside summary.json, metrics.json, pareto.png and ratios.png."""
    s, proto = result["settings"], result["protocol"]
    chosen = proto["chosen"]["method"]
    lines = [
        "# Beyond split-sum: the evaluation",
        "",
        _settings_line(s),
        "",
        "## Protocol",
        "",
        f"- Choosing maps (used to choose the model): {', '.join(proto['choosing'])}.",
        f"- Reporting maps (never used for choosing): {', '.join(proto['reporting'])}.",
        f"- Chosen on the choosing maps ({proto['chosen']['cases']} cases): **{chosen}** "
        f"(ranking: {', '.join(proto['chosen']['ranking'])}).",
        "",
        "## Noise floor (FLIP between two independent references, per band)",
        "",
        *_noise_table(result["noise_floor"]),
        "",
        "## Cases above the better split-sum variant, reporting maps",
        "",
        *_count_table(result["counts"]["reporting"], taps),
        "",
        "Choosing maps:",
        "",
        *_count_table(result["counts"]["choosing"], taps),
        "",
        "## Geometric means of FLIP over the reporting maps and highlight angles (sphere)",
        "",
        *_means_table(
            result["means_reporting"],
            sorted({k[1] for k in result["means_reporting"]} - {NOISE_METHOD}),
        ),
        "",
        *_budget_section(result.get("budget")),
        f"## {chosen}: FLIP / best split-sum FLIP per case (* above 1, ** above 1 + noise)",
        "",
        *_case_table(result["cases"], chosen, [*proto["choosing"], *proto["reporting"]]),
        "",
        f"![per-case ratios]({HEATMAP})",
        "",
        "## Rings (the ring detector on all sphere renders of each roughness together)",
        "",
        "Statistic (upper median of z^2 over sectors and renders, largest over the tested radii)",
        "against the threshold; the view angle of the rings found:",
        "",
        *ring_table(result.get("rings", [])),
        "",
        "Each method's worst case on the reporting maps (rows; the case named in the table of",
        "counts), every method's image of it, FLIP over the whole image in the titles:",
        "",
        f"![worst cases]({WORST_FIGURE})",
        "",
        "![taps vs FLIP](pareto.png)",
        "",
    ]
    return write_text(out / "report.md", "\n".join(lines))


__all__ = ["HEATMAP", "WORST_FIGURE", "heatmap", "write_report"]
