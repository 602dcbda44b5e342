"""The reference shader: the integral of L(l) f(v, l) over the sphere, per pixel, by Monte Carlo.

Estimator (Veach 1997, one-sample-per-technique multiple importance sampling). Each iteration
draws one direction l_b from the GGX visible normals (Heitz 2018, pdf p_b = D G1(v) / (4 v_z)) and
one direction l_e from the environment's luminance distribution (:mod:`.envsampling`, pdf p_e),
and adds

    Y = w_b(l_b) L(l_b) f(l_b) / p_b(l_b)  +  w_e(l_e) L(l_e) f(l_e) / p_e(l_e),

with the power heuristic w_b = p_b^2 / (p_b^2 + p_e^2), w_e = 1 - w_b at the same direction (or
the balance heuristic p_b / (p_b + p_e)); ``mis="none"`` keeps only the VNDF technique
(w_b = 1). Both techniques cover every direction the lobe reaches, so the mean of Y is
unbiased; f / p_b = F G2 / G1(v) is bounded by 1, and the emitter technique resolves a small sun,
which VNDF sampling alone finds only by chance. The weights take p_e rounded to float32
(:meth:`EnvSampler.mis_pdf`) in both techniques, so they still sum to 1 at every direction, and
each technique divides by its exact pdf: unbiased as before, with less memory per lookup.
Here f is the project's lobe (BRDF times cosine, F = 1 or
Schlick's F(v.h) per RGB channel) and L the env map's bilinear lookup in the world direction
frame.T @ l.

Sample points. ``sampler="sobol"``: the first ``spp`` points of the 4-D Sobol sequence, Owen
scrambled independently per pixel and dimension with Burley's hash-based nested uniform scramble
("Practical Hash-based Owen Scrambling", JCGT 2020), so each point is uniform, the pixel's point
set keeps the net's stratification, and pixels are independent; dimensions (0, 1) drive VNDF,
(2, 3) the emitter. ``sampler="independent"``: counter-based pseudo-random numbers (splitmix64 of
seed, pixel, sample, dimension). Both are deterministic for a seed.

Variance. ``variance`` is the per-pixel sample variance of Y divided by ``spp``: the variance of
the pixel mean for independent samples. Owen-scrambled points are uniform one by one, so the same
formula has the right expectation for the per-sample variance, while the mean's true variance is
below it (scrambled nets do no worse than Monte Carlo on such integrands), i.e. it is a
conservative error bar.

The hot loop is one numba kernel, parallel over pixels with dynamic scheduling (chunks of
``_CHUNK`` pixels, so that on a shared machine a descheduled thread does not hold up the render).
Each pixel runs its samples in batches of ``_BATCH`` through four stages: VNDF directions,
their map lookups, emitter directions, their lookups. The lookup stages do nothing but
independent loads, so their cache misses overlap; per sample they read one 16-byte texel record
(RGB and the float32 pdf, :attr:`EnvSampler.texel_records`) per bilinear tap. Emitter sampling
narrows its two binary searches with guide tables (:func:`envsampling.guide_table`: the same bins,
in expected O(1) steps), and sin/cos/atan2/acos come from :mod:`.kernelmath` (branch-free
Cephes polynomials, within 1e-15 of libm). :func:`shade_reference_numpy` computes the
same estimator from the same points with the vectorized numpy references (:mod:`references.ggx`,
:mod:`references.sampling`, :meth:`EnvMap.lookup`, :class:`EnvSampler`) and is the cross-check
and the benchmark's baseline.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import numpy as np
from numba import njit, parallel_chunksize, prange
from scipy.stats import qmc

from ..errors import ApproxlabError, check_choice, check_positive_int
from ..references.ggx import G2_KINDS, lobe
from ..references.sampling import pdf_vndf, sample_vndf
from .envmap import EnvMap
from .envsampling import EnvSampler
from .kernelmath import atan2, sincos_2pi
from .scenes import Scene

MIS_HEURISTICS = ("power", "balance", "none")
SAMPLERS = ("sobol", "independent")
_HEURISTIC_CODE = {"power": 2, "balance": 1, "none": 0}
_SAMPLER_CODE = {"sobol": 0, "independent": 1}
_MASK32 = np.uint64(0xFFFFFFFF)
_INV_2_32 = 1.0 / 4294967296.0


@dataclass(frozen=True, eq=False)
class ReferenceRender:
    """A reference image (H, W, 3), the variance of each pixel's mean, and how it was made."""

    image: np.ndarray = field(repr=False)
    variance: np.ndarray = field(repr=False)
    spp: int
    g2: str
    mis: str
    sampler: str
    seed: int

    @property
    def std_error(self) -> np.ndarray:
        """Standard error of each pixel value, sqrt(variance)."""
        return np.sqrt(self.variance)


