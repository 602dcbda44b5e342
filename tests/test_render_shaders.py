"""Shaders: the MIS reference (furnace, Z-test, mirror limit, kernel == numpy) and split-sum."""

from __future__ import annotations

import numpy as np
import pytest
from numba import get_num_threads, set_num_threads
from scipy import stats

from approxlab.errors import ApproxlabError
from approxlab.references.ggx import ALPHA_MIN
from approxlab.references.integrals import albedo, dfg
from approxlab.render.envmap import EnvMap, equirect_texel_directions
from approxlab.render.prefilter import prefilter_ggx
from approxlab.render.reference import (
    pixel_uniforms,
    shade_reference,
    shade_reference_numpy,
)
from approxlab.render.scenes import plane_scene, sphere_scene
from approxlab.render.splitsum import dfg_table, dominant_direction, shade_split_sum

#: Family-wise false-alarm rate of the per-pixel tests (Sidak-corrected over all pixels).
FAMILY_ALPHA = 0.01


def _sidak_z(n_tests: int) -> float:
    """|z| threshold of a two-sided test at family-wise level FAMILY_ALPHA over n tests."""
    per_test = 1.0 - (1.0 - FAMILY_ALPHA) ** (1.0 / n_tests)
    return float(stats.norm.isf(per_test / 2.0))


def _sun_map(height: int = 64, sun_radiance: float = 3000.0) -> EnvMap:
    """Sky gradient, a dark ground and a small sun (3.5 degrees across, ~50 % of the power):
    VNDF sampling alone rarely finds the sun at low roughness, emitter sampling always does."""
    d = equirect_texel_directions(height)
    sky = np.where(d[..., 1:2] > 0, 0.4 + 0.6 * d[..., 1:2] * [0.5, 0.7, 1.0], 0.08)
    sun_dir = np.array([0.45, 0.55, 0.7]) / np.linalg.norm([0.45, 0.55, 0.7])
    sun = (d @ sun_dir > np.cos(np.radians(1.75)))[..., None] * np.array([1.0, 0.9, 0.7])
    return EnvMap(sky + sun_radiance * sun, name="sun")


@pytest.fixture(scope="module")
def sun_map() -> EnvMap:
    return _sun_map()


# ---------------------------------------------------------------------------------------------
# Sample points
# ---------------------------------------------------------------------------------------------


def test_owen_scrambled_points_keep_the_net_property():
    # Owen scrambling maps a (0, m, 2)-net to a (0, m, 2)-net: for 2^m points every elementary
    # box of area 2^-m (2^a x 2^(m-a) cells) holds exactly one point. Sobol dims (0, 1) are
    # such a net; dims (2, 3) are stratified one by one (each 1-D projection is a (0, m, 1)-net).
    m = 8
    u = pixel_uniforms(np.array([0, 5, 999]), 1 << m, seed=3)
    assert np.all((u >= 0) & (u < 1))
    for pts in u:
        for a in range(m + 1):
            cells = np.floor(pts[:, 0] * 2**a) * 2 ** (m - a) + np.floor(pts[:, 1] * 2 ** (m - a))
            assert np.unique(cells).size == 1 << m
        for d in range(4):
            assert np.unique(np.floor(pts[:, d] * 2**m)).size == 1 << m
    # Pixels are scrambled independently; the same seed repeats, another seed differs.
    assert not np.allclose(u[0], u[1])
    assert np.array_equal(u, pixel_uniforms(np.array([0, 5, 999]), 1 << m, seed=3))
    assert not np.allclose(u, pixel_uniforms(np.array([0, 5, 999]), 1 << m, seed=4))


