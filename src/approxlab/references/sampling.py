"""Direction samplers on the sphere, each paired with its solid-angle pdf.

Every sampler maps u in [0, 1)^2 (shape (..., 2)) to unit directions (..., 3) in the shading frame
(n = +z) and has ``.sample(u, v=None)`` and ``.pdf(dirs, v=None)``; the GGX samplers need the view
``v`` (the view-independent ones have no use for it). :data:`SAMPLERS` lists them all so that one
parametrized test (chi-square, normalization) covers every sampler.

A sampler that cannot produce a direction (a GGX sampler with the view at or below the horizon)
returns the zero vector there, and its pdf is 0 there (Mitsuba's "invalid sample" convention).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numba import njit

from ..errors import ApproxlabError, check_directions, check_range
from ..sphere import dot, normalize, reflect, uniform_sphere
from .ggx import _div, _ndf, _q, check_alpha


def _check_u(u: Any, owner: str) -> np.ndarray:
    u = np.asarray(check_range("u", u, 0.0, 1.0, owner=owner, high_open=True), dtype=np.float64)
    if u.ndim == 0 or u.shape[-1] != 2:
        raise ApproxlabError(
            f"The 'u' parameter of {owner} must be an array of shape (..., 2); got shape {u.shape}."
        )
    return u


def _polar(cos_theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    sin_theta = np.sqrt(np.maximum(0.0, 1.0 - cos_theta * cos_theta))
    return np.stack([sin_theta * np.cos(phi), sin_theta * np.sin(phi), cos_theta], -1)


# ---------------------------------------------------------------------------------------------
# GGX visible normals (Heitz 2018, "Sampling the GGX Distribution of Visible Normals", JCGT 7(4)).
#
# Derivation: stretching the configuration by (alpha, alpha, 1) turns GGX into the alpha = 1
# distribution (a hemisphere of normals); the visible normals of a hemisphere seen from the
# stretched view V_h are the projected area it shows to V_h, i.e. a uniform disk perpendicular to
# V_h, of which only the part 0.5 (1 + V_h.z) in front of the base plane is the hemisphere itself
# (the rest is the half-disk warped onto it: t2 -> lerp(sqrt(1 - t1^2), t2, s)). Lifting the disk
# point onto the hemisphere and un-stretching the normal gives h with density
#     D_v(h) = G1(v) max(0, v.h) D(h) / v_z.
# Reflection l = 2 (v.h) h - v has Jacobian dh/dl = 1 / (4 v.h), so
#     pdf(l) = G1(v) D(h) / (4 v_z) = D(h) / (2 (v_z + q_v))     (G1(v) / v_z = 2 / (v_z + q_v)),
# finite as v_z -> 0 and non-zero also where l falls below the horizon (that mass is on the sphere).
# ---------------------------------------------------------------------------------------------


def _sample_visible_normal(v: np.ndarray, alpha: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Microfacet normals h with density D_v(h) (for v_z > 0; see the derivation above).

    Written per component (no (..., 3) temporaries): it is the hot loop of the integrals.
    """
    # stretched view V_h
    sx, sy, sz = alpha * v[..., 0], alpha * v[..., 1], v[..., 2]
    inv = _div(1.0, np.sqrt(sx * sx + sy * sy + sz * sz))
    sx, sy, sz = sx * inv, sy * inv, sz * inv
    # orthonormal basis (T1, T2, V_h), T1 = normalize(z x V_h) or x when V_h = z
    lensq = sx * sx + sy * sy
    inv_len = _div(1.0, np.sqrt(lensq))
    t1x, t1y = np.where(lensq > 0, -sy * inv_len, 1.0), sx * inv_len
    t2x, t2y, t2z = -sz * t1y, sz * t1x, sx * t1y - sy * t1x  # V_h x T1
    # uniform disk point, warped onto the visible half-disk, lifted onto the hemisphere
    r = np.sqrt(u[..., 0])
    phi = 2.0 * np.pi * u[..., 1]
    p1, p2 = r * np.cos(phi), r * np.sin(phi)
    s = 0.5 * (1.0 + sz)
    p2 = (1.0 - s) * np.sqrt(np.maximum(0.0, 1.0 - p1 * p1)) + s * p2
    p3 = np.sqrt(np.maximum(0.0, 1.0 - p1 * p1 - p2 * p2))
    # back to the unstretched configuration
    hx = alpha * (p1 * t1x + p2 * t2x + p3 * sx)
    hy = alpha * (p1 * t1y + p2 * t2y + p3 * sy)
    hz = np.maximum(0.0, p2 * t2z + p3 * sz)
    inv = _div(1.0, np.sqrt(hx * hx + hy * hy + hz * hz))
    return np.stack([hx * inv, hy * inv, hz * inv], -1)


