"""Beyond the talk: is a hybrid GGX + SG tap model never worse than split-sum and
clearly better at grazing views, on real maps, by FLIP?

The evaluation (:func:`run_evaluation`; ``approxlab run beyond-split-sum`` runs it at a preset):

1. **Tables** (:func:`fit_tables`), all over (roughness, cos_theta) with the same sweep (per-cell
   fits, continuation from normal incidence towards grazing so parameters stay smooth):
   ``hybrid-<T>`` for T = 1..4 taps (models/hybrid.py, equal energy: a GGX tap + T - 1 SG taps;
   T = 1 is a fitted split-sum), fitted to the lobe-space relative L2 error; ``hybrid-free-4``
   the free-amplitude variant (docs/beyond-split-sum.md: why it loses); ``hybrid-image-4`` the 4-tap
   hybrid fitted to the expected image error over natural random environments
   (fitting/image_objective.py); ``combined-<T>``: the talk's combined model, equal energy, with
   T = 1..4 SG taps (``combined-4`` is the talk's final model); ``*-chi2``: the same models fitted
   to the relative chi-square (fitting/objectives.py: each direction's error relative to the
   lobe there, so the tails, where a bright source off the mirror direction still lights a pixel,
   count); ``*-smooth``: a table's sweep followed by the smoothing passes (fitting/smoothing.py).
2. **Scenes**: each map is turned about +y so that its brightest texel's mirror highlight falls
   at view angle 10, 35, 55, 70 and 80 degrees on an orthographic sphere
   (:func:`approxlab.render.compare.highlight_placement`); the maps are the five the package
   ships, or those of a folder given as ``maps_folder``.
3. **Metrics** (:func:`approxlab.render.compare.compare`): HDR-FLIP per view band (normal, mid,
   grazing) for split-sum, split-sum-dominant and every table; records ``{env, highlight_deg,
   scene, roughness, method, band, metric, value}`` in ``metrics.json``; geometric means over maps
   and rotations (``render.compare.geometric_means``), :func:`pareto` gives taps vs FLIP per
   band, and cases/beyond_budget.py judges every configuration of at most 4 taps against the
   targets on the reporting maps and names the cheapest that meets each.
4. **Rings** (cases/beyond_rings.py): per (method, roughness) the ring detector on all the
   sphere renders of that roughness together, against the two references; one record each
   (``metric`` "rings") in ``metrics.json``, the table method x roughness in the report.
   ``hybrid-4-smooth`` is hybrid-4's sweep smoothed (fitting/smoothing.py) to remove its rings.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import xarray as xr

from ..atomic import atomic_path, write_text
from ..errors import check_choice
from ..render.compare import BANDS, NOISE_METHOD, compare, geometric_means, load_maps, map_names
from ..render.validate import BASELINES
from . import refuse_config
from .beyond_budget import assess, cheapest
from .beyond_casewise import WorstCases, case_ratios, counts, noise_floor
from .beyond_protocol import (
    CHOOSING_MAPS,
    HIGHLIGHTS_DEG,
    PROTOCOL_MAPS,
    ROUGHNESS,
    choose,
    split_maps,
)
from .beyond_rings import RingCheck

#: The five CC0 maps the package ships (src/approxlab/data/envmaps) and the procedural sky.
MAP_NAMES = PROTOCOL_MAPS
#: Taps per method (chain reads per pixel).
TAPS = {"split-sum": 1, "split-sum-dominant": 1}


class TableSpec(NamedTuple):
    """One table of :data:`TABLES`: the model family and its settings, and the fit's objective
    (``l2``: relative L2, ``chi2``: relative chi-square, ``image``: fitting/image_objective.py)."""

    kind: str
    lobes: int
    objective: str
    amplitude: str
    ggx_alpha_max: float = 1.0


#: The tables :func:`fit_tables` makes.
TABLES: dict[str, TableSpec] = {
    **{f"hybrid-{t}": TableSpec("hybrid", t - 1, "l2", "equal-energy") for t in (1, 2, 3, 4)},
    "hybrid-free-4": TableSpec("hybrid", 3, "l2", "free"),
    "hybrid-image-4": TableSpec("hybrid", 3, "image", "equal-energy"),
    **{f"combined-{t}": TableSpec("combined", t, "l2", "equal-energy") for t in (1, 2, 3, 4)},
    "hybrid-4-smooth": TableSpec("hybrid", 3, "l2", "equal-energy"),
    **{f"hybrid-{t}-chi2": TableSpec("hybrid", t - 1, "chi2", "equal-energy") for t in (2, 3, 4)},
    "hybrid-4-chi2-smooth": TableSpec("hybrid", 3, "chi2", "equal-energy"),
    "combined-4-chi2": TableSpec("combined", 4, "chi2", "equal-energy"),
    # the GGX tap may read the chain's last level, alpha up to 2 (models/kernels.py)
    "hybrid-4-chi2-wide": TableSpec("hybrid", 3, "chi2", "equal-energy", 2.0),
}
#: Smoothed tables: name -> the table whose sweep they smooth (fitting/smoothing.py, at the
#: shipped settings ``Smoothing()``); their sweep resumes that table's checkpoint, so only the
#: smoothing passes cost anything.
SMOOTHED = {
    "hybrid-4-smooth": "hybrid-4",
    "hybrid-4-chi2-smooth": "hybrid-4-chi2",
}
Progress = Callable[[str], None]


# --- tables ----------------------------------------------------------------------------------


def _model(spec: TableSpec) -> Any:
    from ..models import CombinedMultiLobe
    from ..models.hybrid import HybridLobes

    if spec.kind == "hybrid":
        return HybridLobes(spec.lobes, amplitude=spec.amplitude, ggx_alpha_max=spec.ggx_alpha_max)
    return CombinedMultiLobe(spec.lobes, amplitude=spec.amplitude)


def _problem(spec: TableSpec, samples: int) -> Any:
    from ..fitting.image_objective import ImageFitProblem
    from ..fitting.problem import LobeFitProblem

    common = {"samples": samples, "method": "lbfgsb"}
    if spec.objective == "image":
        return ImageFitProblem(_model(spec), **common)
    norm = {"l2": "relative-l2", "chi2": "relative-chi2"}[spec.objective]
    return LobeFitProblem(_model(spec), norm=norm, **common)


def fit_tables(
    out_dir: str | os.PathLike[str],
    *,
    names: Sequence[str] = tuple(TABLES),
    grid: int = 16,
    samples: int = 4096,
    workers: int | None = None,
    seed: int = 0,
    progress: Progress | None = None,
) -> dict[str, xr.Dataset]:
    """Fit the tables of :data:`TABLES` into ``out_dir/<name>.nc``, reusing a file only when its
    recorded ``config_hash`` is this sweep's (model, samples, grid, seed, traversal); the combined
    tables carry ``albedo`` (E(mu, alpha) at the cells), which their equal-energy shader reads.
    A table of :data:`SMOOTHED` is its twin's sweep plus the smoothing passes; the sweep resumes
    the twin's checkpoint (fitting it first if needed), and the smoothing keys its file's hash."""
    from ..fitting.executors import make_executor
    from ..fitting.smoothing import Smoothing
    from ..fitting.sweep import sweep_config
    from ..fitting.table import read_table
    from ..provenance import config_hash

    for name in names:
        check_choice("names", name, TABLES, owner="fit_tables")
    out = Path(out_dir)
    domain = table_domain(grid)
    tables: dict[str, xr.Dataset] = {}
    with make_executor(workers) as executor:
        for name in names:
            problem = _problem(TABLES[name], samples)
            smoothing = Smoothing() if name in SMOOTHED else None
            base = config_hash(sweep_config(problem, domain, seed=seed, **SWEEP_ORDER))
            key = config_hash(
                sweep_config(problem, domain, seed=seed, smoothing=smoothing, **SWEEP_ORDER)
            )
            path = out / f"{name}.nc"
            if path.exists():
                old = read_table(path)
                if old.attrs.get("config_hash") == key:
                    tables[name] = old
                    continue
            # the checkpoint holds the cells before smoothing: a smoothed table shares its twin's
            checkpoint = out / "checkpoints" / SMOOTHED.get(name, name) / base[:16]
            tables[name] = _fit(name, problem, domain, seed, executor, out, checkpoint, smoothing)
            if progress is not None:
                progress(f"fitted {name} in {tables[name].attrs['fit_seconds']:.0f} s")
    return tables


#: The first roughness row of every table. Rows sit on nodes, both ends included, so that
#: roughness 1 has a row of its own: with texel-centre rows the last row is at 1 - 1 / (2 grid)
#: (0.969 for 16) and clamp-to-edge hands an r = 1 pixel that row's lobe (alpha 0.94, its E):
#: on sunset and city every hybrid then lost to split-sum at r = 1 (0.74-0.91x), and with the
#: node row it wins (1.04-1.22x). The first row, 0.02, is as sharp as a fit stays well posed.
ROUGHNESS_LOW = 0.02


def table_domain(grid: int) -> Any:
    """The (roughness, cos_theta) domain of the evaluation's tables: ``grid`` roughness nodes
    from :data:`ROUGHNESS_LOW` to 1, ``grid`` texel-centre cos_theta cells."""
    from ..domain import Axis, Domain

    return Domain(
        [Axis("roughness", grid, low=ROUGHNESS_LOW, sampling="node"), Axis("cos_theta", grid)]
    )


#: The traversal of every table: continuation from normal incidence towards grazing.
SWEEP_ORDER = {"continuation": "cos_theta", "direction": "descending"}


def _fit(name, problem, domain, seed, executor, out: Path, checkpoint: Path, smoothing):
    # One table's sweep, checkpointed per config (a rerun with other settings starts afresh).
    from ..fitting.sweep import sweep
    from ..fitting.table import with_albedo, write_table

    start = time.perf_counter()
    table = sweep(
        problem, domain, seed=seed, executor=executor,
        checkpoint=checkpoint, resume=True, smoothing=smoothing, **SWEEP_ORDER,
    )  # fmt: skip
    if TABLES[name].amplitude == "equal-energy":
        table = with_albedo(table, samples=16384)
    table.attrs["fit_seconds"] = time.perf_counter() - start
    write_table(table, out / f"{name}.nc")
    return table


def shader_table(name: str, table: xr.Dataset) -> Any:
    """The software shader's view of a table of :data:`TABLES`."""
    from ..render.hybrid_shader import HybridTable
    from ..render.lobe_shaders import LobeTable

    spec = TABLES[name]
    return (HybridTable if spec.kind == "hybrid" else LobeTable)(_model(spec), table)


