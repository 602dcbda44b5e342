"""The polish of a coarse minimum in its Newton frame (fitting/polish.py)."""

from __future__ import annotations

import numpy as np
import pytest

from approxlab.errors import ApproxlabError
from approxlab.fitting.objectives import Objective
from approxlab.fitting.parameters import Parameters
from approxlab.fitting.polish import FrameObjective, LeftBox, frame_polish, newton_frame
from approxlab.fitting.starts import Start, fit_from_starts
from tests._fitting_models import _one_blas_thread

__all__ = ["_one_blas_thread"]  # the autouse fixture


def _ill_conditioned(seed: int, condition: float = 1e6, n: int = 5) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return q @ np.diag(np.geomspace(1.0, condition, n)) @ q.T


class _Valley(Objective):
    """1/2 (z - c)^T A (z - c) + k sum (z - c)^4: a badly conditioned bowl, not a quadratic."""

    has_gradient = True

    def __init__(self, a: np.ndarray, centre: np.ndarray, quartic: float = 0.05) -> None:
        self.a, self.centre, self.quartic, self.calls = a, centre, quartic, 0

    def value_and_grad(self, z):
        self.calls += 1
        d = np.asarray(z, dtype=np.float64) - self.centre
        value = 0.5 * d @ self.a @ d + self.quartic * np.sum(d**4)
        return float(value), self.a @ d + 4.0 * self.quartic * d**3

    def value(self, z):
        return self.value_and_grad(z)[0]


def _pair(seed: int, shift: float = 1e-3, centre=None):
    """A full objective and a coarse estimate of it: the centre moved, and A perturbed by ~5 %
    in its own metric (A^1/2 (I + E) A^1/2, E symmetric: what a subset of a point set does to
    the Hessian of an integral, every eigenvalue off by a few per cent)."""
    rng = np.random.default_rng(seed + 100)
    a = _ill_conditioned(seed)
    lam, q = np.linalg.eigh(a)
    root = q @ np.diag(np.sqrt(lam)) @ q.T
    e = 0.05 * rng.normal(size=a.shape)
    coarse_a = root @ (np.eye(a.shape[0]) + (e + e.T) / 2.0) @ root
    centre = np.full(a.shape[0], 0.5) if centre is None else np.asarray(centre, dtype=np.float64)
    coarse_centre = centre + shift * rng.normal(size=centre.size)
    return _Valley(a, centre), _Valley(coarse_a, coarse_centre)


BOX = [(-2.0, 2.0)] * 5


def _params(x, box=BOX) -> Parameters:
    return Parameters.from_values([f"p{i}" for i in range(len(box))], x, box)


def test_the_newton_step_has_unit_length_in_the_frame():
    a = _ill_conditioned(1)
    target, z = np.array([0.3, -0.2, 0.1, 0.4, 0.0]), np.zeros(5)
    g = a @ (z - target)
    m = newton_frame(a, g)
    # In u the Hessian is sigma^2 I, and the steepest-descent step of unit length lands on the
    # quadratic's minimum: exactly L-BFGS-B's first step without bounds.
    sigma = np.linalg.norm(np.linalg.solve(np.linalg.cholesky(a), g))
    np.testing.assert_allclose(m.T @ a @ m, sigma**2 * np.eye(5), atol=1e-9 * sigma**2)
    g_u = m.T @ g
    np.testing.assert_allclose(z + m @ (-g_u / np.linalg.norm(g_u)), target, atol=1e-12)
    # unusable Hessians give no frame
    assert newton_frame(np.full((2, 2), np.nan), np.ones(2)) is None
    assert newton_frame(np.eye(2), np.zeros(2)) is None


def test_flat_and_negative_curvature_get_a_long_finite_step():
    m = newton_frame(np.diag([1.0, 0.0, -1e-3]), np.array([1.0, 1e-9, 1e-3]))
    assert np.all(np.isfinite(m))
    # |lambda| is used, floored at 1e-8 of the largest: the flat direction's column is 1e4 x
    # the stiff one's, the negative one's sqrt(1e3) x
    lengths = np.sort(np.linalg.norm(m, axis=0))
    np.testing.assert_allclose(lengths / lengths[0], [1.0, 1e3**0.5, 1e4], rtol=1e-12)


