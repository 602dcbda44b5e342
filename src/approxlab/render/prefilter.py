"""Prefiltered cubemap mip chains: a normalized spherical-Gaussian chain and a GGX chain.

Both are computed by direct summation over the texels of an equirect source (render/envmap.py)
with exact texel solid angles, never by random sampling, so they are deterministic and can be
checked against the brute-force sums kept below (:func:`convolve_brute_force`):

    level(d) = sum_s K(d . s) L(s) dOmega(s) / sum_s K(d . s) dOmega(s).

Dividing by the discrete sum of weights (instead of the kernel's closed-form integral) keeps a
constant environment exactly constant at every level; the two differ by the quadrature error of
the kernel, below 1e-4 for the source resolutions chosen here.

**Gaussian chain.** K(c) = exp(lambda (c - 1)), i.e. the normalized SG
lambda / (2 pi (1 - exp(-2 lambda))) exp(lambda (axis . l - 1)) whose integral is 1. Its angular
standard deviation is sigma = 1 / sqrt(lambda) (exp(lambda (cos t - 1)) ~ exp(-t^2 / (2 / lambda))).
Level m has faces of N_m = N_0 / 2^m texels, whose centre texel spans Delta_m = 2 / N_m radians;
we give the kernel ``texels_per_width`` (k, default 2) texels per sigma, sigma_m = k Delta_m:

    lambda_m = 1 / (k Delta_m)^2 = N_m^2 / (4 k^2) = lambda_0 / 4^m,

so every level is band-limited for its texel size (a Gaussian of sigma = 2 Delta keeps
exp(-2 pi^2) = 3e-9 of its spectrum at the Nyquist frequency) and the level of any sharpness is

    lod(lambda) = log_4(lambda_0 / lambda),  clamped to [0, L - 1],

which is linear in log lambda; :meth:`GaussianChain.sample` blends levels floor(lod) and
floor(lod) + 1 linearly in that lod, exactly as GLSL ``textureLod(cube, dir, lod)`` does, so a
shader only needs lambda_0 and L. The chain runs down to N = 1, where lambda = 1 / (4 k^2)
(1/16 for k = 2: a nearly uniform kernel); sharper lobes than lambda_0 read level 0, wider ones
than the last level read the last level.

The kernel is truncated where exp(lambda (c - 1)) < 1e-6, i.e. beyond the cap
lambda (1 - c) > ln(1e6): the normalized SG's mass outside that cap is exactly
(e^(-ln 1e6) - e^(-2 lambda)) / (1 - e^(-2 lambda)) <= 1e-6 of the total, far below the
accuracy asked of a level. The source of level m is the equirect map box-downsampled
(solid-angle weighted, render/envmap.py) to the coarsest resolution that still has
``source_texels`` (default 6) polar texel spacings pi / H per sigma_m and at least
MIN_SOURCE_HEIGHT rows, or the full map: replacing the full-resolution sum by a coarser one
changes a level by the texel's second-moment blur, of relative size (h / sigma)^2 / 12, 2e-3 at
a single bright texel's peak and much less on real maps (tests/test_render_prefilter.py).

**GGX chain** (the split-sum baseline, Karis 2013, "Real Shading in Unreal Engine 4"): with
n = v = r = d, K(c) = D(h) max(c, 0) for l at cos c to d, h = (d + l) / |d + l|, (n . h)^2 =
(1 + c) / 2 and D the GGX NDF of alpha. The level holds

    sum_l L(l) D(h) (n . l) dOmega / sum_l D(h) (n . l) dOmega,

the limit of Karis's estimator sum L(l_k) (n . l_k) / sum (n . l_k) with l_k importance-sampled
from D (its pdf is D(h) / 4 when n = v), i.e. normalized by the sum of the n . l weights: the
split-sum shader multiplies it by the DFG (scale, bias) table. A GGX lobe's l spreads about
2 alpha around d (median of tan theta_h is alpha), so with k texels per 2 alpha

    alpha_m = k Delta_m / 2 = k / N_m = alpha_0 2^m,   lod(alpha) = log_2(alpha / alpha_0),

alpha = max(roughness^2, ALPHA_MIN); the chain ends at the first level with alpha_m >= 2
(GGX_KERNEL_ALPHA_MAX, models/kernels.py; N = 1 for k = 2), past roughness 1 for fitted wide
taps. The NDF's tails fall only as theta^-4, so the sum runs over the whole hemisphere; to keep
it fast the kernel is split by a smooth partition of unity into a core and annuli of doubling
radius, each summed from a source level as coarse as its distance from d allows
(:func:`_ggx_sums`): far from d the kernel varies only on the scale of theta.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit, prange

from ..errors import (
    ApproxlabError,
    check_choice,
    check_directions,
    check_positive_int,
    check_range,
)
from ..models.kernels import GGX_KERNEL_ALPHA_MAX
from ..references import microfacet as mf
from ..references.microfacet import alpha_from_roughness, check_roughness
from .cubemap import Cubemap, MipChain, cube_texel_directions
from .envmap import EnvMap, check_envmap

#: Kernel truncation threshold of the Gaussian chain (relative to the kernel's peak).
SG_CUTOFF = 1e-6
KERNELS = ("gaussian", "ggx")
_SG, _GGX = 0, 1


@njit(cache=True, inline="always", fastmath=True)
def _exp_neg(x: float) -> float:
    """exp(x) for -20 <= x <= 0 (clamped below), vectorizable: (Taylor_9(x / 32))^32.

    |x / 32| <= 0.625, where the degree-9 Taylor remainder is below 0.625^10 / 10! = 2.5e-9
    relative; five squarings multiply that by 32: 8e-8 relative at x = -20, 2e-10 at the
    truncation point x = -13.8 of the Gaussian chain (libm's exp does not vectorize here).
    """
    t = max(x, -20.0) * (1.0 / 32.0)
    p = 1.0 + t * (
        1.0
        + t
        * (
            0.5
            + t
            * (
                1.0 / 6.0
                + t
                * (
                    1.0 / 24.0
                    + t
                    * (
                        1.0 / 120.0
                        + t
                        * (
                            1.0 / 720.0
                            + t * (1.0 / 5040.0 + t * (1.0 / 40320.0 + t * (1.0 / 362880.0)))
                        )
                    )
                )
            )
        )
    )
    p *= p
    p *= p
    p *= p
    p *= p
    return p * p


@njit(cache=True, inline="always", fastmath=True)
def _smootherstep(x: float, lo: float, hi: float) -> float:
    t = min(1.0, max(0.0, (x - lo) / (hi - lo)))
    return t * t * t * (10.0 + t * (6.0 * t - 15.0))


@njit(cache=True, inline="always", fastmath=True)
def _window(chord: float, win) -> float:
    """S(chord; win[0], win[1]) (1 - S(chord; win[2], win[3])), S a C2 ramp from 0 to 1."""
    return _smootherstep(chord, win[0], win[1]) * (1.0 - _smootherstep(chord, win[2], win[3]))


@njit(cache=True, inline="always", fastmath=True)
def _weight(kind: int, param: float, c: float) -> float:
    if kind == _SG:
        return _exp_neg(param * (c - 1.0))
    # D(h) max(c, 0) with (n.h)^2 = (1 + c) / 2 (the n = v = r kernel)
    return mf.jit_ndf_cos2(0.5 * (1.0 + c), param * param) * max(c, 0.0)


@njit(cache=True, fastmath=True)
def _accumulate_row(
    acc, er, eg, eb, omega, cos_phi, sin_phi, j0, j1, a, b, cpd, spd, kind, param, win
):
    """Add sum_j K(c_j) E_j (3 channel rows) and sum_j K(c_j) Omega over columns j0..j1."""
    r, g, bl, wsum = 0.0, 0.0, 0.0, 0.0
    if kind == _SG:
        for j in range(j0, j1 + 1):
            c = a + b * (cos_phi[j] * cpd + sin_phi[j] * spd)
            wt = _exp_neg(param * (c - 1.0))
            r += wt * er[j]
            g += wt * eg[j]
            bl += wt * eb[j]
            wsum += wt
    else:
        for j in range(j0, j1 + 1):
            c = a + b * (cos_phi[j] * cpd + sin_phi[j] * spd)
            chord = math.sqrt(max(0.0, 2.0 - 2.0 * c))
            wt = _weight(kind, param, c) * _window(chord, win)
            r += wt * er[j]
            g += wt * eg[j]
            bl += wt * eb[j]
            wsum += wt
    acc[0] += r
    acc[1] += g
    acc[2] += bl
    acc[3] += wsum * omega


@njit(cache=True, parallel=True)
def _convolve_cap(
    dirs, energy, omega, cos_phi, sin_phi, kind, param, cos_cut, win
):  # pragma: no cover
    """(sum_s K(d.s) W E_s, sum_s K(d.s) W Omega_s), (M, 4), over texels with d.s >= cos_cut.

    W is the radial window of ``win`` (GGX kernel only), as a function of the chord |d - s|.
    ``energy`` (3, H, W) holds L dOmega per texel and channel, ``omega`` (H,) the solid angle
    of a texel per row.
    Rows and, per row, the azimuth range inside the cap are found in closed form: with polar
    angles t_d, t_s and azimuth difference p, d.s = cos t_d cos t_s + sin t_d sin t_s cos p.
    Over 80 lines because it is one compiled parallel loop: the per-direction row and azimuth
    bookkeeping must sit in the prange body to be parallel and to keep its values in registers.
    """
    h, w = omega.shape[0], cos_phi.shape[0]
    out = np.zeros((dirs.shape[0], 4))
    theta_cut = math.acos(max(-1.0, min(1.0, cos_cut)))
    for k in prange(dirs.shape[0]):
        acc = np.zeros(4)
        dx, dy, dz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
        td = math.acos(max(-1.0, min(1.0, dy)))
        ctd, std = math.cos(td), math.sin(td)
        rd = math.sqrt(dx * dx + dz * dz)
        cpd, spd = (-dz / rd, dx / rd) if rd > 0.0 else (1.0, 0.0)  # cos, sin of phi_d
        pd = math.atan2(spd, cpd)
        i0 = max(0, math.floor((td - theta_cut) * h / math.pi - 0.5))
        i1 = min(h - 1, math.ceil((td + theta_cut) * h / math.pi - 0.5))
        for i in range(i0, i1 + 1):
            ts = math.pi * (i + 0.5) / h
            a = ctd * math.cos(ts)
            b = std * math.sin(ts)
            if b > 1e-12:
                q = (cos_cut - a) / b
                if q > 1.0:
                    continue
                half = math.pi if q <= -1.0 else math.acos(q)
            elif a < cos_cut:
                continue
            else:
                half = math.pi
            # column centres phi_j = 2 pi ((j + 0.5) / W - 0.5) within [pd - half, pd + half]
            j0 = math.ceil((pd - half) * w / (2.0 * math.pi) + 0.5 * w - 0.5)
            j1 = math.floor((pd + half) * w / (2.0 * math.pi) + 0.5 * w - 0.5)
            if j1 - j0 + 1 >= w:
                j0, j1 = 0, w - 1
            er, eg, eb, om = energy[0, i], energy[1, i], energy[2, i], omega[i]
            # the range wraps around the seam at most once on either side
            if j0 < 0:
                _accumulate_row(
                    acc,
                    er,
                    eg,
                    eb,
                    om,
                    cos_phi,
                    sin_phi,
                    j0 + w,
                    w - 1,
                    a,
                    b,
                    cpd,
                    spd,
                    kind,
                    param,
                    win,
                )
                j0 = 0
            if j1 >= w:
                _accumulate_row(
                    acc,
                    er,
                    eg,
                    eb,
                    om,
                    cos_phi,
                    sin_phi,
                    0,
                    j1 - w,
                    a,
                    b,
                    cpd,
                    spd,
                    kind,
                    param,
                    win,
                )
                j1 = w - 1
            _accumulate_row(
                acc, er, eg, eb, om, cos_phi, sin_phi, j0, j1, a, b, cpd, spd, kind, param, win
            )
        out[k] = acc
    return out


def _source_arrays(env: EnvMap) -> tuple[np.ndarray, ...]:
    omega = env.texel_solid_angles()
    energy = np.ascontiguousarray(np.moveaxis(env.pixels, -1, 0), np.float64) * omega[:, None]
    phi = 2.0 * np.pi * ((np.arange(env.width) + 0.5) / env.width - 0.5)
    return energy, omega, np.cos(phi), np.sin(phi)


#: The finest source level of a kernel never has fewer rows than this (the horizon kink of the
#: GGX weight and the curvature of the widest kernels need it; such levels have few texels).
MIN_SOURCE_HEIGHT = 128
#: The outer GGX pieces may be summed from levels down to this many rows.
PYRAMID_FLOOR = 16
#: Window sizes of the GGX kernel pieces, in source texels per ramp width (see _ggx_sums).
GGX_RAMP_TEXELS = 4.0
NO_WINDOW = np.array([-2.0, -1.0, 3.0, 4.0])


class _Pyramid:
    """The equirect source and its 2 x 2 box-downsampled levels down to MIN_SOURCE_HEIGHT rows."""

    def __init__(self, env: EnvMap) -> None:
        self.levels = [env]
        floor = min(PYRAMID_FLOOR, env.height)
        while self.levels[-1].height % 2 == 0 and self.levels[-1].height // 2 >= floor:
            self.levels.append(self.levels[-1].downsample())
        self._arrays: dict[int, tuple[np.ndarray, ...]] = {}

    def index_for(self, spacing: float) -> int:
        """The coarsest level with polar spacing pi / H <= ``spacing`` and H >= 128 (or 0)."""
        floor = min(MIN_SOURCE_HEIGHT, self.levels[0].height)
        fine = [
            m
            for m, env in enumerate(self.levels)
            if math.pi / env.height <= spacing and env.height >= floor
        ]
        return fine[-1] if fine else 0

    def arrays(self, m: int) -> tuple[np.ndarray, ...]:
        """Source arrays of level ``m``, or of the coarsest level if ``m`` goes beyond it."""
        m = min(m, len(self.levels) - 1)
        if m not in self._arrays:
            self._arrays[m] = _source_arrays(self.levels[m])
        return self._arrays[m]


def _sg_sums(pyr: _Pyramid, dirs: np.ndarray, sharpness: float, texels: float) -> np.ndarray:
    """Sums of the SG kernel truncated at SG_CUTOFF, from ``texels`` source texels per sigma."""
    m = pyr.index_for(1.0 / (math.sqrt(sharpness) * texels))
    cos_cut = 1.0 - math.log(1.0 / SG_CUTOFF) / sharpness
    return _convolve_cap(dirs, *pyr.arrays(m), _SG, sharpness, cos_cut, NO_WINDOW)


def _chord(angle: float) -> float:
    return 2.0 * math.sin(0.5 * min(angle, math.pi))


def _ggx_sums(pyr: _Pyramid, dirs: np.ndarray, alpha: float, texels: float) -> np.ndarray:
    """Sums of the GGX kernel over the hemisphere, split into radial pieces.

    The NDF's tails fall as theta^-4, so the whole hemisphere counts, but far from d the kernel
    varies only on the scale of theta. A smooth partition of unity (C2 ramps in the chord
    |d - s|) splits K into a core within 2 r_0 and annuli [r_(j-1), 4 r_(j-1)] with
    r_j = r_0 2^j; piece j is summed on pyramid level f + j, whose texels h_f 2^j are
    GGX_RAMP_TEXELS times finer than its inner ramp (r_0 = 2 GGX_RAMP_TEXELS h_f). The pieces
    add up to K exactly, so only each piece's quadrature error remains; level f has ``texels``
    texels per lobe width 2 alpha.
    """
    f = pyr.index_for(2.0 * alpha / texels)
    h_f = math.pi / pyr.levels[f].height
    r = 2.0 * GGX_RAMP_TEXELS * h_f
    total = np.zeros((dirs.shape[0], 4))
    inner = (-2.0, -1.0)
    j = 0
    # The weight D(h) max(c, 0) has a kink at the horizon, where the midpoint rule errs by
    # ~h^2 K(0) per unit length. The piece that reaches it keeps >= 128 rows unless the kernel
    # is negligible there: D there over D at the peak, D(cos^2 theta_h = 1/2) / D(1)
    # = (2 alpha^2 / (1 + alpha^2))^2, is < 1e-4 (alpha < 0.1).
    a2 = alpha * alpha
    kink = float(mf.ndf_cos2(0.5, a2) / mf.ndf_cos2(1.0, a2)) >= 1e-4
    horizon = pyr.index_for(math.pi / MIN_SOURCE_HEIGHT) if kink else len(pyr.levels) - 1
    while True:
        src = pyr.arrays(f + j)
        # The rest is one piece once it reaches the hemisphere or the coarsest allowed source.
        last = 2.0 * r >= 0.5 * math.pi or f + j >= horizon or pyr.arrays(f + j + 1) is src
        outer = (3.0, 4.0) if last else (_chord(r), _chord(2.0 * r))
        cos_cut = 0.0 if last else math.cos(2.0 * r)
        total += _convolve_cap(dirs, *src, _GGX, alpha, cos_cut, np.array([*inner, *outer]))
        if last:
            return total
        inner = outer
        r *= 2.0
        j += 1


def _normalized(sums: np.ndarray) -> np.ndarray:
    return sums[:, :3] / sums[:, 3:]


def convolve(
    env: EnvMap, dirs: Any, kernel: str, param: float, *, texels: float = 6.0
) -> np.ndarray:
    """The fast normalized convolution of ``env`` at directions (..., 3), RGB (..., 3).

    ``kernel`` 'gaussian' (``param`` = sharpness lambda > 0) or 'ggx' (``param`` = alpha in
    (0, GGX_KERNEL_ALPHA_MAX]); ``texels``: source texels per sigma (Gaussian) or per 2 alpha
    (GGX), as in the chains (module docstring).
    """
    owner = "convolve"
    env = check_envmap(env, owner)
    check_choice("kernel", kernel, KERNELS, owner=owner)
    if kernel == "gaussian":
        check_range("param", param, 0.0, np.inf, owner=owner, low_open=True, high_open=True)
    else:
        check_range("param", param, 0.0, GGX_KERNEL_ALPHA_MAX, owner=owner, low_open=True)
    check_range("texels", texels, 1.0, 64.0, owner=owner)
    d = check_directions("dirs", dirs, owner=owner)
    flat = _unit(d.reshape(-1, 3))
    sums = (_sg_sums if kernel == "gaussian" else _ggx_sums)(_Pyramid(env), flat, param, texels)
    return _normalized(sums).reshape(d.shape)


def convolve_brute_force(env: EnvMap, dirs: Any, kernel: str, param: float) -> np.ndarray:
    """Reference path: the same normalized sum over every texel of ``env``, in plain numpy.

    ``kernel`` 'gaussian' (``param`` = sharpness) or 'ggx' (``param`` = alpha); no truncation,
    no downsampling. O(texels x directions): for tests and benchmarks on small maps.
    """
    env = check_envmap(env, "convolve_brute_force")
    d = _unit(check_directions("dirs", dirs, owner="convolve_brute_force").reshape(-1, 3))
    src = env.texel_directions().reshape(-1, 3)
    omega = np.repeat(env.texel_solid_angles(), env.width)
    radiance = env.pixels.reshape(-1, 3).astype(np.float64)
    out = np.empty((d.shape[0], 3))
    for start in range(0, d.shape[0], 256):
        c = d[start : start + 256] @ src.T
        if kernel == "gaussian":
            k = np.exp(param * (c - 1.0))
        elif kernel == "ggx":
            k = np.where(c > 0.0, mf.ndf_cos2(0.5 * (1.0 + c), param * param) * c, 0.0)
        else:
            raise ApproxlabError(
                f"The 'kernel' parameter of convolve_brute_force must be one of "
                f"{', '.join(repr(k) for k in KERNELS)}; got {kernel!r}."
            )
        k = k * omega
        out[start : start + 256] = (k @ radiance) / k.sum(axis=1)[:, None]
    return out.reshape(np.shape(dirs))


def _unit(d: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    if np.any(n == 0.0):
        raise ApproxlabError("The 'dirs' parameter must not contain zero vectors.")
    return d / n


def _check_size(size: Any, owner: str) -> int:
    size = check_positive_int("size", size, owner=owner)
    if size & (size - 1):
        raise ApproxlabError(f"The 'size' parameter of {owner} must be a power of two; got {size}.")
    return size


def _default_size(env: EnvMap, divisor: int) -> int:
    """The largest power of two <= H / divisor, at least 1."""
    return 1 << max(0, math.floor(math.log2(max(env.height // divisor, 1))))


class _LogChain:
    """A mip chain whose level m holds its kernel at param_0 * ratio^m (module docstring)."""

    param_name = ""

    def __init__(self, chain: MipChain, param0: float, ratio: float) -> None:
        self.chain = chain
        self.param0 = float(param0)
        self.ratio = float(ratio)

    def __len__(self) -> int:
        return len(self.chain)

    @property
    def params(self) -> np.ndarray:
        return self.param0 * self.ratio ** np.arange(len(self.chain))

    def _lod(self, param: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore"):
            lod = np.log(param / self.param0) / np.log(self.ratio)
        return np.clip(lod, 0.0, len(self) - 1.0)

    def _sample(self, dirs: Any, lod: np.ndarray, owner: str) -> np.ndarray:
        d = check_directions("dirs", dirs, owner=owner)
        try:
            lod = np.broadcast_to(lod, d.shape[:-1])
        except ValueError as exc:
            raise ApproxlabError(
                f"The '{self.param_name}' parameter of {owner} must broadcast against the "
                f"directions' leading shape {d.shape[:-1]}; got shape {lod.shape}."
            ) from exc
        return self.chain.lookup(d, lod)


class GaussianChain(_LogChain):
    """Level m: the map convolved with the normalized SG of sharpness lambda_0 / 4^m."""

    param_name = "sharpness"

    @property
    def sharpness(self) -> np.ndarray:
        """lambda_m per level, (L,)."""
        return self.params

    def sharpness_to_level(self, sharpness: Any) -> np.ndarray:
        """Fractional level log_4(lambda_0 / lambda), clamped to [0, L - 1]; lambda >= 0."""
        return self._lod(_check_sharpness(sharpness, "GaussianChain.sharpness_to_level"))

    def sample(self, dirs: Any, sharpness: Any) -> np.ndarray:
        """Radiance (..., 3): bilinear on levels floor(lod), floor(lod) + 1, linear in lod."""
        lam = _check_sharpness(sharpness, "GaussianChain.sample")
        return self._sample(dirs, self._lod(lam), "GaussianChain.sample")


def _check_sharpness(sharpness: Any, owner: str) -> np.ndarray:
    return np.asarray(
        check_range("sharpness", sharpness, 0.0, np.inf, owner=owner, high_open=True), np.float64
    )


class GGXChain(_LogChain):
    """Level m: the n = v = r prefiltered radiance for GGX alpha_0 2^m (Karis normalization)."""

    param_name = "roughness"

    @property
    def alpha(self) -> np.ndarray:
        """alpha_m per level, (L,)."""
        return self.params

    @property
    def roughness(self) -> np.ndarray:
        """Perceptual roughness sqrt(alpha_m) per level, (L,)."""
        return np.sqrt(self.params)

    def roughness_to_level(self, roughness: Any) -> np.ndarray:
        """Fractional level log_2(alpha / alpha_0), alpha = max(r^2, ALPHA_MIN), clamped."""
        owner = "GGXChain.roughness_to_level"
        return self._lod(alpha_from_roughness(check_roughness(roughness, owner)))

    def alpha_to_level(self, alpha: Any) -> np.ndarray:
        """Fractional level log_2(max(alpha, ALPHA_MIN) / alpha_0), clamped; a kernel alpha in
        (0, GGX_KERNEL_ALPHA_MAX] (a fitted tap's, which may exceed 1)."""
        owner = "GGXChain.alpha_to_level"
        a = check_range("alpha", alpha, 0.0, GGX_KERNEL_ALPHA_MAX, owner=owner, low_open=True)
        return self._lod(np.maximum(np.asarray(a, np.float64), mf.ALPHA_MIN))

    def sample(self, dirs: Any, roughness: Any) -> np.ndarray:
        """Radiance (..., 3): bilinear on levels floor(lod), floor(lod) + 1, linear in lod."""
        alpha = alpha_from_roughness(check_roughness(roughness, "GGXChain.sample"))
        return self._sample(dirs, self._lod(alpha), "GGXChain.sample")


def _build_levels(env, size, param_of_size, sums, texels, last_param=np.inf) -> MipChain:
    """Levels of sizes size, size / 2, ... down to 1 or to the first param >= ``last_param``."""
    pyramid = _Pyramid(env)
    levels = []
    n = size
    while True:
        dirs = cube_texel_directions(n).reshape(-1, 3)
        param = param_of_size(n)
        vals = _normalized(sums(pyramid, dirs, param, texels))
        levels.append(Cubemap(vals.reshape(6, n, n, 3)))
        if n == 1 or param >= last_param:
            return MipChain(levels)
        n //= 2


def prefilter_gaussian(
    env: EnvMap,
    *,
    size: int | None = None,
    texels_per_width: float = 2.0,
    source_texels: float = 6.0,
) -> GaussianChain:
    """The Gaussian chain of ``env``: faces of ``size`` (a power of two) texels down to 1.

    ``size`` defaults to the largest power of two <= H / 2 (256 for a 1024 x 512 map);
    lambda_m = N_m^2 / (4 k^2) with k = ``texels_per_width``; each level is summed from the
    coarsest source with ``source_texels`` polar texels per sigma (module docstring).
    """
    owner = "prefilter_gaussian"
    env = check_envmap(env, owner)
    size = _default_size(env, 2) if size is None else _check_size(size, owner)
    k = float(check_range("texels_per_width", texels_per_width, 0.5, 64.0, owner=owner))
    check_range("source_texels", source_texels, 1.0, 64.0, owner=owner)

    def sharpness(n: int) -> float:
        return n * n / (4.0 * k * k)

    chain = _build_levels(env, size, sharpness, _sg_sums, source_texels)
    return GaussianChain(chain, sharpness(size), 0.25)


def prefilter_ggx(
    env: EnvMap,
    *,
    size: int | None = None,
    texels_per_width: float = 2.0,
    source_texels: float = 6.0,
) -> GGXChain:
    """The GGX split-sum chain of ``env``: alpha_m = k / N_m from faces of ``size`` texels.

    ``size`` defaults to the largest power of two <= H / 4 (128 for a 1024 x 512 map); the
    chain ends at the first level with alpha_m >= GGX_KERNEL_ALPHA_MAX (module docstring).
    """
    owner = "prefilter_ggx"
    env = check_envmap(env, owner)
    size = _default_size(env, 4) if size is None else _check_size(size, owner)
    k = float(check_range("texels_per_width", texels_per_width, 0.5, 64.0, owner=owner))
    check_range("source_texels", source_texels, 1.0, 64.0, owner=owner)

    def alpha(n: int) -> float:
        return k / n

    chain = _build_levels(
        env, size, alpha, _ggx_sums, source_texels, last_param=GGX_KERNEL_ALPHA_MAX
    )
    return GGXChain(chain, alpha(size), 2.0)