def method_taps(name: str) -> int:
    """Chain reads per pixel of a method."""
    if name in TAPS:
        return TAPS[name]
    spec = TABLES[name]
    return spec.lobes + 1 if spec.kind == "hybrid" else spec.lobes


# --- summaries -------------------------------------------------------------------------------


def pareto(summary: Mapping[tuple[float, str, str], float]) -> dict[str, dict[str, Any]]:
    """Per band: each method's taps and FLIP (geometric mean over roughness too), and the methods
    on the Pareto front (no other method has fewer or equal taps and lower FLIP); ``noise``: the
    reference-vs-reference FLIP's geometric mean, where the records have it."""
    methods = sorted({k[1] for k in summary} - {NOISE_METHOD})
    rough = sorted({k[0] for k in summary})
    out = {}
    for band in BANDS:
        noise = [
            summary[(r, NOISE_METHOD, band)] for r in rough if (r, NOISE_METHOD, band) in summary
        ]
        flip = {
            m: float(np.exp(np.mean([np.log(summary[(r, m, band)]) for r in rough])))
            for m in methods
        }
        front = [
            m
            for m in methods
            if not any(
                method_taps(o) <= method_taps(m) and flip[o] < flip[m] for o in methods if o != m
            )
        ]
        out[band] = {"flip": flip, "taps": {m: method_taps(m) for m in methods}, "front": front}
        if noise:
            out[band]["noise"] = float(np.exp(np.mean(np.log(noise))))
    return out


