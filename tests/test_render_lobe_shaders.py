"""Software lobe shaders: GPU-exact LUT filtering, vectorized lobes, white furnace, ideal ASG."""

import numpy as np
import pytest
import xarray as xr

from approxlab.domain import Axis, Domain, ibl_domain
from approxlab.errors import ApproxlabError
from approxlab.models import (
    AnisotropicSphericalGaussian,
    CombinedMultiLobe,
    IndependentMultiLobe,
    SphericalGaussian,
)
from approxlab.models.asg import frame
from approxlab.render.envmap import EnvMap
from approxlab.render.lobe_shaders import (
    LobeTable,
    asg_frames,
    guess_table,
    lobe_table,
    model_lobes,
    shade_asg_ideal,
    shade_lobes,
)
from approxlab.render.prefilter import prefilter_gaussian
from approxlab.render.scenes import sphere_scene

DOMAIN = ibl_domain(4, 6)
VARIANTS = {
    "combined-equal-energy": CombinedMultiLobe(4),
    "combined-free": CombinedMultiLobe(3, amplitude="free"),
    "combined-artifact-free": CombinedMultiLobe(4, amplitude="free", artifact_free=True),
    "combined-2": CombinedMultiLobe(2, amplitude="equal-energy", artifact_free=True),
    "multilobe-independent": IndependentMultiLobe(3),
    "sg": SphericalGaussian(),
}


@pytest.fixture(scope="module", params=sorted(VARIANTS))
def table(request):
    return guess_table(VARIANTS[request.param], DOMAIN, samples=128)


def _per_cell_model(table, values):
    """The model for one LUT value row, as the fitting code would build it."""
    model = table.model
    if table.equal_energy:
        return model.with_albedo(float(values[-1])), values[:-1]
    return model, values


def test_model_lobes_match_the_models_own_lobes(table):
    rng = np.random.default_rng(0)
    values = table.lookup(rng.uniform(0, 1, 7), rng.uniform(0, 1, 7))
    axes, lam, amp = model_lobes(table.model, values)
    for i, row in enumerate(values):
        model, params = _per_cell_model(table, row)
        ref = model.lobes(params)
        np.testing.assert_allclose(axes[i], ref.axes, atol=1e-14)
        np.testing.assert_allclose(lam[i], ref.sharpness, rtol=1e-14)
        np.testing.assert_allclose(amp[i], ref.amplitude, rtol=1e-12)


def test_lut_lookup_is_gpu_bilinear_with_texel_centres_and_clamp():
    dom = Domain([Axis("roughness", 3), Axis("cos_theta", 4, mapping="angle", low=0.0)])
    ds = dom.empty_dataset()
    grid = np.arange(12.0).reshape(3, 4) ** 1.5
    ds["sharpness"] = (dom.names, grid)
    for name in ("base", "spread", "peak"):
        ds[name] = (dom.names, np.ones((3, 4)))
    t = LobeTable(CombinedMultiLobe(2, amplitude="free"), ds)
    r, mu = dom["roughness"].values, dom["cos_theta"].values
    col = t.variables.index("sharpness")
    # At texel centres: the stored texel.
    np.testing.assert_allclose(t.lookup(r[1], mu[2])[col], grid[1, 2], rtol=1e-14)
    # Half way between centres in both axes (mu half way in the *mapped* coordinate, theta).
    mid_mu = dom["cos_theta"].from_unit(0.5)  # centres 3/8 and 5/8 (indices 1 and 2)
    want = grid[1:3, 1:3].mean()
    np.testing.assert_allclose(t.lookup(2.0 / 3.0, mid_mu)[col], want, rtol=1e-14)
    # Outside the outermost centres: CLAMP_TO_EDGE holds the edge texel.
    np.testing.assert_allclose(t.lookup(0.0, 1.0)[col], grid[0, 3], rtol=1e-14)


@pytest.fixture(scope="module")
def white_chain():
    return prefilter_gaussian(EnvMap.constant(1.0, 16), size=16)


def test_white_furnace_equals_the_models_integral(table, white_chain):
    scene = sphere_scene(24, 0.55)
    img = shade_lobes(scene, white_chain, table)
    m = scene.mask
    values = table.lookup(0.55, scene.mu[m])
    want = np.array(
        [_per_cell_model(table, v)[0].integral(_per_cell_model(table, v)[1]) for v in values]
    )
    # A constant map prefilters to exactly 1 (normalized sums, float32 1.0), so each tap is its
    # weight: equality to rounding.
    np.testing.assert_allclose(img[m], np.repeat(want[:, None], 3, 1), rtol=1e-6)
    assert np.all(img[~m] == 0.0)
    if table.equal_energy:  # and the integral is the interpolated albedo
        np.testing.assert_allclose(img[m][:, 0], values[:, -1], rtol=1e-6)


