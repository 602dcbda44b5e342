"""Directions, frames and point sets on the unit sphere.

Conventions (DESIGN.md): the shading normal is +z; the view direction lies in the xz-plane,
v = (sin theta_v, 0, cos theta_v) with mu = cos theta_v. Directions are float arrays of shape
(..., 3) and every function vectorizes over the leading axes.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import qmc

from .errors import check_positive_int, check_range


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product over the last axis."""
    return np.einsum("...i,...i->...", a, b)


def normalize(w: np.ndarray) -> np.ndarray:
    """Unit vectors along ``w``; zero vectors stay zero (never NaN)."""
    w = np.asarray(w, dtype=np.float64)
    n = np.linalg.norm(w, axis=-1, keepdims=True)
    return np.divide(w, n, out=np.zeros_like(w), where=n > 0)


def view_direction(mu: np.ndarray | float) -> np.ndarray:
    """The view vector v = (sqrt(1 - mu^2), 0, mu) for mu = cos theta_v in [0, 1]."""
    mu = np.asarray(check_range("mu", mu, 0.0, 1.0), dtype=np.float64)
    s = np.sqrt(np.maximum(0.0, 1.0 - mu * mu))
    return np.stack([s, np.zeros_like(mu), mu], axis=-1)


def reflect(v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Mirror reflection of ``v`` (pointing away from the surface) about ``n``: 2 (v.n) n - v."""
    return 2.0 * dot(v, n)[..., None] * n - v


def spherical_to_cartesian(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Unit vector at polar angle ``theta`` from +z and azimuth ``phi`` from +x towards +y."""
    st = np.sin(theta)
    return np.stack(np.broadcast_arrays(st * np.cos(phi), st * np.sin(phi), np.cos(theta)), -1)


def cartesian_to_spherical(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(theta, phi) of unit vectors; phi in (-pi, pi]."""
    w = np.asarray(w, dtype=np.float64)
    theta = np.arccos(np.clip(w[..., 2], -1.0, 1.0))
    phi = np.arctan2(w[..., 1], w[..., 0])
    return theta, phi


def orthonormal_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (t, b) with (t, b, n) right-handed, continuous except at n = -z.

    Duff et al. 2017, "Building an Orthonormal Basis, Revisited" (branchless, no NaN).
    """
    n = np.asarray(n, dtype=np.float64)
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    sign = np.where(z >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + z)
    b = x * y * a
    t = np.stack([1.0 + sign * x * x * a, sign * b, -sign * x], -1)
    bt = np.stack([b, sign + y * y * a, -y], -1)
    return t, bt


def to_local(w: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Express world directions ``w`` in the frame whose z-axis is ``n``."""
    t, b = orthonormal_basis(n)
    return np.stack([dot(w, t), dot(w, b), dot(w, n)], -1)


def to_world(w_local: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_local`."""
    t, b = orthonormal_basis(n)
    return w_local[..., 0:1] * t + w_local[..., 1:2] * b + w_local[..., 2:3] * np.asarray(n, float)


def sobol_points(n: int, dim: int = 2, *, seed: int = 0) -> np.ndarray:
    """``n`` scrambled Sobol points in [0, 1)^dim, deterministic for a given seed.

    ``n`` should be a power of two for the balance properties of the sequence; other counts are
    allowed (the first ``n`` points of the next power of two).
    """
    n = check_positive_int("n", n, owner="sobol_points")
    dim = check_positive_int("dim", dim, owner="sobol_points")
    engine = qmc.Sobol(d=dim, scramble=True, seed=np.random.default_rng(seed))
    m = int(np.ceil(np.log2(n)))
    pts = engine.random_base2(m)[:n]
    # Keep strictly inside (0, 1): samplers take logs and square roots of these.
    return np.clip(pts, 1e-12, 1.0 - 1e-12)


def uniform_sphere(u: np.ndarray) -> np.ndarray:
    """Area-preserving map of [0,1)^2 onto the sphere (pdf 1 / (4 pi))."""
    z = 1.0 - 2.0 * u[..., 0]
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = 2.0 * np.pi * u[..., 1]
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], -1)


def sobol_directions(n: int, *, seed: int = 0) -> np.ndarray:
    """``n`` well-spread directions on the sphere (scrambled Sobol, equal-area map)."""
    return uniform_sphere(sobol_points(n, 2, seed=seed))