def pareto_figure(data: Mapping[str, Any], path: str | os.PathLike[str]) -> Path:
    """Taps vs FLIP (geometric mean over maps, rotations and roughness) per band, as a PNG:
    split-sum variants as black markers, hybrids blue, the talk's combined model orange."""
    import matplotlib.figure

    fig = matplotlib.figure.Figure(figsize=(12, 3.8), layout="constrained")
    axes = fig.subplots(1, len(BANDS), sharey=True)
    style = {"split": ("k", "s"), "hybrid": ("tab:blue", "o"), "combined": ("tab:orange", "^")}
    for ax, band in zip(axes, BANDS, strict=True):
        entry = data[band]
        for m, v in sorted(entry["flip"].items()):
            kind = "split" if m in BASELINES else m.split("-")[0]
            color, marker = style.get(kind, ("tab:gray", "x"))
            taps = entry["taps"][m] + (0.08 if m == "split-sum-dominant" else 0.0)
            ax.plot(taps, v, marker, color=color, mfc="none" if m in entry["front"] else color)
            ax.annotate(m, (taps, v), fontsize=7, xytext=(4, 2), textcoords="offset points")
        if "noise" in entry:  # differences below the noise floor are not resolved
            ax.axhline(entry["noise"], color="gray", ls="--", lw=0.8, label="noise floor")
            ax.legend(fontsize=7, loc="upper right")
        ax.set_title(f"{band} band")
        ax.set_xlabel("taps (chain reads per pixel)")
        ax.set_xticks(range(1, 5))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("HDR-FLIP (geometric mean)")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return Path(path)


