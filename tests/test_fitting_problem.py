"""Cell problems: LobeFitProblem against the real GGX reference and lobe models, its reported
error against an independent quadrature, constraints, determinism, pickling, a real sweep."""

from __future__ import annotations

import functools
import pickle

import numpy as np
import pytest
from scipy.optimize import minimize as scipy_minimize

from approxlab.domain import Axis, Domain
from approxlab.errors import ApproxlabError
from approxlab.fitting.executors import LocalExecutor
from approxlab.fitting.objectives import LobeObjective, PointSet
from approxlab.fitting.optimizers import method_info, method_names, minimize
from approxlab.fitting.parameters import Parameters
from approxlab.fitting.problem import CurveFitProblem, GGXLobe, LobeFitProblem
from approxlab.fitting.result import STATUS_CONVERGED, STATUS_FAILED
from approxlab.fitting.starts import StartPlan
from approxlab.fitting.sweep import cell_seed, sweep
from approxlab.models.sg import SphericalGaussian
from approxlab.provenance import canonical_json
from approxlab.references.sampling import UniformSphere
from tests._fitting_models import DECAY_X, SGSum, _one_blas_thread, decay, decay_jac
from tests._quadrature import ggx_lobe, sphere_rule

__all__ = ["_one_blas_thread"]  # the autouse fixture

CELL = {"roughness": 0.5, "cos_theta": 0.7}


@functools.cache
def fitted(model_key: str, method: str = "lbfgsb", seed: int = 0, **kw):
    model = {"sg": SphericalGaussian(), "sgsum1": SGSum(1), "sgsum2": SGSum(2)}[model_key]
    problem = LobeFitProblem(model, samples=1024, method=method, **kw)
    return problem, problem.fit_cell(CELL, None, seed)


def independent_relative_l2(model, x) -> float:
    """sqrt(int (f-g)^2 / int f^2) by a deterministic product rule (Gauss-Legendre in cos theta,
    split at the horizon, times 512 uniform phi), with the GGX lobe written in the tests: it
    shares no code with the point sets. Converged: 256 and 512 nodes agree to 1e-14."""
    dirs, w = sphere_rule(256, 512)
    f = ggx_lobe(CELL["cos_theta"], CELL["roughness"] ** 2, dirs)
    d = model.eval(x, dirs) - f
    return float(np.sqrt((w @ d**2) / (w @ f**2)))


def test_reported_error_matches_an_independent_quadrature():
    problem, result = fitted("sg")
    assert result.success and result.start == "guess" and result.method == "lbfgsb"
    # The reported value is a 1024-point estimate at the fit's own optimum, which adapts to its
    # point set and so reads low: measured 0.29 % below the quadrature (0.19373 vs 0.19429).
    truth = independent_relative_l2(problem.model, result.x)
    assert truth * 0.99 < result.error <= truth
    assert 0.05 < result.error < 0.5  # one SG cannot match a GGX lobe at r = 0.5


def test_engine_agrees_with_the_independent_model_and_more_lobes_fit_better():
    _, h4 = fitted("sg")  # approxlab.models' SphericalGaussian
    _, own = fitted("sgsum1")  # the tests' own SG: same family, other parameterization
    assert own.error == pytest.approx(h4.error, rel=1e-3)
    _, two = fitted("sgsum2")
    assert two.error < 0.8 * h4.error


def test_closed_form_and_pure_mc_objectives_reach_the_same_fit():
    _, closed = fitted("sg")  # closed-form L2 (the default for a model with integral_squared)
    _, mc = fitted("sg", method="trf", closed_form=False)  # residual form, least squares
    assert mc.error == pytest.approx(closed.error, rel=1e-2)


def test_albedo_constraint_by_elimination_and_natively():
    model = SphericalGaussian()
    for method, solve_for in (("lbfgsb", "amplitude"), ("slsqp", None)):
        problem = LobeFitProblem(
            model, samples=1024, method=method, albedo_constraint=True, solve_for=solve_for
        )
        result = problem.fit_cell(CELL, None, 0)
        albedo = problem.point_set(CELL, 0).f1
        assert model.integral(result.x) == pytest.approx(albedo, rel=1e-8)
        # Constrained: no better than the free fit (which has the same point set).
        assert result.error >= fitted("sg")[1].error - 1e-12


def test_fit_cell_is_deterministic_and_picklable():
    problem, first = fitted("sg")
    clone = pickle.loads(pickle.dumps(problem))
    again = clone.fit_cell(CELL, None, 0)
    np.testing.assert_array_equal(again.x, first.x)
    assert again.error == first.error
    other = clone.fit_cell(CELL, None, 1)  # another seed draws another point set
    assert other.error != first.error


