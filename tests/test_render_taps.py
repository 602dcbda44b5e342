"""Taps and their kernels: closed-form integrals against quadrature, taps against brute force."""

import numpy as np
import pytest
from scipy.integrate import quad

from approxlab.errors import ApproxlabError
from approxlab.models.kernels import GGXKernel, SGKernel
from approxlab.render.envmap import EnvMap
from approxlab.render.prefilter import convolve_brute_force, prefilter_gaussian, prefilter_ggx
from approxlab.render.taps import ChainTap, kernel_of, sg_lobe_weight

from ._export_fixtures import procedural_env

RTOL_QUAD = 1e-10  # scipy quad at epsrel 1e-12 on smooth integrands in adapted variables


def _sg_quad(lam, power=1):
    # t = lambda (1 - c): k = exp(-t), dOmega = 2 pi dc = 2 pi dt / lambda, t in [0, 2 lambda]
    # (cut at t = 80: exp(-80) = 2e-35 of the peak, so quad sees where the mass is).
    f = lambda t: 2.0 * np.pi / lam * np.exp(-power * t)  # noqa: E731
    return quad(f, 0.0, min(2.0 * lam, 80.0), epsrel=1e-12, epsabs=0.0, limit=200)[0]


@pytest.mark.parametrize("lam", [1e-3, 0.3, 1.0, 7.0, 250.0, 1e6])
def test_sg_kernel_integrals_match_quadrature(lam):
    k = SGKernel()
    norm = _sg_quad(lam)
    np.testing.assert_allclose(k.norm(lam), norm, rtol=RTOL_QUAD)
    np.testing.assert_allclose(k.square_integral(lam), _sg_quad(lam, 2) / norm**2, rtol=RTOL_QUAD)
    np.testing.assert_allclose(sg_lobe_weight(2.5, lam), 2.5 * norm, rtol=RTOL_QUAD)


def _ggx_quad(alpha, power):
    # Over the half vector, u = tan(theta_h) / alpha (the NDF's own scale): l = reflect(n, h),
    # c = n.l = cos(2 theta_h) > 0 for theta_h < pi/4, dOmega_l = 4 cos(theta_h) dOmega_h.
    def f(u):
        th = np.arctan(alpha * u)
        h = np.array([np.sin(th), 0.0, np.cos(th)])
        # GGX's D written out (references.ggx.ndf stops at alpha = 1; the kernel goes to 2)
        a2 = alpha * alpha
        k = a2 / (np.pi * (h[2] ** 2 * (a2 - 1.0) + 1.0) ** 2) * np.cos(2 * th)
        jac = 2 * np.pi * np.sin(th) * 4 * np.cos(th) * alpha / (1 + (alpha * u) ** 2)
        return k**power * jac

    return quad(f, 0.0, 1.0 / alpha, epsrel=1e-12, epsabs=0.0, limit=400)[0]


@pytest.mark.parametrize("alpha", [1e-3, 0.02, 0.3, 0.6, 0.8, 0.9, 0.97, 1.0, 1.05, 1.5, 2.0])
def test_ggx_kernel_integrals_match_quadrature(alpha):
    # 0.8 .. 1.1 run through the power series (|alpha^2 - 1| < 0.25), the rest the closed form;
    # past 1 (b > 0) are the wide kernels of the chain's last level.
    k = GGXKernel()
    norm = _ggx_quad(alpha, 1)
    np.testing.assert_allclose(k.norm(alpha), norm, rtol=RTOL_QUAD)
    np.testing.assert_allclose(k.square_integral(alpha), _ggx_quad(alpha, 2) / norm**2, rtol=1e-9)


def test_ggx_kernel_series_and_closed_form_agree_at_the_switch():
    k = GGXKernel()
    a_lo, a_hi = np.sqrt(0.75 - 1e-9), np.sqrt(0.75 + 1e-9)  # b = -0.25 from either side
    np.testing.assert_allclose(k.norm(a_lo), k.norm(a_hi), rtol=1e-8)
    np.testing.assert_allclose(k.square_integral(a_lo), k.square_integral(a_hi), rtol=1e-8)


@pytest.fixture(scope="module")
def env():
    return procedural_env(32)


def test_gaussian_tap_at_a_level_equals_the_brute_force_convolution(env):
    chain = prefilter_gaussian(env, size=8)
    tap = ChainTap(chain)
    assert isinstance(tap.kernel, SGKernel)
    rng = np.random.default_rng(3)
    d = rng.normal(size=(40, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    lam = chain.sharpness[1]
    np.testing.assert_allclose(tap.level(lam), 1.0)
    got = tap.read(d, lam)
    want = convolve_brute_force(env, d, "gaussian", lam)
    # The tap is the bilinear lookup of a 4 x 4 level of the map, whose kernel (sigma = 2 texels)
    # keeps the level band-limited: measured 0.3 % worst over random directions, 3 % allowed
    # for the bilinear reconstruction between texel centres.
    np.testing.assert_allclose(got, want, rtol=3e-2)


def test_ggx_tap_reads_the_split_sum_chain_at_the_alpha_level(env):
    chain = prefilter_ggx(env, size=4)
    tap = ChainTap(chain)
    assert isinstance(tap.kernel, GGXKernel)
    alpha = chain.alpha[1]
    np.testing.assert_allclose(tap.level(alpha), 1.0, atol=1e-12)
    d = np.array([[0.0, 1.0, 0.0], [0.6, 0.0, -0.8]])
    np.testing.assert_allclose(tap.read(d, alpha), chain.chain.levels[1].lookup(d))
    # weight * the normalized read, per channel
    np.testing.assert_allclose(tap.lobe(d, alpha, [2.0, 3.0]), [[2.0], [3.0]] * tap.read(d, alpha))


def test_constant_environment_reads_one_at_every_parameter():
    chain = prefilter_gaussian(EnvMap.constant(1.0, 16), size=8)
    d = np.array([[0.0, 0.0, 1.0], [0.577, 0.577, 0.577]])
    for lam in (1e-2, 0.7, 3.0, 1e4):
        np.testing.assert_allclose(ChainTap(chain).read(d, lam), 1.0, rtol=1e-6)


def test_bad_input():
    with pytest.raises(ApproxlabError, match="'chain' parameter must be a GaussianChain"):
        kernel_of(object())
    with pytest.raises(ApproxlabError, match=r"'alpha' parameter of GGXKernel must be in \(0, 2\]"):
        GGXKernel().norm(2.5)
    with pytest.raises(ApproxlabError, match="'sharpness' parameter of SGKernel"):
        SGKernel().norm(0.0)
