"""Contract tests run over every lobe model and variant (pbrt/Mitsuba style: one parametrized
suite): closed-form integrals vs Monte Carlo, analytic gradients vs finite differences, sampler
vs pdf by the chi-square test, pdf normalization, and parameter validation."""

import numpy as np
import pytest

from approxlab.chi2 import chi2_test
from approxlab.errors import ApproxlabError
from approxlab.models import (
    AnisotropicSphericalGaussian,
    CombinedMultiLobe,
    IndependentMultiLobe,
    SphericalGaussian,
)
from approxlab.sphere import uniform_sphere, view_direction

VIEW = view_direction(0.6)
ALPHA = 0.45  # guesses with sharpness ~ 4: lobes wide enough for uniform Monte Carlo


def _perturbed(model, seed=0):
    """The model's guess, moved off its symmetric start so every derivative is exercised."""
    x = model.guess(view=VIEW, alpha=ALPHA, albedo=getattr(model, "albedo", None) or 0.9)
    rng = np.random.default_rng(seed)
    x = x * (1.0 + 0.08 * rng.standard_normal(x.size))
    names = model.param_names
    for i, n in enumerate(names):
        if n.startswith("elevation") or n == "twist":
            x[i] = 0.15 * (i + 1) / len(names)
        if n == "spread_fraction":
            x[i] = 0.7
    bounds = model.default_bounds(view=VIEW, alpha=ALPHA)
    lo, hi = np.array(bounds).T
    return np.clip(x, lo + 1e-6, hi - 1e-6)


MODELS = {
    "sg": SphericalGaussian(),
    "asg": AnisotropicSphericalGaussian(),
    "independent-3": IndependentMultiLobe(3),
    "combined-1-ee": CombinedMultiLobe(1, albedo=0.7),
    "combined-2-free": CombinedMultiLobe(2, amplitude="free"),
    "combined-4-ee": CombinedMultiLobe(4, albedo=0.9),
    "combined-4-free": CombinedMultiLobe(4, amplitude="free"),
    "combined-5-ee-af": CombinedMultiLobe(5, albedo=0.8, artifact_free=True),
    "combined-8-free-af": CombinedMultiLobe(8, amplitude="free", artifact_free=True),
}
CASES = [pytest.param(m, id=k) for k, m in MODELS.items()]


def _mc(values: np.ndarray) -> tuple[float, float]:
    """Uniform-sphere MC estimate of an integral and its standard error."""
    w = 4.0 * np.pi * values
    return float(w.mean()), float(w.std() / np.sqrt(w.size))


@pytest.fixture(scope="module")
def uniform_dirs():
    # pseudo-random (not QMC) so that the standard error is a valid error bar
    return uniform_sphere(np.random.default_rng(11).random((1 << 19, 2)))


@pytest.mark.parametrize("model", CASES)
def test_integral_and_integral_squared_match_monte_carlo(model, uniform_dirs):
    x = _perturbed(model)
    g = model.eval(x, uniform_dirs)
    # 5 standard errors: a false failure has probability < 1e-6 per assertion.
    est, se = _mc(g)
    assert abs(model.integral(x) - est) < 5 * se, (model.integral(x), est, se)
    est2, se2 = _mc(g * g)
    assert abs(model.integral_squared(x) - est2) < 5 * se2, (model.integral_squared(x), est2)
    assert se < 3e-3 * est  # the check has teeth: the MC error is small against the value


def _central_difference(f, x, rel=1e-6):
    grad = []
    for i in range(x.size):
        h = rel * max(1.0, abs(x[i]))
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        grad.append((f(xp) - f(xm)) / (2 * h))
    return np.array(grad).T


@pytest.mark.parametrize("model", CASES)
def test_analytic_gradients_match_finite_differences(model):
    x = _perturbed(model, seed=1)
    dirs = uniform_sphere(np.random.default_rng(2).random((64, 2)))
    # Central differences with h = 1e-6 have truncation O(h^2 f''') and rounding
    # O(eps f / h) ~ 1e-10 relative: 1e-7 of the gradient's scale separates bugs from noise.
    val, jac = model.eval_grad(x, dirs)
    np.testing.assert_allclose(val, model.eval(x, dirs), rtol=1e-13, atol=0)
    fd = _central_difference(lambda p: model.eval(p, dirs), x)
    scale = np.abs(fd).max(axis=0) + 1e-12
    assert np.all(np.abs(jac - fd).max(axis=0) <= 1e-7 * scale + 1e-12)
    for f, df in [
        (model.integral_squared, model.integral_squared_grad),
        (model.integral, model.integral_grad),
    ]:
        fd = _central_difference(f, x)
        np.testing.assert_allclose(df(x), fd, rtol=1e-7, atol=1e-8 * abs(f(x)))