def test_hint_adds_a_continuation_start_and_never_loses_to_the_cold_start():
    problem, cold = fitted("sg")
    hint = cold.x * np.array([1.0, 1.0, 0.5, 0.5])  # a poor neighbour solution
    warm = problem.fit_cell(CELL, hint, 0)
    assert warm.starts == ("guess", "continuation")
    assert warm.fun <= cold.fun
    assert warm.nfev > cold.nfev  # both starts were run


def test_scan_starts_and_labels():
    problem = LobeFitProblem(SGSum(1), samples=512, starts=StartPlan(scan=2, scan_candidates=16))
    result = problem.fit_cell(CELL, None, 0)
    assert result.starts == ("guess", "scan-1", "scan-2")
    assert result.start in result.starts


def test_model_resampling_scheme_fits_like_the_fixed_point_set():
    # The LTC paper's MIS: part of the points follow the model being fitted (fixed u); no
    # analytic gradient, so a derivative-free method.
    _, fixed = fitted("sgsum1", method="nelder-mead", closed_form=False)
    problem = LobeFitProblem(
        SGSum(1), samples=768, method="nelder-mead", closed_form=False, resample_model=256
    )
    result = problem.fit_cell(CELL, None, 0)
    assert result.error == pytest.approx(fixed.error, rel=5e-2)


def test_config_is_json_and_errors_are_clear():
    problem, _ = fitted("sg")
    canonical_json(problem.config)
    with pytest.raises(ApproxlabError) as err:
        problem.fit_cell({"roughness": 0.5}, None, 0)
    assert str(err.value) == (
        "The 'coords' of LobeFitProblem need 'roughness' and 'cos_theta'; missing ['cos_theta']."
    )
    with pytest.raises(ApproxlabError, match="The 'method' parameter of minimize must be one of"):
        LobeFitProblem(SphericalGaussian(), method="newton")
    with pytest.raises(ApproxlabError, match="Unknown option 'gtoll' for method 'bfgs'"):
        LobeFitProblem(SphericalGaussian(), method="bfgs", options={"gtoll": 1e-3})


def test_lobe_problem_in_a_real_sweep():
    domain = Domain([Axis("roughness", 2, low=0.4, high=0.8), Axis("cos_theta", 2, low=0.5)])
    problem = LobeFitProblem(SphericalGaussian(), samples=512)
    table = sweep(
        problem, domain, seed=3, executor=LocalExecutor(workers=1), continuation="cos_theta"
    )
    assert set(SphericalGaussian().param_names) <= set(table.data_vars)
    assert np.all(np.isfinite(table["error"].values))
    # Rougher lobes are wider and less Gaussian-like near grazing; every error stays < 0.5.
    assert float(table["error"].max()) < 0.5
    # Every cell is at its minimum: converged, or (L-BFGS-B at ftol 1e-13) a line search that
    # failed at the rounding floor, where a tight Nelder-Mead polish from the table's x lowers
    # the objective by < 1e-10 relative (measured 6e-15 on the one such cell of this sweep).
    assert set(np.unique(table["status"].values)) <= {STATUS_CONVERGED, STATUS_FAILED}
    names = SphericalGaussian().param_names
    for index, coords in domain.cells():
        cell = table.isel(roughness=index[0], cos_theta=index[1])
        x = np.array([float(cell[n]) for n in names])
        objective = problem.objective(
            coords, cell_seed(3, int(np.ravel_multi_index(index, (2, 2))))
        )
        tight = {"xatol": 1e-12, "fatol": 1e-18, "maxiter": 4000}
        polish = scipy_minimize(objective.value, x, method="Nelder-Mead", options=tight)
        assert float(cell["fun"]) == pytest.approx(objective.value(x), rel=1e-12)
        assert objective.value(x) - polish.fun <= 1e-10 * objective.value(x)
    # The point set is y-mirrored (the default), so the best axis is exactly in-plane: the
    # objective is even in the elevation and its minimizer sits at 0 up to rounding.
    assert float(np.max(np.abs(table["elevation"].values))) < 1e-12


def decay_cell_data(coords, seed):
    truth = [1.0 + coords["a"], 1.3, 0.4]
    return DECAY_X, decay(DECAY_X, truth), None


def decay_guess(coords):
    return np.array([1.0, 1.0, 0.0])


