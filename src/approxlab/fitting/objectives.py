"""Objectives over a model's full parameter vector: Monte Carlo error integrals on the sphere and
residuals of curve fits.

Every objective has ``value(x) -> float``; the optional parts are announced by flags that the
optimizers read: ``has_gradient`` (``value_and_grad``), ``has_residuals`` (``residuals``, with
``value(x) == sum(residuals(x)**2)``), ``has_residual_jacobian`` (``residuals_and_jacobian``),
``linear`` (residuals affine in x) and ``has_em_step`` (``em_step``, see ``fitting.mixture``).

Sphere integrals use a fixed :class:`PointSet` per cell: directions l_i drawn once from one or
several sampling strategies (the reference's own sampler, a uniform "defensive" sampler, the model
at a fixed parameter vector, ...) and combined with the multi-sample balance heuristic,

    int h  ~=  sum_i h(l_i) w_i,     w_i = 1 / sum_j n_j p_j(l_i),

which is unbiased for any h whose support is covered by some p_j. The reference values f_i and the
weights w_i are computed once, so an evaluation touches only the model, and the objective is a
deterministic, smooth function of x (bit-identical for the same point set).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..errors import ApproxlabError, check_choice, check_positive_int
from ..sphere import sobol_points

NORMS = ("l1", "l2", "l3", "relative-l2", "relative-chi2")
#: The floor of the relative chi-square's denominator, as a fraction of the cell's largest f:
#: where f is above it, an error counts relative to f (see :class:`LobeObjective`).
CHI2_FLOOR = 1e-2


def check_chi2_floor(norm: str, chi2_floor: float | None) -> float | None:
    """The relative chi-square's floor (default :data:`CHI2_FLOOR`); refused with another norm,
    which has none."""
    if chi2_floor is None:
        return CHI2_FLOOR if norm == "relative-chi2" else None
    if norm != "relative-chi2":
        raise ApproxlabError(
            f"The 'chi2_floor' parameter applies to the 'relative-chi2' norm only; got it "
            f"({chi2_floor!r}) with norm={norm!r}."
        )
    if isinstance(chi2_floor, bool) or not isinstance(chi2_floor, int | float):
        raise ApproxlabError(f"The 'chi2_floor' parameter must be a number; got {chi2_floor!r}.")
    if not 0.0 < float(chi2_floor) <= 1.0:
        raise ApproxlabError(
            f"The 'chi2_floor' parameter must be in (0, 1] (a fraction of the cell's largest "
            f"lobe value); got {chi2_floor!r}."
        )
    return float(chi2_floor)


class Sampler(Protocol):
    """Anything that maps u in [0,1)^2 to directions and knows its solid-angle pdf."""

    def sample(self, u: np.ndarray) -> np.ndarray: ...

    def pdf(self, dirs: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True, eq=False)
class ModelSampler:
    """A model's own sampler at a fixed parameter vector, as a :class:`Sampler`."""

    model: Any
    params: np.ndarray

    def sample(self, u: np.ndarray) -> np.ndarray:
        return self.model.sample(self.params, u)

    def pdf(self, dirs: np.ndarray) -> np.ndarray:
        return self.model.pdf(self.params, dirs)


def _stream_seeds(seed: int, count: int) -> list[int]:
    """Independent integer seeds, one per sampling strategy."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(count)]


def _balance_weights(dirs: np.ndarray, strategies: Sequence[tuple[Sampler, int]], extra=None):
    """w = 1 / sum_j n_j p_j(l); ``extra`` adds n p(l) values of one more strategy."""
    return _balance_from_pdfs(_strategy_pdfs(dirs, strategies), [n for _, n in strategies], extra)


def _strategy_pdfs(dirs: np.ndarray, strategies: Sequence[tuple[Sampler, int]]) -> np.ndarray:
    """Each strategy's pdf at ``dirs``, (S, N)."""
    return np.array([np.asarray(sampler.pdf(dirs), dtype=np.float64) for sampler, _ in strategies])


def _balance_from_pdfs(pdfs: Sequence[np.ndarray], counts: Sequence[int], extra=None):
    """The balance weights from each strategy's pdf values and point count."""
    denom = np.zeros(pdfs[0].shape[0])
    for pdf, count in zip(pdfs, counts, strict=True):
        denom += count * pdf
    if extra is not None:
        denom += extra
    return np.divide(1.0, denom, out=np.zeros_like(denom), where=denom > 0)


