"""Branch-free sin/cos and atan2 for the render kernels, accurate to a few units in the last place.

The reference kernel calls sin/cos twice and atan2/acos three times per sample; libm's versions
cost 10-20 ns each there (measured, numba 0.68 on a Xeon), about a third of a sample. These are
Cephes' double-precision polynomials (S. Moshier, "Methods and Programs for Mathematical
Functions", 1989: sin.c, atan.c) with the range reductions written as selects, so that they
inline into the kernel without calls or unpredictable branches:

- :func:`sincos_2pi` takes the angle in turns, u -> (sin 2 pi u, cos 2 pi u). Reducing in turns is
  exact in floating point (q = round(4 u), r = u - q / 4 needs no rounding), so the only errors
  are the rounding of 2 pi r and the polynomials': within 1e-15 of numpy's sin(2 pi u) (which
  rounds 2 pi u itself; tests/test_render_kernelmath.py);
- :func:`atan2` agrees with numpy's to 4.5e-16 absolute (same test), with numpy's quadrant and
  signed-zero conventions (atan2(+-0, -0) = +-pi). acos(y) of a unit vector's component is taken
  as atan2(sqrt(x^2 + z^2), y), which is exact where acos is ill-conditioned.

Kernels stay within 1e-15 of the numpy references that use libm, far inside the 1e-9 of the
tests that tie them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_TWO_PI = 2.0 * np.pi
_PI_2 = 0.5 * np.pi
_PI_4 = 0.25 * np.pi
# Cephes' extra bits of pi/2 and pi/4 beyond double precision (atan.c's MOREBITS).
_MOREBITS = 6.123233995736765886130e-17


@njit(cache=True, inline="always")
def sincos_2pi(u):  # pragma: no cover - compiled
    """(sin 2 pi u, cos 2 pi u) for any finite u."""
    q = np.floor(4.0 * u + 0.5)  # nearest quarter turn; u - q / 4 is exact
    x = _TWO_PI * (u - 0.25 * q)  # in [-pi / 4, pi / 4]
    z = x * x
    s = (
        ((((1.58962301576546568060e-10 * z - 2.50507477628578072866e-8) * z
        + 2.75573136213857245213e-6) * z - 1.98412698295895385996e-4) * z
        + 8.33333333332211858878e-3) * z - 1.66666666666666307295e-1
    )  # fmt: skip
    s = x + x * z * s
    c = (
        ((((-1.13585365213876817300e-11 * z + 2.08757008419747316778e-9) * z
        - 2.75573141792967388112e-7) * z + 2.48015872888517045348e-5) * z
        - 1.38888888888730564116e-3) * z + 4.16666666666665929218e-2
    )  # fmt: skip
    c = 1.0 - 0.5 * z + z * z * c
    # Quadrant k: (sin, cos) of x + k pi / 2 is (s, c), (c, -s), (-s, -c), (-c, s), written as
    # selects (no branches or switch), so that loops calling this vectorize. k = q mod 4 is
    # taken in floating point (exact for integral q): AVX2 has no packed float-to-int64
    # conversion, so int(q) & 3 made LLVM convert lane by lane.
    k = q - 4.0 * np.floor(0.25 * q)
    odd = (k == 1.0) | (k == 3.0)
    sa = c if odd else s
    ca = s if odd else c
    return (-sa if k >= 2.0 else sa), (-ca if (k == 1.0) | (k == 2.0) else ca)


@njit(cache=True, inline="always")
def _atan_ratio(lo, hi):  # pragma: no cover - compiled
    """atan(lo / hi) for 0 <= lo <= hi (0 for hi = 0): Cephes atan.c for t = lo / hi in [0, 1]
    without its t > tan(3 pi / 8) branch. Its reduction (t - 1) / (t + 1) above t = 0.66 is
    taken as (lo - hi) / (lo + hi), so one division gives the reduced argument where two did
    (the kernels are bound by their divisions and square roots), and it is not rounded twice.
    lo + hi must not overflow (|x|, |y| below 8e307)."""
    big = lo > 0.66 * hi
    num = lo - hi if big else lo
    den = lo + hi if big else (hi if hi > 0.0 else 1.0)
    x = num / den
    z = x * x
    p = (
        (((-8.750608600031904122785e-1 * z - 1.615753718733365076637e1) * z
        - 7.500855792314704667340e1) * z - 1.228866684490136173410e2) * z
        - 6.485021904942025371773e1
    )  # fmt: skip
    q = (
        ((((z + 2.485846490142306297962e1) * z + 1.650270098316988542046e2) * z
        + 4.328810604912902668951e2) * z + 4.853903996359136964868e2) * z
        + 1.945506571482613964425e2
    )  # fmt: skip
    r = x + x * (z * p / q)
    if big:
        return (_PI_4 + r) + 0.5 * _MOREBITS
    return r


@njit(cache=True, inline="always")
def atan2(y, x):  # pragma: no cover - compiled
    """The angle of (x, y) in [-pi, pi], as numpy.arctan2 (atan2(0, 0) = 0), for |x|, |y|
    below 8e307."""
    ax, ay = abs(x), abs(y)
    a = _atan_ratio(min(ax, ay), max(ax, ay))
    if ay > ax:
        a = (_PI_2 - a) + _MOREBITS
    if math.copysign(1.0, x) < 0.0:  # x < 0 or x = -0, as numpy
        a = (np.pi - a) + 2.0 * _MOREBITS
    return math.copysign(a, y)