# ---------------------------------------------------------------------------------------------
# Random numbers: splitmix64, bit reversal, Laine-Karras permutation (all on uint64 holding
# 32-bit values where noted, so that the arithmetic wraps exactly as in C).
# ---------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _splitmix64(x):  # pragma: no cover - compiled
    x = x + np.uint64(0x9E3779B97F4A7C15)
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


@njit(cache=True, inline="always")
def _hash3(seed, a, b):  # pragma: no cover - compiled
    h = _splitmix64(np.uint64(seed))
    h = _splitmix64(h ^ np.uint64(a))
    return _splitmix64(h ^ np.uint64(b))


@njit(cache=True, inline="always")
def _reverse32(x):  # pragma: no cover - compiled
    """Bit reversal of a 32-bit value held in an int64 (signed ints: fast float conversion)."""
    x = ((x >> 1) & 0x55555555) | ((x & 0x55555555) << 1)
    x = ((x >> 2) & 0x33333333) | ((x & 0x33333333) << 2)
    x = ((x >> 4) & 0x0F0F0F0F) | ((x & 0x0F0F0F0F) << 4)
    x = ((x >> 8) & 0x00FF00FF) | ((x & 0x00FF00FF) << 8)
    return ((x >> 16) | (x << 16)) & 0xFFFFFFFF


@njit(cache=True, inline="always")
def _owen_reversed(x_reversed, seed):  # pragma: no cover - compiled
    """Owen scramble of a 32-bit value given bit-reversed (Burley 2020), as a float in [0, 1).

    Burley's nested uniform scramble is reverse, Laine-Karras permutation, reverse: in reversed
    order each bit is flipped by a hash of the same and more significant original bits only
    (additions and multiplications carry upwards), which is exactly an Owen scramble with
    hash-drawn flips. The Sobol table is stored reversed, so one reversal per draw remains.
    All products are taken mod 2^32 (int64 arithmetic masked to the low 32 bits).
    """
    m = 0xFFFFFFFF
    x = (x_reversed + seed) & m
    x = (x ^ (x * 0x6C50B47C)) & m
    x = (x ^ (x * 0xB82F1E52)) & m
    x = (x ^ (x * 0xC7AFE638)) & m
    x = (x ^ (x * 0x8D22F6E6)) & m
    return float(_reverse32(x)) * _INV_2_32


@njit(cache=True, inline="always")
def _pixel_seeds(seed, pixel, seeds):  # pragma: no cover - compiled
    """Per-pixel, per-dimension scramble seeds (32 bits each)."""
    for d in range(4):
        seeds[d] = np.int64(_hash3(seed, pixel, d) & _MASK32)


@njit(cache=True, inline="always")
def _uniform(points, k, d, pixel, seed, seeds, sampler):  # pragma: no cover - compiled
    """Dimension ``d`` of sample ``k`` of pixel ``pixel`` in [0, 1)."""
    if sampler == 0:
        return _owen_reversed(points[k, d], seeds[d])
    h = _hash3(seed, pixel, np.uint64(k) * np.uint64(8) + np.uint64(d))
    return float(np.int64(h >> np.uint64(11))) * (1.0 / 9007199254740992.0)


@cache
def _sobol_points(spp: int) -> np.ndarray:
    """The first ``spp`` points of the unscrambled 4-D Sobol sequence, 32 bits, bit-reversed."""
    m = max(0, int(np.ceil(np.log2(spp))))
    pts = qmc.Sobol(d=4, scramble=False, bits=32).random_base2(m)[:spp]
    ints = np.round(pts * 4294967296.0).astype(np.int64)
    bits = (ints[..., None] >> np.arange(32)) & 1  # bit b of each value
    out = (bits << (31 - np.arange(32))).sum(-1).astype(np.int64)
    out.flags.writeable = False
    return out


@njit(cache=True, parallel=True)
def _uniforms_kernel(points, pixels, spp, seed, sampler, out):  # pragma: no cover - compiled
    for p in prange(pixels.shape[0]):
        seeds = np.empty(4, np.int64)
        _pixel_seeds(seed, pixels[p], seeds)
        for k in range(spp):
            for d in range(4):
                out[p, k, d] = _uniform(points, k, d, pixels[p], seed, seeds, sampler)


