"""The beyond-split-sum case: summaries and targets on certified records, the quick preset end to
end through the command line (per-case ratios recomputed from the stored FLIPs), table reuse
keyed by the config hash, the presets and the protocol's choosing step."""

import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from approxlab.cases import beyond_split_sum as bss
from approxlab.cases.beyond_budget import TARGETS
from approxlab.cases.beyond_casewise import RATIO_METRIC
from approxlab.cases.beyond_protocol import (
    CHOOSING_MAPS,
    HIGHLIGHTS_DEG,
    REPORTING_MAPS,
    ROUGHNESS,
    case_id,
    choose,
    split_maps,
)
from approxlab.cases.beyond_rings import RING_METRIC, ring_table
from approxlab.errors import ApproxlabError
from approxlab.fitting.smoothing import Smoothing
from approxlab.render.compare import BANDS, NOISE_METHOD, geometric_means
from approxlab.render.validate import BASELINES


def _records(values):
    """Records for two maps x one highlight: FLIP per (roughness, method, band)."""
    out = []
    for (r, method, band), pair in values.items():
        for env, v in zip(("a", "b"), pair, strict=True):
            out.append({"env": env, "highlight_deg": 10.0, "roughness": r, "method": method,
                        "band": band, "metric": "flip", "value": v})  # fmt: skip
    return out


def test_summary_gains_and_pareto(tmp_path):
    values = {}
    for band in BANDS:
        values[(0.3, "split-sum", band)] = (0.2, 0.2)
        values[(0.3, "split-sum-dominant", band)] = (0.1, 0.4)  # geomean 0.2
        # hybrid-4: 0.1 everywhere (2x better), hybrid-1 better at normal only
        values[(0.3, "hybrid-4", band)] = (0.05, 0.2)  # geomean 0.1
        values[(0.3, "hybrid-1", band)] = (0.1, 0.1) if band == "normal" else (0.3, 0.3)
    summary = geometric_means(_records(values))
    assert summary[(0.3, "split-sum-dominant", "mid")] == pytest.approx(0.2)
    assert summary[(0.3, "hybrid-4", "grazing")] == pytest.approx(0.1)
    costs = {"hybrid-4": {"taps": 4, "lut_values": 10}, "hybrid-1": {"taps": 1, "lut_values": 5}}
    a = bss.assess(summary, [], [], costs)
    assert a["hybrid-4"]["worst_gain"]["grazing"]["gain"] == pytest.approx(2)
    assert a["hybrid-4"]["met"]["grazing"] and a["hybrid-4"]["met"]["mid"]
    assert a["hybrid-1"]["worst_gain"]["mid"]["gain"] == pytest.approx(0.2 / 0.3)
    front = bss.pareto(summary)
    assert bss.pareto_figure(front, tmp_path / "p.png").stat().st_size > 1000
    # ties stay on the front (neither split-sum variant is strictly lower); hybrid-1 is dominated
    assert set(front["grazing"]["front"]) == {"hybrid-4", "split-sum", "split-sum-dominant"}
    assert front["normal"]["taps"]["hybrid-4"] == 4


def test_a_table_is_reused_only_for_its_own_config(tmp_path):
    # <name>.nc is reused only when its config hash is the sweep's: another grid, sample count
    # or seed refits (and overwrites it) instead of returning the old table.
    fit = lambda **kw: bss.fit_tables(tmp_path, names=["hybrid-1"], workers=1, **kw)["hybrid-1"]  # noqa: E731
    base = fit(grid=3, samples=64, seed=0)
    assert fit(grid=3, samples=64, seed=0).attrs["config_hash"] == base.attrs["config_hash"]
    for kw in ({"grid": 4, "samples": 64, "seed": 0}, {"grid": 3, "samples": 32, "seed": 0},
               {"grid": 3, "samples": 64, "seed": 1}):  # fmt: skip
        other = fit(**kw)
        assert other.attrs["config_hash"] != base.attrs["config_hash"], kw
        assert other.sizes["roughness"] == kw["grid"]
        config = json.loads(other.attrs["config_json"])
        assert config["seed"] == kw["seed"]
        assert config["problem"]["samples"] == kw["samples"]
        on_disk = bss.fit_tables(tmp_path, names=["hybrid-1"], workers=1, **kw)["hybrid-1"]
        assert on_disk.attrs["config_hash"] == other.attrs["config_hash"]
    # back to the first settings: refitted once more, bit-identical to the first fit
    np.testing.assert_array_equal(
        fit(grid=3, samples=64, seed=0)["error"].values, base["error"].values
    )