def test_frame_objective_maps_counts_and_stops_at_the_box():
    full, _ = _pair(2)
    origin = np.full(5, 0.1)
    at_origin = full.value_and_grad(origin)
    full.calls = 0
    matrix = 0.5 * np.eye(5)
    lower, upper = np.full(5, -1.0), np.full(5, 1.0)
    frame = FrameObjective(full, origin, matrix, lower, upper, at_origin=at_origin)
    value, grad = frame.value_and_grad(np.zeros(5))  # answered from at_origin, not evaluated
    assert (value, full.calls, frame.evaluations) == (at_origin[0], 0, 0)
    np.testing.assert_array_equal(grad, matrix.T @ at_origin[1])
    u = np.array([0.2, 0.0, 0.0, 0.0, -0.4])
    value, grad = frame.value_and_grad(u)
    expected = full.value_and_grad(origin + matrix @ u)
    assert value == expected[0] and frame.evaluations == 1
    np.testing.assert_allclose(grad, matrix.T @ expected[1], rtol=1e-15)
    frame.value(np.zeros(5))  # the second visit of u = 0 is a real evaluation
    assert frame.evaluations == 2
    with pytest.raises(LeftBox):
        frame.value(np.array([2.0, 0, 0, 0, 0]))  # z_0 = 1.1 > 1


def _fit(full, coarse, x0, polish, box=BOX):
    starts = [Start("guess", np.asarray(x0, dtype=np.float64))]
    opts = {"ftol": 1e-14, "gtol": 1e-11}
    return fit_from_starts(
        full, _params(x0, box), starts, "lbfgsb", options=opts, coarse=coarse, polish=polish
    )[0]


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_frame_polish_reaches_the_minimum_with_fewer_full_evaluations(seed):
    calls = {}
    results = {}
    for polish in ("plain", "frame"):
        full, coarse = _pair(seed)
        results[polish] = _fit(full, coarse, np.zeros(5), polish)
        calls[polish] = full.calls
    # Both end at the full objective's minimum (the centre), to its conditioning's precision.
    for r in results.values():
        np.testing.assert_allclose(r.x, np.full(5, 0.5), atol=1e-5)
        assert r.fun < 1e-12
    assert calls["frame"] <= calls["plain"] / 2


def _with_uncoupled_first(v: _Valley) -> _Valley:
    a = v.a.copy()
    a[0, 1:] = a[1:, 0] = 0.0
    return _Valley(a, v.centre, v.quartic)


def test_a_bound_active_at_the_coarse_minimum_stays_fixed():
    # p0 is uncoupled and its centre (5) lies beyond its upper bound (0.3) for both objectives:
    # it sits on the bound, fixed there, while the frame polishes the other four.
    centre = np.array([5.0, 0.1, -0.2, 0.3, 0.0])
    box = [(-2.0, 0.3), *BOX[1:]]
    out = {}
    for polish in ("plain", "frame"):
        full, coarse = (_with_uncoupled_first(v) for v in _pair(6, centre=centre))
        out[polish] = _fit(full, coarse, np.zeros(5), polish, box), full.calls
    (plain, plain_calls), (framed, framed_calls) = out["plain"], out["frame"]
    assert plain.x[0] == framed.x[0] == 0.3
    np.testing.assert_allclose(framed.x, plain.x, atol=1e-6)
    assert framed.fun == pytest.approx(plain.fun, rel=1e-9)
    assert framed_calls < plain_calls


