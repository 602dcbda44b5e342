"""HybridLobes: the GGX tap is the chain kernel; gradients, integrals, energy, errors."""

import numpy as np
import pytest

from approxlab.errors import ApproxlabError
from approxlab.fitting.problem import LobeFitProblem
from approxlab.models.hybrid import HybridLobes, dominant_angle
from approxlab.models.kernels import GGXKernel
from approxlab.render.splitsum import dominant_direction
from approxlab.sphere import view_direction


def _dirs(n: int, seed: int = 0) -> np.ndarray:
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _sphere_integral(fn) -> float:
    """int fn over the sphere: Gauss-Legendre in theta on three panels (the lobes here are wider
    than 0.1 rad, so 200 nodes per panel converge to rounding) x the periodic trapezoid rule in
    phi (spectrally accurate for smooth periodic integrands)."""
    total = 0.0
    phi = 2 * np.pi * np.arange(512) / 512
    for lo, hi in ((0.0, 0.5), (0.5, 1.2), (1.2, np.pi)):
        t, w = np.polynomial.legendre.leggauss(200)
        theta = 0.5 * (hi - lo) * t + 0.5 * (hi + lo)
        th, ph = np.meshgrid(theta, phi, indexing="ij")
        d = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
        values = fn(d.reshape(-1, 3)).reshape(th.shape) * np.sin(th)
        total += 0.5 * (hi - lo) * float(w @ values.mean(axis=1)) * 2 * np.pi
    return total


@pytest.mark.parametrize("amplitude", ["free", "equal-energy"])
@pytest.mark.parametrize("lobes", [0, 1, 3])
def test_gradient_matches_central_differences(lobes, amplitude):
    model = HybridLobes(lobes, amplitude=amplitude, albedo=0.8 if amplitude != "free" else None)
    x = model.guess(view=view_direction(0.4), alpha=0.25, albedo=0.8)
    d = _dirs(300)
    _, jac = model.eval_grad(x, d)
    for i in range(x.size):
        h = 1e-6 * max(1.0, abs(x[i]))
        e = np.zeros_like(x)
        e[i] = h
        fd = (model.eval(x + e, d) - model.eval(x - e, d)) / (2 * h)
        # central differences err by O(h^2 f''') + rounding / h: ~1e-8 of the column's scale
        np.testing.assert_allclose(jac[:, i], fd, atol=1e-6 * np.abs(jac[:, i]).max() + 1e-12)


def test_ggx_tap_is_the_normalized_split_sum_kernel():
    # One GGX tap of weight w at angle beta: g(l) = w k(d.l) / int k, the chain's kernel.
    model = HybridLobes(0)
    alpha, beta, w = 0.3, 0.4, 0.7
    d = _dirs(500, 1)
    axis = np.array([-np.sin(beta), 0.0, np.cos(beta)])
    kernel = GGXKernel()
    expected = w * kernel.shape(alpha, d @ axis) / kernel.norm(alpha)
    np.testing.assert_allclose(model.eval([beta, alpha, w], d), expected, rtol=1e-13)
    np.testing.assert_allclose(model.ggx_axis([beta, alpha, w]), axis, atol=1e-15)


def test_integral_against_quadrature():
    # closed forms (normalized GGX tap: w; SG row: 4 pi a e(2 lambda)) vs product quadrature
    # (converged to ~1e-9 on these lobes; the GGX kernel's kink at its horizon costs the most)
    for model, albedo in ((HybridLobes(2), None), (HybridLobes(2, amplitude="equal-energy"), 0.9)):
        if albedo is not None:
            model = model.with_albedo(albedo)
        x = model.guess(view=view_direction(0.7), alpha=0.5, albedo=0.9)
        value = _sphere_integral(lambda d, m=model, x=x: m.eval(x, d))
        assert value == pytest.approx(model.integral(x), rel=1e-5)


def test_equal_energy_integral_is_the_albedo_for_any_share():
    # the integral is exactly share E + (1 - share) E whatever the other parameters
    model = HybridLobes(3, amplitude="equal-energy", albedo=0.63)
    x = model.guess(view=view_direction(0.2), alpha=0.3)
    for share in (0.0, 0.3, 1.0):
        x[2] = share
        assert model.integral(x) == pytest.approx(0.63, rel=1e-14)


def test_guess_points_the_ggx_tap_at_the_dominant_direction():
    mu, alpha = 0.3, 0.36
    n = np.array([0.0, 0.0, 1.0])
    v = view_direction(mu)
    r = 2 * mu * n - v
    d = dominant_direction(n, r, alpha)
    angle = dominant_angle(mu, alpha)
    np.testing.assert_allclose([-np.sin(angle), 0.0, np.cos(angle)], d, atol=1e-12)
    x = HybridLobes(1).guess(view=v, alpha=alpha, albedo=0.5)
    assert x[0] == pytest.approx(angle)


