"""LTC model: density against closed forms, sampler by chi-square, polygon and sphere integrals."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate

from approxlab.chi2 import chi2_test
from approxlab.errors import ApproxlabError
from approxlab.models.ltc import (
    LTC,
    clip_polygon_to_horizon,
    ltc_density,
    ltc_matrix,
    polygon_form_factor,
    polygon_integral_minv,
    sphere_form_factor,
)
from approxlab.references.ggx import ndf
from approxlab.sphere import normalize, sobol_directions

SKEWED = [
    ((0.4, 0.4, 0.0), (0.0, 0.0, 1.0)),
    ((0.7, 0.3, 0.2), (np.sin(0.6), 0.0, np.cos(0.6))),
    ((1.3, 0.9, -0.4), (np.sin(1.2), 0.0, np.cos(1.2))),
]


def test_isotropic_ltc_is_the_projected_ggx_ndf():
    # M = diag(a, a, 1): D(w) = a^2 z / (pi (x^2 + y^2 + a^2 z^2)^2) = D_GGX(w; a) z, a closed
    # form independent of the Jacobian code path.
    w = sobol_directions(4096, seed=3)
    for a in (0.05, 0.3, 1.0):
        d = ltc_density(np.linalg.inv(ltc_matrix((a, a, 0.0))), w)
        expected = ndf(w, a) * np.maximum(w[:, 2], 0.0)
        np.testing.assert_allclose(d, expected, rtol=1e-12, atol=1e-300)


def test_identity_is_the_clamped_cosine_and_eval_scales_by_magnitude():
    w = sobol_directions(512, seed=1)
    model = LTC(magnitude=0.7)
    np.testing.assert_allclose(model.pdf((1, 1, 0), w), np.maximum(w[:, 2], 0) / np.pi)
    np.testing.assert_allclose(model.eval((1, 1, 0), w), 0.7 * np.maximum(w[:, 2], 0) / np.pi)
    assert model.integral((1, 1, 0)) == 0.7


@pytest.mark.parametrize(("params", "z"), SKEWED)
def test_density_integrates_to_one(params, z):
    # Sphere quadrature by importance sampling from a wide LTC (cosine around z, scaled by 1.5):
    # 2^16 Sobol points; the relative standard error measured over seeds is < 2e-3 for these
    # moderate matrices, so 1e-2 is a 5-sigma bound.
    model = LTC(z)
    wide = LTC(z)
    wide_params = (1.5 * params[0], 1.5 * params[1], params[2])
    u = np.random.default_rng(0).random((1 << 16, 2))
    dirs = wide.sample(wide_params, u)
    est = np.mean(model.pdf(params, dirs) / wide.pdf(wide_params, dirs))
    uniform = np.mean(model.pdf(params, sobol_directions(1 << 16, seed=5))) * 4 * np.pi
    assert abs(est - 1.0) < 1e-2
    assert abs(uniform - 1.0) < 2e-2  # uniform sphere points: noisier for the peaked lobe


@pytest.mark.parametrize(("params", "z"), SKEWED)
def test_sampler_matches_pdf_chi2(params, z):
    model = LTC(z)
    result = chi2_test(
        lambda u: model.sample(params, u),
        lambda d: model.pdf(params, d),
        sample_count=200_000,
        theta_bins=20,
        phi_bins=40,
        seed=11,
    )
    assert result.passed, result


def test_polygon_form_factor_of_a_rectangle_matches_the_corner_formula():
    # Differential area under the corner of a parallel a x b rectangle at height c:
    # F = 1/(2 pi) [A/sqrt(1+A^2) atan(B/sqrt(1+A^2)) + B/sqrt(1+B^2) atan(A/sqrt(1+B^2))].
    a, b, c = 1.3, 0.7, 0.9
    big_a, big_b = a / c, b / c
    sa, sb = np.sqrt(1 + big_a**2), np.sqrt(1 + big_b**2)
    exact = (big_a / sa * np.arctan(big_b / sa) + big_b / sb * np.arctan(big_a / sb)) / (2 * np.pi)
    quad = np.array([[0, 0, c], [a, 0, c], [a, b, c], [0, b, c]], float)
    assert polygon_form_factor(quad) == pytest.approx(exact, rel=1e-12)
    # Reversed winding: the back side; one-sided gives 0, two-sided the same value.
    assert polygon_form_factor(quad[::-1]) == 0.0
    assert polygon_form_factor(quad[::-1], sided="two-sided") == pytest.approx(exact, rel=1e-12)


def test_huge_quad_covers_the_hemisphere():
    s = 1e6
    quad = np.array([[-s, -s, 1], [s, -s, 1], [s, s, 1], [-s, s, 1]], float)
    assert polygon_form_factor(quad) == pytest.approx(1.0, abs=1e-5)


def hits_parallelogram(quad: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Whether rays from the origin along ``d`` cross the parallelogram p0 + s1 e1 + s3 e3."""
    p0, e1, e3 = quad[0], quad[1] - quad[0], quad[3] - quad[0]
    assert np.allclose(quad[2], p0 + e1 + e3)
    normal = np.cross(e1, e3)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.dot(p0, normal) / (d @ normal)
    x = d * t[:, None] - p0
    gram = np.array([[e1 @ e1, e1 @ e3], [e1 @ e3, e3 @ e3]])
    s = np.linalg.solve(gram, np.stack([x @ e1, x @ e3]))
    return (t > 0) & np.all((s >= 0) & (s <= 1), axis=0)