def pixel_uniforms(
    pixels: np.ndarray, spp: int, *, seed: int = 0, sampler: str = "sobol"
) -> np.ndarray:
    """The shader's sample points (P, spp, 4) in [0, 1) for flat pixel indices ``pixels``."""
    spp = check_positive_int("spp", spp, owner="pixel_uniforms")
    check_choice("sampler", sampler, SAMPLERS, owner="pixel_uniforms")
    seed = _check_seed(seed, "pixel_uniforms")
    pixels = np.ascontiguousarray(pixels, dtype=np.int64)
    out = np.empty((pixels.size, spp, 4))
    _uniforms_kernel(_sobol_points(spp), pixels, spp, seed, _SAMPLER_CODE[sampler], out)
    return out


# ---------------------------------------------------------------------------------------------
# Scalar GGX, env lookup and env sampling for the kernel (the numpy versions are the references).
# ---------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _vndf_normal(vx, vy, vz, alpha, u0, u1):  # pragma: no cover - compiled
    """Heitz 2018 visible-normal sample, written exactly as references.sampling does it."""
    sx, sy, sz = alpha * vx, alpha * vy, vz
    n = np.sqrt(sx * sx + sy * sy + sz * sz)
    sx, sy, sz = sx / n, sy / n, sz / n
    lensq = sx * sx + sy * sy
    if lensq > 0.0:
        inv = 1.0 / np.sqrt(lensq)
        ax, ay = -sy * inv, sx * inv
    else:
        ax, ay = 1.0, 0.0
    # t2_axis = s x (ax, ay, 0)
    bx, by, bz = -sz * ay, sz * ax, sx * ay - sy * ax
    r = np.sqrt(u0)
    sin_phi, cos_phi = sincos_2pi(u1)
    t1 = r * cos_phi
    t2 = r * sin_phi
    s = 0.5 * (1.0 + sz)
    t2 = (1.0 - s) * np.sqrt(max(0.0, 1.0 - t1 * t1)) + s * t2
    t3 = np.sqrt(max(0.0, 1.0 - t1 * t1 - t2 * t2))
    nx = t1 * ax + t2 * bx + t3 * sx
    ny = t1 * ay + t2 * by + t3 * sy
    nz = t2 * bz + t3 * sz
    hx, hy, hz = alpha * nx, alpha * ny, max(0.0, nz)
    n = np.sqrt(hx * hx + hy * hy + hz * hz)
    if n > 0.0:
        return hx / n, hy / n, hz / n
    return 0.0, 0.0, 0.0


@njit(cache=True, inline="always")
def _lobe_pdf(vx, vy, vz, lx, ly, lz, a2, separable):  # pragma: no cover - compiled
    """(f with F = 1, VNDF pdf, v.h) at l; the forms of references.ggx (q = |w_z|(1 + 2 Lambda))."""
    hx, hy, hz = vx + lx, vy + ly, vz + lz
    hn2 = hx * hx + hy * hy + hz * hz
    if hn2 <= 0.0:
        return 0.0, 0.0, 0.0
    dd = hx * hx + hy * hy + a2 * hz * hz
    d = a2 * hn2 * hn2 / (np.pi * dd * dd) if hz > 0.0 else 0.0
    qv = np.sqrt(vz * vz + a2 * (vx * vx + vy * vy))
    pdf = d / (2.0 * (vz + qv))
    vdoth = (vx * hx + vy * hy + vz * hz) / np.sqrt(hn2)
    if lz <= 0.0:
        return 0.0, pdf, vdoth
    ql = np.sqrt(lz * lz + a2 * (lx * lx + ly * ly))
    if separable:
        f = d * (2.0 * lz / (lz + ql)) / (2.0 * (vz + qv))
    else:
        f = d * lz / (2.0 * (qv * lz + ql * vz))
    return f, pdf, vdoth


#: Samples per batch: each pixel's samples go through the kernel's stages a batch at a time.
_BATCH = 64
#: Pixels per dynamically scheduled chunk of the parallel loop.
_CHUNK = 64


