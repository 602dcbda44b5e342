"""Importance sampling of an environment map by luminance (emitter sampling for the reference).

The density is piecewise constant *in solid angle* over the equirect texels (the convention of
:mod:`approxlab.render.envmap`):

    pdf(d) = Y_ij / sum_kl Y_kl Omega_k      for d in texel (i, j),

with Omega_i the exact solid angle of a texel of row i, (2 pi / W) (cos(pi i / H) -
cos(pi (i + 1) / H)) -- the sin-theta weighting, integrated over the row instead of taken at its
centre -- and Y_ij the mean over the texel of the luminance that the *bilinear lookup* returns
(negative values count as 0). Bilinear interpolation between texel centres, averaged over a
texel, weighs the texel and its neighbours by [1/8, 3/4, 1/8] along each axis (pbrt-v4 also
builds its distribution from the filtered image): so pdf > 0 wherever the lookup is > 0, and the
ratio L / pdf stays bounded next to a small bright source. With raw texel luminance instead, the
half-texel halo that bilinear filtering spreads around a sun would get pdf ~ 0 and only BSDF
samples would find it: an unbiased but heavy-tailed estimator whose sample variance is useless.

Sampling inverts the density in two steps (pbrt's Distribution2D): a row i from the marginal
P(i) ~ Omega_i sum_j Y_ij, then a column j from the conditional P(j | i) ~ Y_ij, and inside the
texel a point uniform in solid angle (cos theta uniform between the row's edges, phi uniform
between the column's). Each step reuses the remainder of its uniform variate, so the map from
[0, 1)^2 is monotone in both coordinates and keeps the stratification of QMC points. The pdf
that both the kernel and :meth:`EnvSampler.pdf` use is this inversion's own density, the product
of its two CDF steps over Omega_i: the formula above up to the rounding of the CDFs.

:class:`EnvSampler` is the vectorized numpy version (the chi-square test and the shaders' numpy
baseline use it); the reference shader's numba kernel inlines the same inversion and is tested
against it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ApproxlabError, check_directions, check_range
from .envmap import EnvMap, direction_to_equirect


class EnvSampler:
    """Luminance importance sampling of ``env`` in world directions (y up)."""

    def __init__(self, env: EnvMap) -> None:
        if not isinstance(env, EnvMap):
            raise ApproxlabError(
                f"The 'env' parameter of EnvSampler must be an EnvMap; got {type(env).__name__}."
            )
        h, w = env.height, env.width
        lum = _bilinear_texel_mean(np.maximum(env.luminance(), 0.0))
        omega = env.texel_solid_angles()  # (H,)
        row_power = lum.sum(axis=1) * omega
        total = float(row_power.sum())
        if not total > 0.0:
            raise ApproxlabError(
                f"EnvSampler needs a map with some positive luminance; map '{env.name}' is black."
            )
        self.height, self.width = h, w
        #: Total luminous power sum Y Omega (the normalization of the pdf).
        self.total = total
        self.row_cdf = _cdf(row_power)  # (H + 1,)
        # Rows of zero luminance get a uniform conditional (never selected, kept well defined).
        safe = np.where(lum.sum(axis=1, keepdims=True) > 0, lum, 1.0)
        self.col_cdf = np.ascontiguousarray(np.stack([_cdf(row) for row in safe]))  # (H, W + 1)
        #: Per row, P(row) / Omega_i, (H,): times a texel's conditional probability (its column
        #: CDF step) it gives the texel's pdf, so the reference kernel takes p_e from the CDF
        #: entries that its search has just read instead of loading it from a table.
        self.row_density = np.diff(self.row_cdf) / omega
        #: Solid-angle pdf per texel, (H, W): the density of the inversion as stored, the
        #: product of its two CDF steps over Omega_i. It is Y_ij / total up to the CDFs'
        #: rounding (1e-13 relative typically, 9e-11 at most for the benchmark's sun map, where
        #: a sky texel's step is a small difference of values near 1), and exact for the
        #: sampler that inverts these CDFs, which keeps the estimators unbiased to rounding.
        steps = np.diff(self.col_cdf, axis=1)
        self.texel_pdf = np.ascontiguousarray(steps * self.row_density[:, None])
        self._col_flat = (self.col_cdf + np.arange(h)[:, None]).ravel()
        #: cos theta at the row edges, (H + 1,): cos(pi i / H), theta measured from +y.
        self.cos_edges = np.cos(np.pi * np.arange(h + 1) / h)
        #: Per texel (H, W, 4) float32: the map's RGB and the pdf rounded to float32, the one
        #: record the reference kernel reads per sample (16 bytes, the four texels of a bilinear
        #: lookup in two cache lines). The rounded pdf serves the MIS weights only
        #: (:meth:`mis_pdf`).
        self.texel_records = np.empty((h, w, 4), np.float32)
        self.texel_records[..., :3] = env.pixels
        self.texel_records[..., 3] = self.texel_pdf
        #: Guide tables of the two inversions (16 H and W cells rounded up to powers of
        #: two): (G + 1,) int32 and (H, G + 1), see :func:`guide_table`. Fine enough that
        #: nearly every search ends in the guide's range of one or two bins, which the kernel
        #: decides without a branch (for the benchmark's sun map 99.6% of the row searches and
        #: 98.8% of the column searches; 95% and 76% with 2 H and W / 2 cells), small enough
        #: to stay in cache beside the CDFs: 32 KB for the rows of a 1024 x 512 map, and the
        #: column guide int16 where W allows (1 MB).
        self.row_guide = guide_table(self.row_cdf, _pow2_at_least(16 * h))
        self.col_guide = np.stack([guide_table(c, _pow2_at_least(w)) for c in self.col_cdf]).astype(
            np.int16 if w <= np.iinfo(np.int16).max else np.int32
        )

    def sample(self, u: Any) -> np.ndarray:
        """World directions (..., 3) for u in [0, 1)^2 of shape (..., 2)."""
        u = np.asarray(check_range("u", u, 0.0, 1.0, owner="EnvSampler.sample", high_open=True))
        if u.ndim == 0 or u.shape[-1] != 2:
            raise ApproxlabError(
                "The 'u' parameter of EnvSampler.sample must be an array of shape (..., 2); "
                f"got shape {u.shape}."
            )
        h, w = self.height, self.width
        u0, u1 = u[..., 0], u[..., 1]
        row, t0 = _invert(self.row_cdf, u0, h)
        # The conditional CDFs laid end to end, row i shifted by i, make one sorted array, so a
        # single searchsorted finds the column of every sample at once.
        flat_col, t1 = _invert(self._col_flat, row + u1, self._col_flat.size - 1)
        col = np.clip(flat_col - row * (w + 1), 0, w - 1)
        cos_theta = self.cos_edges[row] + t0 * (self.cos_edges[row + 1] - self.cos_edges[row])
        sin_theta = np.sqrt(np.maximum(0.0, 1.0 - cos_theta * cos_theta))
        phi = 2.0 * np.pi * ((col + t1) / w - 0.5)
        return np.stack([sin_theta * np.sin(phi), cos_theta, -sin_theta * np.cos(phi)], -1)

    def pdf(self, dirs: Any) -> np.ndarray:
        """Solid-angle pdf (...,) at world directions (..., 3)."""
        return self.texel_pdf[_texel_of(self, dirs, "EnvSampler.pdf")]

    def mis_pdf(self, dirs: Any) -> np.ndarray:
        """The pdf rounded to float32 (as float64), (...,), for MIS weights.

        Multiple importance sampling stays unbiased for any weights that sum to 1 at every
        direction (Veach 1997, sec. 9.2.2): the power heuristic evaluated with this p_e in both
        techniques is such a partition of unity, while each technique still divides by its exact
        pdf. Rounding moves the weights by ~1e-7 relative, which changes the variance by as
        little, and halves the memory the reference kernel reads per lookup.
        """
        row, col = _texel_of(self, dirs, "EnvSampler.mis_pdf")
        return self.texel_records[row, col, 3].astype(np.float64)


def _texel_of(sampler: EnvSampler, dirs: Any, owner: str) -> tuple[np.ndarray, np.ndarray]:
    u, v = direction_to_equirect(check_directions("dirs", dirs, owner=owner))
    row = np.minimum((v * sampler.height).astype(np.intp), sampler.height - 1)
    col = np.minimum((u * sampler.width).astype(np.intp), sampler.width - 1)
    return row, col


def _bilinear_texel_mean(lum: np.ndarray) -> np.ndarray:
    """Mean over each texel of the bilinear interpolant of ``lum`` (periodic in u, clamped in v).

    Along one axis the interpolant over texel i runs from (L_{i-1} + L_i) / 2 at its left edge
    through L_i at its centre to (L_i + L_{i+1}) / 2, piecewise linear: its mean is
    L_{i-1} / 8 + 3 L_i / 4 + L_{i+1} / 8. The 2-D mean is the tensor product.
    """
    cols = 0.75 * lum + 0.125 * (np.roll(lum, 1, axis=1) + np.roll(lum, -1, axis=1))
    up = np.concatenate([cols[:1], cols[:-1]])  # clamped: the row beyond a pole is the pole row
    down = np.concatenate([cols[1:], cols[-1:]])
    return 0.75 * cols + 0.125 * (up + down)


def _cdf(weights: np.ndarray) -> np.ndarray:
    """Normalized cumulative sum with a leading 0 and a last entry of exactly 1."""
    c = np.concatenate([[0.0], np.cumsum(weights, dtype=np.float64)])
    c /= c[-1]
    c[-1] = 1.0
    return c


def guide_table(cdf: np.ndarray, cells: int) -> np.ndarray:
    """Chen and Asau's guide table for inverting ``cdf`` (n + 1 entries): entry g (0..cells) is
    the bin of the probability g / cells, min(n - 1, max{k : cdf[k] <= g / cells}).

    For u in [g, g + 1) / cells the bin of u, min(n - 1, max{k : cdf[k] <= u}), lies in
    [guide[g], guide[g + 1]] because both ends are monotone in the probability, so a search in
    that range finds exactly the bin that a search over the whole CDF finds, in expected O(1)
    steps (the range is short wherever u is likely). ``cells`` is a power of two so that
    g = floor(u cells) is exact, hence g / cells <= u.
    """
    if cells < 1 or cells & (cells - 1):
        raise ApproxlabError(
            f"The 'cells' parameter of guide_table must be a power of two; got {cells}."
        )
    n = cdf.size - 1
    k = np.searchsorted(cdf, np.arange(cells + 1) / cells, side="right") - 1
    return np.clip(k, 0, n - 1).astype(np.int32)


def _pow2_at_least(n: int) -> int:
    return 1 << max(0, int(n - 1).bit_length())


def _invert(cdf: np.ndarray, u: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Bin k with cdf[k] <= u < cdf[k + 1] (skipping empty bins) and the position t in it."""
    k = np.clip(np.searchsorted(cdf, u, side="right") - 1, 0, n - 1)
    lo, hi = cdf[k], cdf[k + 1]
    t = np.clip(np.divide(u - lo, hi - lo, out=np.zeros_like(u), where=hi > lo), 0.0, 1.0)
    return k, t