def test_scrambled_points_are_uniform():
    # Kolmogorov-Smirnov over many pixels of the first point of each dimension: uniform on [0, 1).
    u = pixel_uniforms(np.arange(4000), 4, seed=0)
    for d in range(4):
        assert stats.kstest(u[:, 0, d], "uniform").pvalue > 1e-3
    ind = pixel_uniforms(np.arange(10), 2000, seed=0, sampler="independent").reshape(-1, 4)
    for d in range(4):
        assert stats.kstest(ind[:, d], "uniform").pvalue > 1e-3


# ---------------------------------------------------------------------------------------------
# Reference shader
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("mis", "g2", "sampler", "f0"),
    [
        ("power", "height-correlated", "sobol", None),
        ("balance", "separable", "independent", (0.9, 0.6, 0.2)),
        ("none", "height-correlated", "sobol", 0.04),
    ],
)
def test_kernel_matches_numpy(sun_map, mis, g2, sampler, f0):
    """The numba kernel and the vectorized numpy references agree sample for sample."""
    scene = sphere_scene(14, 0.35, f0=f0)
    kw = {"spp": 32, "g2": g2, "mis": mis, "sampler": sampler, "seed": 5}
    fast = shade_reference(scene, sun_map, **kw)
    slow = shade_reference_numpy(scene, sun_map, **kw)
    # Same points, same formulas: only floating-point association differs (~1e-15 relative).
    scale = np.abs(slow.image).max()
    assert np.allclose(fast.image, slow.image, rtol=1e-9, atol=1e-12 * scale)
    assert np.allclose(fast.variance, slow.variance, rtol=1e-8, atol=1e-12 * scale**2)
    assert np.all(fast.image[~scene.mask] == 0)


@pytest.mark.parametrize("sampler", ["sobol", "independent"])
def test_kernel_blocks_and_threads(sun_map, sampler):
    """Samples run in blocks of 128 (the kernel's _BATCH): 200 spp is a full block and a
    partial one, which must still match numpy sample for sample; and the image does not depend
    on the number of threads (pixels are independent, each summed in one order)."""
    scene = sphere_scene(12, 0.5, f0=0.5)
    kw = {"spp": 200, "sampler": sampler, "seed": 8}
    fast = shade_reference(scene, sun_map, **kw)
    slow = shade_reference_numpy(scene, sun_map, **kw)
    scale = np.abs(slow.image).max()  # tolerances as in test_kernel_matches_numpy
    assert np.allclose(fast.image, slow.image, rtol=1e-9, atol=1e-12 * scale)
    assert np.allclose(fast.variance, slow.variance, rtol=1e-8, atol=1e-12 * scale**2)
    threads = get_num_threads()
    set_num_threads(1)
    try:
        one = shade_reference(scene, sun_map, **kw)
    finally:
        set_num_threads(threads)
    assert np.array_equal(one.image, fast.image) and np.array_equal(one.variance, fast.variance)


@pytest.mark.parametrize(
    ("roughness", "g2", "sampler"),
    [(0.3, "height-correlated", "sobol"), (0.7, "separable", "independent")],
)
def test_white_furnace(roughness, g2, sampler):
    """Under L = 1 the reference is the directional albedo E(mu, alpha), within its error bar."""
    scene = sphere_scene(24, roughness)
    render = shade_reference(
        scene, EnvMap.constant(1.0, height=16), spp=128, g2=g2, sampler=sampler, seed=1
    )
    m = scene.mask
    # E by H1's QMC albedo with 2^15 points: its own error (~1e-5) is far below the render's.
    expected = albedo(scene.mu[m], scene.alpha, samples=1 << 15, g2=g2)
    for c in range(3):
        z = (render.image[m, c] - expected) / render.std_error[m, c]
        assert np.max(np.abs(z)) < _sidak_z(m.sum())
    if sampler == "independent":
        # With independent samples the error bar is calibrated: z ~ N(0, 1), so mean z^2 is
        # chi^2_n / n with sd sqrt(2 / n) ~ 0.07 for n ~ 450 (pixels, one channel).
        z = (render.image[m, 0] - expected) / render.std_error[m, 0]
        assert np.mean(z**2) == pytest.approx(1.0, abs=0.3)
    assert np.all(render.image[m] <= 1.0 + 5 * render.std_error[m])  # energy conservation