@njit(cache=True, inline="always")
def _bilinear(rec, u, v, out):  # pragma: no cover - compiled
    """EnvMap.lookup at (u, v) from the texel records (RGB in channels 0-2): bilinear between
    texel centres, periodic in u, clamped in v."""
    h, w = rec.shape[0], rec.shape[1]
    x = u * w - 0.5
    y = min(max(v * h - 0.5, 0.0), h - 1.0)
    x0 = np.floor(x)
    y0 = min(np.floor(y), max(h - 2, 0))
    fx, fy = x - x0, y - y0
    i0 = int(y0)
    i1 = min(i0 + 1, h - 1)
    j0 = int(x0) % w
    j1 = (j0 + 1) % w
    for c in range(3):
        top = rec[i0, j0, c] * (1.0 - fx) + rec[i0, j1, c] * fx
        bottom = rec[i1, j0, c] * (1.0 - fx) + rec[i1, j1, c] * fx
        out[c] = top * (1.0 - fy) + bottom * fy


@njit(cache=True, inline="always")
def _equirect(dx, dy, dz):  # pragma: no cover - compiled
    """(u, v) of a world direction (envmap.direction_to_equirect); acos(d_y / |d|) is taken as
    atan2(sqrt(d_x^2 + d_z^2), d_y), equal and better conditioned near the poles."""
    u = 0.5 + atan2(dx, -dz) / (2.0 * np.pi)
    if u >= 1.0:
        u -= 1.0
    return u, atan2(np.sqrt(dx * dx + dz * dz), dy) / np.pi


@njit(cache=True, inline="always")
def _search(cdf, lo, hi, x):  # pragma: no cover - compiled
    """Largest k in [lo, hi) with cdf[k] <= x (cdf sorted): searchsorted(side='right') - 1."""
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if cdf[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True, inline="always")
def _guided_search(cdf, guide, n, x):  # pragma: no cover - compiled
    """_search(cdf, 0, n, x) for x in [0, 1), narrowed by a guide table (envsampling.guide_table):
    the same bin in expected O(1) steps. guide.size - 1 is a power of two, so g is exact."""
    g = int(x * (guide.shape[0] - 1))
    return _search(cdf, guide[g], min(guide[g + 1] + 1, n), x)


@njit(cache=True, inline="always")
def _schlick(f0, vdoth, c):  # pragma: no cover - compiled
    """Schlick's F(v.h) for channel c."""
    m = 1.0 - min(max(vdoth, 0.0), 1.0)
    m2 = m * m
    return f0[c] + (1.0 - f0[c]) * (m2 * m2 * m)


@njit(cache=True, inline="always")
def _heuristic(p_this, p_other, code):  # pragma: no cover - compiled
    if code == 0:
        return 1.0
    if code == 1:
        return p_this / (p_this + p_other)
    a, b = p_this * p_this, p_other * p_other
    return a / (a + b)


@njit(cache=True)
def _bsdf_stage(R, vx, vy, vz, alpha, a2, separable, points, k0, n, pixel, seed, seeds,
                sampler, ok, ratio, pdf, eu, ev, vdoth):  # fmt: skip  # pragma: no cover
    """VNDF directions of samples k0 .. k0 + n - 1: validity, f / p_b, p_b, equirect (u, v) of
    the world direction and v.h. Arithmetic only, no memory traffic beyond the sample points."""
    for t in range(n):
        u0 = _uniform(points, k0 + t, 0, pixel, seed, seeds, sampler)
        u1 = _uniform(points, k0 + t, 1, pixel, seed, seeds, sampler)
        hx, hy, hz = _vndf_normal(vx, vy, vz, alpha, u0, u1)
        vh = vx * hx + vy * hy + vz * hz
        lx, ly, lz = 2.0 * vh * hx - vx, 2.0 * vh * hy - vy, 2.0 * vh * hz - vz
        f, pb, vdoth[t] = _lobe_pdf(vx, vy, vz, lx, ly, lz, a2, separable)
        ok[t] = lz > 0.0 and pb > 0.0 and f > 0.0
        ratio[t] = f / pb if ok[t] else 0.0
        pdf[t] = pb
        wx = R[0, 0] * lx + R[1, 0] * ly + R[2, 0] * lz
        wy = R[0, 1] * lx + R[1, 1] * ly + R[2, 1] * lz
        wz = R[0, 2] * lx + R[1, 2] * ly + R[2, 2] * lz
        eu[t], ev[t] = _equirect(wx, wy, wz)


