"""Combined multi-lobe: layout, equal energy, artifact-free guarantee, variants, bad input."""

import numpy as np
import pytest

from approxlab.errors import ApproxlabError
from approxlab.models import CombinedMultiLobe, IndependentMultiLobe, lobe_width
from approxlab.models.sg import SGMixture
from approxlab.sphere import sobol_directions, view_direction


def _random_in_bounds(model, rng, count=200, **context):
    lo, hi = np.array(model.default_bounds(**context)).T
    return lo + (hi - lo) * rng.random((count, lo.size))


@pytest.mark.parametrize("lobes", range(1, 9))
@pytest.mark.parametrize("artifact_free", [False, True])
def test_equal_energy_integral_is_the_albedo(lobes, artifact_free):
    rng = np.random.default_rng(lobes)
    model = CombinedMultiLobe(lobes, artifact_free=artifact_free, albedo=0.83)
    corners = np.array(model.default_bounds(alpha=0.2, view=view_direction(0.3))).T
    for x in [*_random_in_bounds(model, rng, alpha=0.2, view=view_direction(0.3)), *corners]:
        assert abs(model.integral(x) - 0.83) <= 1e-12
        assert np.all(np.abs(model.integral_grad(x)) <= 1e-12 * np.abs(x).max() + 1e-12)


@pytest.mark.parametrize("lobes", range(2, 9))
@pytest.mark.parametrize("amplitude", ["equal-energy", "free"])
def test_artifact_free_spread_never_exceeds_the_lobe_width(lobes, amplitude):
    albedo = 0.9 if amplitude == "equal-energy" else None
    rng = np.random.default_rng(lobes)
    free = CombinedMultiLobe(lobes, amplitude=amplitude, albedo=albedo)
    safe = CombinedMultiLobe(lobes, amplitude=amplitude, artifact_free=True, albedo=albedo)
    xs = _random_in_bounds(safe, rng, count=500, alpha=0.05)
    corners = np.array(safe.default_bounds(alpha=0.05)).T
    ratios = [safe.spread_ratio(x) for x in [*xs, *corners]]
    assert max(ratios) <= 1.0 + 1e-15
    assert max(ratios) > 0.99  # the bound is reached, not just respected loosely
    # the unconstrained variant's bounds do allow spread > width (the talk's artifact)
    xs = _random_in_bounds(free, rng, count=500, alpha=0.05)
    assert max(free.spread_ratio(x) for x in xs) > 1.0
    # the ratio is the spread over the lobe width, measured from the lobe axes
    x = xs[0]
    axes = free.lobes(x).axes
    step = np.arccos(np.clip(axes[0] @ axes[1], -1, 1))
    assert free.spread_ratio(x) == pytest.approx(step / lobe_width(x[2]), rel=1e-9)


def test_lobe_width_is_the_standard_deviation_at_the_peak():
    # -d^2/dt^2 log SG(t) at t = 0 is the sharpness, so sigma = 1 / sqrt(sharpness)
    lam, h = 37.0, 1e-4
    log_sg = lambda t: lam * (np.cos(t) - 1)  # noqa: E731
    curvature = -(log_sg(h) - 2 * log_sg(0) + log_sg(-h)) / h**2
    assert lobe_width(lam) == pytest.approx(1 / np.sqrt(curvature), rel=1e-6)


def test_layout_amplitude_envelope_and_mirror_convention():
    model = CombinedMultiLobe(5, amplitude="free")
    assert model.param_names == ("base", "spread", "sharpness", "peak", "width")
    theta_v = np.arccos(0.4)
    x = np.array([theta_v, 0.1, 30.0, 2.0, 1.5])
    lobes = model.lobes(x)
    offsets = np.arange(5) - 2
    beta = theta_v + 0.1 * offsets
    np.testing.assert_allclose(lobes.axes, np.column_stack([-np.sin(beta), 0 * beta, np.cos(beta)]))
    # base = theta_v: the middle lobe is the mirror direction of v
    v = view_direction(0.4)
    np.testing.assert_allclose(lobes.axes[2], [-v[0], 0.0, v[2]], atol=1e-15)
    np.testing.assert_allclose(lobes.amplitude, 2.0 * np.exp(-(offsets**2) / (2 * 1.5**2)))
    assert np.all(lobes.sharpness == 30.0)
    np.testing.assert_allclose(model.amplitudes(x), lobes.amplitude)