def test_white_furnace_with_fresnel():
    """With Schlick's F and L = 1 the reference is f0 scale + bias (H1's DFG integrals)."""
    f0 = np.array([0.95, 0.5, 0.04])
    scene = sphere_scene(16, 0.5, f0=f0)
    render = shade_reference(scene, EnvMap.constant(1.0), spp=128, seed=2)
    m = scene.mask
    scale, bias = dfg(scene.mu[m], scene.alpha, samples=1 << 15)
    expected = f0 * scale[:, None] + bias[:, None]
    z = (render.image[m] - expected) / render.std_error[m]
    assert np.max(np.abs(z)) < _sidak_z(z.size)


def _z_test(low, high, mask) -> tuple[float, float]:
    """Max |z| over masked pixels and channels, and the Sidak threshold for that many tests.

    As in Mitsuba 3's render regression tests, the variance comes from the high-sample render:
    its per-sample variance (variance x spp, estimated from thousands of samples) scaled to each
    render's sample count. A low-sample render's own sample variance is no good here: in a
    pixel whose few samples missed the sun, the mean and the variance are low together.
    """
    per_sample = high.variance * high.spp
    var = per_sample / low.spp + high.variance
    z = (low.image - high.image)[mask] / np.sqrt(var[mask])
    return float(np.max(np.abs(z))), _sidak_z(z.size)


def test_z_test_against_high_sample_render(sun_map):
    """Mitsuba-style regression: a 128 spp render agrees with a 4096 spp render pixel by pixel
    (independent seeds, Sidak correction over all pixels and channels), and the test has power:
    a render at a different roughness is rejected.

    With independent samples z is close to N(0, 1) at 128 spp (checked: mean z^2 ~ 1); with
    Owen-scrambled Sobol points the error is below the Monte Carlo variance, so the test is
    conservative. At 32 spp the skew of sun-hit contributions made the Gaussian tail too thin.
    """
    scene = sphere_scene(24, 0.3)
    high = shade_reference(scene, sun_map, spp=4096, seed=11)
    for sampler in ("independent", "sobol"):
        low = shade_reference(scene, sun_map, spp=128, seed=12, sampler=sampler)
        z_max, threshold = _z_test(low, high, scene.mask)
        assert z_max < threshold, (sampler, z_max, threshold)
    wrong = shade_reference(scene.with_material(0.24), sun_map, spp=128, seed=12)
    z_max, threshold = _z_test(wrong, high, scene.mask)
    assert z_max > threshold


def test_mis_tames_the_sun(sun_map):
    """Emitter sampling is what makes a small sun converge: at 64 spp the MIS render's error
    against a 4096 spp render is a fraction of VNDF-only sampling's, with no bias either way.

    (The two sample variances would not show it: VNDF-only samples that miss the sun report a
    small variance.)
    """
    scene = sphere_scene(16, 0.2)
    m = scene.mask
    high = shade_reference(scene, sun_map, spp=4096, seed=9)
    mis = shade_reference(scene, sun_map, spp=64, seed=3)
    bsdf = shade_reference(scene, sun_map, spp=64, seed=3, mis="none")
    rms = lambda a: np.sqrt(np.mean((a.image - high.image)[m] ** 2))  # noqa: E731
    assert rms(mis) < 0.3 * rms(bsdf)
    high_bsdf = shade_reference(scene, sun_map, spp=4096, seed=9, mis="none")
    assert np.mean(high_bsdf.image[m]) == pytest.approx(np.mean(high.image[m]), rel=0.02)


