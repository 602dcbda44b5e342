"""The built-in GGX IBL fit configs, presets, runtime tables and artifact flags."""

from __future__ import annotations

import numpy as np
import pytest

from approxlab.cases.ggx_ibl_fit import (
    PRESETS,
    VARIANTS,
    builtin_config,
    config_names,
    fit_ibl_tables,
    resolve_config,
    summary,
)
from approxlab.cli import main
from approxlab.errors import ApproxlabError
from approxlab.fitting.config import build_job
from approxlab.fitting.table import read_table
from approxlab.references.ggx import alpha_from_roughness
from approxlab.references.integrals import albedo


@pytest.mark.parametrize("name", config_names())
@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_every_builtin_config_validates_at_every_preset(name, preset):
    cfg = builtin_config(name, preset)
    grid, samples = PRESETS[preset]["grid"], PRESETS[preset]["samples"]
    assert [a["size"] for a in cfg["domain"].values()] == [grid, grid]
    assert cfg["objective"]["samples"] == samples and cfg["objective"]["norm"] == "relative-l2"
    gradient = name in ("ggx-asg", "ggx-multilobe-independent", "ggx-hybrid")
    assert cfg["optimizer"]["method"] == ("lbfgsb" if gradient else "nelder-mead")
    s = cfg["starts"]
    scan = 0 if name == "ggx-hybrid" else 1  # beyond_split_sum.py's starts: guess + continuation
    assert (s["guess"], s["scan"], s["continuation"]) == (True, scan, "cos_theta")
    assert build_job(cfg).domain.shape == (grid, grid)
    assert resolve_config(name, preset) == cfg


def test_variants_are_the_models_the_talk_tried():
    models = {v: builtin_config(v)["model"] for v in VARIANTS}
    assert models["asg"]["name"] == "asg" and models["multilobe-independent"]["lobes"] == 4
    assert models["combined-equal-energy"]["amplitude"] == "equal-energy"
    assert models["combined-free"]["amplitude"] == "free"
    assert models["combined-artifact-free"]["artifact_free"] is True
    # the hybrid-4 (docs/beyond-split-sum.md): one GGX tap, three SG taps; lobes overrides K
    # (the validated section fills the constructor's defaults: the roughness-1 widest GGX kernel)
    assert models["hybrid"] == {
        "name": "hybrid",
        "lobes": 3,
        "amplitude": "equal-energy",
        "ggx_alpha_max": 1.0,
    }
    assert builtin_config("ggx-hybrid", "quick", lobes=1)["model"]["lobes"] == 1


def test_config_errors_name_what_is_allowed(tmp_path):
    with pytest.raises(ApproxlabError, match="neither a file nor a built-in config"):
        resolve_config("ggx-nope")
    path = tmp_path / "c.toml"
    path.write_text(
        '[domain.roughness]\nsize = 2\n[domain.cos_theta]\nsize = 2\n[model]\nname = "sg"\n'
    )
    with pytest.raises(ApproxlabError, match="applies to the built-in configs"):
        resolve_config(path, "quick")
    assert resolve_config(path)["model"]["name"] == "sg"
    with pytest.raises(ApproxlabError, match="Unknown override 'method'"):
        builtin_config("sg", method="bfgs")
    with pytest.raises(ApproxlabError, match="has no lobe count"):
        builtin_config("sg", lobes=2)
    with pytest.raises(SystemExit) as info:
        main(["fit", "ggx-nope", "--out", str(tmp_path / "o")])
    assert info.value.code == 2


@pytest.fixture(scope="module")
def tiny_tables(tmp_path_factory):
    out = tmp_path_factory.mktemp("ibl")
    from approxlab.cases import ggx_ibl_fit

    paths = {}
    for variant in ("combined-free", "sg"):
        paths[variant] = ggx_ibl_fit.fit_variant(
            variant, out, preset="quick", workers=1, grid=2, samples=256
        )
    return out, paths


def test_fit_writes_the_fit_and_runtime_tables_with_the_artifact_flag(tiny_tables):
    _, paths = tiny_tables
    fit_path, runtime_path = paths["combined-free"]
    table, runtime = read_table(fit_path), read_table(runtime_path)
    assert table.sizes == {"roughness": 2, "cos_theta": 2}
    # independent recomputation of spread / lobe width = spread * sqrt(sharpness)
    ratio = table["spread"].values * np.sqrt(table["sharpness"].values)
    np.testing.assert_allclose(table["spread_ratio"].values, ratio, rtol=1e-12)
    assert np.array_equal(table["artifact"].values, ratio > 1)
    # the LUT's node texels at r, mu = 0 and 1 lie beyond the fit's cell centres (0.25, 0.75):
    # the GPU's clamp-to-edge gives exactly the corner cells
    for var in ("base", "spread", "sharpness", "peak", "width", "error"):
        np.testing.assert_array_equal(runtime[var].values, table[var].values)
    # E(mu, alpha) at the LUT texels agrees with an independently seeded estimate (QMC, 16k and
    # 64k directions: ~1e-4 apart)
    mu, r = np.meshgrid([0.0, 1.0], [0.0, 1.0])
    other = albedo(mu, alpha_from_roughness(r), samples=65536, seed=7)
    np.testing.assert_allclose(runtime["albedo"].values, other, atol=2e-3)
    assert "spread_ratio" not in read_table(paths["sg"][0])  # one lobe has no spread


def test_a_second_run_resumes_from_the_checkpoints_and_gives_the_same_table(tiny_tables):
    out, paths = tiny_tables
    first = read_table(paths["sg"][0]).load()
    calls = []
    again = fit_ibl_tables(
        "quick",
        out,
        models=["ggx-sg"],
        workers=1,
        grid=2,
        samples=256,
        progress=lambda *args: calls.append(args),
    )
    assert again == {"sg": paths["sg"][0]}
    # every cell came from the checkpoint: the sweep's first report already counts all 4 as
    # done, and no cell was fitted after it
    assert calls == [("sg", 4, 4)]
    table = read_table(again["sg"])
    assert table.attrs["config_hash"] == read_table(paths["sg"][1]).attrs["config_hash"]
    # bit for bit the first run's table: every fitted parameter, error and count
    assert set(table.data_vars) == set(first.data_vars)
    for var in first.data_vars:
        np.testing.assert_array_equal(table[var].values, first[var].values, err_msg=var)


def test_summary_reports_median_and_p95(tiny_tables):
    _, paths = tiny_tables
    t = read_table(paths["combined-free"][0])
    row = summary({"c": t})["c"]
    e = np.sort(t["error"].values.ravel())
    assert row["median"] == pytest.approx(0.5 * (e[1] + e[2]))
    # numpy's linear percentile of 4 values: position 0.95 * 3 = 2.85 between e[2] and e[3]
    assert row["p95"] == pytest.approx(e[2] + 0.85 * (e[3] - e[2]), rel=1e-12)
    assert row["p95"] == np.percentile(t["error"].values, 95)
    assert row["artifact_share"] == np.mean(t["artifact"].values)