def test_parameter_names_per_variant():
    assert CombinedMultiLobe(1, albedo=1.0).param_names == ("base", "sharpness")
    assert CombinedMultiLobe(2, amplitude="free").param_names == (
        "base",
        "spread",
        "sharpness",
        "peak",
    )
    assert CombinedMultiLobe(4, artifact_free=True, albedo=0.5).param_names == (
        "base",
        "spread_fraction",
        "sharpness",
        "width",
    )


def test_equal_energy_amplitudes_follow_the_free_model_with_solved_peak():
    ee = CombinedMultiLobe(4, albedo=0.7)
    free = CombinedMultiLobe(4, amplitude="free")
    x = np.array([0.5, 0.08, 40.0, 1.2])
    peak = ee.lobes(x).amplitude.max() / np.exp(-(0.5**2) / (2 * 1.2**2))
    xf = np.array([0.5, 0.08, 40.0, peak, 1.2])
    dirs = view_direction(np.linspace(0, 1, 7))
    np.testing.assert_allclose(ee.eval(x, dirs), free.eval(xf, dirs), rtol=1e-13)
    assert free.integral(xf) == pytest.approx(0.7, rel=1e-13)


def test_with_albedo_and_albedo_context():
    model = CombinedMultiLobe(3)
    assert model.with_albedo(0.6).albedo == 0.6
    x = model.with_albedo(0.6).guess(view=view_direction(0.5), alpha=0.3)
    assert model.with_albedo(0.6).integral(x) == pytest.approx(0.6, rel=1e-13)
    with pytest.raises(ApproxlabError) as info:
        model.integral(x)
    assert str(info.value) == (
        "The 'albedo' parameter of CombinedMultiLobe is required for amplitude='equal-energy'; "
        "give it to the constructor or use with_albedo(E)."
    )
    with pytest.raises(ApproxlabError) as info:
        model.with_albedo(0.6).guess(view=view_direction(0.5), alpha=0.3, albedo=0.5)
    assert str(info.value) == (
        "The 'albedo' parameter of CombinedMultiLobe is 0.6 for this model; got albedo=0.5 in "
        "the context (use with_albedo)."
    )


@pytest.mark.parametrize("lobes", [0, 9, 2.5, True, "4"])
def test_lobe_count_out_of_range_raises(lobes):
    for cls in (CombinedMultiLobe, IndependentMultiLobe):
        with pytest.raises(ApproxlabError) as info:
            cls(lobes)
        assert str(info.value) == (
            f"The 'lobes' parameter of {cls.__name__} must be an integer in [1, 8]; got {lobes!r}."
        )


def test_bad_settings_and_out_of_range_parameters_raise():
    with pytest.raises(ApproxlabError) as info:
        CombinedMultiLobe(4, amplitude="fixed")
    assert str(info.value) == (
        "The 'amplitude' parameter of CombinedMultiLobe must be one of 'equal-energy', 'free'; "
        "got 'fixed'."
    )
    with pytest.raises(ApproxlabError) as info:
        CombinedMultiLobe(4, amplitude="free", albedo=0.5)
    assert str(info.value) == (
        "The 'albedo' parameter of CombinedMultiLobe applies to amplitude='equal-energy' only; "
        "got albedo=0.5 with amplitude='free'."
    )
    safe = CombinedMultiLobe(3, artifact_free=True, albedo=0.5)
    with pytest.raises(ApproxlabError) as info:
        safe.eval(np.array([0.2, 1.5, 10.0, 1.0]), np.array([[0.0, 0.0, 1.0]]))
    assert str(info.value) == (
        "The 'spread_fraction' parameter of CombinedMultiLobe must be in [0, 1]; got 1.5."
    )
    model = CombinedMultiLobe(3, albedo=0.5)
    with pytest.raises(ApproxlabError) as info:
        model.eval(np.array([0.2, -0.1, 10.0, 1.0]), np.array([[0.0, 0.0, 1.0]]))
    assert (
        str(info.value)
        == "The 'spread' parameter of CombinedMultiLobe must be in [0, inf); got -0.1."
    )
    with pytest.raises(ApproxlabError) as info:
        model.guess(view=np.array([0.0, 0.6, 0.8]), alpha=0.3)
    assert str(info.value) == (
        "The 'view' parameter of CombinedMultiLobe must be a unit vector in the xz-plane with "
        "z >= 0, (sin theta, 0, cos theta); got (0.0, 0.6, 0.8)."
    )
    with pytest.raises(ApproxlabError) as info:
        model.guess(view=view_direction(0.5), alpha=1.5)
    assert (
        str(info.value) == "The 'alpha' parameter of CombinedMultiLobe must be in (0, 1]; got 1.5."
    )