def _smooth_map(height: int) -> EnvMap:
    """Low-order harmonics: smooth at every scale the tests resolve."""
    d = equirect_texel_directions(height)
    pix = 1.0 + 0.5 * d[..., :1] * [1.0, 0.3, 0.2] + 0.4 * d[..., 1:2] ** 2 + 0.3 * d[..., 2:3]
    return EnvMap(pix, name="smooth")


def test_mirror_limit():
    """At alpha = ALPHA_MIN the sphere mirrors the map: L(reflect(v, n)) times E(mu, alpha)."""
    # Across the lobe's 1e-4 rad the smooth map is constant to 1e-8, and bilinear filtering of
    # its 64 x 128 texels is exact to ~1e-3 of its range.
    env = _smooth_map(64)
    scene = sphere_scene(32, 0.0)
    assert scene.alpha == ALPHA_MIN
    m = scene.mask & (scene.theta_v_deg < 80)
    expected = env.lookup(scene.reflection[m]) * albedo(scene.mu[m], ALPHA_MIN)[:, None]
    # VNDF sampling alone: f / pdf = G2 / G1 ~ 1 and l within ~1e-4 rad of the mirror direction.
    vndf = shade_reference(scene, env, spp=16, seed=0, mis="none")
    assert np.allclose(vndf.image[m], expected, rtol=2e-3)
    # With MIS, an emitter sample that lands in the lobe's tail, where p_e ~ p_b (about 1 in
    # 10^4 samples here), adds up to L / 2 / spp to its pixel: legitimate Monte Carlo noise,
    # which the pixel's error bar reports. All other pixels are as exact as VNDF's.
    mis = shade_reference(scene, env, spp=16, seed=0)
    err = np.abs(mis.image[m] - expected)
    assert np.all(err <= 2e-3 * expected + 4 * mis.std_error[m])
    assert np.mean(np.all(err <= 2e-3 * expected, axis=1)) > 0.99


def test_plane_scene_renders(sun_map):
    scene = plane_scene(24, 16, 0.4)
    render = shade_reference(scene, sun_map, spp=16)
    assert np.all(np.isfinite(render.image)) and np.all(render.image >= 0)
    assert np.all(render.image[scene.mask].sum(-1) > 0)
    assert np.all(render.image[~scene.mask] == 0)


def test_reference_bad_input(sun_map):
    scene = sphere_scene(8, 0.5)
    with pytest.raises(ApproxlabError, match="spp"):
        shade_reference(scene, sun_map, spp=0)
    with pytest.raises(ApproxlabError, match="mis"):
        shade_reference(scene, sun_map, mis="veach")
    with pytest.raises(ApproxlabError, match="g2"):
        shade_reference(scene, sun_map, g2="uncorrelated")
    with pytest.raises(ApproxlabError, match="seed"):
        shade_reference(scene, sun_map, seed=-1)
    with pytest.raises(ApproxlabError, match="EnvMap"):
        shade_reference(scene, np.ones((8, 16, 3)))
    with pytest.raises(ApproxlabError, match="black"):
        shade_reference(scene, EnvMap.constant(0.0))


# ---------------------------------------------------------------------------------------------
# Split-sum shader
# ---------------------------------------------------------------------------------------------


def test_dfg_table_is_a_clamped_bilinear_lut():
    table = dfg_table(8, samples=1024)
    c = table.centres
    scale, bias = dfg(c[:, None], np.maximum(c[None, :] ** 2, ALPHA_MIN), samples=1024)
    # At texel centres the lookup returns the tabulated DFG itself.
    s, b = table.lookup(c[:, None], c[None, :])
    assert np.allclose(s, scale, atol=1e-14) and np.allclose(b, bias, atol=1e-14)
    # Half-way between centres it is the mean of the two; beyond the outer centres it clamps.
    s, _ = table.lookup(0.5 * (c[2] + c[3]), c[5])
    assert s == pytest.approx(0.5 * (scale[2, 5] + scale[3, 5]), abs=1e-14)
    s, _ = table.lookup(0.0, 1.0)
    assert s == pytest.approx(scale[0, -1], abs=1e-14)
    assert dfg_table(8, samples=1024) is table  # tabulated once