#: y -> -y: the mirror in the plane of incidence (xz) of the shading frame.
MIRROR_Y = np.array([1.0, -1.0, 1.0])


@dataclass(frozen=True, eq=False)
class PointSet:
    """A fixed quadrature on the sphere: directions, reference values f and weights w.

    ``f2`` = sum w f^2 estimates int f^2 and ``f1`` = sum w f estimates int f. The reference and
    the strategies are kept so that model re-sampling (see :class:`LobeObjective`) can extend it.

    ``mirrored``: the set is exactly symmetric under y -> -y, laid out as a first half and its
    mirror images ``dirs[h + i] = dirs[i] * (1, -1, 1)`` with the same f and w (h = size / 2).
    :meth:`folded` is then the first half with doubled weights: for any g with g(l) = g(mirror l)
    it gives sum_i w_i h(f_i, g(l_i)) over the full set exactly (up to summation order).
    """

    dirs: np.ndarray
    f: np.ndarray
    weights: np.ndarray
    reference: Callable[[np.ndarray], np.ndarray]
    strategies: tuple[tuple[Sampler, int], ...]
    seed: int
    mirrored: bool = False
    #: each strategy's pdf at the drawn points (the first half of a mirrored set), (S, n), as
    #: drawn by :meth:`importance`; what :meth:`prefix` re-weights with.
    pdfs: np.ndarray | None = None

    @classmethod
    def importance(
        cls,
        reference: Callable[[np.ndarray], np.ndarray],
        strategies: Sequence[tuple[Sampler, int]],
        *,
        seed: int = 0,
        mirror: bool = False,
    ) -> PointSet:
        """Draw ``n_j`` scrambled-Sobol points from each strategy and weight them by the balance
        heuristic. ``reference(dirs) -> f`` is evaluated here, once.

        ``mirror=True`` (the caller's promise: the reference and every strategy's pdf are
        invariant under y -> -y, e.g. a lobe whose view lies in the xz plane) draws n_j / 2 points
        per strategy and adds their mirror images, an antithetic set of the same size. Each
        mirrored point is distributed like its strategy (the pdf is symmetric), so the balance
        weights 1 / sum_j n_j p_j(l) with the full counts n_j keep the estimator unbiased; f and
        w of a mirror image are those of its original (equal by the symmetry), so the reference
        and the pdfs run on half the points and the set is symmetric bit for bit.
        """
        if not strategies:
            raise ApproxlabError("The 'strategies' parameter of PointSet must not be empty.")
        for _, count in strategies:
            check_positive_int("count", count, owner="PointSet strategy")
            if mirror and count % 2:
                raise ApproxlabError(
                    f"The 'count' of a PointSet strategy must be even with mirror=True "
                    f"(half the points and their mirror images); got {count}."
                )
        drawn = [count // 2 if mirror else count for _, count in strategies]
        parts = [
            np.asarray(sampler.sample(sobol_points(n, 2, seed=s)), dtype=np.float64)
            for (sampler, _), n, s in zip(
                strategies, drawn, _stream_seeds(seed, len(strategies)), strict=True
            )
        ]
        dirs = np.concatenate(parts, axis=0)
        f = np.asarray(reference(dirs), dtype=np.float64)
        if not np.all(np.isfinite(f)):
            raise ApproxlabError("The reference returned non-finite values on the point set.")
        pdfs = _strategy_pdfs(dirs, strategies)
        return cls._assemble(dirs, f, pdfs, reference, tuple(strategies), seed, bool(mirror))

    @classmethod
    def _assemble(cls, dirs, f, pdfs, reference, strategies, seed, mirror) -> PointSet:
        """The set from its drawn points: balance weights, then the mirror images if mirrored."""
        weights = _balance_from_pdfs(pdfs, [count for _, count in strategies])
        if mirror:
            dirs = np.concatenate([dirs, dirs * MIRROR_Y], axis=0)
            f, weights = np.concatenate([f, f]), np.concatenate([weights, weights])
        return cls(dirs, f, weights, reference, strategies, seed, mirrored=mirror, pdfs=pdfs)

    def prefix(self, counts: Sequence[int]) -> PointSet:
        """The set :meth:`importance` would draw with the same seed and ``counts[j]`` points
        from strategy j (at most its count here, even when mirrored), without drawing: each
        strategy's scrambled Sobol points are a prefix of one sequence per seed
        (``sphere.sobol_points``), so the smaller set is the first points of each strategy's
        block here, f as stored, and balance weights of the smaller counts from the stored pdfs
        (tests/test_fitting_objectives.py checks it against a fresh draw)."""
        if self.pdfs is None:
            raise ApproxlabError("PointSet.prefix needs a set drawn by PointSet.importance.")
        counts = [int(c) for c in counts]
        full = [count for _, count in self.strategies]
        if len(counts) != len(full) or not all(
            0 < c <= n and not (self.mirrored and c % 2) for c, n in zip(counts, full, strict=True)
        ):
            raise ApproxlabError(
                f"The 'counts' of PointSet.prefix must give each strategy between 1 and its "
                f"count {full}{' (even: the set is mirrored)' if self.mirrored else ''}; "
                f"got {counts}."
            )
        half = 2 if self.mirrored else 1
        starts = np.cumsum([0] + [n // half for n in full[:-1]])
        index = np.concatenate(
            [np.arange(s, s + c // half) for s, c in zip(starts, counts, strict=True)]
        )
        strategies = tuple(
            (sampler, c) for (sampler, _), c in zip(self.strategies, counts, strict=True)
        )
        return self._assemble(
            self.dirs[index], self.f[index], self.pdfs[:, index], self.reference, strategies,
            self.seed, self.mirrored,
        )  # fmt: skip

    @property
    def size(self) -> int:
        return int(self.f.size)

    @property
    def f1(self) -> float:
        return float(self.weights @ self.f)

    @property
    def f2(self) -> float:
        return float(self.weights @ (self.f * self.f))

    def folded(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(dirs, f, weights) of the first half with doubled weights (``mirrored`` sets only):
        the quadrature for integrands that are invariant under y -> -y, at half the cost."""
        if not self.mirrored:
            raise ApproxlabError("PointSet.folded needs a mirrored point set (mirror=True).")
        h = self.size // 2
        return self.dirs[:h], self.f[:h], 2.0 * self.weights[:h]


class Objective:
    """Base class: subclasses implement ``value`` and whichever optional parts they support."""

    has_gradient = False
    has_residuals = False
    has_residual_jacobian = False
    has_em_step = False
    linear = False

    def value(self, x: np.ndarray) -> float:
        raise NotImplementedError

    def __call__(self, x: np.ndarray) -> float:
        return self.value(x)

    def value_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        raise NotImplementedError(f"{type(self).__name__} has no analytic gradient")

    def residuals(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError(f"{type(self).__name__} has no residual form")

    def residuals_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError(f"{type(self).__name__} has no residual Jacobian")

    def em_step(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError(f"{type(self).__name__} has no EM step")


class LobeObjective(Objective):
    """Monte Carlo error integral between ``model`` and the reference of ``points``.

    norms (d = g - f, all integrals over the sphere):
      'l1' int |d|,  'l2' int d^2,  'l3' int |d|^3,  'relative-l2' int d^2 / int f^2,
      'relative-chi2' int d^2 / (f + c) / int f^2 / (f + c), c = chi2_floor max f
      (``chi2_floor`` default CHI2_FLOOR = 0.01).
    The reported relative L2 error of a fit is sqrt(relative-l2).

    Why the chi-square: an image's error from a small bright source at l is its power times
    d(l), and a perceptual metric sees that relative to the image there, i.e. to f(l). L2 weighs
    d^2 alike everywhere, so it spends a model's freedom near the peak and leaves the tails (where
    f is 1 % of its peak and a sun off the mirror direction still dominates a pixel) to chance;
    dividing by f + c counts each point's error relative to its own f down to the floor c. It is
    pure Monte Carlo (no closed form, no model re-sampling).

    ``closed_form`` (L2 norms; default: when the model has ``integral_squared``) uses
    int d^2 = int f^2 - 2 int f g + int g^2 with int f^2 estimated once, int f g by the point set
    and int g^2 in closed form. That removes the MC noise of the g^2 term and, unlike the pure MC
    sum, needs no samples where f = 0 but g is not (e.g. below the horizon), so a reference-only
    point set is enough. It has no residual form (least-squares methods need ``closed_form=False``).

    Gradients are exact when the model has ``eval_grad`` (and ``integral_squared_grad`` for the
    closed form). For 'l1' the gradient is the a.e. derivative sign(d) dg/dx.

    ``resample_model=n`` adds n directions drawn from the model *at the current x* with fixed
    random numbers u (the LTC paper's MIS scheme): each evaluation then samples the model, evaluates
    the reference at the n new directions, and recomputes the balance weights of all points with
    the model's pdf at x -- n reference evaluations plus N + n model pdf evaluations per call, and
    no analytic gradient. The objective stays deterministic (fixed u).

    ``linear=True`` declares the model linear in the free parameters (e.g. only amplitudes vary),
    for the 'linear' method, which checks it.

    Mirror folding: on a ``mirrored`` point set, a model that declares ``plane_symmetric``
    (g(l) = g(mirror l) for every x: all lobe axes in the xz plane) is evaluated on the first half
    with doubled weights (``PointSet.folded``): every sum over mirror pairs w (h(f, g(l)) +
    h(f, g(mirror l))) is 2 w h(f, g(l)), so value, gradient, residual sums and the reported error
    are those of the full set (up to summation order) at half the model evaluations. Other
    models, and model re-sampling (whose samples are not mirrored), use the full set.
    """

    def __init__(
        self,
        model: Any,
        points: PointSet,
        *,
        norm: str = "l2",
        closed_form: bool | None = None,
        resample_model: int = 0,
        linear: bool = False,
        chi2_floor: float | None = None,
    ) -> None:
        self.model = model
        self.points = points
        self.linear = bool(linear)
        self.norm = check_choice("norm", norm, NORMS, owner="LobeObjective")
        self.power = {"l1": 1, "l2": 2, "l3": 3, "relative-l2": 2, "relative-chi2": 2}[norm]
        if norm == "relative-chi2" and (closed_form or resample_model):
            raise ApproxlabError(
                "The 'relative-chi2' norm of LobeObjective weighs each point by its own f, which "
                "the closed form and model re-sampling cannot; got "
                f"closed_form={closed_form}, resample_model={resample_model}."
            )
        if norm == "relative-chi2":
            closed_form = False
        has_sq = hasattr(model, "integral_squared")
        if closed_form is None:
            closed_form = self.power == 2 and has_sq and not resample_model
        if closed_form and (self.power != 2 or not has_sq or resample_model):
            raise ApproxlabError(
                "The 'closed_form' parameter of LobeObjective needs an L2 norm, a model with "
                "integral_squared and no model re-sampling; got "
                f"norm={norm!r}, integral_squared={'yes' if has_sq else 'no'}, "
                f"resample_model={resample_model}."
            )
        self.closed_form = bool(closed_form)
        self.resample_model = int(resample_model)
        self.folded = (
            points.mirrored
            and bool(getattr(model, "plane_symmetric", False))
            and not self.resample_model
        )
        self._dirs, self._f, self._w = (
            points.folded() if self.folded else (points.dirs, points.f, points.weights)
        )
        if self.resample_model:
            check_positive_int("resample_model", resample_model, owner="LobeObjective")
            self._u = sobol_points(self.resample_model, 2, seed=_stream_seeds(points.seed, 2)[1])
        f2 = points.f2
        if norm in ("relative-l2", "relative-chi2") and not f2 > 0:
            raise ApproxlabError(f"The {norm} norm needs a reference with int f^2 > 0.")
        self.scale = 1.0 / f2 if norm == "relative-l2" else 1.0
        # the weights the fit's sums use: the quadrature's, divided by f + floor for chi-square
        self._wfit = self._w
        self.chi2_floor = check_chi2_floor(norm, chi2_floor)
        if norm == "relative-chi2":
            floor = self.chi2_floor * float(np.max(self._f))
            self._wfit = self._w / (self._f + floor)
            self.scale = 1.0 / float(self._wfit @ (self._f * self._f))
        self.has_gradient = hasattr(model, "eval_grad") and not self.resample_model
        if self.closed_form:
            self.has_gradient = self.has_gradient and hasattr(model, "integral_squared_grad")
        self.has_residuals = self.power == 2 and not self.closed_form
        self.has_residual_jacobian = self.has_residuals and self.has_gradient
        # The closed form's cross term int f g = sum w f g only: a model that can prepare the
        # fixed point set for it (SG mixtures, one matrix product for value and gradient) does.
        self._prepared = None
        self._f2 = f2
        if self.closed_form and hasattr(model, "prepare_weighted"):
            self._prepared = model.prepare_weighted(self._dirs, self._w * self._f)
        self.has_gradient = self.has_gradient or (
            self._prepared is not None
            and hasattr(model, "weighted_sum_grad")
            and hasattr(model, "integral_squared_grad")
        )
        # Models that also give both params-dependent terms from one set-up (SG mixtures).
        self._fused = self._prepared is not None and hasattr(model, "cross_and_gram_grad")

    def _cross(self, x: np.ndarray) -> float:
        """int f g = sum_i w_i f_i g(l_i) on the fixed point set (closed-form path)."""
        if self._prepared is not None:
            return float(self.model.weighted_sum(x, self._prepared))
        g = np.asarray(self.model.eval(x, self._dirs), dtype=np.float64)
        return float((self._w * self._f) @ g)

    @property
    def quadrature_points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(dirs, f, w) of the fixed quadrature the model is evaluated on: the point set, or its
        folded half for a plane-symmetric model on a mirrored set (see the class doc)."""
        return self._dirs, self._f, self._w

    def _quadrature(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(dirs, f, w) used at x: the fixed set, extended by model samples when re-sampling."""
        p = self.points
        if not self.resample_model:
            return self._dirs, self._f, self._w
        new = np.asarray(self.model.sample(x, self._u), dtype=np.float64)
        dirs = np.concatenate([p.dirs, new], axis=0)
        f = np.concatenate([p.f, np.asarray(p.reference(new), dtype=np.float64)])
        extra = self.resample_model * np.asarray(self.model.pdf(x, dirs), dtype=np.float64)
        return dirs, f, _balance_weights(dirs, p.strategies, extra)

    def value(self, x: np.ndarray) -> float:
        x = np.asarray(x, dtype=np.float64)
        if self.closed_form and self._fused:  # one lobe set-up for both terms
            cross, gram = self.model.cross_and_gram(x, self._prepared)
            total = self._f2 - 2.0 * cross + gram
        elif self.closed_form:  # never with model re-sampling: the point set is the fixed one
            total = self._f2 - 2.0 * self._cross(x) + float(self.model.integral_squared(x))
        else:
            dirs, f, w = self._quadrature(x)
            w = self._wfit if self.resample_model == 0 else w
            g = np.asarray(self.model.eval(x, dirs), dtype=np.float64)
            d = np.abs(g - f)
            total = float(w @ (d if self.power == 1 else d**self.power))
        return self.scale * total

    def value_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        if not self.has_gradient:
            return super().value_and_grad(x)
        x = np.asarray(x, dtype=np.float64)
        dirs, f, w = self._dirs, self._f, self._w
        if self._fused:
            cross, gram, dcross, dgram = self.model.cross_and_gram_grad(x, self._prepared)
            value = self._f2 - 2.0 * cross + gram
            return self.scale * value, self.scale * (dgram - 2.0 * dcross)
        if self._prepared is not None:
            cross, dcross = self.model.weighted_sum_grad(x, self._prepared)
            value = self._f2 - 2.0 * cross + float(self.model.integral_squared(x))
            grad = -2.0 * np.asarray(dcross) + self.model.integral_squared_grad(x)
            return self.scale * value, self.scale * np.asarray(grad, dtype=np.float64)
        g, jac = self.model.eval_grad(x, dirs)
        w = self._wfit
        if self.closed_form:
            value = self._f2 - 2.0 * float(w @ (f * g)) + float(self.model.integral_squared(x))
            grad = -2.0 * (w * f) @ jac + self.model.integral_squared_grad(x)
            return self.scale * value, self.scale * np.asarray(grad, dtype=np.float64)
        d = g - f
        a = np.abs(d)
        # d/dx |d|^p = p |d|^(p-1) sign(d) dg/dx
        value = float(w @ (a if self.power == 1 else a**self.power))
        slope = self.power * np.sign(d) * (a ** (self.power - 1) if self.power > 1 else 1.0)
        return self.scale * value, self.scale * ((w * slope) @ jac)

    def residuals(self, x: np.ndarray) -> np.ndarray:
        if not self.has_residuals:
            return super().residuals(x)
        x = np.asarray(x, dtype=np.float64)
        dirs, f, w = self._quadrature(x)
        w = self._wfit if self.resample_model == 0 else w
        g = np.asarray(self.model.eval(x, dirs), dtype=np.float64)
        return np.sqrt(self.scale * w) * (g - f)

    def residuals_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not self.has_residual_jacobian:
            return super().residuals_and_jacobian(x)
        g, jac = self.model.eval_grad(np.asarray(x, dtype=np.float64), self._dirs)
        s = np.sqrt(self.scale * self._wfit)
        return s * (g - self._f), s[:, None] * jac

    def relative_l2(self, x: np.ndarray) -> float:
        """sqrt(int (f-g)^2 / int f^2) at x: the error reported per cell.

        Always the pure MC sum sum_i w_i (g_i - f_i)^2 / sum_i w_i f_i^2: its noise shrinks with
        the error itself (it is exactly 0 at g = f), whereas the closed form's estimate
        int f^2 - 2 int f g + int g^2 carries the MC noise eps of int f^2 even at g = f, a floor of
        sqrt(eps) (~2% at 8192 points) on the reported error. It is unbiased when the point set's
        strategies cover where g > 0 (a defensive uniform part, or model re-sampling).
        """
        x = np.asarray(x, dtype=np.float64)
        dirs, f, w = self._quadrature(x)
        g = np.asarray(self.model.eval(x, dirs), dtype=np.float64)
        return float(np.sqrt(float(w @ (g - f) ** 2) / float(w @ (f * f))))


class ResidualObjective(Objective):
    """Curve fit of tabulated data: r = weights * (fn(xdata, x) - ydata), value = sum r^2.

    ``fn(xdata, params) -> (M,)`` is vectorized over the data; ``jac(xdata, params) -> (M, P)``
    is optional. ``linear=True`` declares fn affine in params (required by the 'linear' method,
    which checks it).
    """

    def __init__(
        self,
        fn: Callable[[np.ndarray, np.ndarray], np.ndarray],
        xdata: np.ndarray,
        ydata: np.ndarray,
        *,
        weights: np.ndarray | None = None,
        jac: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
        linear: bool = False,
    ) -> None:
        self.fn = fn
        self.xdata = np.asarray(xdata, dtype=np.float64)
        self.ydata = np.asarray(ydata, dtype=np.float64).ravel()
        w = np.ones_like(self.ydata) if weights is None else np.asarray(weights, dtype=np.float64)
        if w.shape != self.ydata.shape or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ApproxlabError(
                "The 'weights' parameter of ResidualObjective must be finite, >= 0 and shaped "
                f"like ydata {self.ydata.shape}; got shape {w.shape}."
            )
        if not np.all(np.isfinite(self.ydata)):
            raise ApproxlabError("The 'ydata' parameter of ResidualObjective must be finite.")
        self.weights = w
        self.jac = jac
        self.linear = bool(linear)
        self.has_residuals = True
        self.has_residual_jacobian = jac is not None
        self.has_gradient = jac is not None

    def residuals(self, x: np.ndarray) -> np.ndarray:
        y = np.asarray(self.fn(self.xdata, np.asarray(x, dtype=np.float64)), dtype=np.float64)
        return self.weights * (y.ravel() - self.ydata)

    def value(self, x: np.ndarray) -> float:
        r = self.residuals(x)
        return float(r @ r)

    def residuals_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.jac is None:
            return super().residuals_and_jacobian(x)
        jac = np.asarray(self.jac(self.xdata, np.asarray(x, dtype=np.float64)), dtype=np.float64)
        return self.residuals(x), self.weights[:, None] * jac

    def value_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        r, jac = self.residuals_and_jacobian(x)
        return float(r @ r), 2.0 * (r @ jac)