def test_fit_beats_its_guess_and_k0_at_grazing():
    # a real cell fit (fixed point set): the SG taps must lower the error of the GGX tap alone
    # where the lobe stretches (grazing), and no fit may end above its start
    cell = {"roughness": 0.5, "cos_theta": 0.15}
    errors = {}
    for lobes in (0, 2):
        problem = LobeFitProblem(
            HybridLobes(lobes, amplitude="equal-energy"), samples=1024, norm="relative-l2"
        )
        objective = problem.objective(cell, 3)
        model = objective.model
        guess = model.guess(view=view_direction(0.15), alpha=0.25)
        result = problem.fit_cell(cell, None, 3)
        assert objective.value(result.x) <= objective.value(guess)
        errors[lobes] = result.error
    assert errors[2] < 0.9 * errors[0]


def test_bad_input_is_named():
    with pytest.raises(ApproxlabError, match="'lobes' parameter of HybridLobes"):
        HybridLobes(8)
    with pytest.raises(ApproxlabError, match="'lobes'"):
        HybridLobes(True)
    with pytest.raises(ApproxlabError, match="'amplitude'"):
        HybridLobes(1, amplitude="loud")
    with pytest.raises(ApproxlabError, match="'albedo' parameter of HybridLobes applies"):
        HybridLobes(1, albedo=0.5)
    with pytest.raises(ApproxlabError, match="'albedo' parameter of HybridLobes is required"):
        HybridLobes(1, amplitude="equal-energy").eval(np.zeros(5) + 0.5, _dirs(2))
    model = HybridLobes(0)
    with pytest.raises(ApproxlabError, match="'ggx_alpha'"):
        model.eval([0.0, 0.0, 1.0], _dirs(2))
    with pytest.raises(ApproxlabError, match="'ggx_weight'"):
        model.eval([0.0, 0.5, -1.0], _dirs(2))
    with pytest.raises(ApproxlabError, match="length 3"):
        model.eval([0.0, 0.5], _dirs(2))


def test_reachable_from_a_fit_config():
    from approxlab.fitting.config import build_job, validate_config

    config = validate_config(
        {
            "domain": {"roughness": {"size": 2}, "cos_theta": {"size": 2}},
            "model": {"name": "hybrid", "lobes": 2, "amplitude": "equal-energy"},
            "objective": {"samples": 64},
        }
    )
    job = build_job(config)
    assert isinstance(job.problem.model, HybridLobes) and job.problem.model.count == 2
    assert job.problem.model.amplitude == "equal-energy"
    with pytest.raises(ApproxlabError, match="lobes"):
        validate_config({**config, "model": {"name": "hybrid", "lobes": 9}})


def test_a_wide_ggx_tap_reads_kernels_past_alpha_one():
    # ggx_alpha_max = 2: the tap may use the chain's last level; the kernel, its integral and
    # the gradient stay exact there; the default model refuses alpha > 1 and keeps its config
    wide = HybridLobes(1, amplitude="equal-energy", albedo=0.7, ggx_alpha_max=2.0)
    assert wide.config == {"lobes": 1, "amplitude": "equal-energy", "ggx_alpha_max": 2.0}
    assert HybridLobes(1).config == {"lobes": 1, "amplitude": "free"}
    assert wide.with_albedo(0.5).ggx_alpha_max == 2.0 and "ggx_alpha_max=2" in repr(wide)
    bounds = wide.default_bounds(view=view_direction(0.5), alpha=0.9)
    assert bounds[1][1] == 2.0
    assert HybridLobes(1).default_bounds(view=view_direction(0.5), alpha=0.9)[1][1] == 1.0
    x = wide.guess(view=view_direction(0.5), alpha=0.9)
    x[1] = 1.7
    value = _sphere_integral(lambda d: wide.eval(x, d))
    assert value == pytest.approx(wide.integral(x), rel=1e-5) and wide.integral(x) == (
        pytest.approx(0.7)
    )
    d = _dirs(300, 3)
    _, jac = wide.eval_grad(x, d)
    h = 1e-6 * x[1]
    e = np.zeros_like(x)
    e[1] = h
    fd = (wide.eval(x + e, d) - wide.eval(x - e, d)) / (2 * h)
    np.testing.assert_allclose(jac[:, 1], fd, atol=1e-6 * np.abs(jac[:, 1]).max() + 1e-12)
    with pytest.raises(ApproxlabError, match=r"'ggx_alpha' parameter of HybridLobes must be in"):
        HybridLobes(1, amplitude="equal-energy", albedo=0.7).eval(x, d)
    for bad in (0.5, 2.5, "2", True):
        with pytest.raises(ApproxlabError, match="'ggx_alpha_max' parameter of HybridLobes"):
            HybridLobes(1, ggx_alpha_max=bad)