@pytest.mark.parametrize("f0", [None, (1.0, 0.5, 0.04)])
@pytest.mark.parametrize("direction", ["reflection", "dominant"])
def test_split_sum_white_furnace(f0, direction):
    """Under L = 1 the chain is 1 everywhere, so the image is the DFG value f0 scale + bias."""
    chain = prefilter_ggx(EnvMap.constant(1.0, height=32))
    scene = sphere_scene(24, 0.45, f0=f0)
    image = shade_split_sum(scene, chain, direction=direction)
    m = scene.mask
    f0v = np.ones(3) if f0 is None else np.asarray(f0)
    s, b = dfg_table().lookup(scene.mu[m], scene.roughness)
    # The chain normalizes by its discrete kernel sum, so a constant map stays constant to
    # float32 rounding.
    assert np.allclose(image[m], f0v * s[:, None] + b[:, None], rtol=1e-6)
    # Against the DFG integrals themselves: the 32 x 32 LUT's bilinear error (curvature x h^2/8)
    # measured below 2.5e-3 over the sphere's view angles; 5e-3 leaves a margin.
    scale, bias = dfg(scene.mu[m], scene.alpha)
    assert np.allclose(image[m], f0v * scale[:, None] + bias[:, None], atol=5e-3)
    assert np.all(image[~m] == 0)


def test_dominant_direction_limits():
    n = np.array([0.0, 0.0, 1.0])
    r = np.array([np.sin(1.0), 0.0, np.cos(1.0)])
    assert np.allclose(dominant_direction(n, r, 0.0), r)  # lerp factor 1
    assert np.allclose(dominant_direction(n, r, 1.0), n)  # lerp factor 0
    angles = [np.arccos(dominant_direction(n, r, a) @ r) for a in np.linspace(0, 1, 11)]
    assert np.all(np.diff(angles) > 0)  # leans monotonically from r towards n
    # Lagarde's lerp factor at alpha = 0.5: 0.5 (sqrt(0.5) + 0.5) = 0.6036.
    expected = n + 0.5 * (np.sqrt(0.5) + 0.5) * (r - n)
    assert np.allclose(dominant_direction(n, r, 0.5), expected / np.linalg.norm(expected))


def test_split_sum_against_reference():
    """On a smooth map the split sum tracks the reference; Frostbite's dominant direction
    removes much of the error that the n = v = r assumption makes at high roughness."""
    env = _smooth_map(32)
    chain = prefilter_ggx(env)
    for roughness in (0.5, np.sqrt(0.5)):  # exact levels of this chain (alpha 0.25, 0.5)
        scene = sphere_scene(24, roughness)
        m = scene.mask
        ref = shade_reference(scene, env, spp=256).image[m]
        rel = {
            d: shade_split_sum(scene, chain, direction=d)[m] / ref - 1.0
            for d in ("reflection", "dominant")
        }
        rms = {d: np.sqrt(np.mean(e**2)) for d, e in rel.items()}
        # Measured: rms 0.059 / 0.030 (r = 0.5) and 0.093 / 0.030 (r = 0.71).
        assert rms["dominant"] < 0.6 * rms["reflection"]
        assert rms["dominant"] < 0.05
        normal = (scene.theta_v_deg < 45)[m]
        assert np.max(np.abs(rel["dominant"][normal])) < 0.06


def test_split_sum_bad_input():
    chain = prefilter_ggx(EnvMap.constant(1.0, height=16))
    with pytest.raises(ApproxlabError, match="direction"):
        shade_split_sum(sphere_scene(8, 0.5), chain, direction="half")
    with pytest.raises(ApproxlabError, match="GGXChain"):
        shade_split_sum(sphere_scene(8, 0.5), EnvMap.constant(1.0))