def image_figure(
    kept: Mapping[tuple[str, float, float], Any],
    methods: Sequence[str],
    path: str | os.PathLike[str],
    flips: Mapping[tuple[str, float, float, str], float] | None = None,
) -> Path:
    """Rows: kept cases (env, highlight, roughness); columns: the reference and ``methods``,
    tone-mapped (ACES) with one exposure per row (the reference's mean luminance -> 0.18)."""
    import matplotlib.figure

    from ..render.tonemap import to_ldr
    from ..render.validate import auto_exposure

    rows = sorted(kept)
    cols = ["reference", *methods]
    fig = matplotlib.figure.Figure(figsize=(2.0 * len(cols), 2.1 * len(rows)), layout="constrained")
    axes = np.atleast_2d(fig.subplots(len(rows), len(cols)))
    for i, key in enumerate(rows):
        images, mask = kept[key]
        exposure = auto_exposure(images["reference"], mask)
        for j, m in enumerate(cols):
            ax = axes[i, j]
            ax.imshow(to_ldr(images[m], exposure=exposure))
            ax.set_xticks([])
            ax.set_yticks([])
            title = m
            if flips is not None and (*key, m) in flips:
                title += f"\nFLIP {flips[(*key, m)]:.3f}"
            ax.set_title(title, fontsize=8)
            if j == 0:
                ax.set_ylabel(f"{key[0]} {key[1]:g} deg r={key[2]:g}", fontsize=8)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    return Path(path)


def write_json(path: str | os.PathLike[str], data: Any) -> Path:
    return write_text(path, json.dumps(data, indent=1))


def summary_records(summary: Mapping[tuple[float, str, str], float]) -> list[dict[str, Any]]:
    return [
        {"roughness": r, "method": m, "band": b, "metric": "flip-geomean", "value": v}
        for (r, m, b), v in sorted(summary.items())
    ]


def method_costs(tables: Mapping[str, xr.Dataset]) -> dict[str, dict[str, int]]:
    """What each table costs at run time: chain reads per pixel (``taps``) and the values its
    LUT holds (``lut_values``: the shader's LUT variables x texels)."""
    out = {}
    for name, table in tables.items():
        shader = shader_table(name, table)
        texels = int(np.prod([table.sizes[d] for d in ("roughness", "cos_theta")]))
        out[name] = {"taps": method_taps(name), "lut_values": len(shader.variables) * texels}
    return out


