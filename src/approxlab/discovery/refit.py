"""Refit a curve model's parameters to data: through the fitting engine when it offers the method.

:func:`fit_parameters` is the one entry the DFG case and discovery use. It hands the residuals to
``approxlab.fitting.minimize`` (a :class:`~approxlab.fitting.objectives.ResidualObjective` over
:class:`~approxlab.fitting.parameters.Parameters`) when that engine is importable and registers the
method; otherwise it calls scipy directly (``scipy.optimize.least_squares`` / ``minimize``), so the
case study runs either way. ``FitResult.method`` records which path ran.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import scipy.optimize

from ..errors import ApproxlabError, check_choice, check_positive_int
from ..fitting.result import STATUS_CONVERGED, STATUS_FAILED, STATUS_MAXITER, FitResult

#: Our method name -> the names the fitting engine may register it under.
METHODS: dict[str, tuple[str, ...]] = {
    "least-squares": ("least-squares", "least_squares", "trf", "lm"),
    "nelder-mead": ("nelder-mead", "nelder_mead", "neldermead"),
}

Residuals = Callable[[np.ndarray], np.ndarray]


def _engine_method(method: str) -> str | None:
    """The engine's registered name for ``method``, or None when the engine lacks it."""
    try:
        from ..fitting.optimizers import method_names
    except ImportError:
        return None
    registered = set(method_names())
    for name in METHODS[method]:
        if name in registered:
            return name
    return None


def _finite(residuals: Residuals, x: np.ndarray, size: int) -> np.ndarray:
    """Residuals with non-finite entries replaced by a large value (a barrier, not a NaN)."""
    r = np.asarray(residuals(x), dtype=np.float64).ravel()
    if r.size != size:
        raise ApproxlabError(f"The residual function returned {r.size} values; expected {size}.")
    return np.where(np.isfinite(r), r, 1e3)


def fit_parameters(
    residuals: Residuals,
    start: Sequence[float] | np.ndarray,
    *,
    names: Sequence[str] | None = None,
    bounds: Sequence[tuple[float, float]] | None = None,
    method: str = "least-squares",
    max_nfev: int | None = None,
) -> FitResult:
    """Minimize sum(residuals(x)^2) from ``start``; never returns a point worse than the start."""
    check_choice("method", method, METHODS, owner="fit_parameters")
    x0 = np.asarray(start, dtype=np.float64).ravel()
    if x0.size == 0:
        raise ApproxlabError("fit_parameters needs at least one parameter; got none.")
    names = tuple(names) if names is not None else tuple(f"p{i}" for i in range(x0.size))
    if max_nfev is not None:
        max_nfev = check_positive_int("max_nfev", max_nfev, owner="fit_parameters")
    size = np.asarray(residuals(x0)).size
    engine = _engine_method(method)
    if engine is not None:
        from ..fitting.objectives import ResidualObjective
        from ..fitting.optimizers import minimize
        from ..fitting.parameters import Parameters

        objective = ResidualObjective(
            lambda _x, p: _finite(residuals, p, size), np.zeros(size), np.zeros(size)
        )
        params = Parameters.from_values(names, x0, bounds)
        return minimize(objective, params, method=engine, max_nfev=max_nfev)
    return _scipy_fit(residuals, x0, bounds, method, max_nfev, size)


def _scipy_fit(
    residuals: Residuals,
    x0: np.ndarray,
    bounds: Sequence[tuple[float, float]] | None,
    method: str,
    max_nfev: int | None,
    size: int,
) -> FitResult:
    def fun(x: np.ndarray) -> np.ndarray:
        return _finite(residuals, x, size)

    r0 = fun(x0)
    fun_start = float(r0 @ r0)
    lo = np.array([b[0] for b in bounds]) if bounds else np.full(x0.size, -np.inf)
    hi = np.array([b[1] for b in bounds]) if bounds else np.full(x0.size, np.inf)
    if method == "least-squares":
        res = scipy.optimize.least_squares(
            fun, x0, bounds=(lo, hi), method="trf", x_scale="jac", max_nfev=max_nfev
        )
        x, value, nit = res.x, float(2.0 * res.cost), int(res.nfev)
        status = STATUS_CONVERGED if res.status > 0 else STATUS_MAXITER
        if res.status < 0:
            status = STATUS_FAILED
    else:

        def sum_squares(x: np.ndarray) -> float:
            r = fun(x)
            return float(r @ r)

        res = scipy.optimize.minimize(
            sum_squares,
            x0,
            method="Nelder-Mead",
            bounds=list(zip(lo, hi, strict=True)) if bounds else None,
            options={
                "maxfev": max_nfev or 400 * x0.size,
                "xatol": 1e-10,
                "fatol": 1e-14,
                "adaptive": True,
            },
        )
        x, value, nit = res.x, float(res.fun), int(res.nit)
        status = STATUS_CONVERGED if res.success else STATUS_MAXITER
    if not value <= fun_start:  # never worse than the start
        x, value = x0.copy(), fun_start
    return FitResult(
        x=np.asarray(x, dtype=np.float64),
        fun=value,
        success=status == STATUS_CONVERGED,
        status=status,
        message=str(res.message),
        nfev=int(res.nfev),
        nit=nit,
        start="given",
        method=f"scipy:{method}",
        fun_start=fun_start,
        x_start=x0.copy(),
    )