@njit(cache=True)
def _emitter_stage(R, vx, vy, vz, a2, separable, row_cdf, col_cdf, row_guide, col_guide,
                   cos_edges, texel_pdf, points, k0, n, pixel, seed, seeds, sampler, ok, ratio,
                   pdf, eu, ev, vdoth, row, col):  # fmt: skip  # pragma: no cover
    """Emitter directions (envsampling.EnvSampler.sample) of samples k0 .. k0 + n - 1: validity,
    f / p_e, p_b, equirect (u, v), v.h and the sampled texel."""
    h, w = row_cdf.shape[0] - 1, col_cdf.shape[1] - 1
    for t in range(n):
        u2 = _uniform(points, k0 + t, 2, pixel, seed, seeds, sampler)
        u3 = _uniform(points, k0 + t, 3, pixel, seed, seeds, sampler)
        i = _guided_search(row_cdf, row_guide, h, u2)
        lo, hi = row_cdf[i], row_cdf[i + 1]
        t0 = min(max((u2 - lo) / (hi - lo), 0.0), 1.0) if hi > lo else 0.0
        j = _guided_search(col_cdf[i], col_guide[i], w, u3)
        lo, hi = col_cdf[i, j], col_cdf[i, j + 1]
        t1 = min(max((u3 - lo) / (hi - lo), 0.0), 1.0) if hi > lo else 0.0
        ct = cos_edges[i] + t0 * (cos_edges[i + 1] - cos_edges[i])
        st = np.sqrt(max(0.0, 1.0 - ct * ct))
        eu[t] = (j + t1) / w
        ev[t] = atan2(st, ct) / np.pi  # acos(ct) / pi
        sin_phi, cos_phi = sincos_2pi(eu[t] - 0.5)
        wx, wy, wz = st * sin_phi, ct, -st * cos_phi
        lx = R[0, 0] * wx + R[0, 1] * wy + R[0, 2] * wz
        ly = R[1, 0] * wx + R[1, 1] * wy + R[1, 2] * wz
        lz = R[2, 0] * wx + R[2, 1] * wy + R[2, 2] * wz
        pe = texel_pdf[i, j]
        f, pdf[t], vdoth[t] = _lobe_pdf(vx, vy, vz, lx, ly, lz, a2, separable)
        ok[t] = lz > 0.0 and pe > 0.0 and f > 0.0
        ratio[t] = f / pe if ok[t] else 0.0
        row[t], col[t] = i, j


@njit(cache=True)
def _shade_stage(rec, f0, use_f0, heuristic, bsdf, n, ok, ratio, pdf, eu, ev, vdoth, row, col,
                 y):  # fmt: skip  # pragma: no cover - compiled
    """Adds each valid sample's MIS-weighted L f / p (x Schlick's F) to y (n, 3): the stage that
    reads the map, one independent lookup per sample so that their cache misses overlap.

    The weights take both pdfs at the sample's texel, p_e from the records' float32 copy (the
    BSDF technique's texel from (u, v), the emitter's the sampled one), p_b exact."""
    h, w = rec.shape[0], rec.shape[1]
    rad = np.empty(3)
    for t in range(n):
        if not ok[t]:
            continue
        if bsdf:
            i, j = min(int(ev[t] * h), h - 1), min(int(eu[t] * w), w - 1)
        else:
            i, j = row[t], col[t]
        pe = np.float64(rec[i, j, 3])
        if bsdf:
            weight = _heuristic(pdf[t], pe, heuristic) * ratio[t]
        else:
            weight = _heuristic(pe, pdf[t], heuristic) * ratio[t]
        _bilinear(rec, eu[t], ev[t], rad)
        for c in range(3):
            y[t, c] += rad[c] * (weight * _schlick(f0, vdoth[t], c) if use_f0 else weight)