def analyse(
    records: Sequence[Mapping[str, Any]],
    maps: Sequence[str],
    choosing: Sequence[str],
    costs: Mapping[str, Mapping[str, int]] | None = None,
    rings: Sequence[Mapping[str, Any]] = (),
) -> dict[str, Any]:
    """The protocol's view of the records: per-case ratios, the model chosen on the choosing maps
    (:func:`~.beyond_protocol.choose` never sees a reporting map's case), counts and noise floors
    per side, geometric means on the reporting maps, and with ``costs`` the budget
    (cases/beyond_budget.py): every configuration against the targets on the reporting maps and
    the cheapest meeting each. ``rings``: the ring records (a ring is a table's, found on the
    spheres of every map)."""
    pick, held = split_maps(maps, choosing)
    cases = case_ratios(records)
    chosen = choose([c for c in cases if c["env"] in pick], pick, method_taps)
    means = geometric_means(records, envs=held)
    budget = None
    if costs is not None:
        held_cases = [c for c in cases if c["env"] in held]
        assessment = assess(means, held_cases, rings, costs)
        budget = {"assessment": assessment, "cheapest": cheapest(assessment)}
    return {
        "protocol": {"choosing": pick, "reporting": held, "chosen": chosen},
        "cases": cases,
        "counts": {"choosing": counts(cases, pick), "reporting": counts(cases, held)},
        "noise_floor": {
            "choosing": noise_floor(records, pick),
            "reporting": noise_floor(records, held),
        },
        "means_reporting": means,
        "budget": budget,
    }