def _cli(*args):
    from approxlab.cli import main

    with pytest.raises(SystemExit) as info:
        main([str(a) for a in args])
    return info.value.code


@pytest.mark.slow
def test_tiny_end_to_end_run(tmp_path, capsys):
    """`approxlab run beyond-split-sum --preset quick`: the records hold one ratio per case and
    method, recomputed here from the stored FLIPs; the choice never read a reporting map."""
    out = tmp_path / "run"
    assert _cli("run", "beyond-split-sum", "--preset", "quick", "--out", out) == 0
    assert str(out / "report.md") in capsys.readouterr().out.replace("\n", "")
    quick = bss.PRESETS["quick"]
    records = json.loads((out / "metrics.json").read_text())
    flips = [r for r in records if r["metric"] == "flip"]
    assert {r["method"] for r in flips} == {*BASELINES, NOISE_METHOD, *quick["tables"]}
    assert {r["scene"] for r in flips} == {"sphere", "plane"}
    sphere = [r for r in flips if r["scene"] == "sphere"]
    assert all(abs(r["achieved_highlight_deg"] - r["highlight_deg"]) < 0.8 for r in sphere)
    # one ratio record per (map, scene, highlight, roughness, band) x table, where the band has
    # pixels (the plane has none at normal incidence)
    ratios = [r for r in records if r["metric"] == RATIO_METRIC]
    by_case = {}
    for r in flips:
        if r["band"] in BANDS and np.isfinite(r["value"]):
            by_case.setdefault(case_id(r), {})[r["method"]] = r["value"]
    planes = {(r["env"], r["highlight_deg"]) for r in flips if r["scene"] == "plane"}
    expected = {(e, "sphere", h, r, b) for e in quick["maps"] for h in quick["highlights"]
                for r in quick["roughness"] for b in BANDS}  # fmt: skip
    expected |= {(e, "plane", h, r, b) for e, h in planes for r in quick["roughness"]
                 for b in ("mid", "grazing")}  # fmt: skip
    assert set(by_case) == expected and len(planes) == len(quick["maps"])
    keys = [(*case_id(r), r["method"]) for r in ratios]
    assert len(keys) == len(set(keys)) == len(expected) * len(quick["tables"])
    for r in ratios:
        f = by_case[case_id(r)]
        best = min(f["split-sum"], f["split-sum-dominant"])
        assert r["value"] == pytest.approx(f[r["method"]] / best, rel=1e-12)
        assert r["noise_floor"] == f[NOISE_METHOD] > 0
        assert r["above"] == (f[r["method"]] > best)
        assert r["above_noise"] == (f[r["method"]] - best > f[NOISE_METHOD])
    summary = json.loads((out / "summary.json").read_text())
    proto = summary["protocol"]
    assert proto["choosing"] == ["studio"] and proto["reporting"] == ["sunset"]
    assert proto["chosen"]["maps"] == ["studio"] and proto["chosen"]["method"] in quick["tables"]
    n_choosing = len([k for k in expected if k[0] == "studio"])
    assert proto["chosen"]["cases"] == n_choosing
    for side, maps in (("choosing", ["studio"]), ("reporting", ["sunset"])):
        for method, c in summary["counts"][side].items():
            mine = [r for r in ratios if r["method"] == method and r["env"] in maps]
            assert c["cases"] == len(mine) and c["above"] == sum(r["above"] for r in mine)
            assert c["above_noise"] == sum(r["above_noise"] for r in mine)
        assert set(summary["noise_floor"][side]) == set(BANDS)
    report = (out / "report.md").read_text()
    # the budget: every table judged on the reporting map, the cheapest named per target
    budget = summary["budget"]
    assert set(budget["assessment"]) == set(quick["tables"])
    assert set(budget["cheapest"]) == set(TARGETS)
    for method, row in budget["assessment"].items():
        c = summary["counts"]["reporting"][method]
        assert (row["cases"], row["above"], row["above_noise"]) == (
            c["cases"], c["above"], c["above_noise"])  # fmt: skip
        assert row["met"]["per-case"] == (c["above_noise"] == 0)
        assert row["taps"] == bss.method_taps(method)
        assert row["lut_values"] == 4 * 4 * len(bss.shader_table(method, xr.open_dataset(
            out / f"{method}.nc")).variables)  # fmt: skip
    for target, pick in budget["cheapest"].items():
        meeting = [m for m, row in budget["assessment"].items() if row["met"][target]]
        assert set(pick["meeting"]) == set(meeting)
        assert (pick["method"] is None) == (not meeting)
    assert "## The best model per budget (at most 4 taps, reporting maps)" in report
    assert "Choosing maps (used to choose the model): studio." in report
    assert "Reporting maps (never used for choosing): sunset." in report
    assert (out / "ratios.png").stat().st_size > 1000 and (out / "pareto.png").is_file()
    assert (out / "worst.png").stat().st_size > 1000 and "![worst cases](worst.png)" in report
    # the ring step: one record per (method, roughness) over every sphere render of it
    rings = [r for r in records if r["metric"] == RING_METRIC]
    keys = [(r["method"], r["roughness"]) for r in rings]
    assert len(keys) == len(set(keys))
    assert set(keys) == {(m, r) for m in (*BASELINES, *quick["tables"]) for r in quick["roughness"]}
    for rec in rings:
        assert rec["renders"] == len(quick["maps"]) * len(quick["highlights"])
        assert rec["found"] == (rec["statistic"] > rec["threshold"]) == bool(rec["rho"])
        assert rec["statistic"] == max(v for v in rec["statistic_by_ring"] if v is not None)
        assert rec["view_deg"] == pytest.approx(np.degrees(np.arcsin(rec["rho"])))
    assert len(summary["rings"]) == len(rings)
    table = ring_table(rings)
    assert "\n".join(table) in report and len(table) >= 2 + len(BASELINES) + len(quick["tables"])
    for line in table[2 : 2 + len(BASELINES) + len(quick["tables"])]:
        assert line.count("ring") == len(quick["roughness"]), line
    flagged = any(r["found"] for r in rings if r["method"] in BASELINES)
    assert ("A split-sum variant, smooth by construction, is flagged" in report) == flagged
    # the smoothed table is hybrid-4's sweep smoothed at the shipped settings, resuming its cells
    smooth = json.loads(xr.open_dataset(out / "hybrid-4-smooth.nc").attrs["config_json"])
    assert smooth["smoothing"] == Smoothing().to_dict()
    assert {p.name for p in (out / "checkpoints").iterdir()} == {
        "hybrid-1",
        "hybrid-4",
        "hybrid-4-chi2",
    }
    # the same settings again reuse the fitted table: the file is not rewritten
    table = out / "hybrid-1.nc"
    stamp = table.stat().st_mtime_ns
    again = bss.fit_tables(out, names=["hybrid-1"], grid=4, samples=256, workers=1)["hybrid-1"]
    assert table.stat().st_mtime_ns == stamp and again.sizes["roughness"] == quick["grid"]