@njit(cache=True, parallel=True)
def _reference_kernel(
    frames, views, pixels, alpha, f0, use_f0, separable, rec, texel_pdf, row_cdf, col_cdf,
    row_guide, col_guide, cos_edges, points, spp, seed, sampler, heuristic, mean, var,
):  # fmt: skip  # pragma: no cover - compiled
    """Per pixel, batches of _BATCH samples through the stages: BSDF directions, their lookups,
    emitter directions, their lookups; then the running sums of Y and Y^2."""
    a2 = alpha * alpha
    for p in prange(frames.shape[0]):
        R = frames[p]
        vx, vy, vz = views[p, 0], views[p, 1], views[p, 2]
        pixel = pixels[p]
        seeds = np.empty(4, np.int64)
        _pixel_seeds(seed, pixel, seeds)
        ok = np.empty(_BATCH, np.bool_)
        ratio, pdf = np.empty(_BATCH), np.empty(_BATCH)
        eu, ev, vdoth = np.empty(_BATCH), np.empty(_BATCH), np.empty(_BATCH)
        row, col = np.empty(_BATCH, np.int64), np.empty(_BATCH, np.int64)
        y = np.empty((_BATCH, 3))
        s1 = np.zeros(3)
        s2 = np.zeros(3)
        if vz <= 0.0:
            spp_here = 0
        else:
            spp_here = spp
        for k0 in range(0, spp_here, _BATCH):
            n = min(_BATCH, spp - k0)
            y[:n] = 0.0
            _bsdf_stage(R, vx, vy, vz, alpha, a2, separable, points, k0, n, pixel, seed, seeds,
                        sampler, ok, ratio, pdf, eu, ev, vdoth)  # fmt: skip
            _shade_stage(rec, f0, use_f0, heuristic, True, n, ok, ratio, pdf, eu, ev, vdoth,
                         row, col, y)  # fmt: skip
            if heuristic != 0:
                _emitter_stage(R, vx, vy, vz, a2, separable, row_cdf, col_cdf, row_guide,
                               col_guide, cos_edges, texel_pdf, points, k0, n, pixel, seed,
                               seeds, sampler, ok, ratio, pdf, eu, ev, vdoth, row, col)  # fmt: skip
                _shade_stage(rec, f0, use_f0, heuristic, False, n, ok, ratio, pdf, eu, ev,
                             vdoth, row, col, y)  # fmt: skip
            for t in range(n):
                for c in range(3):
                    s1[c] += y[t, c]
                    s2[c] += y[t, c] * y[t, c]
        for c in range(3):
            if vz <= 0.0:
                mean[p, c] = 0.0
                var[p, c] = 0.0
                continue
            m = s1[c] / spp
            mean[p, c] = m
            if spp > 1:
                var[p, c] = max(0.0, s2[c] - spp * m * m) / ((spp - 1.0) * spp)
            else:
                var[p, c] = np.inf


def _check_seed(seed: object, owner: str) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ApproxlabError(
            f"The 'seed' parameter of {owner} must be an integer >= 0; got {seed!r}."
        )
    return int(seed)


def _check_args(scene, env, spp, g2, mis, sampler, seed, owner):
    if not isinstance(scene, Scene):
        raise ApproxlabError(
            f"The 'scene' parameter of {owner} must be a Scene; got {type(scene).__name__}."
        )
    if not isinstance(env, EnvMap):
        raise ApproxlabError(
            f"The 'env' parameter of {owner} must be an EnvMap; got {type(env).__name__}."
        )
    spp = check_positive_int("spp", spp, owner=owner)
    check_choice("g2", g2, G2_KINDS, owner=owner)
    check_choice("mis", mis, MIS_HEURISTICS, owner=owner)
    check_choice("sampler", sampler, SAMPLERS, owner=owner)
    return spp, _check_seed(seed, owner)


