"""SG closed forms vs scipy quadrature and asymptotics; the vMF sampler at extreme sharpness."""

import itertools

import numpy as np
import pytest
from scipy import integrate

from approxlab.chi2 import chi2_test
from approxlab.models import (
    IndependentMultiLobe,
    SphericalGaussian,
    angles_from_axis,
    axis_from_angles,
    sg_inner,
    sg_integral,
    sg_product,
)
from approxlab.models.base import exprel
from approxlab.models.sg import Lobes, sample_sg_local, sg_gram
from approxlab.sphere import reflect, uniform_sphere, view_direction


def _sphere_quad(f):
    """Integral of f(dirs) over the sphere by scipy dblquad in (cos theta, phi)."""

    def integrand(phi, z):
        r = np.sqrt(max(0.0, 1.0 - z * z))
        return f(np.array([[r * np.cos(phi), r * np.sin(phi), z]]))[0]

    return integrate.dblquad(integrand, -1.0, 1.0, 0.0, 2 * np.pi, epsabs=0, epsrel=1e-10)[0]


@pytest.mark.parametrize("sharpness", [1e-9, 1e-3, 0.5, 3.0, 40.0, 1e4, 1e9])
def test_sg_integral_matches_quadrature_and_limits(sharpness):
    # 1-D adaptive quadrature over t = 1 - cos(theta) in pieces at the lobe's scales
    # (independent of the expm1 closed form)
    edges = sorted({0.0, 2.0, *(min(2.0, m / sharpness) for m in (1, 5, 20, 80))})
    quad = sum(
        integrate.quad(
            lambda t: 2 * np.pi * 1.7 * np.exp(-sharpness * t), a, b, epsabs=0, epsrel=1e-13
        )[0]
        for a, b in itertools.pairwise(edges)
    )
    assert sg_integral(1.7, sharpness) == pytest.approx(quad, rel=1e-11)
    limit = 4 * np.pi * 1.7 if sharpness < 1e-6 else 2 * np.pi * 1.7 / sharpness
    if sharpness < 1e-6 or sharpness > 1e3:
        assert sg_integral(1.7, sharpness) == pytest.approx(limit, rel=1e-6)


def test_exprel_series_matches_the_closed_form_where_both_are_accurate():
    # Near x = 1 (the switch) and above 0.1 the closed forms lose < 2 digits; the series is used
    # below 1, so agreement to 1e-14 there checks its coefficients and recurrence.
    x = np.array([0.1, 0.5, 0.9, 1 - 1e-12])
    v, d = exprel(x)
    np.testing.assert_allclose(v, -np.expm1(-x) / x, rtol=1e-14)
    np.testing.assert_allclose(d, (np.exp(-x) * (1 + x) - 1) / x**2, rtol=1e-13)
    assert exprel(np.array([0.0]))[0][0] == 1.0 and exprel(np.array([0.0]))[1][0] == -0.5


@pytest.mark.parametrize(
    ("l1", "l2", "gamma"), [(2.0, 3.0, 0.4), (8.0, 1.0, 1.2), (5.0, 5.0, np.pi), (0.3, 6.0, 0.1)]
)
def test_inner_product_matches_sphere_quadrature(l1, l2, gamma):
    a1 = np.array([0.0, 0.0, 1.0])
    a2 = np.array([np.sin(gamma), 0.0, np.cos(gamma)])
    sg = SphericalGaussian()
    p1 = np.array([*angles_from_axis(a1), l1, 0.7])
    p2 = np.array([*angles_from_axis(a2), l2, 1.3])
    truth = _sphere_quad(lambda d: sg.eval(p1, d) * sg.eval(p2, d))
    assert sg_inner(a1, l1, 0.7, a2, l2, 1.3) == pytest.approx(truth, rel=1e-8)


