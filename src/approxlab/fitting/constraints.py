"""Equality constraints c(x) = 0 on the model's full parameter vector.

Methods that support constraints (SLSQP, trust-constr) receive them directly. Every other method
gets them by *elimination*: the constraint names one free parameter (``solve_for``) that leaves the
optimizer's vector and is recomputed from the others at every evaluation, either in closed form
when c is affine in it (``affine=True``: two evaluations of c give the root exactly, e.g. a scale
factor when the constraint is "the model's integral equals the reference albedo") or by a bracketed
1-D root solve (Brent) inside that parameter's bounds. When the bracket holds no sign change the
constraint cannot be met there; the bound with the smaller |c| is used and the violation shows in
the result.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ..errors import ApproxlabError


@dataclass(frozen=True)
class EqualityConstraint:
    """c(x) = 0. ``grad(x) -> (P,)`` is optional (finite differences otherwise)."""

    fun: Callable[[np.ndarray], float]
    grad: Callable[[np.ndarray], np.ndarray] | None = None
    solve_for: str | None = None
    affine: bool = False
    name: str = "constraint"

    def __call__(self, x: np.ndarray) -> float:
        return float(self.fun(x))

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """dc/dx, analytic when given, else central differences."""
        if self.grad is not None:
            return np.asarray(self.grad(x), dtype=np.float64)
        x = np.asarray(x, dtype=np.float64)
        out = np.empty_like(x)
        for i in range(x.size):
            h = 1e-6 * max(1.0, abs(x[i]))
            e = np.zeros_like(x)
            e[i] = h
            out[i] = (self(x + e) - self(x - e)) / (2.0 * h)
        return out

    def solver(
        self, lower: float, upper: float
    ) -> Callable[[Callable[[float], np.ndarray]], float]:
        """The function that eliminates ``solve_for``: given ``assemble(s) -> full x`` it
        returns the s with c(assemble(s)) = 0 (clipped into [lower, upper])."""
        if self.solve_for is None:
            raise ApproxlabError(
                f"The constraint '{self.name}' needs 'solve_for' (the parameter to eliminate) "
                "for a method without native constraints."
            )
        if not self.affine and not (math.isfinite(lower) and math.isfinite(upper)):
            raise ApproxlabError(
                f"The parameter '{self.solve_for}' solved by a root search needs finite bounds; "
                f"got [{lower:g}, {upper:g}] (or declare the constraint affine=True)."
            )

        def solve(assemble: Callable[[float], np.ndarray]) -> float:
            c = lambda s: self(assemble(s))  # noqa: E731
            if self.affine:
                # c(s) = c0 + s (c1 - c0) exactly, so the root is -c0 / (c1 - c0).
                c0, c1 = c(0.0), c(1.0)
                if c1 == c0:
                    return float(np.clip(0.0, lower, upper))
                return float(np.clip(-c0 / (c1 - c0), lower, upper))
            c_lo, c_hi = c(lower), c(upper)
            if c_lo == 0.0:
                return lower
            if np.sign(c_lo) == np.sign(c_hi):
                return lower if abs(c_lo) <= abs(c_hi) else upper
            return float(brentq(c, lower, upper, xtol=1e-14, rtol=4 * np.finfo(float).eps))

        return solve


@dataclass(frozen=True)
class _IntegralGap:
    """c(x) = model.integral(x) - target (a class, not a lambda, so that it pickles)."""

    model: object
    target: float

    def __call__(self, x: np.ndarray) -> float:
        return float(self.model.integral(x)) - self.target


def integral_constraint(
    model, target: float, *, solve_for: str | None = None, affine: bool = False
) -> EqualityConstraint:
    """The constraint model.integral(x) = ``target`` (e.g. the reference lobe's albedo).

    Uses ``model.integral_grad`` when the model has one. For a model whose integral is linear in an
    amplitude parameter give ``solve_for=<that name>, affine=True``.
    """
    grad = getattr(model, "integral_grad", None)
    return EqualityConstraint(
        fun=_IntegralGap(model, float(target)),
        grad=grad,
        solve_for=solve_for,
        affine=affine,
        name="integral",
    )