def _masked(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat indices, frames (P, 3, 3) and local views (P, 3) of the scene's masked pixels."""
    flat = np.flatnonzero(scene.mask.ravel())
    frames = scene.frame.reshape(-1, 3, 3)[flat]
    views = scene.view_local.reshape(-1, 3)[flat]
    return flat, np.ascontiguousarray(frames), np.ascontiguousarray(views)


def _unflatten(scene: Scene, flat: np.ndarray, values: np.ndarray) -> np.ndarray:
    out = np.zeros((*scene.shape, 3))
    out.reshape(-1, 3)[flat] = values
    return out


def shade_reference(
    scene: Scene,
    env: EnvMap,
    *,
    spp: int = 256,
    g2: str = "height-correlated",
    mis: str = "power",
    sampler: str = "sobol",
    seed: int = 0,
) -> ReferenceRender:
    """Render ``scene`` under ``env`` with the MIS estimator above (``spp`` iterations per pixel).

    Each iteration takes one BSDF and (unless ``mis="none"``) one emitter sample. Pixels outside
    the scene's mask are 0.
    """
    spp, seed = _check_args(scene, env, spp, g2, mis, sampler, seed, "shade_reference")
    flat, frames, views = _masked(scene)
    es = EnvSampler(env)
    f0 = np.zeros(3) if scene.f0 is None else np.asarray(scene.f0, dtype=np.float64)
    mean = np.empty((flat.size, 3))
    var = np.empty((flat.size, 3))
    with parallel_chunksize(_CHUNK):
        _reference_kernel(
            frames, views, flat, scene.alpha, f0, scene.f0 is not None, g2 == "separable",
            es.texel_records, es.texel_pdf, es.row_cdf, es.col_cdf, es.row_guide, es.col_guide,
            es.cos_edges, _sobol_points(spp), spp, seed, _SAMPLER_CODE[sampler],
            _HEURISTIC_CODE[mis], mean, var,
        )  # fmt: skip
    return ReferenceRender(
        image=_unflatten(scene, flat, mean),
        variance=_unflatten(scene, flat, var),
        spp=spp,
        g2=g2,
        mis=mis,
        sampler=sampler,
        seed=seed,
    )


def shade_reference_numpy(
    scene: Scene,
    env: EnvMap,
    *,
    spp: int = 256,
    g2: str = "height-correlated",
    mis: str = "power",
    sampler: str = "sobol",
    seed: int = 0,
    chunk: int = 1 << 16,
) -> ReferenceRender:
    """The same estimator as :func:`shade_reference`, vectorized in numpy over (pixel, sample).

    Straightforward and slow: the brute-force cross-check of the kernel and the benchmark's
    baseline. ``chunk`` bounds the number of (pixel, sample) pairs held in memory at once.
    """
    owner = "shade_reference_numpy"
    spp, seed = _check_args(scene, env, spp, g2, mis, sampler, seed, owner)
    chunk = check_positive_int("chunk", chunk, owner=owner)
    flat, frames, views = _masked(scene)
    es = EnvSampler(env)
    f0 = None if scene.f0 is None else np.asarray(scene.f0, dtype=np.float64)
    alpha = scene.alpha
    mean = np.empty((flat.size, 3))
    var = np.empty((flat.size, 3))
    step = max(1, chunk // spp)
    for s in range(0, flat.size, step):
        sl = slice(s, s + step)
        u = pixel_uniforms(flat[sl], spp, seed=seed, sampler=sampler)  # (P, N, 4)
        R = frames[sl][:, None]  # (P, 1, 3, 3)
        v = np.broadcast_to(views[sl][:, None], (*u.shape[:2], 3))
        lb = sample_vndf(v, alpha, u[..., :2])
        y = _technique(v, lb, np.einsum("...ji,...j->...i", R, lb), env, es, alpha, g2, f0, mis, 0)
        if mis != "none":
            lw = es.sample(u[..., 2:])
            le = np.einsum("...ij,...j->...i", R, lw)
            y += _technique(v, le, lw, env, es, alpha, g2, f0, mis, 1)
        mean[sl] = y.mean(axis=1)
        var[sl] = y.var(axis=1, ddof=1) / spp if spp > 1 else np.inf
    return ReferenceRender(
        image=_unflatten(scene, flat, mean),
        variance=_unflatten(scene, flat, var),
        spp=spp,
        g2=g2,
        mis=mis,
        sampler=sampler,
        seed=seed,
    )


def _technique(v, l, lw, env, es, alpha, g2, f0, mis, which):
    """Weighted contributions (P, N, 3) of technique ``which`` (0 BSDF, 1 emitter) at local
    directions ``l`` = world directions ``lw``."""
    fF = lobe(v, l, alpha, g2=g2)
    pb = pdf_vndf(v, l, alpha)
    # Weights from the float32 p_e (EnvSampler.mis_pdf), division by the exact pdf.
    pe_w = es.mis_pdf(lw) if mis != "none" else np.zeros_like(pb)
    p_this = pb if which == 0 else es.pdf(lw)
    w_this, w_other = (pb, pe_w) if which == 0 else (pe_w, pb)
    k = _HEURISTIC_CODE[mis]
    ok = (l[..., 2] > 0) & (fF > 0) & (p_this > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        weight = np.ones_like(pb) if k == 0 else w_this**k / (w_this**k + w_other**k)
        ratio = np.where(ok, weight * fF / p_this, 0.0)
    out = env.lookup(lw) * ratio[..., None]
    if f0 is not None:
        h = v + l
        h = h / np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-300)
        fc = (1.0 - np.clip(np.einsum("...i,...i->...", v, h), 0.0, 1.0)) ** 5
        out *= f0 + (1.0 - f0) * fc[..., None]
    return out