def test_curve_fit_problem():
    problem = CurveFitProblem(
        decay, ("b0", "b1", "b2"), decay_cell_data, decay_guess, jac=decay_jac,
        bounds=[(0, 10), (0.01, 5), (-2, 2)],
    )  # fmt: skip
    problem = pickle.loads(pickle.dumps(problem))
    result = problem.fit_cell({"a": 0.5}, None, 0)
    np.testing.assert_allclose(result.x, [1.5, 1.3, 0.4], rtol=1e-8)
    assert result.error < 1e-8 and result.method == "trf"
    canonical_json(problem.config)


@functools.cache
def real_lobe_objective(least_squares: bool) -> tuple:
    lobe = GGXLobe(CELL["roughness"], CELL["cos_theta"])
    points = PointSet.importance(lobe, [(lobe, 1843), (UniformSphere(), 205)], seed=0)
    model = SphericalGaussian()
    ctx = {"view": lobe.view, "alpha": lobe.ggx.alpha, "albedo": points.f1}
    params = Parameters.from_values(
        model.param_names, model.guess(**ctx), model.default_bounds(**ctx)
    )
    return LobeObjective(model, points, closed_form=not least_squares), params


@functools.cache
def reference_fit_error() -> float:
    obj, params = real_lobe_objective(False)
    return obj.relative_l2(minimize(obj, params, "lbfgsb").x)


@pytest.mark.parametrize(
    "method", [m for m in method_names() if method_info(m).requires not in ("linear", "em_step")]
)
def test_every_method_reaches_the_same_fit_of_a_real_ggx_lobe(method):
    # The closed-form and residual objectives share their minimizer up to MC error (1e-3 band
    # measured at 2048 points); every method from the model's guess must find it.
    obj, params = real_lobe_objective(method_info(method).least_squares)
    r = minimize(obj, params, method, seed=0, max_nfev=3000)
    assert obj.relative_l2(r.x) == pytest.approx(reference_fit_error(), rel=1e-3)


class _UnclaimedInPlaneSG(SphericalGaussian):
    """The in-plane SG without its plane_symmetric claim: fitted on the full mirrored set."""

    @property
    def plane_symmetric(self) -> bool:
        return False


def test_mirrored_point_set_and_the_folded_fit_match_the_full_one():
    problem = LobeFitProblem(SphericalGaussian(in_plane=True), samples=2048, norm="relative-l2")
    points = problem.point_set(CELL, 5)
    h = points.size // 2
    assert points.mirrored and points.size == 2048 and problem.uniform_count() == 204
    # The copies' f and w are the lobe's and the pdfs' own values at the mirror images (the
    # view is in the xz plane): to 1e-13 relative (a few ulp through D, G2 and the VNDF pdf).
    lobe = GGXLobe(CELL["roughness"], CELL["cos_theta"])
    np.testing.assert_array_equal(points.dirs[h:], points.dirs[:h] * [1.0, -1.0, 1.0])
    np.testing.assert_allclose(lobe(points.dirs[h:]), points.f[h:], rtol=1e-13, atol=0)
    by_hand = 1.0 / (1844 * lobe.pdf(points.dirs[h:]) + 204 / (4 * np.pi))
    np.testing.assert_allclose(points.weights[h:], by_hand, rtol=1e-13)
    assert problem.objective(CELL, 5).folded
    full = LobeFitProblem(_UnclaimedInPlaneSG(in_plane=True), samples=2048, norm="relative-l2")
    assert not full.objective(CELL, 5).folded
    a, b = problem.fit_cell(CELL, None, 5), full.fit_cell(CELL, None, 5)
    # The same objective up to summation order (~1e-15): both L-BFGS-B runs end at the same
    # minimum, to the optimizer's tolerance (ftol 1e-13 on a value ~0.05: x to ~1e-6).
    assert a.fun == pytest.approx(b.fun, rel=1e-9)
    assert a.error == pytest.approx(b.error, rel=1e-6)
    np.testing.assert_allclose(a.x, b.x, rtol=1e-5)


def test_mirror_option():
    assert LobeFitProblem(SphericalGaussian(), samples=1000).uniform_count() == 100
    assert LobeFitProblem(SphericalGaussian(), samples=32768).uniform_count() == 3276  # even
    plain = LobeFitProblem(SphericalGaussian(), samples=1001, mirror=False)
    assert plain.uniform_count() == 100 and not plain.point_set(CELL, 0).mirrored
    assert plain.config["mirror"] is False
    assert LobeFitProblem(SphericalGaussian()).config["mirror"] is True
    with pytest.raises(ApproxlabError, match="'samples' parameter of LobeFitProblem must be even"):
        LobeFitProblem(SphericalGaussian(), samples=1001)
    with pytest.raises(ApproxlabError, match="'mirror' parameter of LobeFitProblem must be True"):
        LobeFitProblem(SphericalGaussian(), mirror="yes")


