"""Diagonal scaling of a fit's parameters: optimize z = x / s instead of x.

Why. A lobe's parameters live on very different scales: angles move by a fraction of a lobe
width (~0.05 rad), sharpness by tens to thousands, amplitudes by units. In the raw coordinates
the Hessian of an L2 objective is then badly conditioned (diagonal ratios of 1e6 and more for
four independent lobes), and L-BFGS-B, whose 10-pair memory cannot learn that scaling, creeps
along the valley: 15000 evaluations for one cell of IndependentMultiLobe(4) where, scaled,
it converges in ~300 (docs/ibl-fitting.md). Nelder-Mead is invariant to diagonal scaling
(except for its absolute ``xatol``), so scaling costs it nothing.

The scale is the Gauss-Newton (Jacobi) one, as in MINPACK's ``diag`` or scipy least_squares'
``x_scale="jac"``: s_i = ||g|| / ||dg/dx_i|| at the start, with ||h||^2 = sum_n w_n h(l_n)^2 on
the cell's point set, so a unit step in any z_i changes the model by about its own L2 norm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ApproxlabError
from .constraints import EqualityConstraint
from .objectives import Objective
from .parameters import Parameters


def jacobian_scale(
    model, x: np.ndarray, dirs: np.ndarray, weights: np.ndarray, bounds
) -> np.ndarray:
    """s_i = ||g|| / ||dg/dx_i|| at x (weighted L2 on the point set), capped at the width of a
    finite box; 1 where a column vanishes (the parameter has no effect at x) or g is 0."""
    g, jac = model.eval_grad(x, dirs)
    w = np.asarray(weights, dtype=np.float64)
    norm_g = float(np.sqrt(w @ (g * g)))
    norm_j = np.sqrt(w @ (jac * jac))
    ok = (norm_j > 0) & np.isfinite(norm_j) & (norm_g > 0)
    scale = np.where(ok, norm_g / np.where(ok, norm_j, 1.0), 1.0)
    width = np.array([hi - lo for lo, hi in bounds], dtype=np.float64)
    capped = np.isfinite(width) & (width > 0)
    scale[capped] = np.minimum(scale[capped], width[capped])
    return scale


@dataclass(frozen=True, eq=False)
class ScaledObjective(Objective):
    """``objective`` seen in z = x / scale; values are unchanged, gradients chain by ``scale``.

    ``lower``/``upper`` are the box of x: z * scale is clipped into it, so that the round-off of
    the scaled bounds never hands the model a value one ulp outside its own bounds.
    """

    objective: Objective
    scale: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "has_gradient", bool(self.objective.has_gradient))
        object.__setattr__(self, "has_residuals", bool(self.objective.has_residuals))
        object.__setattr__(
            self, "has_residual_jacobian", bool(self.objective.has_residual_jacobian)
        )
        object.__setattr__(self, "linear", bool(self.objective.linear))

    def x(self, z: np.ndarray) -> np.ndarray:
        # = np.clip(z * scale, lower, upper) (clip is max then min, NaN propagates in both), in
        # place on the one fresh product: np.clip's dispatch costs more than the arithmetic here.
        y = np.multiply(z, self.scale, dtype=np.float64)
        np.maximum(y, self.lower, out=y)
        return np.minimum(y, self.upper, out=y)

    def value(self, z: np.ndarray) -> float:
        return self.objective.value(self.x(z))

    def value_and_grad(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        value, grad = self.objective.value_and_grad(self.x(z))
        return value, np.asarray(grad, dtype=np.float64) * self.scale

    def residuals(self, z: np.ndarray) -> np.ndarray:
        return self.objective.residuals(self.x(z))

    def residuals_and_jacobian(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r, jac = self.objective.residuals_and_jacobian(self.x(z))
        return r, np.asarray(jac, dtype=np.float64) * self.scale


def scale_parameters(parameters: Parameters, scale: np.ndarray) -> Parameters:
    """The same parameters in z = x / scale (values and bounds divided; no ties allowed)."""
    if any(p.tie is not None for p in parameters):
        raise ApproxlabError("Scaled parameters cannot carry ties (they name unscaled values).")
    bounds = [(p.min / s, p.max / s) for p, s in zip(parameters, scale, strict=True)]
    values = np.clip(parameters.values / scale, [b[0] for b in bounds], [b[1] for b in bounds])
    fixed = [p.name for p in parameters if not p.vary]
    return Parameters.from_values(parameters.names, values, bounds, fixed=fixed)


@dataclass(frozen=True, eq=False)
class _ScaledFunction:
    fun: object
    scale: np.ndarray

    def __call__(self, z: np.ndarray) -> float:
        return self.fun(np.asarray(z, dtype=np.float64) * self.scale)


@dataclass(frozen=True, eq=False)
class _ScaledGradient:
    constraint: EqualityConstraint
    scale: np.ndarray

    def __call__(self, z: np.ndarray) -> np.ndarray:
        return self.constraint.gradient(np.asarray(z, dtype=np.float64) * self.scale) * self.scale


def scale_constraint(constraint: EqualityConstraint, scale: np.ndarray) -> EqualityConstraint:
    """c(z * scale) = 0: the same constraint in z (still affine in ``solve_for`` if it was)."""
    return EqualityConstraint(
        fun=_ScaledFunction(constraint.fun, scale),
        grad=_ScaledGradient(constraint, scale),
        solve_for=constraint.solve_for,
        affine=constraint.affine,
        name=constraint.name,
    )