def test_inner_product_of_sharp_nearby_lobes_is_stable():
    # lambda = 1e8, axes 2e-5 apart: the plane-Gaussian limit
    # 2 pi a1 a2 / (l1 + l2) exp(-l1 l2 d^2 / (2 (l1 + l2))) holds to O(1 / lambda).
    l1, l2, d = 1e8, 3e8, 2e-5
    a1 = np.array([0.0, 0.0, 1.0])
    a2 = np.array([np.sin(d), 0.0, np.cos(d)])
    chord2 = np.sum((a1 - a2) ** 2)
    limit = 2 * np.pi / (l1 + l2) * np.exp(-l1 * l2 * chord2 / (2 * (l1 + l2)))
    assert sg_inner(a1, l1, 1.0, a2, l2, 1.0) == pytest.approx(limit, rel=1e-6)
    assert sg_inner(a1, 1e9, 1.0, -a1, 1e9, 1.0) == 0.0  # opposite sharp lobes: no NaN


def test_product_is_the_pointwise_product():
    rng = np.random.default_rng(0)
    a1, a2 = uniform_sphere(rng.random((2, 2)))
    axis, lam, amp = sg_product(a1, 3.0, 0.5, a2, 7.0, 2.0)
    dirs = uniform_sphere(rng.random((100, 2)))
    direct = 0.5 * np.exp(3.0 * (dirs @ a1 - 1)) * 2.0 * np.exp(7.0 * (dirs @ a2 - 1))
    np.testing.assert_allclose(amp * np.exp(lam * (dirs @ axis - 1)), direct, rtol=1e-12)


def test_gram_sum_is_the_sum_of_pairwise_inner_products():
    rng = np.random.default_rng(1)
    axes = uniform_sphere(rng.random((4, 2)))
    lam, amp = rng.uniform(0.5, 30, 4), rng.uniform(0.1, 2, 4)
    pairs = sum(
        sg_inner(axes[j], lam[j], amp[j], axes[k], lam[k], amp[k])
        for j in range(4)
        for k in range(4)
    )
    assert sg_gram(Lobes(axes, lam, amp))[0] == pytest.approx(pairs, rel=1e-13)


@pytest.mark.parametrize("sharpness", [1e-8, 1.0, 1e3, 1e8])
def test_vmf_sampler_moments_at_extreme_sharpness(sharpness):
    # E[1 - cos theta] = 1/lambda - 2 / (exp(2 lambda) - 1) for the vMF on S^2 (exact). The
    # midpoint-stratified u make the mean a midpoint rule over the quantile function, whose log
    # singularity at u -> 1 (sharp lobes) costs about 0.3 / n = 5e-6 relative: tolerance 2e-5.
    n = 1 << 16
    u = np.column_stack([(np.arange(n) + 0.5) / n, np.linspace(0, 1, n, endpoint=False)])
    w = sample_sg_local(np.float64(sharpness), u)
    assert np.all(np.isfinite(w))
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), 1.0, atol=1e-15)
    tail = 2 * np.exp(-2 * sharpness) / -np.expm1(-2 * sharpness)
    expected = 1 / sharpness - tail if sharpness > 1e-3 else 1.0
    assert np.mean(1 - w[:, 2]) == pytest.approx(expected, rel=2e-5)


def test_sharp_lobe_sampler_passes_chi_square():
    sg = SphericalGaussian()
    x = np.array([0.7, -0.3, 150.0, 1.0])
    result = chi2_test(
        lambda u: sg.sample(x, u),
        lambda d: sg.pdf(x, d),
        sample_count=200_000,
        theta_bins=90,
        phi_bins=180,
        seed=4,
    )
    assert result.passed, result.message


