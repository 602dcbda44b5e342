"""Prefiltered chains against brute-force sums, white furnace, energy, the level rules."""

import numpy as np
import pytest

from approxlab.errors import ApproxlabError
from approxlab.references.ggx import ndf
from approxlab.render import (
    EnvMap,
    convolve,
    convolve_brute_force,
    load_builtin,
    prefilter_gaussian,
    prefilter_ggx,
)
from approxlab.sphere import to_local


@pytest.fixture(scope="module")
def studio():
    return load_builtin("studio").downsample()  # 512 x 256: the downsampled-source path runs


@pytest.fixture(scope="module")
def gchain(studio):
    return prefilter_gaussian(studio)


@pytest.fixture(scope="module")
def kchain(studio):
    return prefilter_ggx(studio)


def _unit(n, seed):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _level_error(env, cube, kernel, param):
    """max |level - brute force| / max |brute force| over <= 150 texels of the level."""
    dirs = cube.texel_directions().reshape(-1, 3)
    step = max(1, len(dirs) // 150)
    ref = convolve_brute_force(env, dirs[::step], kernel, param)
    got = cube.faces.reshape(-1, 3)[::step]
    return np.abs(got - ref).max() / np.abs(ref).max()


# Budget 1e-3 of the level's peak: truncation (1e-6 of the kernel mass), float32 storage
# (6e-8) and the downsampled sources' blur, (h / sigma)^2 / 12 <= 2.3e-3 at a single texel's
# peak for 6 texels per sigma and far less on a real map (the studio's lights span many texels).
@pytest.mark.slow
def test_gaussian_levels_match_brute_force(studio, gchain):
    assert gchain.chain.sizes == (128, 64, 32, 16, 8, 4, 2, 1)
    np.testing.assert_allclose(gchain.sharpness, 128.0**2 / 16 / 4.0 ** np.arange(8))
    for cube, lam in zip(gchain.chain.levels, gchain.sharpness, strict=True):
        assert _level_error(studio, cube, "gaussian", lam) < 1e-3, lam


# GGX pieces add their own midpoint error (4 texels per ramp): measured <= 1.6e-3 at
# alpha = 0.125 on this map; 3e-3 leaves room for other maps without hiding a wrong kernel,
# which errs by > 1e-2 (e.g. dropping the n.l factor).
@pytest.mark.slow
def test_ggx_levels_match_brute_force(studio, kchain):
    # down to the 1 x 1 face of alpha 2, past roughness 1, for the fitted taps' wide kernels
    assert kchain.chain.sizes == (64, 32, 16, 8, 4, 2, 1)
    np.testing.assert_allclose(kchain.alpha, 2.0 / np.array([64, 32, 16, 8, 4, 2, 1]))
    for cube, alpha in zip(kchain.chain.levels, kchain.alpha, strict=True):
        assert _level_error(studio, cube, "ggx", alpha) < 3e-3, alpha


def test_ggx_brute_force_kernel_is_karis_with_the_reference_ndf():
    """sum L D(h) (n.l) dOmega / sum D(h) (n.l) dOmega with D from references.ggx."""
    env = load_builtin("studio").downsample().downsample().downsample()  # 128 x 64
    n = _unit(5, 7)
    alpha = 0.3
    src = env.texel_directions().reshape(-1, 3)
    omega = np.repeat(env.texel_solid_angles(), env.width)
    for k in range(len(n)):
        nl = src @ n[k]
        h = src + n[k]
        h /= np.linalg.norm(h, axis=1, keepdims=True)
        w = np.where(nl > 0, ndf(to_local(h, np.broadcast_to(n[k], h.shape)), alpha) * nl, 0)
        w *= omega
        ref = w @ env.pixels.reshape(-1, 3) / w.sum()
        got = convolve_brute_force(env, n[k], "ggx", alpha)
        np.testing.assert_allclose(got, ref, rtol=1e-9)


def test_fast_convolution_matches_brute_force_off_texel_centres():
    env = load_builtin("studio").downsample().downsample()  # 256 x 128
    d = _unit(100, 8)
    for kernel, param in (("gaussian", 300.0), ("gaussian", 3.0), ("ggx", 0.05), ("ggx", 0.8)):
        ref = convolve_brute_force(env, d, kernel, param)
        err = np.abs(convolve(env, d, kernel, param) - ref).max() / np.abs(ref).max()
        assert err < 1e-3, (kernel, param, err)  # full-resolution source: truncation only


def test_white_furnace_every_level():
    rgb = [2.5, 1.0, 0.25]
    env = EnvMap.constant(rgb, 32)
    d = _unit(20, 9)
    for chain in (prefilter_gaussian(env), prefilter_ggx(env)):
        for cube in chain.chain.levels:
            np.testing.assert_allclose(
                cube.faces, np.broadcast_to(rgb, cube.faces.shape), rtol=1e-6
            )
        np.testing.assert_allclose(
            chain.sample(d, _param(chain)), np.broadcast_to(rgb, d.shape), rtol=1e-6
        )


def _param(chain):
    return np.full(20, 50.0) if hasattr(chain, "sharpness") else np.full(20, 0.4)


@pytest.mark.slow
def test_gaussian_levels_preserve_energy(studio, gchain):
    """A normalized kernel keeps the sphere integral: int (K * L) = int L int K = int L."""
    total = studio.integral()
    for cube, lam in zip(gchain.chain.levels, gchain.sharpness, strict=True):
        # The cube integral is a midpoint quadrature of a field smoothed to sigma = 2 texels
        # (relative error ~ (texel / sigma)^2 / 24 ~ 1e-2 locally, averaging out to < 2e-3).
        np.testing.assert_allclose(cube.integral(), total, rtol=3e-3, err_msg=f"lambda {lam}")


def test_level_rules_and_trilinear_sample(studio):
    env = studio.downsample().downsample()  # 128 x 64: chains of 64 (SG) and 16 (GGX) faces
    g = prefilter_gaussian(env)
    lam0 = g.sharpness[0]
    np.testing.assert_allclose(
        g.sharpness_to_level([lam0, lam0 / 4, lam0 / 2, 1e9, 0.0]),
        [0.0, 1.0, 0.5, 0.0, len(g) - 1.0],
    )
    d = _unit(40, 10)
    lv = g.chain.levels
    np.testing.assert_allclose(g.sample(d, lam0 / 4), lv[1].lookup(d))
    # lod linear in log lambda: the geometric mean of two levels' sharpness is halfway.
    np.testing.assert_allclose(
        g.sample(d, np.sqrt(g.sharpness[1] * g.sharpness[2])),
        0.5 * (lv[1].lookup(d) + lv[2].lookup(d)),
    )
    k = prefilter_ggx(env)
    assert k.alpha[0] == pytest.approx(2 / 16) and k.alpha[-1] == pytest.approx(2.0)
    # a kernel alpha past 1 (a fitted tap's) reads the last level; roughness stops at 1
    np.testing.assert_allclose(k.alpha_to_level([k.alpha[2], 2.0, 1e-9]), [2.0, len(k) - 1, 0.0])
    np.testing.assert_allclose(k.alpha_to_level(1.0), k.roughness_to_level(1.0))
    with pytest.raises(ApproxlabError, match=r"'alpha' parameter of GGXChain\.alpha_to_level"):
        k.alpha_to_level(2.5)
    r = np.sqrt(np.sqrt(k.alpha[1] * k.alpha[2]))
    np.testing.assert_allclose(k.roughness_to_level(r), 1.5)
    np.testing.assert_allclose(
        k.sample(d, r), 0.5 * (k.chain.levels[1].lookup(d) + k.chain.levels[2].lookup(d))
    )
    np.testing.assert_allclose(k.sample(d, 0.0), k.chain.levels[0].lookup(d))


def test_bad_input_messages():
    env = EnvMap.constant(1.0, 8)
    g = prefilter_gaussian(env)
    with pytest.raises(ApproxlabError) as e:
        g.sample([[0, 0, 1.0]], -1.0)
    assert str(e.value) == (
        "The 'sharpness' parameter of GaussianChain.sample must be in [0, inf); got -1.0."
    )
    with pytest.raises(ApproxlabError) as e:
        prefilter_ggx(env).sample([[0, 0, 1.0]], 1.5)
    assert (
        str(e.value) == "The 'roughness' parameter of GGXChain.sample must be in [0, 1]; got 1.5."
    )
    with pytest.raises(ApproxlabError) as e:
        prefilter_gaussian(env, size=3)
    assert (
        str(e.value) == "The 'size' parameter of prefilter_gaussian must be a power of two; got 3."
    )
    with pytest.raises(ApproxlabError) as e:
        prefilter_gaussian(np.zeros((8, 16, 3)))
    assert (
        str(e.value) == "The 'env' parameter of prefilter_gaussian must be an EnvMap; got ndarray."
    )
    with pytest.raises(ApproxlabError, match="must be an array of directions of shape"):
        g.sample(np.zeros((4, 2)), 1.0)
    with pytest.raises(ApproxlabError, match="The 'kernel' parameter of convolve must be one of"):
        convolve(env, [[0, 0, 1.0]], "box", 1.0)