def test_presets_are_validated_and_sized():
    from approxlab.cases import run_case

    nowhere = Path("/nonexistent/x")
    for call in (bss.run, lambda out, p: run_case("beyond-split-sum", out, preset=p)):
        with pytest.raises(ApproxlabError, match="'preset'") as info:
            call(nowhere, "huge")
        message = str(info.value)
        assert "\n" not in message and "'huge'" in message
        assert all(f"'{p}'" in message for p in ("quick", "standard", "full")), message
    full, standard, quick = (bss.PRESETS[p] for p in ("full", "standard", "quick"))
    # the resolving evaluation: full-resolution maps, a 192-pixel sphere, >= 1024 spp, the plane
    assert full["env_height"] is None and full["size"] == 192 and full["spp"] >= 1024
    assert "scenes" not in full and "maps" not in full  # the defaults: sphere + plane, six maps
    assert bss.run_evaluation.__kwdefaults__["scenes"] == ("sphere", "plane")
    # every table, the smoothed hybrid-4 included, in standard and full (which keep the default)
    assert "tables" not in standard and "tables" not in full
    assert bss.run_evaluation.__kwdefaults__["tables"] == tuple(bss.TABLES)
    assert {"hybrid-4", "hybrid-4-smooth"} <= set(bss.TABLES) & set(quick["tables"])
    assert bss.MAP_NAMES == (*CHOOSING_MAPS, *REPORTING_MAPS) and "procedural" in CHOOSING_MAPS
    for preset in (full, standard):
        assert tuple(preset["roughness"]) == (0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0)
        assert min(preset["highlights"]) == 10.0 and max(preset["highlights"]) == 85.0
    assert set(quick["roughness"]) < set(ROUGHNESS) and set(quick["highlights"]) < set(
        HIGHLIGHTS_DEG
    )
    assert {m in CHOOSING_MAPS for m in quick["maps"]} == {True, False}