def _sample_vndf(v: np.ndarray, alpha: np.ndarray, u: np.ndarray) -> np.ndarray:
    l = reflect(v, _sample_visible_normal(v, alpha, u))
    return np.where((v[..., 2] > 0)[..., None], l, 0.0)


def sample_vndf(v: Any, alpha: Any, u: Any) -> np.ndarray:
    """Reflected directions l = reflect(v, h) with h drawn from GGX's visible normals."""
    v = check_directions("v", v, owner="sample_vndf")
    alpha = check_alpha(alpha, "sample_vndf")
    u = _check_u(u, "sample_vndf")
    return _sample_vndf(v, alpha, u)


def _pdf_vndf(v: np.ndarray, l: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    a2 = alpha * alpha
    h = normalize(v + l)
    vz = v[..., 2]
    return _div(_ndf(h, a2), 2.0 * (vz + _q(v, a2)), vz > 0)


def pdf_vndf(v: Any, l: Any, alpha: Any) -> np.ndarray:
    """Solid-angle pdf of :func:`sample_vndf`: D(h) G1(v) / (4 v_z), h = normalize(v + l)."""
    v = check_directions("v", v, owner="pdf_vndf")
    l = check_directions("l", l, owner="pdf_vndf")
    alpha = check_alpha(alpha, "pdf_vndf")
    return _pdf_vndf(v, l, alpha)


@njit(cache=True)
def _vndf_kernel(v, alpha, u, out):  # pragma: no cover - compiled
    """:func:`_sample_vndf` for one view v (3,) and scalar alpha, point by point into out (N, 3).

    The same operations in the same order as the array version (so the same numbers up to the
    last bit of libm's sin/cos), without its ~20 (N,) temporaries: a fitting cell draws 30k
    points, and the array version was most of the cost of building its point set.
    """
    if v[2] <= 0.0:
        out[:] = 0.0
        return
    sx, sy, sz = alpha * v[0], alpha * v[1], v[2]
    norm = np.sqrt(sx * sx + sy * sy + sz * sz)
    inv = 1.0 / norm if norm > 0.0 else 0.0
    sx, sy, sz = sx * inv, sy * inv, sz * inv
    lensq = sx * sx + sy * sy
    inv_len = 1.0 / np.sqrt(lensq) if lensq > 0.0 else 0.0
    t1x = -sy * inv_len if lensq > 0.0 else 1.0
    t1y = sx * inv_len
    t2x, t2y, t2z = -sz * t1y, sz * t1x, sx * t1y - sy * t1x
    s = 0.5 * (1.0 + sz)
    for n in range(u.shape[0]):
        r = np.sqrt(u[n, 0])
        phi = 2.0 * np.pi * u[n, 1]
        p1, p2 = r * np.cos(phi), r * np.sin(phi)
        p2 = (1.0 - s) * np.sqrt(max(0.0, 1.0 - p1 * p1)) + s * p2
        p3 = np.sqrt(max(0.0, 1.0 - p1 * p1 - p2 * p2))
        hx = alpha * (p1 * t1x + p2 * t2x + p3 * sx)
        hy = alpha * (p1 * t1y + p2 * t2y + p3 * sy)
        hz = max(0.0, p2 * t2z + p3 * sz)
        hn = np.sqrt(hx * hx + hy * hy + hz * hz)
        inv = 1.0 / hn if hn > 0.0 else 0.0
        hx, hy, hz = hx * inv, hy * inv, hz * inv
        vh2 = 2.0 * (v[0] * hx + v[1] * hy + v[2] * hz)
        out[n, 0] = vh2 * hx - v[0]
        out[n, 1] = vh2 * hy - v[1]
        out[n, 2] = vh2 * hz - v[2]


@njit(cache=True)
def _pdf_vndf_kernel(v, dirs, alpha, out):  # pragma: no cover - compiled
    """:func:`_pdf_vndf` for one view v (3,) and scalar alpha at dirs (N, 3), into out (N,)."""
    a2 = alpha * alpha
    vz = v[2]
    qv = np.sqrt(vz * vz + a2 * (v[0] * v[0] + v[1] * v[1]))
    den2 = 2.0 * (vz + qv)
    for n in range(dirs.shape[0]):
        hx, hy, hz = v[0] + dirs[n, 0], v[1] + dirs[n, 1], v[2] + dirs[n, 2]
        hn = np.sqrt(hx * hx + hy * hy + hz * hz)
        if vz <= 0.0 or hn <= 0.0 or den2 <= 0.0:
            out[n] = 0.0
            continue
        hx, hy, hz = hx / hn, hy / hn, hz / hn
        dd = hx * hx + hy * hy + a2 * hz * hz
        d = a2 / (np.pi * dd * dd) if hz > 0.0 and dd > 0.0 else 0.0
        out[n] = d / den2


def vndf_directions(v: np.ndarray, alpha: float, u: np.ndarray) -> np.ndarray:
    """:meth:`VNDFSampler.sample` for one view ``v`` (3,) and scalar ``alpha`` (the fused
    kernel); u (N, 2) -> directions (N, 3). Inputs are the caller's to validate."""
    out = np.empty((u.shape[0], 3))
    _vndf_kernel(np.ascontiguousarray(v, dtype=np.float64), float(alpha),
                 np.ascontiguousarray(u, dtype=np.float64), out)  # fmt: skip
    return out


def vndf_pdf(v: np.ndarray, dirs: np.ndarray, alpha: float) -> np.ndarray:
    """:meth:`VNDFSampler.pdf` for one view ``v`` (3,) and scalar ``alpha`` at dirs (N, 3)
    (the fused kernel). Inputs are the caller's to validate."""
    out = np.empty(dirs.shape[0])
    _pdf_vndf_kernel(np.ascontiguousarray(v, dtype=np.float64),
                     np.ascontiguousarray(dirs, dtype=np.float64), float(alpha), out)  # fmt: skip
    return out


class Sampler:
    """Common interface; subclasses set ``name`` and whether they need ``alpha`` and ``v``."""

    name: ClassVar[str]
    uses_alpha: ClassVar[bool] = False
    uses_view: ClassVar[bool] = False

    def _view(self, v: Any) -> np.ndarray:
        if v is None:
            raise ApproxlabError(
                f"The 'v' parameter of {type(self).__name__} must be a view direction of shape "
                "(..., 3); got None."
            )
        return check_directions("v", v, owner=type(self).__name__)

    def sample(self, u: Any, v: Any = None) -> np.ndarray:
        raise NotImplementedError

    def pdf(self, dirs: Any, v: Any = None) -> np.ndarray:
        raise NotImplementedError


class UniformSphere(Sampler):
    """Uniform on the sphere. z = 1 - 2 u0 is uniform because the area between two heights is
    proportional to their distance (Archimedes); phi = 2 pi u1. pdf = 1 / (4 pi)."""

    name = "uniform-sphere"

    def sample(self, u: Any, v: Any = None) -> np.ndarray:
        return uniform_sphere(_check_u(u, "UniformSphere"))

    def pdf(self, dirs: Any, v: Any = None) -> np.ndarray:
        dirs = check_directions("dirs", dirs, owner="UniformSphere")
        return np.full(dirs.shape[:-1], 1.0 / (4.0 * np.pi))


class UniformHemisphere(Sampler):
    """Uniform on the upper hemisphere: z = u0 (same argument as the sphere), phi = 2 pi u1.
    pdf = 1 / (2 pi) for z > 0, else 0."""

    name = "uniform-hemisphere"

    def sample(self, u: Any, v: Any = None) -> np.ndarray:
        u = _check_u(u, "UniformHemisphere")
        return _polar(u[..., 0], 2.0 * np.pi * u[..., 1])

    def pdf(self, dirs: Any, v: Any = None) -> np.ndarray:
        dirs = check_directions("dirs", dirs, owner="UniformHemisphere")
        return np.where(dirs[..., 2] > 0, 1.0 / (2.0 * np.pi), 0.0)


class CosineHemisphere(Sampler):
    """Cosine-weighted hemisphere (Malley): a uniform disk point (r = sqrt(u0), phi = 2 pi u1)
    lifted to z = sqrt(1 - r^2); the disk's uniform area density projects to cos theta / pi."""

    name = "cosine-hemisphere"

    def sample(self, u: Any, v: Any = None) -> np.ndarray:
        u = _check_u(u, "CosineHemisphere")
        return _polar(np.sqrt(1.0 - u[..., 0]), 2.0 * np.pi * u[..., 1])

    def pdf(self, dirs: Any, v: Any = None) -> np.ndarray:
        dirs = check_directions("dirs", dirs, owner="CosineHemisphere")
        return np.maximum(dirs[..., 2], 0.0) / np.pi


class NDFSampler(Sampler):
    """GGX normals h ~ D(h) cos theta_h, reflected: l = reflect(v, h).

    The marginal of D(h) cos theta_h in theta is alpha^2 2 tan theta sec^2 theta dtheta /
    (alpha^2 + tan^2 theta)^2, whose CDF is tan^2 / (alpha^2 + tan^2); inverting gives
    tan^2 theta_h = alpha^2 u0 / (1 - u0), phi = 2 pi u1. With dh/dl = 1 / (4 |v.h|),
    pdf(l) = D(h) h_z / (4 |v.h|), where h = +-normalize(v + l) is the upper-hemisphere one
    (reflection about h and -h coincide). l may fall below the horizon; that mass stays on the
    sphere.
    """

    name = "ggx-ndf"
    uses_alpha = True
    uses_view = True

    def __init__(self, alpha: Any) -> None:
        self.alpha = check_alpha(alpha, "NDFSampler")

    def sample(self, u: Any, v: Any = None) -> np.ndarray:
        v = self._view(v)
        u = _check_u(u, "NDFSampler")
        tan2 = self.alpha**2 * u[..., 0] / (1.0 - u[..., 0])
        h = _polar(1.0 / np.sqrt(1.0 + tan2), 2.0 * np.pi * u[..., 1])
        return reflect(v, h)

    def pdf(self, dirs: Any, v: Any = None) -> np.ndarray:
        v = self._view(v)
        dirs = check_directions("dirs", dirs, owner="NDFSampler")
        h = normalize(v + dirs)
        h = np.where((h[..., 2] < 0)[..., None], -h, h)
        return _div(_ndf(h, self.alpha**2) * h[..., 2], 4.0 * np.abs(dot(v, h)))


class VNDFSampler(Sampler):
    """GGX visible normals, reflected (see the derivation above :func:`sample_vndf`)."""

    name = "ggx-vndf"
    uses_alpha = True
    uses_view = True

    def __init__(self, alpha: Any) -> None:
        self.alpha = check_alpha(alpha, "VNDFSampler")

    def sample(self, u: Any, v: Any = None) -> np.ndarray:
        v = self._view(v)
        return _sample_vndf(v, self.alpha, _check_u(u, "VNDFSampler"))

    def pdf(self, dirs: Any, v: Any = None) -> np.ndarray:
        v = self._view(v)
        return _pdf_vndf(v, check_directions("dirs", dirs, owner="VNDFSampler"), self.alpha)


#: Every sampler by name; construct with ``cls(alpha)`` when ``cls.uses_alpha``, else ``cls()``.
SAMPLERS: dict[str, type[Sampler]] = {
    cls.name: cls
    for cls in (UniformSphere, UniformHemisphere, CosineHemisphere, NDFSampler, VNDFSampler)
}
