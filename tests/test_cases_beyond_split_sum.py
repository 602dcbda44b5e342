"""The beyond-split-sum evaluation: highlight placement geometry, the rotated-camera equivalence,
summaries and targets on certified records, and a tiny end-to-end run."""

import json
import math

import numpy as np
import pytest

from approxlab.cases import beyond_split_sum as bss
from approxlab.errors import ApproxlabError
from approxlab.render.envmap import EnvMap
from approxlab.render.scenes import sphere_scene


def _brightest(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    e, a = math.radians(elevation_deg), math.radians(azimuth_deg)
    return np.array([math.cos(e) * math.sin(a), math.sin(e), math.cos(e) * math.cos(a)])


@pytest.mark.parametrize("elevation", [3.3, 14.6, 47.6, -20.0])
@pytest.mark.parametrize("theta", bss.HIGHLIGHTS_DEG)
def test_highlight_lands_at_the_view_angle(elevation, theta):
    # the rotation is rounded to whole columns of a 1024-wide map: the highlight moves by at most
    # half a column, 0.18 deg of direction, i.e. 0.09 deg of view angle (plus the tilt's exactness)
    b = _brightest(elevation, 123.0)
    angle, camera = bss.highlight_placement(b, theta, 1024)
    assert (angle * 1024 / (2 * math.pi)) == pytest.approx(round(angle * 1024 / (2 * math.pi)))
    assert bss.highlight_view_angle(b, angle, camera) == pytest.approx(theta, abs=0.1)
    # independent check on a sphere: the pixel whose mirror direction is nearest R b
    scene = sphere_scene(256, 0.5, camera=camera)
    target = bss.rotation_y(angle) @ b
    cos = np.where(scene.mask, np.einsum("hwi,i->hw", scene.reflection, target), -2.0)
    i, j = np.unravel_index(np.argmax(cos), cos.shape)
    # pixel pitch 2/256 on the image plane: view angle resolution ~0.5 deg near the rim
    assert scene.theta_v_deg[i, j] == pytest.approx(theta, abs=1.5)


def test_rotated_camera_sees_the_rotated_map():
    # the approximations read the unrotated map from camera R^-1 c; the reference reads
    # EnvMap.rotate(angle) from c: per pixel the same mu and the same world lookups
    b = _brightest(30.0, 40.0)
    angle, camera = bss.highlight_placement(b, 55.0, 64)
    a = sphere_scene(32, 0.4, camera=camera)
    r = sphere_scene(32, 0.4, camera=bss.rotation_y(-angle) @ camera)
    np.testing.assert_array_equal(a.mask, r.mask)
    np.testing.assert_allclose(a.mu, r.mu, atol=1e-12)
    rng = np.random.default_rng(0)
    env = EnvMap(rng.random((32, 64, 3)).astype(np.float32))
    rotated = env.rotate(angle)  # whole columns: exact
    m = a.mask
    np.testing.assert_allclose(
        rotated.lookup(a.reflection[m]), env.lookup(r.reflection[m]), rtol=1e-5, atol=1e-6
    )


def test_placement_rejects_unreachable():
    with pytest.raises(ApproxlabError, match="theta_v_deg"):
        bss.highlight_placement(_brightest(10, 0), 95.0, 64)
    with pytest.raises(ApproxlabError, match="cannot be placed"):
        bss.highlight_placement(_brightest(89.9, 0), 4.0, 64)  # camera tilt 82 deg


def _records(values):
    """Records for two maps x one highlight: FLIP per (roughness, method, band)."""
    out = []
    for (r, method, band), pair in values.items():
        for env, v in zip(("a", "b"), pair, strict=True):
            out.append({"env": env, "highlight_deg": 10.0, "roughness": r, "method": method,
                        "band": band, "metric": "flip", "value": v})  # fmt: skip
    return out


def test_summary_targets_and_pareto(tmp_path):
    values = {}
    for band in bss.BANDS:
        values[(0.3, "split-sum", band)] = (0.2, 0.2)
        values[(0.3, "split-sum-dominant", band)] = (0.1, 0.4)  # geomean 0.2
        # hybrid-4: 0.1 everywhere (2x better), hybrid-1 better at normal only
        values[(0.3, "hybrid-4", band)] = (0.05, 0.2)  # geomean 0.1
        values[(0.3, "hybrid-1", band)] = (0.1, 0.1) if band == "normal" else (0.3, 0.3)
    summary = bss.summarize(_records(values))
    assert summary[(0.3, "split-sum-dominant", "mid")] == pytest.approx(0.2)
    assert summary[(0.3, "hybrid-4", "grazing")] == pytest.approx(0.1)
    t = bss.targets(summary)
    assert t["hybrid-4"]["targets_met"] and t["hybrid-4"]["grazing_ratio_min"] == pytest.approx(2)
    assert not t["hybrid-1"]["never_worse"]
    assert t["hybrid-1"]["worst_ratio"] == pytest.approx(0.2 / 0.3)
    front = bss.pareto(summary)
    assert bss.pareto_figure(front, tmp_path / "p.png").stat().st_size > 1000
    # ties stay on the front (neither split-sum variant is strictly lower); hybrid-1 is dominated
    assert set(front["grazing"]["front"]) == {"hybrid-4", "split-sum", "split-sum-dominant"}
    assert front["normal"]["taps"]["hybrid-4"] == 4


@pytest.mark.slow
def test_tiny_end_to_end_run(tmp_path):
    result = bss.run(
        tmp_path, grid=3, samples=64, size=24, spp=8, maps=["studio"], highlights=[35.0],
        roughness=[0.5], tables=["hybrid-1", "hybrid-2"], env_height=64, workers=1,
    )  # fmt: skip
    records = json.loads((tmp_path / "metrics.json").read_text())
    methods = {r["method"] for r in records}
    assert methods == {"split-sum", "split-sum-dominant", "hybrid-1", "hybrid-2"}
    assert {r["band"] for r in records} == {"all", *bss.BANDS}
    assert all(r["highlight_deg"] == 35.0 for r in records)
    # 128 columns: the rotation is rounded to 2.8 deg steps, half of which is 0.7 deg of view
    assert all(abs(r["achieved_highlight_deg"] - 35.0) < 0.8 for r in records)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["targets"]) == {"hybrid-1", "hybrid-2"}
    assert result["settings"]["env_height"] == 64
    # a second run reuses the fitted tables
    again = bss.fit_tables(tmp_path, names=["hybrid-1"], grid=3, samples=64, workers=1)
    assert "fit_seconds" in again["hybrid-1"].attrs


def test_registered_as_a_case_with_presets(tmp_path, monkeypatch):
    """`approxlab run beyond-split-sum` runs the evaluation at a preset, on the maps present."""
    from approxlab.cases import run_case

    tiny = {
        "grid": 3,
        "samples": 64,
        "size": 24,
        "spp": 8,
        "roughness": (0.5,),
        "highlights": (35.0,),
        "env_height": 64,
        "tables": ("hybrid-1",),
        "workers": 1,
    }
    monkeypatch.setitem(bss.PRESETS, "quick", tiny)
    monkeypatch.setattr(bss, "available_maps", lambda: ["studio"])
    seen = []
    summary = run_case(
        "beyond-split-sum",
        tmp_path,
        preset="quick",
        progress=lambda label, done, total: seen.append((label, done)),
    )
    assert summary == tmp_path / "summary.json"
    assert json.loads(summary.read_text())["settings"]["maps"] == ["studio"]
    assert (tmp_path / "pareto.png").stat().st_size > 0
    assert seen and all(label.startswith("beyond-split-sum ") for label, _ in seen)
    assert [d for _, d in seen] == list(range(1, len(seen) + 1))