def _case(env, method, value, *, above_noise=False, band="normal"):
    where = {"env": env, "scene": "sphere", "highlight_deg": 10.0, "roughness": 0.3, "band": band}
    return {**where, "method": method, "value": value, "above": value > 1,
            "above_noise": above_noise}  # fmt: skip


def test_the_reporting_maps_never_reach_the_choosing_step(monkeypatch):
    taps = {"a": 2, "b": 4, "c": 6}.get
    choosing = [_case("studio", "a", 0.9), _case("studio", "b", 0.5), _case("studio", "c", 0.1)]
    # on the reporting map b is far worse and a far better: the choice must not move
    poison = [_case("city", "a", 0.01), _case("city", "b", 50.0, above_noise=True)]
    alone = choose(choosing, ["studio"], taps)
    assert alone["method"] == "b" and alone["ranking"] == ["b", "a"]  # c has 6 taps
    mixed = choose(choosing + poison, ["studio"], taps)
    assert mixed == alone and mixed["maps"] == ["studio"]
    assert choose(choosing + poison, ["city"], taps)["method"] == "a"  # it can tell them apart
    with pytest.raises(ApproxlabError, match="no case on the choosing maps"):
        choose(poison, ["studio"], taps)
    # within the evaluation's analysis, the choosing step is handed the choosing maps' cases only
    seen = []
    real = bss.choose
    monkeypatch.setattr(
        bss, "choose", lambda cases, *a, **k: seen.append(cases) or real(cases, *a, **k)
    )
    records = []
    for env in ("studio", "city"):
        flips = {"split-sum": 0.2, "split-sum-dominant": 0.3, NOISE_METHOD: 0.01, "hybrid-1": 0.1,
                 "hybrid-4": 0.15 if env == "studio" else 0.01}  # fmt: skip
        for method, v in flips.items():
            for band in BANDS:
                records.append({"env": env, "scene": "sphere", "highlight_deg": 10.0,
                                "roughness": 0.3, "band": band, "method": method,
                                "metric": "flip", "value": v})  # fmt: skip
    analysis = bss.analyse(records, ["studio", "city"], ["studio"])
    assert {c["env"] for c in seen[0]} == {"studio"}
    assert analysis["protocol"]["chosen"]["method"] == "hybrid-1"
    assert analysis["protocol"]["reporting"] == ["city"]
    assert analysis["counts"]["reporting"]["hybrid-4"]["above"] == 0
    with pytest.raises(ApproxlabError, match="one other \\(reporting\\) map"):
        split_maps(["studio", "procedural"])
    with pytest.raises(ApproxlabError, match="at least one choosing"):
        bss.run_evaluation("/nonexistent/x", maps=["city"])  # refused before any work