def test_guess_centres_the_row_on_the_mirror_direction():
    model = CombinedMultiLobe(4, amplitude="free", artifact_free=True)
    x = model.guess(view=view_direction(0.3), alpha=0.2, albedo=0.75)
    assert x[0] == pytest.approx(np.arccos(0.3))
    assert model.spread_ratio(x) == pytest.approx(0.5)
    assert model.integral(x) == pytest.approx(0.75, rel=1e-12)


@pytest.mark.parametrize("lobes", [1, 2, 4])
@pytest.mark.parametrize("amplitude", ["equal-energy", "free"])
@pytest.mark.parametrize("artifact_free", [False, True])
def test_plane_symmetric_claim_holds_for_random_parameters(lobes, amplitude, artifact_free):
    """Every axis is (-sin beta, 0, cos beta), so g(x, y, z) = g(x, -y, z) for any parameters
    (what lets objectives fold a y-mirrored point set): the same arithmetic, bit for bit."""
    model = CombinedMultiLobe(lobes, amplitude=amplitude, artifact_free=artifact_free)
    if amplitude == "equal-energy":
        model = model.with_albedo(0.7)
    assert model.plane_symmetric
    rng = np.random.default_rng(lobes)
    u = rng.random((400, 2))
    z = 2.0 * u[:, 0] - 1.0
    r, phi = np.sqrt(1.0 - z * z), 2.0 * np.pi * u[:, 1]
    dirs = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    mirror = dirs * [1.0, -1.0, 1.0]
    context = {"view": view_direction(0.3), "alpha": 0.3}
    if amplitude == "free":
        context["albedo"] = 0.7
    lo, hi = np.array(model.default_bounds(**context)).T
    for _ in range(10):
        x = lo + rng.random(lo.size) * (np.minimum(hi, lo + 60.0) - lo)
        np.testing.assert_array_equal(model.eval(x, dirs), model.eval(x, mirror))
        np.testing.assert_array_equal(model.eval_grad(x, dirs)[1], model.eval_grad(x, mirror)[1])


def _variant(lobes, amplitude, artifact_free):
    albedo = 0.8 if amplitude == "equal-energy" else None
    return CombinedMultiLobe(lobes, amplitude=amplitude, artifact_free=artifact_free, albedo=albedo)


