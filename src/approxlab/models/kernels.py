"""Closed forms of the normalized kernels that prefiltered chains are convolved with.

A tap (render/taps.py) reads int L(l) K_p(d . l) dl from a chain prefiltered with the normalized
kernel K_p = k_p / int k_p; a model fitted to be read through taps must use exactly that kernel,
so each kernel carries its unnormalized shape, its sphere integral and the square integral of the
normalized kernel (what a closed-form L2 objective needs), and the chain level for a parameter.

The kernels (c = d . l):

- :class:`SGKernel` (the Gaussian chain): k(c) = exp(lambda (c - 1)), the SG of DESIGN.md;
  int k = 4 pi e(2 lambda), int k^2 = 4 pi e(4 lambda), e(x) = (1 - exp(-x)) / x.
- :class:`GGXKernel` (the split-sum chain, Karis 2013's n = v = r assumption):
  k(c) = D(h) max(c, 0) with h the half vector of d and l, (n.h)^2 = x = (1 + c) / 2. Reflecting
  about h maps d omega_l = 4 (n.h) d omega_h = 4 pi dx, so with b = alpha^2 - 1 and
  D = alpha^2 / (pi (1 + b x)^2)

      int k   = 4 alpha^2 int_{1/2}^{1} (2x - 1) / (1 + b x)^2 dx
              = (4 / b^2) (2 alpha^2 ln(2 alpha^2 / (1 + alpha^2)) - b),
      int k^2 = (4 alpha^4 / pi) int_{1/2}^{1} (2x - 1)^2 / (1 + b x)^4 dx
              = (4 alpha^4 / (pi b^3)) [-4 / y + 2 (2 + b) / y^2 - (2 + b)^2 / (3 y^3)]_{y0}^{y1},

  y = 1 + b x from y0 = 1 + b / 2 to y1 = alpha^2 (substitute y in the rational integrand). Both
  cancel catastrophically as alpha -> 1 (b -> 0), where the series
  int (2x - 1) x^n dx, expanded from (1 + b x)^-m = sum_n C(n + m - 1, m - 1) (-b x)^n, is used
  instead for |b| < SERIES_RADIUS.

  alpha runs up to :data:`GGX_KERNEL_ALPHA_MAX` = 2, past the GGX NDF's usual alpha <= 1: D is a
  normalized NDF for any alpha > 0 and for alpha > 1 it is flatter than the cosine (b > 0, D
  grows towards grazing half vectors), so k is a wider kernel than any roughness <= 1 gives.
  The split-sum chain ends at the level of that alpha (a 1 x 1 face for k = 2 texels per width),
  and a fitted tap may read it: the kernel weighs l by max(c, 0), which the lobe does not, and a
  rough lobe is wider than the kernel of its own alpha.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb
from typing import Any, Protocol

import numpy as np

from ..errors import check_range
from ..references.microfacet import ndf_cos2
from .base import exprel

FOUR_PI = 4.0 * np.pi
#: Below this |alpha^2 - 1| the GGX kernel integrals use their power series (40 terms: the
#: remainder is below 0.25^40 * 40^3 = 5e-20 relative).
SERIES_RADIUS = 0.25
_SERIES_TERMS = 40


class Kernel(Protocol):
    """The normalized kernel of one prefiltered chain."""

    name: str
    param_name: str

    def shape(self, param: Any, cos: Any) -> np.ndarray: ...
    def norm(self, param: Any) -> np.ndarray: ...
    def square_integral(self, param: Any) -> np.ndarray: ...
    def level(self, chain: Any, param: Any) -> np.ndarray: ...


def _moments(b: np.ndarray, power: int, square: bool) -> np.ndarray:
    """sum_n C(n + p - 1, p - 1) (-b)^n int_{1/2}^1 (2x - 1)^(1 + square) x^n dx (|b| small)."""
    total = np.zeros_like(b)
    for n in range(_SERIES_TERMS):
        # int_{1/2}^{1} (2x - 1) x^n dx and int (2x - 1)^2 x^n dx, from the monomials x^(n+k).
        def mono(k: int, n: int = n) -> float:
            return (1.0 - 0.5 ** (n + k + 1)) / (n + k + 1)

        m = 4 * mono(2) - 4 * mono(1) + mono(0) if square else 2 * mono(1) - mono(0)
        total = total + comb(n + power - 1, power - 1) * (-b) ** n * m
    return total


@dataclass(frozen=True)
class SGKernel:
    """Normalized SG kernel of the Gaussian chain; ``param`` is the sharpness lambda > 0."""

    name: str = "gaussian"
    param_name: str = "sharpness"

    def _check(self, param: Any) -> np.ndarray:
        return np.asarray(
            check_range(
                "sharpness", param, 0.0, np.inf, owner="SGKernel", low_open=True, high_open=True
            ),
            np.float64,
        )

    def shape(self, param: Any, cos: Any) -> np.ndarray:
        """Unnormalized k(c) = exp(lambda (c - 1)) (peak 1)."""
        lam = self._check(param)
        return np.exp(lam * (np.asarray(cos, np.float64) - 1.0))

    def norm(self, param: Any) -> np.ndarray:
        """int k over the sphere, 4 pi e(2 lambda)."""
        return FOUR_PI * exprel(2.0 * self._check(param))[0]

    def square_integral(self, param: Any) -> np.ndarray:
        """int (k / int k)^2 over the sphere, e(4 lambda) / (4 pi e(2 lambda)^2)."""
        lam = self._check(param)
        return exprel(4.0 * lam)[0] / (FOUR_PI * exprel(2.0 * lam)[0] ** 2)

    def level(self, chain: Any, param: Any) -> np.ndarray:
        """The chain's fractional mip level for sharpness lambda (prefilter.py's rule)."""
        return chain.sharpness_to_level(self._check(param))


#: The widest GGX kernel alpha: the last level of the split-sum chain (module docstring).
GGX_KERNEL_ALPHA_MAX = 2.0


@dataclass(frozen=True)
class GGXKernel:
    """The n = v = r GGX kernel of the split-sum chain; ``param`` is GGX alpha in
    (0, GGX_KERNEL_ALPHA_MAX]."""

    name: str = "ggx"
    param_name: str = "alpha"

    def _check(self, param: Any) -> np.ndarray:
        return np.asarray(
            check_range(
                "alpha", param, 0.0, GGX_KERNEL_ALPHA_MAX, owner="GGXKernel", low_open=True
            ),
            np.float64,
        )

    def shape(self, param: Any, cos: Any) -> np.ndarray:
        """Unnormalized k(c) = D(h) max(c, 0), (n.h)^2 = (1 + c) / 2."""
        a2 = self._check(param) ** 2
        c = np.asarray(cos, np.float64)
        return np.where(c > 0.0, ndf_cos2(0.5 * (1.0 + c), a2) * np.maximum(c, 0.0), 0.0)

    def norm(self, param: Any) -> np.ndarray:
        """int k over the sphere (module docstring): 1 at alpha = 1, -> 4 as alpha -> 0."""
        a2 = self._check(param) ** 2
        b = a2 - 1.0
        small = np.abs(b) < SERIES_RADIUS
        bs = np.where(small, 0.5, b)  # any non-small value keeps the closed form finite
        closed = 4.0 / bs**2 * (2.0 * a2 * np.log1p(bs / (2.0 + bs)) - bs)
        return np.where(small, 4.0 * a2 * _moments(np.where(small, b, 0.0), 2, False), closed)

    def square_integral(self, param: Any) -> np.ndarray:
        """int (k / int k)^2 over the sphere (module docstring)."""
        alpha = self._check(param)
        a2 = alpha**2
        b = a2 - 1.0
        small = np.abs(b) < SERIES_RADIUS
        bs = np.where(small, 0.5, b)
        c = 2.0 + bs

        def prim(y: np.ndarray) -> np.ndarray:
            return -4.0 / y + 2.0 * c / y**2 - c * c / (3.0 * y**3)

        closed = (prim(1.0 + bs) - prim(1.0 + 0.5 * bs)) / bs**3
        series = _moments(np.where(small, b, 0.0), 4, True)
        raw = 4.0 * a2 * a2 / np.pi * np.where(small, series, closed)
        return raw / self.norm(alpha) ** 2

    def level(self, chain: Any, param: Any) -> np.ndarray:
        """The chain's fractional mip level for alpha (log2(alpha / alpha_0), clamped)."""
        return chain.alpha_to_level(self._check(param))


#: The kernels by name, the ``kernel`` of a :class:`approxlab.models.protocol.Tap`.
KERNELS: dict[str, Kernel] = {"gaussian": SGKernel(), "ggx": GGXKernel()}


def sg_lobe_weight(amplitude: Any, sharpness: Any) -> np.ndarray:
    """The tap weight of an SG lobe a exp(lambda (axis.l - 1)): a int k = a 4 pi e(2 lambda)."""
    return np.asarray(amplitude, np.float64) * KERNELS["gaussian"].norm(sharpness)
