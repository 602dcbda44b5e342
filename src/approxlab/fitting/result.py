"""Immutable result records of one optimization (`FitResult`) and of one fitted cell (`CellResult`).

Field names follow scipy.optimize.OptimizeResult (x, fun, success, status, message, nfev, nit) so
that a reader of scipy's documentation knows them; ``start`` names the starting point strategy the
winning run came from ('guess', 'scan-3', 'continuation', ...) and ``method`` the registered method.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

# Status codes shared by every method (scipy's own codes differ per method; these are ours).
STATUS_CONVERGED = 0  # the method reported convergence
STATUS_MAXITER = 1  # the method stopped on its iteration or evaluation budget (max_nfev)
STATUS_CALLBACK = 2  # the user's callback asked to stop
STATUS_FAILED = 3  # the method reported a failure (line search, singular system, ...)


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`approxlab.fitting.minimize`: the best point seen, never worse than start.

    ``x`` is the model's flat parameter vector (all parameters, fixed and tied included) and ``fun``
    the objective value there. ``x_start``/``fun_start`` record where the run began.
    """

    x: np.ndarray
    fun: float
    success: bool
    status: int
    message: str
    nfev: int
    nit: int
    start: str = "given"
    method: str = ""
    njev: int = 0
    fun_start: float = float("nan")
    x_start: np.ndarray | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python (JSON-ready) copy: arrays become lists."""
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}


@dataclass(frozen=True)
class CellResult:
    """Outcome of fitting one domain cell.

    ``fun`` is the optimizer's objective value at ``x``; ``error`` is the per-cell error reported in
    tables (for lobe fits the relative L2 error sqrt(int (f-g)^2 / int f^2)), which may differ from
    ``fun`` when the objective is another norm or carries penalties. ``starts`` lists the labels
    of every start that was tried, ``start`` the one that won.
    """

    x: np.ndarray
    fun: float
    error: float
    nfev: int
    nit: int
    status: int
    success: bool
    start: str
    method: str
    message: str = ""
    starts: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python (JSON-ready) copy: arrays become lists, tuples lists."""
        out = {f.name: _plain(getattr(self, f.name)) for f in fields(self)}
        out["starts"] = list(self.starts)
        return out

    @classmethod
    def from_fit(cls, fit: FitResult, error: float, *, starts: tuple[str, ...] = ()) -> CellResult:
        """The cell record of a finished fit with its reported ``error``."""
        return cls(
            x=np.asarray(fit.x, dtype=np.float64),
            fun=float(fit.fun),
            error=float(error),
            nfev=int(fit.nfev),
            nit=int(fit.nit),
            status=int(fit.status),
            success=bool(fit.success),
            start=fit.start,
            method=fit.method,
            message=fit.message,
            starts=tuple(starts),
        )
