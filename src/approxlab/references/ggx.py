"""The GGX (Trowbridge-Reitz) microfacet reference: NDF, Smith masking, Fresnel and the lobe.

Shading frame n = +z; directions are unit float64 arrays of shape (..., 3); ``alpha`` broadcasts
against the leading axes. The lobe is the BRDF times the cosine,

    f(v, l) = D(h) G2(v, l) F(v.h) / (4 n.v),   h = normalize(v + l),

for v and l strictly above the surface and 0 otherwise (pbrt/Mitsuba convention: grazing or
lower-hemisphere geometry gives 0, never NaN).

Numerics. Everything is written with q(w) = sqrt(w_z^2 + alpha^2 (w_x^2 + w_y^2)) = |w_z| (1 + 2
Lambda(w)), which removes the 1/cos theta of tan theta and the cancellation in
sqrt(1 + alpha^2 tan^2) - 1:

    Lambda(w) = alpha^2 (w_x^2 + w_y^2) / (2 |w_z| (q + |w_z|))
    G1(w)     = 2 |w_z| / (|w_z| + q)
    G2_hc     = 1 / (1 + Lambda_v + Lambda_l) = 2 |v_z| |l_z| / (q_v |l_z| + q_l |v_z|)
    f_hc      = D l_z F / (2 (q_v l_z + q_l v_z))          (the 1/(4 v_z) cancels)
    f_sep     = D G1(l) F / (2 (v_z + q_v))
    D(h)      = alpha^2 / (pi (h_x^2 + h_y^2 + alpha^2 h_z^2)^2)   (no 1 - cos^2 cancellation)

The fast lobe is a fused numba kernel of these forms; :func:`lobe_reference` composes the public
D, G2 and F literally and is kept beside it as the brute-force check.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from ..errors import ApproxlabError, check_choice, check_directions, check_range
from ..sphere import normalize

#: Floor on GGX alpha (alpha = max(roughness^2, ALPHA_MIN), i.e. roughness 0.01). Below it the
#: lobe is a near-delta (D(n) = 1 / (pi alpha^2) = 3.2e7 sr^-1 at the floor) that no sampled
#: quadrature or fitted table resolves, while float64 stays far from overflow and underflow in
#: every formula here (the smallest intermediate, alpha^2 h_z^2, is 1e-8).
ALPHA_MIN = 1e-4

#: The Smith G2 variants: height-correlated (Heitz 2014, the default) and separable G1(v) G1(l).
G2_KINDS = ("height-correlated", "separable")


def alpha_from_roughness(roughness: Any, *, owner: str = "alpha_from_roughness") -> Any:
    """GGX alpha = max(roughness^2, ALPHA_MIN) for perceptual roughness in [0, 1]."""
    r = np.asarray(check_range("roughness", roughness, 0.0, 1.0, owner=owner), dtype=np.float64)
    return np.maximum(r * r, ALPHA_MIN)


def check_alpha(alpha: Any, owner: str) -> np.ndarray:
    """``alpha`` as float64, or raise unless it lies in [ALPHA_MIN, 1]."""
    return np.asarray(check_range("alpha", alpha, ALPHA_MIN, 1.0, owner=owner), dtype=np.float64)


def _div(num: np.ndarray, den: np.ndarray, mask: np.ndarray | bool = True) -> np.ndarray:
    """num / den where ``mask`` and den > 0, else 0 (no warnings, never NaN)."""
    num, den = np.broadcast_arrays(np.asarray(num, np.float64), np.asarray(den, np.float64))
    return np.divide(num, den, out=np.zeros(num.shape), where=(den > 0) & mask)


def _q(w: np.ndarray, a2: np.ndarray) -> np.ndarray:
    """q(w) = sqrt(w_z^2 + alpha^2 (w_x^2 + w_y^2)) = |w_z| (1 + 2 Lambda(w))."""
    return np.sqrt(w[..., 2] ** 2 + a2 * (w[..., 0] ** 2 + w[..., 1] ** 2))


def _ndf(h: np.ndarray, a2: np.ndarray) -> np.ndarray:
    den = h[..., 0] ** 2 + h[..., 1] ** 2 + a2 * h[..., 2] ** 2
    return _div(a2, np.pi * den * den, h[..., 2] > 0)


def _g1(w: np.ndarray, a2: np.ndarray) -> np.ndarray:
    az = np.abs(w[..., 2])
    return _div(2.0 * az, az + _q(w, a2))


def _g2(v: np.ndarray, l: np.ndarray, a2: np.ndarray, kind: str) -> np.ndarray:
    if kind == "separable":
        return _g1(v, a2) * _g1(l, a2)
    vz, lz = np.abs(v[..., 2]), np.abs(l[..., 2])
    return _div(2.0 * vz * lz, _q(v, a2) * lz + _q(l, a2) * vz)


def ndf(h: Any, alpha: Any) -> np.ndarray:
    """GGX normal distribution D(h) in sr^-1 (0 for h_z <= 0); int D(h) h_z dh = 1."""
    h = check_directions("h", h, owner="ndf")
    alpha = check_alpha(alpha, "ndf")
    return _ndf(h, alpha * alpha)


def smith_lambda(w: Any, alpha: Any) -> np.ndarray:
    """Smith Lambda(w) = (sqrt(1 + alpha^2 tan^2 theta) - 1) / 2; +inf exactly at the horizon."""
    w = check_directions("w", w, owner="smith_lambda")
    alpha = check_alpha(alpha, "smith_lambda")
    a2 = alpha * alpha
    az = np.abs(w[..., 2])
    num, den = np.broadcast_arrays(
        a2 * (w[..., 0] ** 2 + w[..., 1] ** 2), 2.0 * az * (_q(w, a2) + az)
    )
    out = np.where(num > 0, np.inf, 0.0)
    return np.divide(num, den, out=out, where=den > 0)


def g1(w: Any, alpha: Any) -> np.ndarray:
    """Smith masking G1(w) = 1 / (1 + Lambda(w)); 0 at the horizon."""
    w = check_directions("w", w, owner="g1")
    alpha = check_alpha(alpha, "g1")
    return _g1(w, alpha * alpha)


def g2(v: Any, l: Any, alpha: Any, kind: str = "height-correlated") -> np.ndarray:
    """Smith masking-shadowing G2: height-correlated 1/(1 + Lambda_v + Lambda_l) or G1(v) G1(l)."""
    v = check_directions("v", v, owner="g2")
    l = check_directions("l", l, owner="g2")
    alpha = check_alpha(alpha, "g2")
    kind = check_choice("kind", kind, G2_KINDS, owner="g2")
    return _g2(v, l, alpha * alpha, kind)


def _fresnel(cos_theta: np.ndarray, f0: np.ndarray) -> np.ndarray:
    c = np.clip(cos_theta, 0.0, 1.0)
    return f0 + (1.0 - f0) * (1.0 - c) ** 5


def fresnel_schlick(cos_theta: Any, f0: Any) -> np.ndarray:
    """Schlick's Fresnel F = f0 + (1 - f0) (1 - cos theta)^5, cos theta clamped to [0, 1]."""
    f0 = np.asarray(check_range("f0", f0, 0.0, 1.0, owner="fresnel_schlick"), dtype=np.float64)
    cos_theta = np.asarray(
        check_range("cos_theta", cos_theta, -1.0, 1.0, owner="fresnel_schlick"), dtype=np.float64
    )
    return _fresnel(cos_theta, f0)