@pytest.mark.parametrize("model", CASES)
def test_sampler_passes_chi_square_and_pdf_integrates_to_one(model, uniform_dirs):
    x = _perturbed(model, seed=2)
    result = chi2_test(
        lambda u: model.sample(x, u),
        lambda d: model.pdf(x, d),
        sample_count=100_000,
        theta_bins=16,
        phi_bins=32,
        seed=3,
        test_count=len(MODELS),
    )
    assert result.passed, result.message
    assert result.invalid_count == 0
    est, se = _mc(model.pdf(x, uniform_dirs))
    assert abs(est - 1.0) < 5 * se, (est, se)


@pytest.mark.parametrize("model", CASES)
def test_sampler_rejects_a_wrong_pdf(model):
    """The chi-square test above can fail: the same sampler against a slightly wider pdf fails."""
    x = _perturbed(model, seed=2)
    i = next(i for i, n in enumerate(model.param_names) if "sharpness" in n or "bandwidth" in n)
    wrong = x.copy()
    wrong[i] *= 0.8
    result = chi2_test(
        lambda u: model.sample(x, u),
        lambda d: model.pdf(wrong, d),
        sample_count=100_000,
        theta_bins=16,
        phi_bins=32,
        seed=3,
    )
    assert not result.passed


@pytest.mark.parametrize("model", CASES)
def test_eval_vectorizes_over_leading_axes(model):
    x = _perturbed(model)
    dirs = uniform_sphere(np.random.default_rng(5).random((4, 5, 2)))
    out = model.eval(x, dirs)
    assert out.shape == (4, 5)
    np.testing.assert_array_equal(out.ravel(), model.eval(x, dirs.reshape(-1, 3)))
    assert model.sample(x, np.full((3, 2, 2), 0.5)).shape == (3, 2, 3)


@pytest.mark.parametrize("model", CASES)
def test_guess_lies_inside_bounds_and_matches_albedo(model):
    albedo = getattr(model, "albedo", None) or 0.9
    for mu in (0.05, 0.5, 1.0):
        for alpha in (1e-4, 0.02, 0.3, 1.0):  # 1e-4 = GGX ALPHA_MIN
            view = view_direction(mu)
            x = model.guess(view=view, alpha=alpha, albedo=albedo)
            bounds = np.array(model.default_bounds(view=view, alpha=alpha, albedo=albedo))
            assert np.all((bounds[:, 0] < x) & (x < bounds[:, 1])), (mu, alpha)
            # the guess spends exactly the target energy (ASG: exact integral at the guess)
            assert model.integral(x) == pytest.approx(albedo, rel=1e-9)


@pytest.mark.parametrize("model", CASES)
def test_bad_params_and_directions_raise(model):
    x = _perturbed(model)
    owner = type(model).__name__
    with pytest.raises(ApproxlabError) as info:
        model.eval(x[:-1], np.array([[0.0, 0.0, 1.0]]))
    assert str(info.value).startswith(
        f"The 'params' parameter of {owner} must be a vector of length {x.size} ("
    )
    nan = x.copy()
    nan[0] = np.nan
    with pytest.raises(ApproxlabError, match=r"must be finite; got nan for '"):
        model.integral(nan)
    with pytest.raises(ApproxlabError) as info:
        model.eval(x, np.array([[0.0, np.nan, 1.0]]))
    assert str(info.value) == (
        f"The 'dirs' parameter of {owner} must contain finite directions; "
        "got an array with 1 non-finite value(s)."
    )
    i = next(i for i, n in enumerate(model.param_names) if "sharpness" in n or "bandwidth" in n)
    neg = x.copy()
    neg[i] = -1.0
    name = model.param_names[i]
    high = "1e+10]" if "bandwidth" in name else "inf)"
    with pytest.raises(ApproxlabError) as info:
        model.eval(neg, np.array([[0.0, 0.0, 1.0]]))
    assert str(info.value) == f"The '{name}' parameter of {owner} must be in (0, {high}; got -1.0."
