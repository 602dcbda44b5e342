"""ASG: exact integrals vs independent quadrature and limits, frame, sampler at extreme shapes."""

import itertools

import numpy as np
import pytest
from scipy import integrate, special

from approxlab.chi2 import chi2_test
from approxlab.models import AnisotropicSphericalGaussian
from approxlab.models.asg import frame, sqrt_weighted_exp

ASG = AnisotropicSphericalGaussian()


def _params(lam, mu, c=1.3, angle=0.3, elevation=-0.2, twist=0.4):
    return np.array([angle, elevation, twist, lam, mu, c])


def _hemisphere_quad(f, x, n=256):
    """Integral of f(model values) over the lobe's hemisphere: tensor Gauss-Legendre in
    (theta, phi) of the frame (smooth integrand there; converges spectrally), through eval."""
    rot, _ = frame(*x[:3])
    t, w = np.polynomial.legendre.leggauss(n)
    theta, wt = (t + 1) * np.pi / 4, w * np.pi / 4  # [0, pi/2]
    phi, wp = (t + 1) * np.pi, w * np.pi  # [0, 2 pi]
    T, P = np.meshgrid(theta, phi, indexing="ij")
    local = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1)
    values = f(ASG.eval(x, local @ rot.T)) * np.sin(T)
    return float(wt @ values @ wp)


def _azimuth_reference(fun, lam, mu):
    """int_0^2pi fun(lam cos^2 + mu sin^2) dphi by adaptive quad, split at the narrow region."""
    big, small = max(lam, mu), min(lam, mu)
    w0 = np.sqrt(max(small, 1.0) / big)  # width of the region where k is small (around w = 0)

    def g(w):  # w: azimuth measured from the direction of the smaller bandwidth
        return fun(big * np.sin(w) ** 2 + small * np.cos(w) ** 2)

    edges = sorted({0.0, np.pi / 2, *(min(np.pi / 2, w0 * m) for m in (1, 3, 10, 100, 1e4))})
    return 4 * sum(
        integrate.quad(g, a, b, epsabs=0, epsrel=1e-13, limit=500)[0]
        for a, b in itertools.pairwise(edges)
    )


@pytest.mark.parametrize(
    ("lam", "mu"),
    [(1e-3, 1e-3), (1e-3, 1e10), (1e10, 0.5), (3.0, 3e7), (1e10, 1e10), (40.0, 41.0), (0.9, 1.1)],
)
def test_fixed_quadrature_matches_adaptive_at_the_corners_of_the_bounds(lam, mu):
    # exact inner integrals: e(k) = (1 - exp(-k)) / k and j(2k) via scipy's hyp1f1 (independent)
    def e(k):
        return -np.expm1(-k) / k

    def j2(k):
        return 2 / 3 * special.hyp1f1(1, 2.5, -2 * k)

    x = _params(lam, mu)
    assert ASG.integral(x) == pytest.approx(0.5 * 1.3 * _azimuth_reference(e, lam, mu), rel=1e-12)
    ref2 = 0.5 * 1.3**2 * _azimuth_reference(j2, lam, mu)
    assert ASG.integral_squared(x) == pytest.approx(ref2, rel=1e-11)


def test_limits_cosine_lobe_and_xu_approximation():
    cosine = _params(1e-12, 1e-12, c=1.0)
    assert ASG.integral(cosine) == pytest.approx(np.pi, rel=1e-10)  # int max(z, 0) = pi
    assert ASG.integral_squared(cosine) == pytest.approx(2 * np.pi / 3, rel=1e-10)
    # Xu et al.'s pi c / sqrt(lambda mu) is exact up to exp(-min) for large bandwidths...
    sharp = _params(60.0, 900.0, c=1.0)
    assert ASG.integral(sharp) == pytest.approx(np.pi / np.sqrt(60 * 900), rel=1e-15)
    # ...and wrong for wide lobes (which is why the integral is computed exactly)
    wide = _params(1.0, 1.0, c=1.0)
    assert ASG.integral(wide) == pytest.approx(np.pi * -np.expm1(-1.0), rel=1e-13)
    assert ASG.integral(wide) < 0.7 * np.pi


def test_sqrt_weighted_exp_matches_hyp1f1_across_the_branch_switch():
    k = np.array([0.0, 1e-6, 0.3, 1 - 1e-12, 1.0, 1.5, 30.0, 1e6])
    j, dj = sqrt_weighted_exp(k)
    np.testing.assert_allclose(j, 2 / 3 * special.hyp1f1(1, 2.5, -k), rtol=1e-13)
    # d/dK M(1, 5/2, -K) = -(1 / (5/2)) M(2, 7/2, -K)
    np.testing.assert_allclose(dj, -2 / 3 * 0.4 * special.hyp1f1(2, 3.5, -k), rtol=1e-11)


def test_frame_is_orthonormal_right_handed_and_its_derivative_is_exact():
    angles = np.array([0.7, -0.4, 1.1])
    rot, drot = frame(*angles)
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-15)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    for p in range(3):
        h = np.zeros(3)
        h[p] = 1e-6
        fd = (frame(*(angles + h))[0] - frame(*(angles - h))[0]) / 2e-6
        np.testing.assert_allclose(drot[p], fd, atol=1e-9)
    # twist 0 at elevation 0: x lies in the plane of incidence, y = -(0, 1, 0)
    rot0, _ = frame(0.5, 0.0, 0.0)
    np.testing.assert_allclose(rot0[:, 1], [0, -1, 0], atol=1e-15)
    assert abs(rot0[1, 0]) < 1e-15


@pytest.mark.parametrize(("lam", "mu"), [(2.0, 200.0), (0.01, 0.02), (300.0, 0.05)])
def test_sampler_passes_chi_square_for_extreme_shapes(lam, mu):
    x = _params(lam, mu, angle=-0.5, elevation=0.3, twist=1.0)
    result = chi2_test(
        lambda u: ASG.sample(x, u),
        lambda d: ASG.pdf(x, d),
        sample_count=200_000,
        theta_bins=64,
        phi_bins=128,
        seed=7,
        test_count=3,
    )
    assert result.passed, result.message
    assert result.pdf_integral == pytest.approx(1.0, abs=2e-3)  # cubature budget 0.05 sqrt(E)/N


def test_pdf_vanishes_below_the_lobe_horizon_and_samples_stay_above():
    x = _params(3.0, 5.0)
    rot, _ = frame(*x[:3])
    samples = ASG.sample(x, np.random.default_rng(0).random((5000, 2)))
    assert np.all(samples @ rot[:, 2] >= 0)
    below = -rot[:, 2][None] * np.ones((3, 1))
    assert np.all(ASG.pdf(x, below) == 0) and np.all(ASG.eval(x, below) == 0)


def test_guess_is_stretched_in_the_plane_of_incidence_at_grazing():
    from approxlab.sphere import view_direction

    x = ASG.guess(view=view_direction(0.2), alpha=0.3)
    assert x[0] == pytest.approx(np.arccos(0.2))
    assert x[4] == pytest.approx(x[3] / 0.2**2)  # out-of-plane bandwidth larger by 1 / mu^2