def _check_lobe_args(
    v: Any, l: Any, alpha: Any, g2: str, f0: Any, owner: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str, np.ndarray | None]:
    v = check_directions("v", v, owner=owner)
    l = check_directions("l", l, owner=owner)
    alpha = check_alpha(alpha, owner)
    g2 = check_choice("g2", g2, G2_KINDS, owner=owner)
    if f0 is not None:
        f0 = np.asarray(check_range("f0", f0, 0.0, 1.0, owner=owner), dtype=np.float64)
    return v, l, alpha, g2, f0


def lobe_reference(
    v: Any, l: Any, alpha: Any, *, g2: str = "height-correlated", f0: Any = None
) -> np.ndarray:
    """Brute-force lobe D(h) G2(v, l) F / (4 n.v), composed from the public pieces.

    Kept beside the fused kernel of :func:`lobe` as its independent check (and the benchmark's
    baseline).
    """
    v, l, alpha, g2, f0 = _check_lobe_args(v, l, alpha, g2, f0, "lobe_reference")
    a2 = alpha * alpha
    h = normalize(v + l)
    fresnel = 1.0 if f0 is None else _fresnel(np.einsum("...i,...i->...", v, h), f0)
    above = (v[..., 2] > 0) & (l[..., 2] > 0)
    return _div(_ndf(h, a2) * _g2(v, l, a2, g2) * fresnel, 4.0 * v[..., 2], above)


