"""QMC albedo and DFG against independent adaptive quadrature of the lobe, plus their invariants."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cubature

from approxlab.errors import ApproxlabError
from approxlab.references.ggx import ALPHA_MIN, alpha_from_roughness, lobe
from approxlab.references.integrals import albedo, dfg, dfg_reference
from approxlab.sphere import spherical_to_cartesian, view_direction

G2S = ("height-correlated", "separable")
# (mu, alpha): normal, moderate and grazing views; sharp to rough lobes
POINTS = [(1.0, 0.05), (0.5, 0.05), (0.5, 0.3), (0.15, 0.5), (0.8, 1.0), (0.05, 1.0)]


def _quadrature(mu: float, alpha: float, kind: str) -> tuple[float, float, float]:
    """(E, scale, bias) by adaptive cubature over (theta_l, phi_l) of the lobe itself.

    The integrand is split at the mirror direction (theta_l = theta_v, phi_l = pi), where the
    lobe peaks; tolerances 1e-9 are far below the 1e-3 comparison.
    """
    v = view_direction(mu)
    theta_v = np.arccos(mu)

    def integrand(x: np.ndarray) -> np.ndarray:
        l = spherical_to_cartesian(x[:, 0], x[:, 1])
        f = lobe(v, l, alpha, g2=kind) * np.sin(x[:, 0])
        h = (v + l) / np.linalg.norm(v + l, axis=-1, keepdims=True)
        fc = (1.0 - np.clip(h @ v, 0.0, 1.0)) ** 5
        return np.stack([f, f * (1.0 - fc), f * fc], -1)

    res = cubature(integrand, [0.0, 0.0], [np.pi / 2, 2 * np.pi], rtol=1e-9, atol=1e-10,
                   points=[np.array([theta_v, np.pi])])  # fmt: skip
    assert res.status == "converged"
    return tuple(float(x) for x in res.estimate)


@pytest.mark.parametrize("kind", G2S)
def test_albedo_and_dfg_match_adaptive_quadrature(kind: str) -> None:
    mu = np.array([p[0] for p in POINTS])
    alpha = np.array([p[1] for p in POINTS])
    energy = albedo(mu, alpha, g2=kind)
    scale, bias = dfg(mu, alpha, g2=kind)
    for i, (m, a) in enumerate(POINTS):
        e_ref, s_ref, b_ref = _quadrature(m, a, kind)
        # 4096 VNDF-sampled Sobol points of a weight bounded by 1: error ~1e-4, so 1e-3 holds
        assert energy[i] == pytest.approx(e_ref, abs=1e-3), (m, a)
        assert scale[i] == pytest.approx(s_ref, abs=1e-3), (m, a)
        assert bias[i] == pytest.approx(b_ref, abs=1e-3), (m, a)


def test_albedo_at_most_one_and_one_for_a_mirror() -> None:
    roughness = np.linspace(0.0, 1.0, 17)[:, None]
    mu = np.linspace(0.0, 1.0, 17)[None, :]
    for kind in G2S:
        energy = albedo(mu, alpha_from_roughness(roughness), g2=kind, samples=1024)
        assert energy.shape == (17, 17)
        assert np.all(energy <= 1.0) and np.all(energy >= 0.0)
    # as alpha -> 0 the masking vanishes and a perfect mirror with F = 1 reflects everything
    sharp = albedo(np.array([0.3, 0.5, 0.9]), ALPHA_MIN)
    np.testing.assert_allclose(sharp, 1.0, atol=1e-3)
    assert np.all(np.diff(albedo(0.5, np.array([ALPHA_MIN, 0.01, 0.1, 0.5, 1.0]))) < 0)


def test_separable_albedo_below_height_correlated() -> None:
    mu, alpha = np.linspace(0.05, 1.0, 8)[:, None], np.linspace(0.1, 1.0, 8)[None, :]
    # same points, and G1(v) G1(l) <= 1 / (1 + Lambda_v + Lambda_l) sample by sample
    assert np.all(albedo(mu, alpha, g2="separable") <= albedo(mu, alpha) + 1e-15)


def test_dfg_splits_albedo_and_f0_one_recovers_it() -> None:
    mu, alpha = np.linspace(0.05, 1.0, 6)[:, None], np.linspace(0.01, 1.0, 5)[None, :]
    scale, bias = dfg(mu, alpha)
    np.testing.assert_allclose(scale + bias, albedo(mu, alpha), rtol=1e-13)
    assert np.all(scale > 0) and np.all(bias > 0)
    # a sharp lobe at normal view has v.h ~ 1, so Fc ~ 0; at grazing view Fc ~ 1 dominates
    assert bias[-1, 0] < 1e-6 and bias[0, 0] > scale[0, 0]


@pytest.mark.parametrize("kind", G2S)
def test_fused_kernel_matches_numpy_path(kind: str) -> None:
    mu = np.array([0.0, 1e-3, 0.2, 0.7, 1.0])[:, None]
    alpha = np.array([ALPHA_MIN, 0.05, 0.4, 1.0])[None, :]
    fused = dfg(mu, alpha, g2=kind, samples=1024, seed=5)
    brute = dfg_reference(mu, alpha, g2=kind, samples=1024, seed=5)
    for a, b in zip(fused, brute, strict=True):
        # the same estimator on the same points; only the summation order differs
        np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-13)


def test_deterministic_for_a_seed_and_broadcasting() -> None:
    mu, alpha = np.linspace(0.1, 1.0, 4), np.linspace(0.1, 1.0, 3)[:, None]
    first = dfg(mu, alpha, seed=3)
    second = dfg(mu, alpha, seed=3)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)
    other = dfg(mu, alpha, seed=4)
    assert not np.array_equal(first[0], other[0])
    np.testing.assert_allclose(first[0], other[0], atol=2e-3)  # both QMC estimates of one value
    # one cell computed alone equals the same cell inside the table
    assert albedo(mu[2], alpha[1, 0], seed=3) == albedo(mu, alpha, seed=3)[1, 2]
    assert albedo(0.0, 0.5) == 0.0  # the lobe's grazing convention


def test_bad_input_messages() -> None:
    with pytest.raises(ApproxlabError) as err:
        albedo(1.2, 0.5)
    assert str(err.value) == "The 'mu' parameter of albedo must be in [0, 1]; got 1.2."
    with pytest.raises(ApproxlabError) as err:
        dfg(0.5, 0.5, g2="uncorrelated")
    assert str(err.value) == (
        "The 'g2' parameter of dfg must be one of 'height-correlated', 'separable'; "
        "got 'uncorrelated'."
    )
    with pytest.raises(ApproxlabError) as err:
        albedo(0.5, 0.5, samples=0)
    assert str(err.value) == "The 'samples' parameter of albedo must be an integer >= 1; got 0."
