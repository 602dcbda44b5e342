"""A branch-free double-precision exp that LLVM vectorizes, its flush-to-zero form for lobe
sums (:func:`exp_ftz`), and an in-place array kernel.

numpy's ``np.exp`` on float64 is SIMD only where the CPU has AVX-512F; on AVX2 machines (AMD
Zen 3, many Xeons) it calls the scalar libm exp, measured at ~6-12 ns per element on this
project's 2-core machines: 0.77 ms for the 4 x 16384 exponentials of one combined-model
evaluation, about half the fitting time. A loop over :func:`exp` compiles to 4-wide (AVX2) or
8-wide (AVX-512) code, since nothing in it branches or calls.

The algorithm is Cephes' exp.c (S. Moshier, "Methods and Programs for Mathematical Functions",
1989): n = round(x log2 e); r = x - n ln 2 in two parts (C1 exact in 32 bits); a (2, 3) Pade
form e^r = 1 + 2 r P(r^2) / (Q(r^2) - r P(r^2)); then e^x = e^r 2^n. The scaling builds 2^n from
its bits: n is read off the low bits of n + 1.5 * 2^52 (the float addition leaves n there, for
|n| < 2^31) and shifted into the exponent field, in two halves 2^(n >> 1) 2^(n - (n >> 1)) so
that every n of the domain (-1075..1024, subnormal results included) stays representable.
Out-of-range inputs are selects: x > 709.78 gives inf, x < -745.14 gives 0, NaN gives NaN.
Relative error within 2.2e-16 of the true value on the tested range (Cephes: peak 2.1e-16,
RMS 4.4e-17; tests/test_vector_math.py checks 1e6 points against numpy to 4.5e-16).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from .errors import ApproxlabError

_LOG2E = 1.4426950408889634073599
_C1 = 6.93145751953125e-1  # ln 2 = C1 + C2, C1 exact in few bits so n * C1 is exact
_C2 = 1.42860682030941723212e-6
_P0, _P1, _P2 = 1.26177193074810590878e-4, 3.02994407707441961300e-2, 9.99999999999999999910e-1
_Q0, _Q1 = 3.00198505138664455042e-6, 2.52448340349684104192e-3
_Q2, _Q3 = 2.27265548208155028766e-1, 2.00000000000000000009e0
_SHIFTER = 6755399441055744.0  # 1.5 * 2^52: adding it rounds to an integer held in the low bits
_MAX = 709.782712893383973096  # ln(DBL_MAX)
_MIN = -745.1332191019411  # below: rounds to 0 (ln of half the smallest subnormal)


@intrinsic
def float_bits(typingctx, x):  # pragma: no cover - compiled
    """The IEEE bits of a float64 as an int64 (a bitcast: no conversion)."""
    if not isinstance(x, types.Float) or x.bitwidth != 64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(x), codegen


@intrinsic
def float_from_bits(typingctx, n):  # pragma: no cover - compiled
    """The float64 whose IEEE bits are the int64 ``n`` (a bitcast: no conversion)."""
    if not isinstance(n, types.Integer) or n.bitwidth != 64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(n), codegen


@njit(cache=True, inline="always")
def _reduced(xc):  # pragma: no cover - compiled
    """(e, n) with e^xc = e 2^n, e = e^r for |r| <= ln 2 / 2 (the Cephes core; n as an int64)."""
    px = np.floor(_LOG2E * xc + 0.5)
    r = xc - px * _C1
    r = r - px * _C2
    rr = r * r
    p = r * ((_P0 * rr + _P1) * rr + _P2)
    q = ((_Q0 * rr + _Q1) * rr + _Q2) * rr + _Q3
    e = 1.0 + 2.0 * (p / (q - p))
    n = float_bits(px + _SHIFTER) - float_bits(_SHIFTER)  # the integer px, exactly
    return e, n


@njit(cache=True, inline="always")
def exp(x):  # pragma: no cover - compiled
    """e^x for a float64 x, branch-free (see the module doc)."""
    xc = min(max(x, -746.0), 710.0)  # keeps n small; out-of-range results are selected below
    e, n = _reduced(xc)
    half = n >> 1
    y = e * float_from_bits((half + 1023) << 52) * float_from_bits((n - half + 1023) << 52)
    y = np.inf if x > _MAX else y
    y = 0.0 if x < _MIN else y
    return x if x != x else y


#: exp_ftz's flush threshold: below it e^x < 2.6e-307 (n >= -1019 from here on, so both
#: scalings below stay in the normal range).
FTZ_THRESHOLD = -706.0


@njit(cache=True, inline="always")
def exp_ftz(x):  # pragma: no cover - compiled
    """e^x with results below 2.6e-307 flushed to 0 (x < FTZ_THRESHOLD), else :func:`exp` bit for
    bit: the form for sums of Gaussian lobes, whose exponents lambda (mu . l - 1) are <= 0 and
    mostly far below -745 for sharp lobes. There :func:`exp` computes exact subnormals, and
    producing a subnormal costs a microcode assist (measured on Zen 3: 5.9 ns per element
    against 2.6 here), for terms that no sum of normal magnitude can see. Every result is
    normal, so the scaling by 2^n is 2^(n - 1) (one normal float, for n up to 1024) times 2,
    both exact, with fewer operations than :func:`exp`'s halves (2.2 against 3.4 ns per element
    on x in [-20, 0]). Overflow gives inf, NaN gives NaN."""
    xc = min(max(x, FTZ_THRESHOLD), _MAX)  # n in [-1019, 1024]
    e, n = _reduced(xc)
    y = e * float_from_bits((n + 1022) << 52) * 2.0
    y = np.inf if x > _MAX else y
    y = 0.0 if x < FTZ_THRESHOLD else y
    return x if x != x else y


@njit(cache=True, error_model="numpy")
def _exp_flat(flat):  # pragma: no cover - compiled
    for i in range(flat.size):
        flat[i] = exp(flat[i])


def exp_inplace(values: np.ndarray) -> np.ndarray:
    """Replace every element of a C-contiguous float64 array by its exponential; returns it."""
    if values.dtype != np.float64 or not values.flags.c_contiguous:
        raise ApproxlabError(
            f"The 'values' of exp_inplace must be a C-contiguous float64 array; got dtype "
            f"{values.dtype}, C-contiguous {values.flags.c_contiguous}."
        )
    flat = values.reshape(-1)
    _exp_flat(flat)
    return values
