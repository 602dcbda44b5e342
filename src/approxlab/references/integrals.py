"""Integrals of the GGX lobe over the sphere by QMC: directional albedo and the split-sum DFG pair.

Estimator (Heitz 2018; the one Filament's libibl and Karis 2013 use). Drawing l with the VNDF
sampler, pdf(l) = G1(v) D(h) / (4 v_z), and the lobe f = D G2 F / (4 v_z) give the weight

    f / pdf = F(v.h) G2(v, l) / G1(v)      for l_z > 0 (0 below the horizon, where f = 0),

which is bounded by 1 and smooth, so 4096 scrambled Sobol points give about 1e-4 accuracy.
With Schlick's F = f0 (1 - Fc) + Fc, Fc = (1 - v.h)^5, the integral splits into

    int f F = f0 * scale + bias,   scale = int f|_{F=1} (1 - Fc),   bias = int f|_{F=1} Fc.

Every cell uses the same point set (``sphere.sobol_points(samples, 2, seed=seed)``), so results are
deterministic for a fixed seed and smooth across the (mu, alpha) domain. mu = 0 gives 0 (the lobe's
grazing convention).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import check_choice, check_positive_int, check_range
from ..sphere import dot, reflect, sobol_points, view_direction
from .ggx import G2_KINDS, _div, _g1, _g2, check_alpha
from .sampling import _sample_visible_normal

_CHUNK_SAMPLES = 1 << 18  # cells x samples evaluated per numpy pass, to bound memory


def _moments(
    mu: Any, alpha: Any, samples: int, g2: str, seed: int, owner: str, fresnel: bool
) -> tuple[np.ndarray, ...]:
    """Per cell: mean of w = G2/G1(v) (``fresnel`` False) or of (w (1 - Fc), w Fc)."""
    mu = np.asarray(check_range("mu", mu, 0.0, 1.0, owner=owner), dtype=np.float64)
    alpha = check_alpha(alpha, owner)
    samples = check_positive_int("samples", samples, owner=owner)
    g2 = check_choice("g2", g2, G2_KINDS, owner=owner)
    shape = np.broadcast_shapes(mu.shape, alpha.shape)
    mu_flat = np.broadcast_to(mu, shape).ravel()
    alpha_flat = np.broadcast_to(alpha, shape).ravel()
    u = sobol_points(samples, 2, seed=seed)[None]  # (1, N, 2), shared by every cell
    outputs = [np.empty(mu_flat.size) for _ in range(2 if fresnel else 1)]
    step = max(1, _CHUNK_SAMPLES // samples)
    for s in range(0, mu_flat.size, step):
        sl = slice(s, s + step)
        v = view_direction(mu_flat[sl])[:, None, :]  # (C, 1, 3)
        a = alpha_flat[sl][:, None]  # (C, 1)
        a2 = a * a
        h = _sample_visible_normal(v, a, u)  # (C, N, 3)
        l = reflect(v, h)
        weight = _div(_g2(v, l, a2, g2), _g1(v, a2), (l[..., 2] > 0) & (v[..., 2] > 0))
        if fresnel:
            fc = (1.0 - np.clip(dot(v, h), 0.0, 1.0)) ** 5
            outputs[0][sl] = np.mean(weight * (1.0 - fc), axis=-1)
            outputs[1][sl] = np.mean(weight * fc, axis=-1)
        else:
            outputs[0][sl] = np.mean(weight, axis=-1)
    return tuple(out.reshape(shape) for out in outputs)


def albedo(
    mu: Any,
    alpha: Any,
    *,
    samples: int = 4096,
    g2: str = "height-correlated",
    seed: int = 0,
) -> np.ndarray:
    """Directional albedo E(mu, alpha) = int f(v, l) dl with F = 1 (mu, alpha broadcast)."""
    return _moments(mu, alpha, samples, g2, seed, "albedo", fresnel=False)[0]


def dfg(
    mu: Any,
    alpha: Any,
    *,
    samples: int = 4096,
    g2: str = "height-correlated",
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """The split-sum pair (scale, bias): int f F_schlick(f0) dl = f0 * scale + bias."""
    scale, bias = _moments(mu, alpha, samples, g2, seed, "dfg", fresnel=True)
    return scale, bias