def run_evaluation(
    out_dir: str | os.PathLike[str],
    *,
    grid: int = 16,
    samples: int = 4096,
    size: int = 128,
    spp: int = 256,
    maps: Sequence[str] | None = None,
    maps_folder: str | os.PathLike[str] | None = None,
    choosing: Sequence[str] = CHOOSING_MAPS,
    tables: Sequence[str] = tuple(TABLES),
    roughness: Sequence[float] = ROUGHNESS,
    highlights: Sequence[float] = HIGHLIGHTS_DEG,
    scenes: Sequence[str] = ("sphere", "plane"),
    env_height: int | None = 256,
    workers: int | None = None,
    seed: int = 0,
    noise_seed: int | None = None,
    keep: Callable[[str, float, float], bool] | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """The whole evaluation: fit, render (two independent references per case: ``seed`` and
    ``noise_seed``, default seed + 1), metrics.json (FLIP records and the per-case ratio records),
    summary.json (settings, protocol, counts, noise floors, geometric means, targets, Pareto
    data) in ``out_dir``; returns the summary plus the kept images and the analysis. ``maps``:
    names among the built-in maps and "procedural" (default: the protocol's six), or of
    ``maps_folder``'s maps (default: all of them); ``choosing``: the maps that choose."""
    if maps is None:
        maps = list(PROTOCOL_MAPS) if maps_folder is None else map_names(maps_folder)
    split_maps(maps, choosing)  # refuse a run that could not choose or report, before any work
    noise_seed = seed + 1 if noise_seed is None else noise_seed
    out = Path(out_dir)
    t0 = time.perf_counter()
    fitted = fit_tables(
        out, names=tables, grid=grid, samples=samples, workers=workers, seed=seed,
        progress=progress,
    )  # fmt: skip
    t1 = time.perf_counter()
    shaders = {name: shader_table(name, t) for name, t in fitted.items()}
    worst = WorstCases(split_maps(maps, choosing)[1])  # each method's worst reporting case
    rings = RingCheck()
    records, kept = compare(
        load_maps(maps, maps_folder, height=env_height), shaders, roughness=roughness,
        highlights=highlights, size=size, spp=spp, seed=seed, noise_seed=noise_seed,
        scenes=scenes, keep=keep, observe=lambda *a: (worst(*a), rings(*a)), progress=progress,
    )  # fmt: skip
    t2 = time.perf_counter()
    summary = geometric_means(records)
    ring_records = rings.records()
    analysis = analyse(records, maps, choosing, method_costs(fitted), ring_records)
    write_json(out / "metrics.json", [*records, *analysis["cases"], *ring_records])
    result = {
        "settings": {
            **dict(grid=grid, samples=samples, size=size, spp=spp, maps=list(maps)),
            "maps_folder": "built-in" if maps_folder is None else str(maps_folder),
            **dict(env_height=env_height, roughness=list(roughness), scenes=list(scenes)),
            **dict(highlights_deg=list(highlights), seed=seed, noise_seed=noise_seed),
            "optimizer": "lbfgsb",
        },
        "seconds": {"fit": t1 - t0, "render": t2 - t1},
        "fit_error_median": {n: float(np.median(t["error"].values)) for n, t in fitted.items()},
        "protocol": analysis["protocol"],
        "counts": analysis["counts"],
        "noise_floor": analysis["noise_floor"],
        "summary": summary_records(summary),
        "summary_reporting": summary_records(analysis["means_reporting"]),
        "budget": analysis["budget"],
        "pareto": pareto(summary),
        "rings": [{k: v for k, v in r.items() if k != "statistic_by_ring"} for r in ring_records],
    }
    write_json(out / "summary.json", result)
    return {**result, "kept": kept, "tables": fitted, "analysis": analysis, "worst": worst}


#: The presets of ``approxlab run beyond-split-sum``. ``quick``: the whole evaluation at toy sizes
#: (a fresh clone and the tests); ``standard``: the protocol's roughness and angles at sizes a
#: workstation runs in an afternoon; ``full``: the evaluation that can resolve the differences
#: (maps at full resolution, a 192-pixel sphere and the grazing plane, 1024 spp references).
PRESETS: dict[str, dict[str, Any]] = {
    "quick": {"grid": 4, "samples": 256, "size": 32, "spp": 64, "env_height": 64,
              "maps": ["studio", "sunset"], "roughness": (0.3, 0.8), "highlights": (55.0,),
              "tables": ("hybrid-1", "hybrid-4", "hybrid-4-smooth", "hybrid-4-chi2"),
              "workers": 1},
    "standard": {"grid": 16, "samples": 4096, "size": 128, "spp": 512, "env_height": 256,
                 "roughness": ROUGHNESS, "highlights": HIGHLIGHTS_DEG},
    "full": {"grid": 16, "samples": 4096, "size": 192, "spp": 1024, "env_height": None,
             "roughness": ROUGHNESS, "highlights": HIGHLIGHTS_DEG},
}  # fmt: skip


def run(
    out_dir: str | os.PathLike[str],
    preset: str = "quick",
    *,
    config: str | os.PathLike[str] | None = None,
    progress: Callable[[str, int, int | None], None] | None = None,
) -> Path:
    """``approxlab run beyond-split-sum``: the evaluation at a preset on the protocol's maps;
    writes report.md, metrics.json, summary.json, pareto.png and ratios.png into ``out_dir``;
    returns report.md."""
    refuse_config("beyond-split-sum", config)
    check_choice("preset", preset, PRESETS, owner="beyond-split-sum")
    out = Path(out_dir)
    steps = [0]

    def step(message: str) -> None:  # the CLI's progress(label, done, total); total unknown
        steps[0] += 1
        if progress is not None:
            progress(f"beyond-split-sum {message}", steps[0], None)

    result = run_evaluation(out, progress=step, **PRESETS[preset])
    result["settings"]["preset"] = preset
    return write_outputs(out, result)


def write_outputs(out_dir: str | os.PathLike[str], result: Mapping[str, Any]) -> Path:
    """pareto.png, ratios.png, worst.png and report.md of a :func:`run_evaluation` result in
    ``out_dir`` (what ``run`` writes after the evaluation); returns report.md."""
    from .beyond_report import HEATMAP, WORST_FIGURE, heatmap, write_report

    out = Path(out_dir)
    pareto_figure(result["pareto"], out / "pareto.png")
    analysis = result["analysis"]
    heatmap(analysis["cases"], result["settings"]["maps"], out / HEATMAP)
    worst = result["worst"]
    methods = [*BASELINES, *sorted(worst.worst)]
    image_figure(worst.images, methods, out / WORST_FIGURE, worst.flips)
    return write_report(out, {**result, **analysis}, method_taps)


__all__ = [
    "HIGHLIGHTS_DEG",
    "MAP_NAMES",
    "PRESETS",
    "ROUGHNESS",
    "TABLES",
    "analyse",
    "fit_tables",
    "method_costs",
    "method_taps",
    "pareto",
    "run",
    "run_evaluation",
    "write_outputs",
]