@njit(cache=True, fastmath=False)
def _lobe_kernel(v, l, alpha, f0, use_f0, separable, out):  # pragma: no cover - compiled
    """Fused lobe over flat (M, 3) v, l and (M,) alpha, f0 (see the module docstring)."""
    for i in range(out.shape[0]):
        vx, vy, vz = v[i, 0], v[i, 1], v[i, 2]
        lx, ly, lz = l[i, 0], l[i, 1], l[i, 2]
        if vz <= 0.0 or lz <= 0.0:
            out[i] = 0.0
            continue
        a2 = alpha[i] * alpha[i]
        hx, hy, hz = vx + lx, vy + ly, vz + lz
        hn2 = hx * hx + hy * hy + hz * hz
        # D of the unnormalized h: alpha^2 |h|^4 / (pi (h_x^2 + h_y^2 + alpha^2 h_z^2)^2)
        dd = hx * hx + hy * hy + a2 * hz * hz
        d = a2 * hn2 * hn2 / (np.pi * dd * dd)
        qv = np.sqrt(vz * vz + a2 * (vx * vx + vy * vy))
        ql = np.sqrt(lz * lz + a2 * (lx * lx + ly * ly))
        if separable:
            val = d * (2.0 * lz / (lz + ql)) / (2.0 * (vz + qv))
        else:
            val = d * lz / (2.0 * (qv * lz + ql * vz))
        if use_f0:
            c = (vx * hx + vy * hy + vz * hz) / np.sqrt(hn2)
            c = min(max(c, 0.0), 1.0)
            val *= f0[i] + (1.0 - f0[i]) * (1.0 - c) ** 5
        out[i] = val


def lobe(
    v: Any, l: Any, alpha: Any, *, g2: str = "height-correlated", f0: Any = None
) -> np.ndarray:
    """The GGX lobe f(v, l) = D(h) G2(v, l) F / (4 n.v) for v_z, l_z > 0, else 0.

    F = 1 when ``f0`` is None, else Schlick's F(v.h) with that f0. ``alpha`` and ``f0`` broadcast
    against the leading axes of ``v`` and ``l``.
    """
    v, l, alpha, g2, f0 = _check_lobe_args(v, l, alpha, g2, f0, "lobe")
    extra = [f0] if f0 is not None else []
    shape = np.broadcast_shapes(v.shape[:-1], l.shape[:-1], alpha.shape, *(x.shape for x in extra))
    flat = lambda x, tail: np.ascontiguousarray(  # noqa: E731
        np.broadcast_to(x, shape + tail).reshape((-1, *tail))
    )
    out = np.empty(int(np.prod(shape, dtype=np.int64)))
    f0_flat = flat(f0, ()) if f0 is not None else np.zeros(1)
    _lobe_kernel(
        flat(v, (3,)), flat(l, (3,)), flat(alpha, ()), f0_flat, f0 is not None,
        g2 == "separable", out,
    )  # fmt: skip
    return out.reshape(shape)


class GGX:
    """The GGX reflection lobe with VNDF importance sampling (Heitz 2018).

    Give exactly one of ``roughness`` (perceptual, in [0, 1]; alpha = max(r^2, ALPHA_MIN)) or
    ``alpha`` (in [ALPHA_MIN, 1]). ``g2`` names the Smith G2; ``f0`` None means F = 1.
    """

    def __init__(
        self,
        roughness: Any = None,
        *,
        alpha: Any = None,
        g2: str = "height-correlated",
        f0: Any = None,
    ) -> None:
        if (roughness is None) == (alpha is None):
            raise ApproxlabError(
                "GGX takes exactly one of the 'roughness' and 'alpha' parameters; got "
                f"roughness={roughness!r}, alpha={alpha!r}."
            )
        if roughness is not None:
            self.alpha = alpha_from_roughness(roughness, owner="GGX")
        else:
            self.alpha = check_alpha(alpha, "GGX")
        self.g2 = check_choice("g2", g2, G2_KINDS, owner="GGX")
        self.f0 = None if f0 is None else np.asarray(check_range("f0", f0, 0.0, 1.0, owner="GGX"))

    def __repr__(self) -> str:
        return f"GGX(alpha={self.alpha!r}, g2={self.g2!r}, f0={self.f0!r})"

    def eval(self, v: Any, l: Any) -> np.ndarray:
        """The lobe (BRDF times n.l)."""
        return lobe(v, l, self.alpha, g2=self.g2, f0=self.f0)

    def sample(self, v: Any, u: Any) -> np.ndarray:
        """Directions l drawn with the visible-normal distribution (see sampling.sample_vndf)."""
        from .sampling import sample_vndf  # sampling builds on this module

        return sample_vndf(v, self.alpha, u)

    def pdf(self, v: Any, l: Any) -> np.ndarray:
        """Solid-angle pdf of :meth:`sample` at l."""
        from .sampling import pdf_vndf

        return pdf_vndf(v, l, self.alpha)
