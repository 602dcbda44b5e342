"""Fitting: parameters with bounds and ties, objectives, the optimizer registry, starting points.

Result records live in :mod:`approxlab.fitting.result`; this package re-exports the public names.
"""

from .result import CellResult, FitResult

__all__ = ["CellResult", "FitResult"]