def test_axis_angles_round_trip_and_mirror_convention():
    rng = np.random.default_rng(2)
    angle, elev = rng.uniform(-3, 3, 50), rng.uniform(-1.5, 1.5, 50)
    axis, d = axis_from_angles(angle, elev)
    back = angles_from_axis(axis)
    np.testing.assert_allclose(back[0], angle, atol=1e-12)
    np.testing.assert_allclose(back[1], elev, atol=1e-12)
    h = 1e-7
    fd = (axis_from_angles(angle + h, elev)[0] - axis_from_angles(angle - h, elev)[0]) / (2 * h)
    np.testing.assert_allclose(d[:, 0], fd, atol=1e-8)
    # angle = theta_v with elevation 0 is the mirror direction of v
    v = view_direction(np.cos(0.8))
    np.testing.assert_allclose(
        axis_from_angles(0.8, 0.0)[0], reflect(v, np.array([0, 0, 1.0])), atol=1e-15
    )


def test_guess_sits_at_the_mirror_direction_with_the_albedo():
    v = view_direction(0.5)
    x = SphericalGaussian().guess(view=v, alpha=0.3, albedo=0.8)
    assert x[0] == pytest.approx(np.arccos(0.5)) and x[1] == 0.0
    assert x[2] == pytest.approx(2 / 0.3**2 / (4 * 0.5))  # Wang et al. NDF fit + warp
    assert SphericalGaussian().integral(x) == pytest.approx(0.8, rel=1e-12)


def test_one_independent_lobe_is_the_spherical_gaussian():
    x = np.array([0.4, 0.1, 12.0, 0.6])
    dirs = uniform_sphere(np.random.default_rng(3).random((200, 2)))
    one, sg = IndependentMultiLobe(1), SphericalGaussian()
    np.testing.assert_allclose(one.eval(x, dirs), sg.eval(x, dirs), rtol=1e-15)
    assert one.integral_squared(x) == pytest.approx(sg.integral_squared(x), rel=1e-15)


def test_independent_lobes_are_interchangeable():
    m = IndependentMultiLobe(3)
    x = np.array([0.1, 0.0, 5.0, 1.0, 0.5, 0.2, 9.0, 0.5, -0.3, -0.1, 2.0, 0.3])
    perm = x.reshape(3, 4)[[2, 0, 1]].ravel()
    dirs = uniform_sphere(np.random.default_rng(4).random((100, 2)))
    np.testing.assert_allclose(m.eval(perm, dirs), m.eval(x, dirs), rtol=1e-14)
    assert m.integral_squared(perm) == pytest.approx(m.integral_squared(x), rel=1e-14)
    assert m.param_names[4:8] == ("angle_1", "elevation_1", "sharpness_1", "amplitude_1")


def _random_in_bounds(model, rng, **context):
    lo, hi = np.array(model.default_bounds(**context)).T
    return lo + rng.random(lo.size) * (np.minimum(hi, lo + 50.0) - lo)


def test_plane_symmetric_claims_hold_and_only_for_in_plane_lobes():
    """``plane_symmetric`` lets objectives fold a y-mirrored point set: it must mean
    g(x, y, z) = g(x, -y, z) for every parameter vector, so it is checked on random ones."""
    rng = np.random.default_rng(4)
    dirs = uniform_sphere(rng.random((512, 2)))
    mirror = dirs * [1.0, -1.0, 1.0]
    context = {"view": view_direction(0.4), "alpha": 0.2, "albedo": 0.9}
    sg = SphericalGaussian(in_plane=True)
    assert sg.plane_symmetric
    for _ in range(20):
        x = _random_in_bounds(sg, rng, **context)
        # the axis has y = 0 exactly, so the two evaluations are the same arithmetic
        np.testing.assert_array_equal(sg.eval(x, dirs), sg.eval(x, mirror))
        np.testing.assert_array_equal(sg.eval_grad(x, dirs)[1], sg.eval_grad(x, mirror)[1])
    # With an elevation the axis leaves the plane: the claim would be false.
    tilted = SphericalGaussian()
    assert not tilted.plane_symmetric
    x = np.array([0.3, 0.2, 10.0, 1.0])
    assert np.max(np.abs(tilted.eval(x, dirs) - tilted.eval(x, mirror))) > 0.1
    # Independent lobes have elevations too: the mixture base class's False stands.
    assert not IndependentMultiLobe(2).plane_symmetric
