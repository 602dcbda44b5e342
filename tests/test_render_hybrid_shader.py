"""The hybrid shader: white furnace, the GGX tap is a split-sum read, the LUT's angle encoding."""

import numpy as np
import pytest

from approxlab.domain import Axis, Domain
from approxlab.errors import ApproxlabError
from approxlab.models.hybrid import HybridLobes
from approxlab.references.ggx import alpha_from_roughness
from approxlab.render.envmap import EnvMap
from approxlab.render.hybrid_shader import HybridTable, mirror_relative, shade_hybrid
from approxlab.render.prefilter import prefilter_gaussian, prefilter_ggx
from approxlab.render.procedural import procedural_sky
from approxlab.render.scenes import sphere_scene
from approxlab.sphere import view_direction

DOMAIN = Domain([Axis("roughness", 4), Axis("cos_theta", 6)])


def _table(model: HybridLobes) -> HybridTable:
    """The model's guess at every cell (with a made-up albedo 0.5 + 0.4 mu), as a fit would."""
    ds = DOMAIN.empty_dataset()
    grid = DOMAIN.grid()
    params = np.empty((*DOMAIN.shape, len(model.param_names)))
    energy = 0.5 + 0.4 * grid["cos_theta"]
    for index, cell in DOMAIN.cells():
        alpha = float(alpha_from_roughness(cell["roughness"]))
        m = model.with_albedo(float(energy[index])) if model.amplitude != "free" else model
        params[index] = m.guess(view=view_direction(cell["cos_theta"]), alpha=alpha, albedo=0.7)
    for i, name in enumerate(model.param_names):
        ds[name] = (DOMAIN.names, params[..., i])
    ds["albedo"] = (DOMAIN.names, energy)
    return HybridTable(model, ds)


@pytest.fixture(scope="module")
def constant_chains():
    env = EnvMap.constant(1.0, height=32)
    return prefilter_gaussian(env, size=8), prefilter_ggx(env, size=8)


@pytest.mark.parametrize("amplitude", ["free", "equal-energy"])
def test_white_furnace_gives_the_models_integral(constant_chains, amplitude):
    # every tap of a constant environment reads 1 (normalized chains), so each pixel shows the
    # model's integral at its interpolated parameters: E (equal energy) or w + sum SG integrals
    table = _table(HybridLobes(2, amplitude=amplitude))
    scene = sphere_scene(24, 0.45)
    image = shade_hybrid(scene, *constant_chains, table)
    m = scene.mask
    values = table.lookup(scene.roughness, scene.mu[m])
    theta = np.arccos(scene.mu[m])
    if amplitude == "equal-energy":
        expected = values[:, -1]
    else:
        model = table.model
        values[:, 0] += theta
        values[:, 3] += theta
        expected = np.array([model.integral(v) for v in values])
    # chain levels are exact normalized sums: 1 to float32 rounding
    np.testing.assert_allclose(image[m], np.repeat(expected[:, None], 3, 1), rtol=1e-5)
    assert np.all(image[~m] == 0)


def test_ggx_tap_reads_the_split_sum_chain():
    # K = 0, free weight 1, angle at the mirror, alpha = roughness^2: the image is the split-sum
    # chain read along the reflection vector at the roughness's level, exactly
    env = procedural_sky(32)
    ggx = prefilter_ggx(env, size=8)
    model = HybridLobes(0)
    ds = DOMAIN.empty_dataset()
    grid = DOMAIN.grid()
    ds["ggx_angle"] = (DOMAIN.names, np.arccos(grid["cos_theta"]))
    ds["ggx_alpha"] = (DOMAIN.names, alpha_from_roughness(grid["roughness"]))
    ds["ggx_weight"] = (DOMAIN.names, np.ones(DOMAIN.shape))
    table = HybridTable(model, ds)
    # roughness on a cell centre: the bilinear lookup returns alpha = r^2 exactly there
    roughness = float(DOMAIN.grid()["roughness"][1, 0])
    scene = sphere_scene(20, roughness)
    image = shade_hybrid(scene, None, ggx, table)
    m = scene.mask
    np.testing.assert_allclose(image[m], ggx.sample(scene.reflection[m], roughness), rtol=1e-9)


def test_mirror_relative_encoding_round_trips():
    table = _table(HybridLobes(1))
    raw = table.table  # already encoded
    assert raw.attrs["angles"] == "mirror-relative"
    assert mirror_relative(raw) is raw  # idempotent
    theta = np.arccos(DOMAIN.grid()["cos_theta"])
    mu = DOMAIN.grid()["cos_theta"]
    alpha = float(alpha_from_roughness(DOMAIN.grid()["roughness"][0, 2]))
    guess = HybridLobes(1).guess(view=view_direction(float(mu[0, 2])), alpha=alpha, albedo=0.7)
    assert float(raw["ggx_angle"][0, 2]) + theta[0, 2] == pytest.approx(guess[0], abs=1e-12)
    assert float(raw["base"][0, 2]) + theta[0, 2] == pytest.approx(guess[3], abs=1e-12)
    assert float(raw["ggx_alpha"][0, 2]) == pytest.approx(guess[1], abs=1e-15)  # not an angle


def test_bad_input_is_named():
    with pytest.raises(ApproxlabError, match="HybridTable must be a HybridLobes"):
        HybridTable(object(), DOMAIN.empty_dataset())
    with pytest.raises(ApproxlabError, match="lacks the variable"):
        HybridTable(HybridLobes(0), DOMAIN.empty_dataset())
    env = EnvMap.constant(1.0, height=16)
    table = _table(HybridLobes(1))
    with pytest.raises(ApproxlabError, match="'gaussian' parameter of shade_hybrid"):
        shade_hybrid(sphere_scene(8, 0.5), None, prefilter_ggx(env, size=4), table)
    with pytest.raises(ApproxlabError, match="'ggx' parameter of shade_hybrid"):
        shade_hybrid(sphere_scene(8, 0.5), prefilter_gaussian(env, size=4), None, table)