def test_lobe_table_reads_the_model_from_config(table):
    again = lobe_table(table.table)
    assert type(again.model) is type(table.model)
    assert again.model.param_names == table.model.param_names
    assert again.variables == table.variables


def test_asg_frames_match_the_models_frame():
    rng = np.random.default_rng(1)
    vals = rng.uniform(-1.2, 1.2, size=(5, 3))
    got = asg_frames(vals)
    for v, f in zip(vals, got, strict=True):
        np.testing.assert_allclose(f, frame(*v)[0], atol=1e-14)


@pytest.fixture(scope="module")
def asg_table():
    return guess_table(AnisotropicSphericalGaussian(), ibl_domain(3, 5), samples=128)


def test_asg_ideal_white_furnace(asg_table):
    scene = sphere_scene(20, 0.6)
    img = shade_asg_ideal(scene, EnvMap.constant(1.0, 128), asg_table)
    m = scene.mask
    vals = asg_table.lookup(0.6, scene.mu[m])
    want = np.array([asg_table.model.integral(v) for v in vals])
    # The direct sum is the midpoint rule over 128 x 256 texels for a lobe whose narrowest
    # standard deviation is ~6 texels at grazing: measured 5e-4 worst; 2e-3 allowed.
    np.testing.assert_allclose(img[m][:, 1], want, rtol=2e-3)


def test_asg_ideal_against_monte_carlo_on_a_varying_map(asg_table):
    # L(d) = 1 + d_y + d_x^2 (smooth): the ideal convolution must equal E_G[L] by the model's
    # own sampler and pdf (an independent estimator), to its Monte Carlo error.
    env0 = EnvMap.constant(1.0, 96)
    d = env0.texel_directions()
    lum = 1.0 + d[..., 1] + d[..., 0] ** 2 + 0.5
    env = EnvMap(np.repeat(lum[..., None], 3, -1))
    scene = sphere_scene(8, 0.6)
    img = shade_asg_ideal(scene, env, asg_table)
    m = np.flatnonzero(scene.mask.ravel())[[3, 20, 40]]
    model = asg_table.model
    u = np.random.default_rng(5).uniform(size=(1 << 16, 2))
    for p in m:
        i, j = divmod(int(p), 8)
        v = asg_table.lookup(0.6, scene.mu[i, j])
        local = model.sample(v, u)
        world = local @ scene.frame[i, j]
        f = model.eval(v, local) / model.pdf(v, local)
        est = f * (1.5 + world[:, 1] + world[:, 0] ** 2)
        se = est.std() / np.sqrt(est.size)
        assert abs(img[i, j, 0] - est.mean()) < 4 * se + 2e-3 * est.mean()


def test_bad_input(white_chain):
    with pytest.raises(ApproxlabError, match="lacks the variable"):
        LobeTable(CombinedMultiLobe(4), xr.Dataset())
    t = guess_table(SphericalGaussian(), DOMAIN, samples=64)
    with pytest.raises(ApproxlabError, match="must be a GaussianChain"):
        shade_lobes(sphere_scene(4, 0.5), object(), t)
    with pytest.raises(ApproxlabError, match="needs an AnisotropicSphericalGaussian"):
        shade_asg_ideal(sphere_scene(4, 0.5), EnvMap.constant(1.0, 8), t)
    with pytest.raises(ApproxlabError, match="no 'config_json'"):
        lobe_table(xr.Dataset())
    with pytest.raises(ApproxlabError, match="model name must be one of"):
        lobe_table(xr.Dataset(attrs={"config_json": '{"model": {"name": "ltc"}}'}))


def test_lobe_table_of_a_direct_sweep_names_its_model_by_class():
    """A table from sweep(LobeFitProblem(...)) records the model as class name + settings."""
    from approxlab.domain import ibl_domain
    from approxlab.fitting.executors import LocalExecutor
    from approxlab.fitting.problem import LobeFitProblem
    from approxlab.fitting.sweep import sweep
    from approxlab.models import CombinedMultiLobe
    from approxlab.render.lobe_shaders import lobe_table

    model = CombinedMultiLobe(3, amplitude="free", artifact_free=True)
    table = sweep(
        LobeFitProblem(model, samples=64),
        ibl_domain(1, 2),
        seed=0,
        executor=LocalExecutor(workers=1),
    )
    assert repr(lobe_table(table).model) == repr(model)