def _mc_cosine_fraction(quad: np.ndarray, n: int = 1 << 18) -> tuple[float, float]:
    # Clamped-cosine integral over the polygon by cosine sampling: the fraction of rays that hit.
    from approxlab.models.ltc import cosine_sample

    d = cosine_sample(np.random.default_rng(7).random((n, 2)))
    p = hits_parallelogram(quad, d).mean()
    return p, np.sqrt(p * (1 - p) / n)


def test_horizon_clipping_matches_monte_carlo():
    # A tilted rectangle that crosses the horizon (two vertices below z = 0).
    quad = np.array([[-1, 1.0, -0.5], [1, 1.0, -0.5], [1, 0.6, 1.2], [-1, 0.6, 1.2]], float)
    clipped = clip_polygon_to_horizon(quad)
    assert len(clipped) == 4 and np.all(clipped[:, 2] >= 0)
    exact = polygon_form_factor(quad, sided="two-sided")
    mc, sigma = _mc_cosine_fraction(quad)
    assert abs(exact - mc) < 4 * sigma
    # One vertex below: five vertices after clipping.
    # (planar: z = 1.2 - 0.8 x - 0.8 y)
    tri_cut = np.array([[0, 0.1, 1.12], [1, 0.1, 0.32], [1, 1.1, -0.48], [0, 1.1, 0.32]], float)
    assert len(clip_polygon_to_horizon(tri_cut)) == 5
    mc, sigma = _mc_cosine_fraction(tri_cut)
    assert abs(polygon_form_factor(tri_cut, sided="two-sided") - mc) < 4 * sigma


@pytest.mark.parametrize(("params", "z"), SKEWED)
def test_ltc_polygon_integral_matches_its_samples(params, z):
    # int_P g = magnitude * P(sample lands in P): count LTC samples through the quad.
    model = LTC(z, magnitude=0.8)
    quad = np.array([[-0.4, -0.6, 1.0], [0.9, -0.6, 1.0], [0.9, 0.5, 0.7], [-0.4, 0.5, 0.7]])
    n = 1 << 18
    d = model.sample(params, np.random.default_rng(3).random((n, 2)))
    p = hits_parallelogram(quad, d).mean()
    sigma = np.sqrt(p * (1 - p) / n)
    value = model.polygon_integral(params, quad, sided="two-sided")
    assert abs(value - 0.8 * p) < 4 * 0.8 * sigma
    # A scaled inverse matrix gives the same integral (the textures store M^-1 / M^-1[1,1]).
    m_inv = np.linalg.inv(model.matrix(params))
    assert polygon_integral_minv(
        3.7 * m_inv, quad, magnitude=0.8, sided="two-sided"
    ) == pytest.approx(value, rel=1e-12)


@pytest.mark.parametrize(("omega", "sigma"), [(0.3, 0.2), (1.2, 0.5), (1.6, 0.4), (2.0, 0.6)])
def test_sphere_form_factor_matches_quadrature(omega, sigma):
    # int over the cap of max(cos theta, 0)/pi, by scipy in cap coordinates (polar angle t from
    # the cap axis, azimuth p), then divided by sin^2 sigma.
    axis = np.array([np.sin(omega), 0, np.cos(omega)])
    t1 = np.array([np.cos(omega), 0, -np.sin(omega)])
    t2 = np.array([0, 1.0, 0])

    def f(p, t):
        w = np.cos(t) * axis + np.sin(t) * (np.cos(p) * t1 + np.sin(p) * t2)
        return max(w[2], 0.0) / np.pi * np.sin(t)

    val, _ = integrate.dblquad(f, 0, sigma, 0, 2 * np.pi, epsabs=1e-11, epsrel=1e-10)
    expected = val / np.sin(sigma) ** 2
    got = float(sphere_form_factor(np.cos(omega), np.sin(sigma) ** 2))
    assert got == pytest.approx(expected, rel=1e-6, abs=1e-9)


def test_sphere_form_factor_limits():
    np.testing.assert_allclose(sphere_form_factor([-0.5, 0.0, 0.4], 0.0), [0.0, 0.0, 0.4])


def test_bad_input_raises():
    with pytest.raises(ApproxlabError, match="'m11' parameter of LTC"):
        ltc_matrix((-1.0, 1.0, 0.0))
    with pytest.raises(ApproxlabError, match="xz-plane"):
        LTC((0.0, 1.0, 0.0))
    with pytest.raises(ApproxlabError, match="'sided'"):
        polygon_form_factor(np.eye(3) + np.array([0, 0, 1.0]), sided="front")
    with pytest.raises(ApproxlabError, match="n >= 3"):
        polygon_form_factor(np.array([[0, 0, 1.0], [1, 0, 1.0]]))


def test_degenerate_directions_give_zero_not_nan():
    d = ltc_density(np.eye(3), np.array([[0.0, 0.0, 0.0], [0, 0, -1.0]]))
    assert np.all(d == 0.0)
    assert np.all(np.isfinite(normalize(np.zeros((2, 3)))))