@pytest.mark.parametrize("lobes", range(1, 9))
@pytest.mark.parametrize("amplitude", ["equal-energy", "free"])
@pytest.mark.parametrize("artifact_free", [False, True])
def test_compiled_terms_match_the_generic_numpy_path(lobes, amplitude, artifact_free):
    """The compiled cross term, Gram sum and chain rules (combined_kernels.terms_kernel) against
    SGMixture's numpy path on the same lobes (a matrix product, sg_gram, einsum chain rules):
    equal up to summation order. The gradients' tolerances are wider than the values': d gram /
    d base is 0 up to the rounding of terms ~1e3 x the gradient, and d cross / d base sums
    c_n l_x terms that cancel, so both show the order of the sums (measured up to 6e-12 and
    2.3e-12 of the gradients' norms)."""
    model = _variant(lobes, amplitude, artifact_free)
    dirs = sobol_directions(3000, seed=5)
    dirs[:, 1] = np.abs(dirs[:, 1])
    c = np.random.default_rng(2).random(3000) * np.exp(30.0 * (dirs[:, 2] - 1.0))
    prepared = model.prepare_weighted(dirs, c)
    rng = np.random.default_rng(lobes)
    context = {"alpha": 0.2, "view": view_direction(0.6)}
    for x in _random_in_bounds(model, rng, count=20, **context):
        cross, gram, dcross, dgram = model.cross_and_gram_grad(x, prepared)
        ref_cross, ref_gram, ref_dcross, ref_dgram = SGMixture.cross_and_gram_grad(
            model, x, prepared
        )
        assert cross == pytest.approx(ref_cross, rel=1e-12)
        assert gram == pytest.approx(ref_gram, rel=1e-13)
        assert np.max(np.abs(dcross - ref_dcross)) <= 1e-11 * np.max(np.abs(ref_dcross))
        assert np.max(np.abs(dgram - ref_dgram)) <= 2e-11 * np.max(np.abs(ref_dgram))
        # every cross/Gram entry point is the one compiled call: equal to the last bit
        assert model.cross_and_gram(x, prepared) == (cross, gram)
        assert model.weighted_sum_grad(x, prepared)[0] == cross
        np.testing.assert_array_equal(model.integral_squared_grad(x), dgram)


@pytest.mark.parametrize("lobes", [1, 2, 3, 5])
@pytest.mark.parametrize("amplitude", ["equal-energy", "free"])
@pytest.mark.parametrize("artifact_free", [False, True])
def test_compiled_lobe_jacobian_matches_central_differences(lobes, amplitude, artifact_free):
    model = _variant(lobes, amplitude, artifact_free)
    rng = np.random.default_rng(10 + lobes)
    for x in _random_in_bounds(model, rng, count=5, alpha=0.3, view=view_direction(0.5)):
        x = np.clip(x, 1e-3, None)  # central differences stay inside the domain
        _, jac = model.lobes_jacobian(x)
        for j in range(x.size):
            h = 1e-6 * max(abs(x[j]), 1.0)
            up, down = x.copy(), x.copy()
            up[j] += h
            down[j] -= h
            plus, minus = model.lobes(up), model.lobes(down)
            for got, a, b in zip(jac, plus, minus, strict=True):
                fd = (a - b) / (2.0 * h)
                np.testing.assert_allclose(
                    got[..., j], fd, rtol=1e-6, atol=1e-7 * np.abs(fd).max() + 1e-12
                )


def test_sharp_lobes_cross_term_is_smooth_in_the_parameters():
    """At the alpha floor the lobes' sharpness reaches ~1e8: the exponents lambda (mu . l - 1) as
    a dot product carried a rounding error of ~lambda eps (1e-8) that moved with the parameters,
    so the cross term jumped by ~1e-7 relative between parameter values 1e-9 apart (and
    L-BFGS-B's line searches crawled). From the half squared distance it is smooth: its second
    differences over such steps are at the rounding floor of the sum."""
    model = CombinedMultiLobe(4, amplitude="free")
    rng = np.random.default_rng(3)
    axis = np.array([-np.sin(0.3), 0.0, np.cos(0.3)])
    dirs = axis + 2e-4 * rng.normal(size=(4000, 3))  # a near-mirror lobe's directions
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    prepared = model.prepare_weighted(dirs, rng.random(4000))
    x = np.array([0.3, 2e-5, 6e7, 1.0, 2.0])  # base, spread, sharpness, peak, width
    for index, step in ((2, 6e7 * 1e-9), (0, 1e-12), (1, 1e-12)):
        values = []
        for k in range(-4, 5):
            xk = x.copy()
            xk[index] += k * step
            values.append(model.weighted_sum(xk, prepared))
        values = np.array(values)
        second = np.abs(values[2:] - 2.0 * values[1:-1] + values[:-2])
        assert np.max(second) <= 1e-13 * np.max(np.abs(values)), (index, second / values[1:-1])
