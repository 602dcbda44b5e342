"""Objectives: MIS point sets, the closed-form vs Monte Carlo L2 paths against exact SG integrals,
analytic gradients against finite differences, determinism, model re-sampling, residuals."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from approxlab.errors import ApproxlabError
from approxlab.fitting.mixture import MixtureLikelihood, VMFMixture, mean_resultant_kappa
from approxlab.fitting.objectives import LobeObjective, ModelSampler, PointSet, ResidualObjective
from approxlab.models import CombinedMultiLobe, SphericalGaussian
from approxlab.references.sampling import UniformSphere
from tests._fitting_models import DECAY_TRUTH, DECAY_X, SGSum, _one_blas_thread, decay, decay_jac

__all__ = ["_one_blas_thread"]  # the autouse fixture

MODEL = SGSum(2)
F_PARAMS = np.array([2.0, 0.5, 0.3, 10.0, 1.0, 1.1, -2.0, 25.0])  # the "reference"
G_PARAMS = np.array([1.6, 0.6, 0.1, 14.0, 1.3, 1.0, -1.7, 18.0])  # a model away from it


def reference(dirs):
    return MODEL.eval(F_PARAMS, dirs)


@functools.cache
def points(n: int = 8192, uniform: int = 1024, seed: int = 0) -> PointSet:
    strategies = [(ModelSampler(MODEL, F_PARAMS), n - uniform)]
    if uniform:
        strategies.append((UniformSphere(), uniform))
    return PointSet.importance(reference, strategies, seed=seed)


def exact_l2(g_params) -> float:
    """int (f - g)^2 in closed form: the squared integral of the 4-lobe SG sum f + (-g)."""
    neg = np.array(g_params, dtype=float).reshape(2, 4).copy()
    neg[:, 0] *= -1.0
    return SGSum(4).integral_squared(np.concatenate([F_PARAMS, neg.ravel()]))


def fd_grad(fun, x, h=1e-6):
    out = np.empty_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h * max(1.0, abs(x[i]))
        out[i] = (fun(x + e) - fun(x - e)) / (2 * e[i])
    return out


def test_mis_point_set_integrates_known_closed_forms():
    p = points()
    # int f and int f^2 in closed form; scrambled Sobol with 8192 points has errors ~1e-4 here,
    # the 2e-3 tolerance leaves a wide margin while a wrong weight (e.g. no MIS) fails by >10%.
    assert p.f1 == pytest.approx(MODEL.integral(F_PARAMS), rel=2e-3)
    assert p.f2 == pytest.approx(MODEL.integral_squared(F_PARAMS), rel=2e-3)
    # The balance weights: 1 / (n1 p1 + n2 p2), checked at one point by hand.
    l = p.dirs[:1]
    by_hand = 1.0 / (7168 * MODEL.pdf(F_PARAMS, l) + 1024 / (4 * np.pi))
    np.testing.assert_allclose(p.weights[:1], by_hand, rtol=1e-14)


def test_closed_form_and_pure_mc_l2_agree_with_the_exact_integral():
    truth = exact_l2(G_PARAMS)
    closed = LobeObjective(MODEL, points(), closed_form=True).value(G_PARAMS)
    mc = LobeObjective(MODEL, points(), closed_form=False).value(G_PARAMS)
    # MC error of both estimators at N = 8192 is well below 1%: the tolerance is a 1% band.
    assert closed == pytest.approx(truth, rel=1e-2)
    assert mc == pytest.approx(truth, rel=1e-2)
    # Different random point sets give different estimates of the same integral.
    other = LobeObjective(MODEL, points(seed=1), closed_form=False).value(G_PARAMS)
    assert other != mc
    assert other == pytest.approx(truth, rel=1e-2)


def test_relative_l2_is_the_scaled_l2_and_the_reported_error():
    p = points()
    obj = LobeObjective(MODEL, p, norm="relative-l2", closed_form=True)
    l2 = LobeObjective(MODEL, p, closed_form=True).value(G_PARAMS)
    assert obj.value(G_PARAMS) == pytest.approx(l2 / p.f2, rel=1e-14)
    # The reported error is the pure MC estimate (1% band: its MC error at N = 8192) ...
    truth = np.sqrt(exact_l2(G_PARAMS) / MODEL.integral_squared(F_PARAMS))
    assert obj.relative_l2(G_PARAMS) == pytest.approx(truth, rel=1e-2)
    # ... which is exactly 0 at g = f, while the closed form keeps the MC noise eps of int f^2,
    # sqrt(|eps|) > 1e-3 here: the reason the report does not use it.
    assert obj.relative_l2(F_PARAMS) == 0.0
    assert np.sqrt(abs(obj.value(F_PARAMS))) > 1e-3


def test_lp_norms_match_direct_sums():
    p = points()
    d = MODEL.eval(G_PARAMS, p.dirs) - p.f
    for norm, power in (("l1", 1), ("l3", 3)):
        value = LobeObjective(MODEL, p, norm=norm).value(G_PARAMS)
        assert value == pytest.approx(float(np.sum(p.weights * np.abs(d) ** power)), rel=1e-13)


@pytest.mark.parametrize(
    ("norm", "closed_form"),
    [("l2", True), ("l2", False), ("relative-l2", True), ("relative-l2", False), ("l1", False),
     ("l3", False), ("relative-chi2", None)],
)  # fmt: skip
def test_analytic_gradients_match_finite_differences(norm, closed_form):
    obj = LobeObjective(MODEL, points(2048, 256), norm=norm, closed_form=closed_form)
    assert obj.has_gradient
    value, grad = obj.value_and_grad(G_PARAMS)
    assert value == pytest.approx(obj.value(G_PARAMS), rel=1e-13)
    # Central differences (h = 1e-6 relative) are accurate to ~1e-8 relative for smooth norms;
    # for L1 a kink crossing inside +-h is possible but has probability ~1e-6 per point.
    np.testing.assert_allclose(grad, fd_grad(obj.value, G_PARAMS), rtol=2e-6, atol=1e-9)


def test_relative_chi2_is_the_direct_sum_with_its_floor():
    p = points()
    g = MODEL.eval(G_PARAMS, p.dirs)
    for floor in (1e-2, 0.2):
        obj = LobeObjective(MODEL, p, norm="relative-chi2", chi2_floor=floor)
        c = floor * p.f.max()
        by_hand = np.sum(p.weights * (g - p.f) ** 2 / (p.f + c)) / np.sum(
            p.weights * p.f**2 / (p.f + c)
        )
        assert not obj.closed_form and obj.chi2_floor == floor
        assert obj.value(G_PARAMS) == pytest.approx(by_hand, rel=1e-12)
        r, jac = obj.residuals_and_jacobian(G_PARAMS)
        assert float(r @ r) == pytest.approx(by_hand, rel=1e-12)
        np.testing.assert_allclose(2 * r @ jac, obj.value_and_grad(G_PARAMS)[1], rtol=1e-11)
        # the reported error stays the relative L2, whatever the norm fitted
        l2 = LobeObjective(MODEL, p, norm="relative-l2", closed_form=False)
        assert obj.relative_l2(G_PARAMS) == l2.relative_l2(G_PARAMS)
    assert LobeObjective(MODEL, p, norm="relative-chi2").chi2_floor == 1e-2  # the default
    # a large floor tends to the relative L2 (f + c ~ c): the two objectives' values converge
    big = LobeObjective(MODEL, p, norm="relative-chi2", chi2_floor=1.0).value(G_PARAMS)
    rel = LobeObjective(MODEL, p, norm="relative-l2", closed_form=False).value(G_PARAMS)
    small = LobeObjective(MODEL, p, norm="relative-chi2", chi2_floor=1e-4).value(G_PARAMS)
    assert abs(big - rel) < abs(small - rel)


def test_relative_chi2_fits_the_tails_that_l2_leaves():
    # A peak with a wide tail (two SGs on one axis, the tail 1/20 as high), fitted by one SG:
    # L2 follows the peak; the chi-square counts the tail's error relative to its own height, so
    # its lobe is wider (lower sharpness) and the tail's relative error is smaller.
    from scipy.optimize import minimize

    peak_tail = np.array([2.0, 0.5, 0.3, 40.0, 0.1, 0.5, 0.3, 4.0])
    ref = lambda d: MODEL.eval(peak_tail, d)  # noqa: E731
    strategies = [(ModelSampler(MODEL, peak_tail), 7168), (UniformSphere(), 1024)]
    p = PointSet.importance(ref, strategies, seed=0)
    one = SGSum(1)
    tail = p.f < 0.05 * p.f.max()
    fits = {}
    for norm in ("relative-l2", "relative-chi2"):
        obj = LobeObjective(one, p, norm=norm, closed_form=False)
        fits[norm] = minimize(obj.value_and_grad, peak_tail[:4], jac=True, method="BFGS").x
    assert fits["relative-chi2"][3] < 0.9 * fits["relative-l2"][3], fits
    rel_tail = {
        n: np.sum(p.weights[tail] * np.abs(one.eval(x, p.dirs[tail]) - p.f[tail]))
        / np.sum(p.weights[tail] * p.f[tail])
        for n, x in fits.items()
    }
    assert rel_tail["relative-chi2"] < 0.95 * rel_tail["relative-l2"], rel_tail


def test_relative_chi2_option_errors():
    with pytest.raises(
        ApproxlabError, match="'chi2_floor' parameter applies to the 'relative-chi2'"
    ):
        LobeObjective(MODEL, points(), norm="l2", chi2_floor=0.1)
    for bad in (0.0, 1.5, -1.0, "a", True):
        with pytest.raises(ApproxlabError, match="'chi2_floor' parameter must be"):
            LobeObjective(MODEL, points(), norm="relative-chi2", chi2_floor=bad)
    with pytest.raises(ApproxlabError, match="cannot; got closed_form=True"):
        LobeObjective(MODEL, points(), norm="relative-chi2", closed_form=True)
    with pytest.raises(ApproxlabError, match="resample_model=8"):
        LobeObjective(MODEL, points(), norm="relative-chi2", resample_model=8)


def test_residual_form_of_the_mc_l2():
    obj = LobeObjective(MODEL, points(2048, 256), norm="relative-l2", closed_form=False)
    r, jac = obj.residuals_and_jacobian(G_PARAMS)
    assert float(r @ r) == pytest.approx(obj.value(G_PARAMS), rel=1e-13)
    np.testing.assert_allclose(2 * r @ jac, obj.value_and_grad(G_PARAMS)[1], rtol=1e-12)
    assert not LobeObjective(MODEL, points(2048, 256), closed_form=True).has_residuals


def test_objective_is_deterministic_bit_for_bit():
    a = LobeObjective(MODEL, PointSet.importance(reference, [(UniformSphere(), 1024)], seed=5))
    b = LobeObjective(MODEL, PointSet.importance(reference, [(UniformSphere(), 1024)], seed=5))
    assert np.array_equal(a.points.dirs, b.points.dirs)
    values = {a.value(G_PARAMS), a.value(G_PARAMS), b.value(G_PARAMS)}
    assert len(values) == 1


class CountingReference:
    def __init__(self):
        self.calls = 0

    def __call__(self, dirs):
        self.calls += 1
        return reference(dirs)


def test_model_resampling_costs_a_reference_call_per_evaluation_and_stays_unbiased():
    ref = CountingReference()
    p = PointSet.importance(ref, [(ModelSampler(MODEL, F_PARAMS), 4096)], seed=2)
    assert ref.calls == 1
    obj = LobeObjective(MODEL, p, closed_form=False, resample_model=2048)
    assert not obj.has_gradient and obj.has_residuals
    first = obj.value(G_PARAMS)
    assert obj.value(G_PARAMS) == first  # fixed random numbers: deterministic
    assert ref.calls == 3
    # The model's samples cover where g > 0 but f ~ 0, so the pure-MC estimate is unbiased
    # without a defensive uniform part; 2% covers the QMC error of 6144 points here.
    assert first == pytest.approx(exact_l2(G_PARAMS), rel=2e-2)


def test_objective_option_errors():
    with pytest.raises(ApproxlabError) as err:
        LobeObjective(MODEL, points(), norm="l4")
    assert str(err.value) == (
        "The 'norm' parameter of LobeObjective must be one of 'l1', 'l2', 'l3', 'relative-l2', "
        "'relative-chi2'; got 'l4'."
    )
    with pytest.raises(ApproxlabError, match="needs an L2 norm, a model with integral_squared"):
        LobeObjective(MODEL, points(), norm="l1", closed_form=True)
    with pytest.raises(ApproxlabError, match="must not be empty"):
        PointSet.importance(reference, [])


def test_residual_objective():
    y = decay(DECAY_X, DECAY_TRUTH)
    w = np.linspace(1.0, 2.0, y.size)
    obj = ResidualObjective(decay, DECAY_X, y, weights=w, jac=decay_jac)
    x = np.array([2.0, 1.0, 0.1])
    r = obj.residuals(x)
    np.testing.assert_allclose(r, w * (decay(DECAY_X, x) - y), rtol=1e-15)
    assert obj.value(x) == pytest.approx(float(r @ r), rel=1e-15)
    np.testing.assert_allclose(obj.value_and_grad(x)[1], fd_grad(obj.value, x), rtol=1e-7)
    assert obj.value(DECAY_TRUTH) == 0.0
    with pytest.raises(ApproxlabError, match="The 'weights' parameter of ResidualObjective"):
        ResidualObjective(decay, DECAY_X, y, weights=-w)


VMF = VMFMixture(2)
VMF_TRUTH = np.array([0.7, 0.5, 0.2, 20.0, 0.3, 1.4, -2.0, 6.0])


def test_vmf_mixture_closed_forms():
    p = PointSet.importance(
        lambda d: VMF.eval(VMF_TRUTH, d), [(ModelSampler(VMF, VMF_TRUTH), 4096)], seed=1
    )
    # Self-normalized importance sampling from its own pdf: int g = sum w exactly up to QMC error.
    assert p.f1 == pytest.approx(VMF.integral(VMF_TRUTH), rel=1e-3)
    g, jac = VMF.eval_grad(VMF_TRUTH, p.dirs[:64])
    np.testing.assert_allclose(g, VMF.eval(VMF_TRUTH, p.dirs[:64]), rtol=1e-13)
    fd = np.stack(
        [fd_grad(lambda x, i=i: VMF.eval(x, p.dirs[i : i + 1])[0], VMF_TRUTH) for i in range(64)]
    )
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-9)
    lik = MixtureLikelihood(VMF, p)
    np.testing.assert_allclose(
        lik.value_and_grad(VMF_TRUTH)[1], fd_grad(lik.value, VMF_TRUTH), rtol=1e-6, atol=1e-8
    )


def test_vmf_kappa_solves_the_mean_resultant_equation():
    kappa = np.array([0.05, 1.0, 7.0, 300.0])
    rbar = 1.0 / np.tanh(kappa) - 1.0 / kappa
    np.testing.assert_allclose(mean_resultant_kappa(rbar), kappa, rtol=1e-9)


# --- y-mirrored point sets and mirror folding -------------------------------------------------

#: An in-plane reference (axes in xz: even in y) with its own symmetric sampler.
SYM_MODEL = CombinedMultiLobe(3, amplitude="free")
SYM_PARAMS = np.array([0.4, 0.3, 12.0, 2.0, 1.2])  # base, spread, sharpness, peak, width


def sym_reference(dirs):
    return SYM_MODEL.eval(SYM_PARAMS, dirs)


@functools.cache
def mirrored_points(n: int = 8192, uniform: int = 1024, seed: int = 0) -> PointSet:
    strategies = [(ModelSampler(SYM_MODEL, SYM_PARAMS), n - uniform), (UniformSphere(), uniform)]
    return PointSet.importance(sym_reference, strategies, seed=seed, mirror=True)


def test_mirrored_point_set_is_exactly_symmetric_and_unbiased():
    p = mirrored_points()
    h = p.size // 2
    assert p.mirrored and p.size == 8192
    np.testing.assert_array_equal(p.dirs[h:], p.dirs[:h] * [1.0, -1.0, 1.0])
    np.testing.assert_array_equal(p.f[h:], p.f[:h])
    np.testing.assert_array_equal(p.weights[h:], p.weights[:h])
    # The copied f and w are what evaluating at the mirror images gives (the reference and both
    # pdfs are even in y), to rounding: 1e-13 relative.
    np.testing.assert_allclose(sym_reference(p.dirs[h:]), p.f[h:], rtol=1e-13, atol=0)
    by_hand = 1.0 / (7168 * SYM_MODEL.pdf(SYM_PARAMS, p.dirs[h:]) + 1024 / (4 * np.pi))
    np.testing.assert_allclose(p.weights[h:], by_hand, rtol=1e-13)
    # Antithetic but still unbiased: the closed-form integrals within the same 2e-3 band as the
    # plain set (QMC error ~1e-4 at 8192 points; a wrong count in the weights is off by 2x).
    assert p.f1 == pytest.approx(SYM_MODEL.integral(SYM_PARAMS), rel=2e-3)
    assert p.f2 == pytest.approx(SYM_MODEL.integral_squared(SYM_PARAMS), rel=2e-3)
    # The folded half integrates the same: sum 2 w f over the half is sum w f over the set.
    dirs, f, w = p.folded()
    assert dirs.shape == (h, 3)
    assert float(w @ f) == pytest.approx(p.f1, rel=1e-13)


def test_mirrored_point_set_errors():
    with pytest.raises(ApproxlabError, match=r"must be even with mirror=True.*got 1023"):
        PointSet.importance(sym_reference, [(UniformSphere(), 1023)], mirror=True)
    with pytest.raises(ApproxlabError, match="needs a mirrored point set"):
        points().folded()


@pytest.mark.parametrize("mirror", [True, False])
def test_prefix_is_the_smaller_draw_without_drawing(mirror):
    """PointSet.prefix(counts) gives the set importance() draws with those counts and the same
    seed: the same directions and f (Sobol prefixes, evaluated point by point) and the balance
    weights of the smaller counts, to rounding."""

    def draw(n, uniform):
        strategies = [(ModelSampler(SYM_MODEL, SYM_PARAMS), n), (UniformSphere(), uniform)]
        return PointSet.importance(sym_reference, strategies, seed=7, mirror=mirror)

    big, small = draw(7168, 1024), draw(922, 102)
    sub = big.prefix([922, 102])
    assert sub.size == small.size == 1024 and sub.mirrored == mirror
    assert [c for _, c in sub.strategies] == [922, 102]
    np.testing.assert_array_equal(sub.dirs, small.dirs)
    np.testing.assert_allclose(sub.f, small.f, rtol=1e-15, atol=0)
    np.testing.assert_allclose(sub.weights, small.weights, rtol=1e-15, atol=0)
    # a prefix of a prefix is the prefix
    np.testing.assert_array_equal(sub.prefix([460, 50]).weights, big.prefix([460, 50]).weights)


def test_prefix_errors():
    p = mirrored_points()
    with pytest.raises(ApproxlabError, match=r"'counts' of PointSet.prefix .* \[7168, 1024\] "
                       r"\(even: the set is mirrored\); got \[7168, 1025\]"):  # fmt: skip
        p.prefix([7168, 1025])
    with pytest.raises(ApproxlabError, match="got \\[8000, 2\\]"):
        p.prefix([8000, 2])
    with pytest.raises(ApproxlabError, match="got \\[100\\]"):
        p.prefix([100])
    with pytest.raises(ApproxlabError, match=r"needs a set drawn by PointSet\.importance"):
        PointSet(p.dirs, p.f, p.weights, p.reference, p.strategies, p.seed).prefix([2, 2])


SYMMETRIC_CASES = {
    "sg-in-plane": (SphericalGaussian(in_plane=True), np.array([0.3, 9.0, 1.5])),
    "combined-free": (SYM_MODEL, np.array([0.2, 0.25, 8.0, 1.0, 1.5])),
    "combined-equal-energy": (
        CombinedMultiLobe(4).with_albedo(0.8),
        np.array([0.5, 0.2, 15.0, 1.7]),
    ),
}


@pytest.mark.parametrize("key", sorted(SYMMETRIC_CASES))
@pytest.mark.parametrize("closed_form", [True, False])
def test_folded_objective_equals_the_full_mirrored_set(key, closed_form):
    model, x = SYMMETRIC_CASES[key]
    p = mirrored_points()
    full_set = dataclasses.replace(p, mirrored=False)  # the same directions, not folded
    norm = "relative-l2"
    folded = LobeObjective(model, p, norm=norm, closed_form=closed_form)
    full = LobeObjective(model, full_set, norm=norm, closed_form=closed_form)
    assert folded.folded and not full.folded
    assert folded.quadrature_points[0].shape[0] == p.size // 2
    # The same sums in another order: equal to ~1e-15 relative; 1e-12 leaves room for the
    # cancellation in f2 - 2 cross + gram (value ~0.1-1 of f2) and still fails if a pair is lost.
    v1, g1 = folded.value_and_grad(x)
    v2, g2 = full.value_and_grad(x)
    assert v1 == pytest.approx(v2, rel=1e-12)
    np.testing.assert_allclose(g1, g2, rtol=1e-11, atol=1e-12 * np.abs(g2).max())
    assert folded.value(x) == pytest.approx(full.value(x), rel=1e-12)
    assert folded.relative_l2(x) == pytest.approx(full.relative_l2(x), rel=1e-12)
    if not closed_form:  # the residual form: the same sum of squares and normal matrix
        r1, j1 = folded.residuals_and_jacobian(x)
        r2, j2 = full.residuals_and_jacobian(x)
        assert r1.size == p.size // 2
        assert float(r1 @ r1) == pytest.approx(float(r2 @ r2), rel=1e-12)
        np.testing.assert_allclose(j1.T @ j1, j2.T @ j2, rtol=1e-10, atol=1e-14)


def test_a_model_that_is_not_plane_symmetric_uses_the_full_set():
    p = mirrored_points()
    model = SphericalGaussian()  # with an elevation: off the plane for elevation != 0
    assert not model.plane_symmetric
    obj = LobeObjective(model, p, norm="relative-l2")
    assert not obj.folded and obj.quadrature_points[0] is p.dirs
    # Its MC objective on the full mirrored set is even in the elevation (the terms of a mirror
    # pair cancel), so d/d elevation = 0 at elevation 0 to rounding; on the folded half it is
    # not (measured -2.0e-4 against |grad| 0.3): folding this model would bias its fit.
    x = np.array([0.4, 0.0, 12.0, 1.5])
    mc = LobeObjective(model, p, norm="relative-l2", closed_form=False)
    assert not mc.folded
    _, grad = mc.value_and_grad(x)
    assert abs(grad[1]) < 1e-14 * np.abs(grad).max()
    half = PointSet(*p.folded(), p.reference, p.strategies, p.seed)
    _, grad_half = LobeObjective(model, half, norm="relative-l2", closed_form=False).value_and_grad(
        x
    )
    assert abs(grad_half[1]) > 1e-4 * np.abs(grad).max()
    # The closed form on the full set agrees with its MC sum (the same integral, MC error ~1%).
    assert obj.value(x) == pytest.approx(mc.value(x), rel=2e-2)
    # SGSum (the test model) declares nothing: no folding either; re-sampling never folds.
    assert not LobeObjective(MODEL, p).folded
    resampled = LobeObjective(SYM_MODEL, p, closed_form=False, resample_model=64)
    assert not resampled.folded
