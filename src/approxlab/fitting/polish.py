"""The polish of a coarse minimum in its Newton frame.

A coarse-first fit (:func:`~approxlab.fitting.starts.fit_from_starts` with ``coarse=``) ends each
start at a minimum z_c of a cheap estimate of the objective (the same integral on a subset of the
point set) and polishes it on the full objective. The two minima lie close (their values differ
by ~3e-4 relative on a lobe fit), but the problem is badly conditioned even in Jacobian-scaled
coordinates (the coarse Hessian's eigenvalues span 1e3-1e6 on Combined(4) cells): L-BFGS-B,
which starts from the identity metric and takes a unit first step, spends ~26 full evaluations
on a gap it would close in a few Newton steps.

Here the polish runs in the Newton frame of the coarse objective at z_c:

    z = z_c + M u,   M = sigma V diag(1 / sqrt(lambda)) (free parameters only),

with H = V diag(lambda) V^T the coarse Hessian (forward differences of the coarse gradient: one
cheap evaluation per free parameter; |lambda| floored at EIGEN_FLOOR x the largest, so a flat or
slightly indefinite direction gets a long but finite step) and sigma = |diag(lambda)^-1/2 V^T g|
the full gradient's Newton step length. In u the full objective's Hessian is ~sigma^2 I and its
Newton step from u = 0 has unit length, which is exactly L-BFGS-B's first step (-g / |g| without
bounds): the method itself is unchanged (any registered method runs on the frame objective),
only its coordinates are. The frame has no bounds; parameters whose bound is active at z_c (the
gradient pushing outward) stay fixed there. A polish that steps outside the box, or ends where a
fixed parameter's gradient points inward (the bound no longer active), is redone as a plain polish
in z from the best point it reached; so is one whose coarse Hessian is unusable (not finite).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from .objectives import Objective
from .parameters import Parameters
from .result import FitResult

#: Forward-difference step of the coarse Hessian, relative to max(1, |z_i|): the coarse objective
#: is deterministic and smooth, so truncation (~1e-6 relative) dominates rounding (~1e-10).
FD_STEP = 1e-6
#: Eigenvalues of the coarse Hessian below this fraction of the largest (in magnitude) are
#: raised to it: a direction that flat gets a step 1e4 x longer than the stiffest one, not an
#: unbounded one.
EIGEN_FLOOR = 1e-8
#: A parameter within this (relative to max(1, |bound|)) of a bound, with the gradient pushing
#: outward, is at that bound.
BOUND_TOL = 1e-10


class LeftBox(Exception):
    """Raised by :class:`FrameObjective` outside the box (the plain polish takes over)."""


@dataclass(eq=False)
class FrameObjective(Objective):
    """``objective`` seen in u, z = origin + matrix @ u, inside [lower, upper] only.

    ``at_origin`` = (value, gradient in z) at u = 0, already computed by the caller, answers the
    first evaluation there. ``best`` keeps the lowest (value, z, gradient in z) seen;
    ``evaluations`` counts the objective's real evaluations.
    """

    objective: Objective
    origin: np.ndarray
    matrix: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    at_origin: tuple[float, np.ndarray] | None
    evaluations: int = 0
    best: tuple[float, np.ndarray, np.ndarray] = field(init=False)

    has_gradient = True

    def __post_init__(self) -> None:
        if self.at_origin is None:
            raise ValueError("FrameObjective needs the value and gradient at its origin.")
        value, grad = self.at_origin
        self.best = (float(value), self.origin, np.asarray(grad, dtype=np.float64))

    def z(self, u: np.ndarray) -> np.ndarray:
        z = self.origin + self.matrix @ np.asarray(u, dtype=np.float64)
        if not (np.all(z >= self.lower) and np.all(z <= self.upper)):
            raise LeftBox
        return z

    def value_and_grad(self, u: np.ndarray) -> tuple[float, np.ndarray]:
        z = self.z(u)
        if self.at_origin is not None and not np.any(u):
            value, grad = self.at_origin
            self.at_origin = None  # once: later visits of u = 0 are evaluated
        else:
            value, grad = self.objective.value_and_grad(z)
            self.evaluations += 1
        grad = np.asarray(grad, dtype=np.float64)
        if value < self.best[0]:
            self.best = (float(value), z, grad)
        return float(value), self.matrix.T @ grad

    def value(self, u: np.ndarray) -> float:
        return self.value_and_grad(u)[0]


def coarse_hessian(
    coarse: Objective, z: np.ndarray, grad: np.ndarray, upper: np.ndarray, free: np.ndarray
) -> np.ndarray:
    """The coarse objective's Hessian at ``z`` over the ``free`` parameters (F x F, symmetrized),
    by forward differences of its gradient ``grad`` there (backward where the step would pass
    ``upper``): one coarse evaluation per free parameter."""
    index = np.flatnonzero(free)
    hessian = np.empty((index.size, index.size))
    for column, i in enumerate(index):
        step = FD_STEP * max(1.0, abs(float(z[i])))
        if z[i] + step > upper[i]:
            step = -step
        probe = z.copy()
        probe[i] += step
        hessian[:, column] = (np.asarray(coarse.value_and_grad(probe)[1])[index] - grad[index]) / (
            probe[i] - z[i]
        )
    return 0.5 * (hessian + hessian.T)


def newton_frame(hessian: np.ndarray, grad: np.ndarray) -> np.ndarray | None:
    """M (F x F) with unit-length Newton step in u (see the module doc), or None when the
    Hessian is not finite or the gradient is 0 (nothing to polish in a frame)."""
    if not (np.all(np.isfinite(hessian)) and np.all(np.isfinite(grad))):
        return None
    lam, vectors = np.linalg.eigh(hessian)
    top = float(np.max(np.abs(lam)))
    if not top > 0.0:
        return None
    root = np.sqrt(np.maximum(np.abs(lam), EIGEN_FLOOR * top))
    sigma = float(np.linalg.norm((vectors.T @ grad) / root))
    if not sigma > 0.0:
        return None
    return sigma * vectors / root


def active_bounds(
    z: np.ndarray, grad: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """True where z sits on a bound that the gradient pushes it against."""
    at_lower = (z - lower <= BOUND_TOL * np.maximum(1.0, np.abs(lower))) & (grad > 0.0)
    at_upper = (upper - z <= BOUND_TOL * np.maximum(1.0, np.abs(upper))) & (grad < 0.0)
    return at_lower | at_upper


Runner = Callable[[Objective, Parameters], FitResult]


def frame_polish(
    objective: Objective,
    coarse: Objective,
    z: np.ndarray,
    at_z: tuple[float, np.ndarray],
    parameters: Parameters,
    run: Runner,
) -> FitResult:
    """Polish the coarse minimum ``z`` on ``objective`` in its Newton frame (module doc).

    ``at_z``: the objective's (value, gradient) at z (the caller's ranking evaluation, not
    counted here); ``parameters``: z's parameters (bounds, fixed ones); ``run(target, start)``:
    the configured method on ``target`` from the Parameters ``start``. The result's x is in z, and
    its nfev counts the coarse evaluations of the Hessian, the frame's and any plain polish's.
    """
    lower = np.array([p.min for p in parameters], dtype=np.float64)
    upper = np.array([p.max for p in parameters], dtype=np.float64)
    vary = np.array([p.vary for p in parameters], dtype=bool)
    grad = np.asarray(at_z[1], dtype=np.float64)
    free = vary & ~active_bounds(z, grad, lower, upper)
    spent = 0
    frame = None
    if np.any(free):
        _, coarse_grad = coarse.value_and_grad(z)
        hessian = coarse_hessian(coarse, z, np.asarray(coarse_grad), upper, free)
        spent = 1 + int(free.sum())
        frame = newton_frame(hessian, grad[free])
    if frame is None:
        return _plain(run, objective, parameters, z, spent)
    matrix = np.zeros((z.size, frame.shape[1]))
    matrix[free] = frame
    target = FrameObjective(objective, z, matrix, lower, upper, at_origin=at_z)
    names = [f"u{i}" for i in range(frame.shape[1])]
    unbounded = [(-np.inf, np.inf)] * len(names)
    try:
        result = run(target, Parameters.from_values(names, np.zeros(len(names)), unbounded))
    except LeftBox:
        _, best_z, _ = target.best
        return _plain(run, objective, parameters, best_z, spent + target.evaluations)
    value, best_z, best_grad = target.best
    fixed = vary & ~free
    if np.any(fixed & ~active_bounds(best_z, best_grad, lower, upper)):
        return _plain(run, objective, parameters, best_z, spent + target.evaluations)
    return replace(
        result,
        x=best_z,
        fun=value,
        nfev=spent + target.evaluations,
        x_start=z,
    )


def _plain(run: Runner, objective: Objective, parameters: Parameters, z, spent: int) -> FitResult:
    result = run(objective, parameters.with_values(z, clip=True))
    return replace(result, nfev=result.nfev + spent)