def test_the_worst_case_of_each_method_is_kept_and_nothing_else():
    from approxlab.cases.beyond_casewise import WorstCases

    def scene_records(env, scene, theta, flips):
        where = {"env": env, "scene": scene, "highlight_deg": theta, "roughness": 0.3,
                 "metric": "flip"}  # fmt: skip
        recs = [{**where, "method": m, "band": b, "value": v}
                for m, v in flips.items() for b in (*BANDS, "all")]  # fmt: skip
        return recs

    keeper = WorstCases(["city"])
    base = {"split-sum": 0.2, "split-sum-dominant": 0.4, NOISE_METHOD: 0.01}
    feed = [
        ("city", "sphere", 10.0, {"a": 0.1, "b": 0.3}),  # a 0.5, b 1.5
        ("city", "sphere", 40.0, {"a": 0.3, "b": 0.2}),  # a 1.5 (worst of a), b 1.0
        ("city", "plane", 86.5, {"a": 0.1, "b": 0.4}),  # b 2.0 (worst of b)
        ("studio", "sphere", 10.0, {"a": 9.0, "b": 9.0}),  # a choosing map: ignored
    ]

    class Scene:
        mask = np.ones((1, 1), bool)

    for env, scene, theta, flips in feed:
        keeper(
            env,
            {"reference": np.zeros(1), **flips},
            Scene,
            scene_records(env, scene, theta, {**base, **flips}),
        )
    assert keeper.worst["a"]["value"] == pytest.approx(1.5) and keeper.worst["b"]["value"] == 2.0
    assert set(keeper.images) == {("city", 40.0, 0.3), ("city plane", 86.5, 0.3)}
    assert keeper.flips[("city plane", 86.5, 0.3, "b")] == 0.4
    assert {k[:3] for k in keeper.flips} == set(keeper.images)


def test_an_unknown_preset_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert _cli("run", "beyond-split-sum", "--preset", "huge", "--out", out) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "'preset'" in err and "'huge'" in err, err
    assert "Traceback" not in err and not out.exists()


def test_the_ring_step_flags_a_table_with_a_jump_and_not_split_sum():
    """compare with the evaluation's ring step on studio at three highlight angles: one record per
    (method, roughness), each what detect_rings says of the stored renders' profiles; the table
    with one cell in another configuration (tests/test_render_rings.py) rings at that cell's view
    angle, its smooth twin and split-sum do not."""
    from approxlab.cases.beyond_rings import RingCheck
    from approxlab.render.compare import compare, load_maps
    from approxlab.render.rings import detect_rings, ring_profile

    from .test_render_rings import _hybrid_table

    check = RingCheck()
    tables = {"jump": _hybrid_table(True), "smooth": _hybrid_table(False)}
    _, kept = compare(
        load_maps(["studio"], height=64), tables, roughness=(0.55,), highlights=(10.0, 60.0, 80.0),
        size=64, spp=128, seed=0, noise_seed=1, keep=lambda *a: True, observe=check,
    )  # fmt: skip
    records = check.records()
    assert all(r["metric"] == RING_METRIC for r in records)
    by_method = {r["method"]: r for r in records}
    assert len(records) == len(by_method) == 4 and set(by_method) == {*BASELINES, *tables}
    for method, rec in by_method.items():
        assert rec["roughness"] == 0.55 and rec["renders"] == 3 and rec["envs"] == ["studio"]
        direct = detect_rings(
            [
                ring_profile(im["reference"], im[method], scene, reference2=im[NOISE_METHOD])
                for im, scene in kept.values()
            ]
        )
        stat = np.array([np.nan if v is None else v for v in rec["statistic_by_ring"]])
        np.testing.assert_allclose(stat, direct.statistic, rtol=1e-12, equal_nan=True)
        assert rec["statistic"] == pytest.approx(np.nanmax(direct.statistic), rel=1e-12)
        assert rec["threshold"] == direct.threshold and rec["found"] == direct.found
        assert rec["rho"] == list(direct.rho)
        assert rec["view_deg"] == pytest.approx(np.degrees(np.arcsin(direct.rho)))
    jump = by_method["jump"]
    assert jump["found"] and any(0.6 < r < 0.78 for r in jump["rho"]), jump
    for method in (*BASELINES, "smooth"):
        assert by_method[method]["found"] is False, by_method[method]


def test_tables_have_a_row_at_roughness_one():
    # centre-sampled rows end at 1 - 1 / (2 grid), and clamp-to-edge would hand an r = 1 pixel
    # that row's lobe; node rows put the last one at exactly 1, read there unblended
    domain = bss.table_domain(16)
    rough = domain["roughness"].values
    assert rough[0] == bss.ROUGHNESS_LOW and rough[-1] == 1.0 and rough.size == 16
    assert domain["roughness"].to_index(1.0) == 15.0
    assert domain["roughness"].to_index(bss.ROUGHNESS_LOW) == 0.0
