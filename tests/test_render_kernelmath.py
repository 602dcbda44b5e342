"""The render kernels' sin/cos and atan2 against numpy's libm over the ranges the kernels use."""

from __future__ import annotations

import numpy as np
from numba import njit

from approxlab.render.kernelmath import atan2, sincos_2pi


@njit(cache=True)
def _sincos_all(u):  # pragma: no cover - compiled
    s, c = np.empty_like(u), np.empty_like(u)
    for i in range(u.size):
        s[i], c[i] = sincos_2pi(u[i])
    return s, c


@njit(cache=True)
def _atan2_all(y, x):  # pragma: no cover - compiled
    out = np.empty_like(y)
    for i in range(y.size):
        out[i] = atan2(y[i], x[i])
    return out


def test_sincos_2pi_matches_libm():
    # Turns in [0, 1) (VNDF) and [-0.5, 0.5) (env sampling), the quadrant boundaries exactly
    # and just beside them. numpy rounds 2 pi u first, an error of up to ulp(2 pi) = 8.9e-16,
    # so 1e-15 bounds the difference; measured 7e-16.
    rng = np.random.default_rng(0)
    quarters = np.arange(-4, 5) / 8.0
    u = np.concatenate(
        [rng.random(200_000), rng.random(200_000) - 0.5, quarters, np.nextafter(quarters, 1)]
    )
    s, c = _sincos_all(u)
    assert np.max(np.abs(s - np.sin(2 * np.pi * u))) < 1e-15
    assert np.max(np.abs(c - np.cos(2 * np.pi * u))) < 1e-15
    assert np.max(np.abs(s * s + c * c - 1.0)) < 1e-15


def test_atan2_matches_numpy():
    # Every quadrant, both sides of Cephes' 0.66 reduction, |y| = |x|, axes and signed zeros,
    # tiny and huge ratios. numpy's result is within ulp(pi) / 2 of the truth and so is this
    # one: 4.5e-16 bounds the difference (measured 4.4e-16).
    rng = np.random.default_rng(1)
    x = rng.normal(size=200_000)
    y = rng.normal(size=200_000)
    y[:1000] = 0.66 * x[:1000]
    y[1000:2000] = np.nextafter(0.66 * x[1000:2000], np.inf)
    y[2000:3000] = x[2000:3000] * 1e-300
    edges = np.array([0.0, -0.0, 1.0, -1.0, 2.0, -2.0, 1e-320, 1e300])
    ye, xe = np.meshgrid(edges, edges)
    x = np.concatenate([x, xe.ravel()])
    y = np.concatenate([y, ye.ravel()])
    got = _atan2_all(y, x)
    expected = np.arctan2(y, x)
    assert np.max(np.abs(got - expected)) <= 4.5e-16
    assert np.array_equal(np.signbit(got), np.signbit(expected))  # +-0 and +-pi as numpy
