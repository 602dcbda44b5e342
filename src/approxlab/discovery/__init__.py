"""Automatic model discovery (symbolic regression) behind one interface, :func:`discover`.

The result is the Pareto front of error against shader cost; each member is formula text that
:mod:`approxlab.models.expression` parses, whose constants become parameters for a refit
(:meth:`FrontMember.model`, :func:`fit_parameters`) and which exports as GLSL.
"""

from .gp import DEFAULT_OPERATORS, OPERATORS, discover
from .plot import plot_front
from .refit import fit_parameters
from .result import DiscoveryResult, FrontMember, pareto_front

__all__ = [
    "DEFAULT_OPERATORS",
    "OPERATORS",
    "DiscoveryResult",
    "FrontMember",
    "discover",
    "fit_parameters",
    "pareto_front",
    "plot_front",
]
