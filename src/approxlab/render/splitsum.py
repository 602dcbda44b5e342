"""The split-sum shader (Karis 2013): prefiltered radiance times the DFG (scale, bias) pair.

    int L(l) f(v, l) F(v.h) dl  ~  Lp(d, roughness) * (f0 * scale(mu, alpha) + bias(mu, alpha)),

where Lp is the GGX chain of :mod:`approxlab.render.prefilter` (prefiltered under n = v = r) and
(scale, bias) are :func:`approxlab.references.integrals.dfg`; F = 1 (f0 None) gives
scale + bias = E(mu, alpha), the directional albedo. The chain is read along

- ``"reflection"``: r = 2 (n.v) n - v, the split-sum's own assumption;
- ``"dominant"``: Frostbite's dominant direction (Lagarde & de Rousiers 2014, "Moving Frostbite
  to PBR", getSpecularDominantDir): lerp(n, r, s (sqrt(s) + alpha)) with s = 1 - alpha,
  normalized; it leans towards the normal as roughness grows, as the lobe's peak does.

The DFG pair is tabulated once as a shader's 2-D LUT would be (:class:`DFGTable`): an N x N grid
over (mu, roughness) with samples at texel centres ((i + 0.5) / N) and bilinear interpolation
clamped to the edge texels, like a GPU sampler with CLAMP_TO_EDGE.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import numpy as np

from ..errors import ApproxlabError, check_choice, check_positive_int, check_range
from ..references.ggx import G2_KINDS, alpha_from_roughness
from ..references.integrals import dfg
from ..sphere import normalize
from .prefilter import GGXChain
from .scenes import Scene

DIRECTIONS = ("reflection", "dominant")


@dataclass(frozen=True, eq=False)
class DFGTable:
    """scale and bias on an N x N grid of texel centres; rows are mu, columns roughness."""

    size: int
    g2: str
    samples: int
    scale: np.ndarray = field(repr=False)  # (N, N): [mu index, roughness index]
    bias: np.ndarray = field(repr=False)

    @property
    def centres(self) -> np.ndarray:
        """Texel-centre coordinates (i + 0.5) / N of both axes."""
        return (np.arange(self.size) + 0.5) / self.size

    def lookup(self, mu: np.ndarray, roughness: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bilinear (scale, bias) at (mu, roughness) in [0, 1]^2, clamped to the edge texels."""
        mu = np.asarray(check_range("mu", mu, 0.0, 1.0, owner="DFGTable.lookup"), np.float64)
        r = np.asarray(
            check_range("roughness", roughness, 0.0, 1.0, owner="DFGTable.lookup"), np.float64
        )
        mu, r = np.broadcast_arrays(mu, r)
        n = self.size
        x = np.clip(mu * n - 0.5, 0.0, n - 1.0)
        y = np.clip(r * n - 0.5, 0.0, n - 1.0)
        i0 = np.minimum(np.floor(x).astype(np.intp), max(n - 2, 0))
        j0 = np.minimum(np.floor(y).astype(np.intp), max(n - 2, 0))
        i1, j1 = np.minimum(i0 + 1, n - 1), np.minimum(j0 + 1, n - 1)
        fx, fy = x - i0, y - j0

        def interp(t: np.ndarray) -> np.ndarray:
            top = t[i0, j0] * (1.0 - fy) + t[i0, j1] * fy
            bottom = t[i1, j0] * (1.0 - fy) + t[i1, j1] * fy
            return top * (1.0 - fx) + bottom * fx

        return interp(self.scale), interp(self.bias)


@cache
def dfg_table(size: int = 32, *, g2: str = "height-correlated", samples: int = 4096) -> DFGTable:
    """The DFG LUT of ``size`` x ``size`` texels (computed once per argument set, then cached)."""
    size = check_positive_int("size", size, owner="dfg_table", minimum=2)
    check_choice("g2", g2, G2_KINDS, owner="dfg_table")
    samples = check_positive_int("samples", samples, owner="dfg_table")
    c = (np.arange(size) + 0.5) / size
    scale, bias = dfg(c[:, None], alpha_from_roughness(c)[None, :], samples=samples, g2=g2)
    for arr in (scale, bias):
        arr.flags.writeable = False
    return DFGTable(size=size, g2=g2, samples=samples, scale=scale, bias=bias)


def dominant_direction(normal: np.ndarray, reflection: np.ndarray, alpha: float) -> np.ndarray:
    """Frostbite's getSpecularDominantDir, normalized: lerp(n, r, s (sqrt(s) + alpha)).

    s = 1 - alpha. (The original leaves it unnormalized because a cubemap fetch does not care.)
    """
    check_range("alpha", alpha, 0.0, 1.0, owner="dominant_direction")
    s = 1.0 - alpha
    t = s * (np.sqrt(s) + alpha)
    return normalize(normal + t * (reflection - normal))


def shade_split_sum(
    scene: Scene,
    chain: GGXChain,
    *,
    direction: str = "reflection",
    table: DFGTable | None = None,
) -> np.ndarray:
    """Split-sum image (H, W, 3) of ``scene`` from a GGX chain; 0 outside the scene's mask.

    ``table`` defaults to ``dfg_table()`` (32 x 32, height-correlated G2, 4096 samples).
    """
    if not isinstance(scene, Scene):
        raise ApproxlabError(
            f"The 'scene' parameter of shade_split_sum must be a Scene; got {type(scene).__name__}."
        )
    if not isinstance(chain, GGXChain):
        raise ApproxlabError(
            "The 'chain' parameter of shade_split_sum must be a GGXChain (prefilter_ggx); got "
            f"{type(chain).__name__}."
        )
    check_choice("direction", direction, DIRECTIONS, owner="shade_split_sum")
    table = dfg_table() if table is None else table
    m = scene.mask
    r = scene.reflection[m]
    d = r if direction == "reflection" else dominant_direction(scene.normal[m], r, scene.alpha)
    radiance = chain.sample(d, scene.roughness)
    scale, bias = table.lookup(scene.mu[m], scene.roughness)
    f0 = np.ones(3) if scene.f0 is None else np.asarray(scene.f0)
    # F = 1 is f0 = 1 in f0 * scale + bias.
    out = np.zeros((*scene.shape, 3))
    out[m] = radiance * (f0 * scale[:, None] + bias[:, None])
    return out