def test_a_polish_that_leaves_the_box_is_finished_plainly():
    # The coarse centre is inside the box, the full one beyond p0's upper bound: the frame
    # polish steps outside, and the plain polish takes over from the best point it reached.
    full = _Valley(_ill_conditioned(7), np.array([0.35, 0.1, -0.2, 0.3, 0.0]))
    coarse = _Valley(full.a, np.array([0.25, 0.1, -0.2, 0.3, 0.0]))
    box = [(-2.0, 0.3), *BOX[1:]]
    start = np.zeros(5)
    framed = _fit(full, coarse, start, "frame", box)
    plain = _fit(
        _Valley(full.a, full.centre), _Valley(coarse.a, coarse.centre), start, "plain", box
    )
    assert framed.x[0] == 0.3
    np.testing.assert_allclose(framed.x, plain.x, atol=1e-6)
    assert framed.fun == pytest.approx(plain.fun, rel=1e-9)


def test_every_evaluation_is_counted():
    full, coarse = _pair(8)
    starts = [Start("guess", np.zeros(5))]
    best, _ = fit_from_starts(full, _params(np.zeros(5)), starts, "lbfgsb", coarse=coarse)
    assert best.nfev == full.calls + coarse.calls


def test_frame_polish_of_a_direct_call():
    full, coarse = _pair(9)
    z = np.full(5, 0.49)
    at_z = full.value_and_grad(z)
    full.calls = coarse.calls = 0

    def run(target, start):
        from approxlab.fitting.optimizers import minimize

        return minimize(target, start, "lbfgsb", options={"ftol": 1e-14, "gtol": 1e-11})

    result = frame_polish(full, coarse, z, at_z, _params(z), run)
    np.testing.assert_allclose(result.x, np.full(5, 0.5), atol=1e-5)
    assert result.nfev == full.calls + coarse.calls
    assert coarse.calls == 6  # the coarse gradient at z and one per free parameter
    np.testing.assert_array_equal(result.x_start, z)


def test_polish_choices_are_checked():
    full, coarse = _pair(10)
    with pytest.raises(ApproxlabError, match=r"'polish'.*'newton'"):
        fit_from_starts(
            full, _params(np.zeros(5)), [Start("guess", np.zeros(5))], "lbfgsb",
            coarse=coarse, polish="newton",
        )  # fmt: skip


@pytest.mark.parametrize("amplitude", ["free", "equal-energy"])
def test_lobe_cells_polished_in_the_frame_match_the_plain_polish(amplitude):
    from approxlab.fitting.problem import LobeFitProblem
    from approxlab.models import CombinedMultiLobe

    def problem(polish):
        return LobeFitProblem(
            CombinedMultiLobe(4, amplitude=amplitude), samples=8192, norm="relative-l2",
            options={"ftol": 1e-10, "gtol": 1e-8}, coarse_samples=1024, polish=polish,
        )  # fmt: skip

    cells = [(0.3, 0.4), (0.5, 0.9), (0.8, 0.2)]
    fits = {
        p: [problem(p).fit_cell({"roughness": r, "cos_theta": mu}, None, 7) for r, mu in cells]
        for p in ("plain", "frame")
    }
    for plain, framed in zip(fits["plain"], fits["frame"], strict=True):
        # the same minimum: the errors agree far below the point set's own noise (~1e-3)
        assert framed.error == pytest.approx(plain.error, rel=1e-5)
    assert sum(f.nfev for f in fits["frame"]) < sum(f.nfev for f in fits["plain"])
    with pytest.raises(ApproxlabError, match="'polish'"):
        problem("fast")


@pytest.mark.parametrize("method", ["nelder-mead", "differential-evolution"])
def test_methods_without_a_gradient_or_with_a_box_polish_plainly(method, monkeypatch):
    # Nelder-Mead would start its simplex at 0.00025 around u = 0, far below the unit Newton
    # step; a global method needs the box, which the frame does not have: both polish in z.
    frames = []
    original = FrameObjective.__post_init__

    def spy(self):
        frames.append(self)
        original(self)

    monkeypatch.setattr(FrameObjective, "__post_init__", spy)
    full, coarse = _pair(11)
    starts = [Start("guess", np.zeros(5))]
    fit_from_starts(full, _params(np.zeros(5)), starts, method, coarse=coarse, max_nfev=300)
    assert frames == []
    fit_from_starts(full, _params(np.zeros(5)), starts, "lbfgsb", coarse=coarse, max_nfev=300)
    assert len(frames) == 1  # the spy sees the frame where there is one
