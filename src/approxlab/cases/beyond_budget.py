"""The best model per budget: which configuration meets which target, and the cheapest that does.

The targets of the beyond-split-sum evaluation, each judged on the reporting maps only
(cases/beyond_protocol.py), for every configuration with at most ``max_taps`` chain reads:

- ``per-case``: in no case (map x scene x highlight angle x roughness x band) is its FLIP above
  the better split-sum variant's by more than that case's noise floor (the FLIP between the two
  independent references); the count of cases above at all is reported beside it;
- ``grazing``, ``mid``, ``normal``: at *every* roughness, the geometric mean over maps and
  highlight angles (sphere) of best-split-sum FLIP / its FLIP is at least :data:`GAIN_TARGETS`
  of that band (2.0, 1.5, 1.15);
- ``no-ring``: the ring detector (cases/beyond_rings.py) finds no ring on its spheres at any
  roughness where the control (both split-sum variants, smooth by construction) is not flagged
  itself; at a roughness where the control is flagged the detector cannot answer, and that
  roughness is listed as unresolved instead of counted. Where it answers at no roughness the
  target is not met (nothing was shown).

"Cheapest" orders by taps (chain reads per pixel, what a shader pays per pixel), then by the LUT's
values per pixel lookup table (channels x texels), then by name. For a target no configuration
meets, :func:`cheapest` names the one that comes closest (the largest worst-roughness gain for a
gain target, the fewest cases above the noise for ``per-case``, the fewest ringing roughness values
for ``no-ring``) with its shortfall, so the report says how far the budget is from the target.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..render.compare import BANDS
from ..render.validate import BASELINES
from .beyond_rings import RING_METRIC

#: The geometric-mean gain over the better split-sum variant each band must reach at every
#: roughness.
GAIN_TARGETS = {"grazing": 2.0, "mid": 1.5, "normal": 1.15}
#: Every target, in the order the report lists them; ``all`` is every one at once.
TARGETS = ("per-case", *GAIN_TARGETS, "no-ring", "all")
#: A gain at its target up to rounding (a geometric mean of exact halves) meets it.
_ROUNDING = 1e-9


def _gains(means: Mapping[tuple[float, str, str], float], method: str) -> dict[str, dict]:
    """{band: {roughness: best split-sum / method}} over the roughness values both have."""
    out: dict[str, dict[float, float]] = {}
    for r, m, band in means:
        if m != method or band not in BANDS:
            continue
        base = [means.get((r, b, band)) for b in BASELINES]
        if any(v is None for v in base):
            continue
        out.setdefault(band, {})[r] = min(base) / max(means[(r, m, band)], 1e-12)
    return {b: dict(sorted(v.items())) for b, v in out.items()}


def _rings(records: Sequence[Mapping[str, Any]], method: str) -> tuple[list, list]:
    """(roughness values where ``method`` rings, roughness values the detector cannot resolve
    because a split-sum variant is flagged there too)."""
    rings = [r for r in records if r.get("metric") == RING_METRIC and r.get("found") is not None]
    control = {r["roughness"] for r in rings if r["method"] in BASELINES and r["found"]}
    mine = [r for r in rings if r["method"] == method]
    found = sorted(r["roughness"] for r in mine if r["found"] and r["roughness"] not in control)
    unresolved = sorted(r["roughness"] for r in mine if r["roughness"] in control)
    return found, unresolved


def _resolved(rings: Sequence[Mapping[str, Any]], method: str, unresolved: list) -> bool:
    """Whether the detector answered for ``method`` at some roughness (one not unresolved)."""
    tested = {r["roughness"] for r in rings if r.get("metric") == RING_METRIC}
    tested &= {r["roughness"] for r in rings if r.get("method") == method}
    return bool(tested - set(unresolved))


def assess(
    means: Mapping[tuple[float, str, str], float],
    cases: Sequence[Mapping[str, Any]],
    rings: Sequence[Mapping[str, Any]],
    costs: Mapping[str, Mapping[str, int]],
    *,
    max_taps: int = 4,
) -> dict[str, dict[str, Any]]:
    """Per configuration of ``costs`` (name -> {"taps", "lut_values"}) with at most ``max_taps``
    taps: its gains per band and roughness, the worst roughness of each band, its case counts,
    the roughness values where it rings, and which targets it meets (module docstring).
    ``means``, ``cases`` and ``rings`` must already be the reporting maps' (the caller's
    protocol)."""
    out = {}
    for method, cost in sorted(costs.items()):
        if cost["taps"] > max_taps:
            continue
        gains = _gains(means, method)
        mine = [c for c in cases if c["method"] == method]
        found, unresolved = _rings(rings, method)
        worst = {
            band: min(((g, r) for r, g in gains[band].items()), default=(float("nan"), None))
            for band in GAIN_TARGETS
            if band in gains
        }
        met = {
            "per-case": bool(mine) and not any(c["above_noise"] for c in mine),
            **{
                band: band in worst and worst[band][0] >= need * (1.0 - _ROUNDING)
                for band, need in GAIN_TARGETS.items()
            },
            # established only where the detector answers: at some roughness with ring records
            # where the control is not flagged
            "no-ring": not found and _resolved(rings, method, unresolved),
        }
        met["all"] = all(met.values())
        out[method] = {
            **dict(cost),
            "gains": {b: {f"{r:g}": g for r, g in v.items()} for b, v in gains.items()},
            "worst_gain": {b: {"gain": g, "roughness": r} for b, (g, r) in worst.items()},
            "cases": len(mine),
            "above": sum(bool(c["above"]) for c in mine),
            "above_noise": sum(bool(c["above_noise"]) for c in mine),
            "rings_at": found,
            "rings_unresolved_at": unresolved,
            "met": met,
        }
    return out


def _cost_key(name: str, row: Mapping[str, Any]) -> tuple:
    return (row["taps"], row["lut_values"], name)


def _closeness(target: str, row: Mapping[str, Any]) -> float:
    """Larger is closer to ``target`` (module docstring)."""
    if target in GAIN_TARGETS:
        return row["worst_gain"].get(target, {}).get("gain", float("-inf"))
    if target == "per-case":
        return -row["above_noise"]
    if target == "no-ring":
        return -len(row["rings_at"])
    return sum(row["met"].values())


def cheapest(assessment: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per target of :data:`TARGETS`: the cheapest configuration meeting it, or None with the
    one that comes closest."""
    out = {}
    for target in TARGETS:
        meeting = sorted(
            (n for n, row in assessment.items() if row["met"][target]),
            key=lambda n: _cost_key(n, assessment[n]),
        )
        closest = max(
            assessment,
            key=lambda n: (
                _closeness(target, assessment[n]),
                -assessment[n]["taps"],
                -assessment[n]["lut_values"],
            ),
            default=None,
        )
        out[target] = {
            "method": meeting[0] if meeting else None,
            "meeting": meeting,
            "closest": None if meeting else closest,
        }
    return out


