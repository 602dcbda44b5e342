"""The chi-square machinery itself: bin cubature, pooling, correction, invalid samples, errors."""

from __future__ import annotations

import numpy as np
import pytest

from approxlab.chi2 import _pooled_statistic, chi2_test, integrate_bins
from approxlab.errors import ApproxlabError
from approxlab.references.sampling import CosineHemisphere, UniformHemisphere, UniformSphere

CAP = 0.7  # cap half-angle, deliberately not a bin edge of the grids below


def _cap_pdf(d: np.ndarray) -> np.ndarray:
    return np.where(d[:, 2] > np.cos(CAP), 1.0 / (2.0 * np.pi * (1.0 - np.cos(CAP))), 0.0)


def _cap_sample(u: np.ndarray) -> np.ndarray:
    z = 1.0 - u[:, 0] * (1.0 - np.cos(CAP))  # uniform in z on the cap
    r = np.sqrt(1.0 - z * z)
    phi = 2.0 * np.pi * u[:, 1]
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], -1)


def test_bin_cubature_resolves_a_discontinuity_inside_bins() -> None:
    x_edges, phi_edges = np.linspace(0.0, np.pi, 17), np.linspace(0.0, 2 * np.pi, 9)
    top = np.minimum(x_edges[1:], CAP)
    exact = np.maximum(np.cos(x_edges[:-1]) - np.cos(top), 0.0) / (1.0 - np.cos(CAP)) / 8
    exact = np.repeat(exact[:, None], 8, 1)
    errors = {}
    for depth in (0, 10):
        tol = lambda p: np.full_like(p, 1e-9)  # noqa: E731 - unreachable: refine to max_depth
        prob = integrate_bins(_cap_pdf, x_edges, phi_edges, mapping="theta", tolerance=tol,
                              max_depth=depth)  # fmt: skip
        errors[depth] = np.abs(prob - exact).max()
    # Bins the cap's edge does not cut are exact (GL on a smooth integrand); in the cut ring no
    # rule blind to the edge beats ~ jump x bin area x 2^-depth (2^d pieces of area 4^-d cut):
    # here 0.68 / sr x 0.1 sr / 1024 = 7e-5 at most; one split leaves ~4e-4.
    assert errors[0] > 2e-4
    assert errors[10] < 1e-5
    assert np.sum(np.abs(prob - exact) > 1e-12) == 8  # only the 8 bins of the cut ring differ


def test_bin_cubature_is_exact_for_polynomials_in_cos_mapping() -> None:
    x_edges, phi_edges = np.linspace(0.0, 2.0, 9), np.linspace(0.0, 2 * np.pi, 5)
    prob = integrate_bins(
        CosineHemisphere().pdf,
        x_edges,
        phi_edges,
        mapping="cos",
        tolerance=lambda p: np.full_like(p, 1e-12),
    )
    z = 1.0 - x_edges  # int z / pi dz dphi over a bin, for z > 0 (the horizon is an edge)
    exact = np.maximum(z[:-1], 0) ** 2 / 2 - np.maximum(z[1:], 0) ** 2 / 2
    np.testing.assert_allclose(prob, np.repeat(exact[:, None] / 2, 4, 1), atol=1e-14)


def test_pooling_follows_mitsuba_rule() -> None:
    observed = np.array([20.0, 0.0, 10.0, 3.0, 1.0])
    expected = np.array([18.0, 0.5, 12.0, 4.0, 1.0])
    statistic, dof, pooled = _pooled_statistic(observed, expected)
    # sorted: 0.5, 1, 4 are below 5 and pooled (5.5 expected, 4 observed); 12 and 18 stand alone
    assert pooled == 3 and dof == 2
    assert statistic == pytest.approx((10 - 12) ** 2 / 12 + (20 - 18) ** 2 / 18 + 1.5**2 / 5.5)


def test_correct_sampler_passes_with_sidak_level_and_repeats() -> None:
    args = dict(sample_count=200_000, theta_bins=16, phi_bins=16, seed=2, test_count=7)
    first = chi2_test(_cap_sample, _cap_pdf, **args)
    again = chi2_test(_cap_sample, _cap_pdf, **args)
    assert first.passed, first.message
    assert first.significance == pytest.approx(1 - 0.99 ** (1 / 7))
    assert first.statistic == again.statistic and first.p_value == again.p_value
    assert first.observed.sum() == 200_000
    # the cap's edge cuts one ring of bins; its cubature error stays inside the test's budget
    assert first.pdf_integral == pytest.approx(1.0, abs=1e-4)
    assert first.expected.shape == (16, 16)


def test_samples_where_pdf_is_zero_fail() -> None:
    result = chi2_test(
        UniformSphere().sample,
        UniformHemisphere().pdf,
        sample_count=10_000,
        theta_bins=8,
        phi_bins=8,
        seed=0,
    )
    assert not result.passed and result.p_value == 0.0
    assert "where the pdf is 0" in result.message


def test_invalid_samples_must_match_missing_pdf_mass() -> None:
    def leaky(u: np.ndarray) -> np.ndarray:
        d = UniformSphere().sample(u)
        d[::10] = 0.0  # every tenth draw fails (a zero vector), independently of its direction
        return d

    honest = chi2_test(
        leaky,
        lambda d: 0.9 * UniformSphere().pdf(d),
        sample_count=100_000,
        theta_bins=16,
        phi_bins=16,
        seed=1,
    )
    assert honest.passed, honest.message
    assert honest.invalid_count == 10_000
    claims_all = chi2_test(
        leaky, UniformSphere().pdf, sample_count=100_000, theta_bins=16, phi_bins=16, seed=1
    )
    assert not claims_all.passed


def test_bad_input_messages() -> None:
    common = dict(sample_count=1000, theta_bins=8, phi_bins=8, seed=0)
    with pytest.raises(ApproxlabError) as err:
        chi2_test(lambda u: u, UniformSphere().pdf, **common)
    assert str(err.value) == (
        "The 'sample' parameter of chi2_test must return directions of shape (1000, 3); "
        "got shape (1000, 2)."
    )
    with pytest.raises(ApproxlabError) as err:
        chi2_test(UniformSphere().sample, lambda d: -np.ones(len(d)), **common)
    assert str(err.value) == (
        "The 'pdf' parameter of chi2_test must return finite values >= 0; got 0 non-finite "
        "and 1600 negative."
    )
    with pytest.raises(ApproxlabError) as err:
        chi2_test(UniformSphere().sample, UniformSphere().pdf, **{**common, "theta_mapping": "z"})
    assert str(err.value) == (
        "The 'theta_mapping' parameter of chi2_test must be one of 'theta', 'cos'; got 'z'."
    )
    with pytest.raises(ApproxlabError) as err:
        chi2_test(UniformSphere().sample, UniformSphere().pdf, significance=1.5, **common)
    assert str(err.value) == "The 'significance' parameter of chi2_test must be in (0, 1); got 1.5."
    with pytest.raises(ApproxlabError, match="0 degrees of freedom after pooling"):
        chi2_test(UniformSphere().sample, UniformSphere().pdf, **{**common, "sample_count": 4})