def test_coarse_cold_start_on_a_subset_reaches_the_full_fit():
    kw = {"samples": 2048, "norm": "relative-l2", "starts": StartPlan(guess=True)}
    full = LobeFitProblem(SphericalGaussian(in_plane=True), **kw)
    coarse = LobeFitProblem(SphericalGaussian(in_plane=True), coarse_samples=256, **kw)
    assert coarse.config["coarse_samples"] == 256
    # The coarse set is a subset of the cell's set: the same seed gives Sobol prefixes.
    small, big = coarse.point_set(CELL, 5, samples=256), coarse.point_set(CELL, 5)
    rows = {tuple(d) for d in big.dirs}
    assert all(tuple(d) in rows for d in small.dirs)
    # Without a hint the guess is refined on the subset, then polished on the full set: the
    # same minimum as the full-set fit (ftol 1e-13 on a value ~0.05: 1e-9 relative).
    a, b = coarse.fit_cell(CELL, None, 5), full.fit_cell(CELL, None, 5)
    assert a.fun == pytest.approx(b.fun, rel=1e-9)
    np.testing.assert_allclose(a.x, b.x, rtol=1e-5)
    # With a hint at the minimum both starts are refined on the subset (to the same coarse
    # minimum here), valued on the full set, and one is polished: the same minimum again.
    hinted = coarse.fit_cell(CELL, b.x, 5)
    assert hinted.starts == ("guess", "continuation")
    assert hinted.fun == pytest.approx(b.fun, rel=1e-9)
    np.testing.assert_allclose(hinted.x, b.x, rtol=1e-5)


def test_coarse_samples_errors():
    rule = r"'coarse_samples' parameter of LobeFitProblem must be 0 \(off\) or an even integer in"
    with pytest.raises(ApproxlabError, match=rule + r" \[16, samples = 1024\).*got 1024"):
        LobeFitProblem(SphericalGaussian(), samples=1024, coarse_samples=1024)
    with pytest.raises(ApproxlabError, match=rule + r".*mirrored\); got 255"):
        LobeFitProblem(SphericalGaussian(), samples=1024, coarse_samples=255)
    # Without mirror images an odd subset is fine, and the message says "an integer".
    odd = LobeFitProblem(SphericalGaussian(), samples=1023, mirror=False, coarse_samples=255)
    assert odd.coarse_samples == 255
    with pytest.raises(
        ApproxlabError, match=r"must be 0 \(off\) or an integer in \[16, samples = 1023\); got 8"
    ):
        LobeFitProblem(SphericalGaussian(), samples=1023, mirror=False, coarse_samples=8)


def test_the_chi2_floor_reaches_the_objective_and_keys_the_config():
    from approxlab.fitting.config import build_job, validate_config
    from approxlab.models.hybrid import HybridLobes

    cell = {"roughness": 0.5, "cos_theta": 0.4}
    model = HybridLobes(1, amplitude="equal-energy")
    chi2 = LobeFitProblem(model, norm="relative-chi2", chi2_floor=0.05, samples=64)
    assert chi2.objective(cell, 0).chi2_floor == 0.05 and chi2.config["chi2_floor"] == 0.05
    default = LobeFitProblem(model, norm="relative-chi2", samples=64)
    assert default.objective(cell, 0).chi2_floor == 1e-2
    # other norms have no floor: their config (and every table's hash) is as it was
    assert "chi2_floor" not in LobeFitProblem(model, norm="relative-l2", samples=64).config
    with pytest.raises(ApproxlabError, match="applies to the 'relative-chi2' norm only"):
        LobeFitProblem(model, norm="relative-l2", chi2_floor=0.05, samples=64)
    config = {
        "domain": {"roughness": {"size": 2}, "cos_theta": {"size": 2}},
        "model": {"name": "hybrid", "lobes": 1, "amplitude": "equal-energy"},
        "objective": {"norm": "relative-chi2", "chi2_floor": 0.2, "samples": 64},
    }
    job = build_job(validate_config(config))
    assert job.problem.norm == "relative-chi2" and job.problem.chi2_floor == 0.2