def budget_table(
    assessment: Mapping[str, Mapping[str, Any]], best: Mapping[str, Mapping[str, Any]]
) -> list[str]:
    """Markdown: one row per target with the cheapest configuration meeting it (or the closest
    and its shortfall), then one row per configuration with its worst gain per band."""
    lines = ["| target | cheapest configuration meeting it | taps | LUT values | "
             "configurations meeting it |", "| --- | --- | --- | --- | --- |"]  # fmt: skip
    for target, pick in best.items():
        name = pick["method"]
        if name is None:
            near = pick["closest"]
            lines.append(
                f"| {target} | none (closest: {near}, {_shortfall(target, assessment[near])}) "
                "| - | - | 0 |"
            )
            continue
        row = assessment[name]
        lines.append(
            f"| {target} | **{name}** | {row['taps']} | {row['lut_values']} | "
            f"{len(pick['meeting'])} |"
        )
    lines += ["", "| configuration | taps | LUT values | " + " | ".join(
        f"{b} worst gain (r)" for b in GAIN_TARGETS) + " | cases above / beyond noise | rings at |",
        "| --- | --- | --- |" + " --- |" * len(GAIN_TARGETS) + " --- | --- |"]  # fmt: skip
    for name, row in sorted(assessment.items(), key=lambda kv: _cost_key(*kv)):
        gains = []
        for band, need in GAIN_TARGETS.items():
            w = row["worst_gain"].get(band)
            if w is None:
                gains.append("-")
                continue
            mark = "" if w["gain"] >= need * (1.0 - _ROUNDING) else " (miss)"
            gains.append(f"{w['gain']:.2f} (r={w['roughness']:g}){mark}")
        rings = ", ".join(f"{r:g}" for r in row["rings_at"]) or "none"
        lines.append(
            f"| {name} | {row['taps']} | {row['lut_values']} | "
            + " | ".join(gains)
            + f" | {row['above']} / {row['above_noise']} of {row['cases']} | {rings} |"
        )
    return lines


def _shortfall(target: str, row: Mapping[str, Any]) -> str:
    if target in GAIN_TARGETS:
        w = row["worst_gain"].get(target)
        if w is None:
            return "no such band"
        return f"{w['gain']:.2f}x at r = {w['roughness']:g} against {GAIN_TARGETS[target]:g}x"
    if target == "per-case":
        return f"{row['above_noise']} of {row['cases']} cases above by more than the noise"
    if target == "no-ring":
        if not row["rings_at"]:
            return "the detector answers at no roughness (the split-sum control is flagged)"
        return "rings at r = " + ", ".join(f"{r:g}" for r in row["rings_at"])
    missed = [t for t, ok in row["met"].items() if not ok and t != "all"]
    return "misses " + ", ".join(missed)


__all__ = ["GAIN_TARGETS", "TARGETS", "assess", "budget_table", "cheapest"]
