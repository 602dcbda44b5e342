"""The expected-image-error objective: its weights against simulation, its SH form against the
addition theorem, and the relative scale."""

import numpy as np
import pytest
from scipy import integrate
from scipy.special import eval_legendre

from approxlab.errors import ApproxlabError
from approxlab.fitting.image_objective import (
    ImageFitProblem,
    ImageObjective,
    NaturalEnvironments,
    real_sh,
)
from approxlab.fitting.problem import LobeFitProblem
from approxlab.models.hybrid import HybridLobes
from approxlab.sphere import view_direction

CELL = {"roughness": 0.5, "cos_theta": 0.4}


def test_source_family_weights_match_simulation():
    # A constant field (log_sigma = 0) plus n log-normal point sources at uniform directions:
    # simulate e = M D + sum_j I_j d(w_j) for d(l) = l_z + 0.3 l_x^2 (D = 0.4 pi, int d^2 by
    # hand) and compare E[e^2] with q_D D^2 + q_white int d^2. 400k draws: the sample mean's
    # relative standard error is ~0.3 %, so 1.5 % is a 5-sigma bound.
    env = NaturalEnvironments(log_mean=0.5, log_sigma=0.0, sources=2, source_log_mean=0.0,
                              source_log_sigma=0.5)  # fmt: skip
    q_d, q_l, q_white = env.weights(4)
    np.testing.assert_allclose(q_l, 0.0, atol=1e-12)  # no field fluctuation
    big_d = 0.3 * 4 * np.pi / 3  # int l_z = 0, int l_x^2 = 4 pi / 3
    d2 = 4 * np.pi / 3 + 0.09 * 4 * np.pi / 5  # int l_z^2 + 0.09 int l_x^4 (cross term odd)
    rng = np.random.default_rng(1)
    n_draws = 400_000
    w = rng.normal(size=(n_draws, 2, 3))
    w /= np.linalg.norm(w, axis=-1, keepdims=True)
    intensity = np.exp(rng.normal(0.0, 0.5, size=(n_draws, 2)))
    e = np.exp(0.5) * big_d + np.sum(intensity * (w[..., 2] + 0.3 * w[..., 0] ** 2), axis=1)
    assert np.mean(e**2) == pytest.approx(q_d * big_d**2 + q_white * d2, rel=0.015)


def test_field_spectrum_is_the_covariance_transform():
    env = NaturalEnvironments(log_sigma=0.8, sources=0)
    # Var G is log_sigma^2 by construction: K_G(1) = sum (2l + 1) / (4 pi) c_l
    c = env.field_log_spectrum()
    ell = np.arange(c.size)
    assert np.sum((2 * ell + 1) / (4 * np.pi) * c) == pytest.approx(0.64, rel=1e-12)
    # C_l against composite Simpson on 3 x 20001 points (independent of the Gauss-Legendre rule;
    # K_f has a narrow peak at t = 1, so the panels refine towards it); measured: Simpson's
    # relative error is ~2e-6 here and falls 100x at 4x the points (fourth order), so 1e-5
    spectrum = env.spectrum(6)
    for n in (0, 1, 4):
        value = 0.0
        for lo, hi in ((-1.0, 0.9), (0.9, 0.999), (0.999, 1.0)):
            t = np.linspace(lo, hi, 20001)
            value += integrate.simpson(env.field_covariance(t) * eval_legendre(n, t), x=t)
        assert spectrum[n] == pytest.approx(2 * np.pi * value, rel=1e-5)
    # a log-normal field's covariance is positive definite: every C_l > 0 (Schoenberg)
    assert np.all(spectrum > 0)


def test_real_sh_are_orthonormal():
    # Gauss-Legendre (cos theta) x periodic trapezoid (phi) integrates degree <= 2 x 6 exactly
    t, wt = np.polynomial.legendre.leggauss(16)
    phi = 2 * np.pi * np.arange(32) / 32
    ct, ph = np.meshgrid(t, phi, indexing="ij")
    st = np.sqrt(1 - ct**2)
    d = np.stack([st * np.cos(ph), st * np.sin(ph), ct], -1).reshape(-1, 3)
    w = np.repeat(wt, 32) * 2 * np.pi / 32
    y = real_sh(d, 6)
    assert y.shape == (d.shape[0], 48)
    np.testing.assert_allclose(y.T @ (w[:, None] * y), np.eye(48), atol=1e-12)


def _objective(degree: int = 5, samples: int = 96) -> ImageObjective:
    problem = LobeFitProblem(HybridLobes(1, amplitude="equal-energy"), samples=samples)
    points = problem.point_set(CELL, 2)
    model = problem.cell_model(points.f1)
    env = NaturalEnvironments(log_sigma=1.2, sources=1, source_log_mean=0.0)
    return ImageObjective(model, points, env, degree=degree)


def test_quadratic_form_equals_the_addition_theorem_double_sum():
    # sum_m Y_lm(x) Y_lm(y) = (2l + 1) / (4 pi) P_l(x . y): the SH residuals must give the
    # kernel form sum_ij (w d)_i Q(l_i . l_j) (w d)_j with Q = q_D + sum_l q_l (2l+1)/(4pi) P_l
    objective = _objective()
    p, model = objective.points, objective.model
    x = model.guess(view=view_direction(CELL["cos_theta"]), alpha=0.25)
    wd = p.weights * (model.eval(x, p.dirs) - p.f)
    q_d, q_l, q_white = objective.environments.weights(objective.degree)
    t = np.clip(p.dirs @ p.dirs.T, -1, 1)
    kernel = q_d + sum(
        q_l[n - 1] * (2 * n + 1) / (4 * np.pi) * eval_legendre(n, t) for n in range(1, 6)
    )
    direct = wd @ kernel @ wd + q_white * np.sum(p.weights * (model.eval(x, p.dirs) - p.f) ** 2)
    assert objective.value(x) == pytest.approx(objective.scale * direct, rel=1e-10)
    value, grad = objective.value_and_grad(x)
    assert value == pytest.approx(objective.value(x), rel=1e-14)
    h = 1e-6
    e = np.zeros_like(x)
    e[1] = h
    fd = (objective.value(x + e) - objective.value(x - e)) / (2 * h)
    assert grad[1] == pytest.approx(fd, rel=1e-5)  # central difference error O(h^2)


def test_relative_scale_and_fit():
    objective = _objective()
    model = objective.model
    x = model.guess(view=view_direction(CELL["cos_theta"]), alpha=0.25)
    # a fit lowers the objective below the guess and reports the lobe-space error
    problem = ImageFitProblem(HybridLobes(1, amplitude="equal-energy"), samples=96, degree=5)
    result = problem.fit_cell(CELL, None, 2)
    cell_objective = problem.objective(CELL, 2)
    assert cell_objective.value(result.x) <= cell_objective.value(x)
    assert result.error == pytest.approx(cell_objective.relative_l2(result.x))
    assert problem.config["objective"] == "image"


def test_bad_settings_are_named():
    with pytest.raises(ApproxlabError, match="'log_sigma'"):
        NaturalEnvironments(log_sigma=-1.0)
    with pytest.raises(ApproxlabError, match="'sources'"):
        NaturalEnvironments(sources=-2)
    with pytest.raises(ApproxlabError, match="'degree'"):
        ImageFitProblem(HybridLobes(0), degree=0)
