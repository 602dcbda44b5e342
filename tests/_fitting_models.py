"""Test support for the fitting tests: a self-contained sum-of-SG model (independent of
approxlab.models, so the engine is tested against its own closed forms), certified curve
datasets, and a counting objective wrapper.

SG(l) = a exp(lambda (mu.l - 1)) with mu = (sin t cos p, sin t sin p, cos t); per lobe the
parameters are (amplitude, theta, phi, sharpness). Closed forms:
  int SG = 2 pi a (1 - exp(-2 lambda)) / lambda,
  int SG_j SG_k = a_j a_k exp(-lambda_j - lambda_k) 4 pi sinh(s) / s,
  with s = |lambda_j mu_j + lambda_k mu_k|.
"""

from __future__ import annotations

import numpy as np
import pytest

from approxlab.fitting.executors import single_threaded_blas
from approxlab.fitting.objectives import Objective
from approxlab.sphere import spherical_to_cartesian, to_world


@pytest.fixture(autouse=True)
def _one_blas_thread():
    """The fitting tests solve tiny problems on 2 shared cores, where BLAS threads only spin
    (L-BFGS-B ran 4x slower with two OpenBLAS threads under load)."""
    with single_threaded_blas():
        yield


def _log_sinhc(s: np.ndarray) -> np.ndarray:
    """log(sinh(s) / s), stable for large s (s > 0)."""
    return s - np.log(2.0 * s) + np.log1p(-np.exp(-2.0 * s))


class SGSum:
    """Sum of ``lobes`` spherical Gaussians with every closed form of the model contract."""

    def __init__(self, lobes: int = 2) -> None:
        self.lobes = lobes
        self.param_names = tuple(
            f"{n}_{k}" for k in range(lobes) for n in ("amplitude", "theta", "phi", "sharpness")
        )

    def _split(self, params):
        p = np.asarray(params, dtype=np.float64).reshape(self.lobes, 4)
        a, t, ph, lam = p.T
        mu = spherical_to_cartesian(t, ph)
        dmu_t = np.stack([np.cos(t) * np.cos(ph), np.cos(t) * np.sin(ph), -np.sin(t)], -1)
        dmu_p = np.stack([-np.sin(t) * np.sin(ph), np.sin(t) * np.cos(ph), 0.0 * t], -1)
        return a, mu, lam, dmu_t, dmu_p

    def eval(self, params, dirs):
        a, mu, lam, _, _ = self._split(params)
        return (a * np.exp(lam * (dirs @ mu.T - 1.0))).sum(axis=1)

    def eval_grad(self, params, dirs):
        a, mu, lam, dmu_t, dmu_p = self._split(params)
        cos = dirs @ mu.T
        e = np.exp(lam * (cos - 1.0))
        jac = np.stack(
            [e, a * e * lam * (dirs @ dmu_t.T), a * e * lam * (dirs @ dmu_p.T), a * e * (cos - 1)],
            axis=-1,
        )
        return (a * e).sum(axis=1), jac.reshape(dirs.shape[0], -1)

    def integral(self, params):
        a, _, lam, _, _ = self._split(params)
        return float(np.sum(2 * np.pi * a * (-np.expm1(-2 * lam)) / lam))

    def _pairs(self, params):
        a, mu, lam, dmu_t, dmu_p = self._split(params)
        u = lam[:, None, None] * mu[:, None, :] + lam[None, :, None] * mu[None, :, :]
        s = np.linalg.norm(u, axis=-1)
        base = np.exp(-lam[:, None] - lam[None, :] + _log_sinhc(s)) * 4 * np.pi
        return a, mu, lam, dmu_t, dmu_p, u, s, base

    def integral_squared(self, params):
        a, *_, base = self._pairs(params)
        return float(a @ base @ a)

    def integral_squared_grad(self, params):
        # d/ds log sinhc(s) = coth(s) - 1/s; ds/du = u/s; du/dlambda_j = mu_j; du/dmu_j = lambda_j.
        a, mu, lam, dmu_t, dmu_p, u, s, base = self._pairs(params)
        pair = a[:, None] * a[None, :] * base
        slope = (1.0 / np.tanh(s) - 1.0 / s) / s  # (d log sinhc / ds) / s
        du = pair[..., None] * slope[..., None] * u  # d pair / d u
        grad = np.empty((self.lobes, 4))
        # The sum over ordered pairs is symmetric: every derivative of lobe j counts twice.
        grad[:, 0] = 2.0 * (base * a[None, :]).sum(axis=1)
        dmu = 2.0 * lam[:, None] * du.sum(axis=1)  # d / d mu_j
        grad[:, 1] = (dmu * dmu_t).sum(axis=1)
        grad[:, 2] = (dmu * dmu_p).sum(axis=1)
        grad[:, 3] = 2.0 * (-pair.sum(axis=1) + (du * mu[:, None, :]).sum(axis=(1, 2)))
        return grad.ravel()

    def sample(self, params, u):
        """Pick a lobe in proportion to its integral, then invert its cos-theta cdf."""
        a, mu, lam, _, _ = self._split(params)
        mass = 2 * np.pi * a * (-np.expm1(-2 * lam)) / lam
        cdf = np.cumsum(mass) / mass.sum()
        k = np.minimum(np.searchsorted(cdf, u[:, 0], side="right"), self.lobes - 1)
        lo = np.where(k > 0, cdf[k - 1], 0.0)
        v = np.clip((u[:, 0] - lo) / (cdf[k] - lo), 0.0, 1.0)
        cos = np.clip(1.0 + np.log(v + (1.0 - v) * np.exp(-2.0 * lam[k])) / lam[k], -1.0, 1.0)
        sin = np.sqrt(1.0 - cos**2)
        phi = 2 * np.pi * u[:, 1]
        return to_world(np.stack([sin * np.cos(phi), sin * np.sin(phi), cos], -1), mu[k])

    def pdf(self, params, dirs):
        return self.eval(params, dirs) / self.integral(params)

    def default_bounds(self, **context):
        return [(0.0, 20.0), (0.0, np.pi), (-np.pi, np.pi), (0.1, 200.0)] * self.lobes

    def guess(self, *, view, alpha, albedo=1.0, **context):
        """Lobes around the mirror direction, sharpness ~ 2 / alpha^2, total integral = albedo."""
        t = float(np.arccos(view[2]))
        lam = min(2.0 / alpha**2, 150.0)
        x = []
        for k in range(self.lobes):
            amp = albedo / self.lobes * lam / (2 * np.pi * (-np.expm1(-2 * lam)))
            x += [min(amp, 19.0), min(t * (0.8 + 0.2 * k), 3.0), np.pi - 1e-3, lam * (1 + k)]
        return np.array(x)


# Two well-separated lobes (the certified sphere dataset).
SG_TRUTH = np.array([3.0, 0.6, 0.4, 12.0, 1.5, 1.2, -1.0, 30.0])

# NIST StRD "Misra1a" (lower difficulty): y = b1 (1 - exp(-b2 x)), certified values below.
MISRA1A_X = np.array(
    [
        77.6,
        114.9,
        141.1,
        190.8,
        239.9,
        289.0,
        332.8,
        378.4,
        434.8,
        477.3,
        536.8,
        593.1,
        689.1,
        760.0,
    ]
)
MISRA1A_Y = np.array(
    [
        10.07,
        14.73,
        17.94,
        23.93,
        29.61,
        35.18,
        40.02,
        44.82,
        50.76,
        55.05,
        61.01,
        66.40,
        75.47,
        81.78,
    ]
)
MISRA1A_CERT = np.array([2.3894212918e02, 5.5015643181e-04])
MISRA1A_SSR = 1.2455138894e-01


def misra1a(x, b):
    return b[0] * (1.0 - np.exp(-b[1] * x))


def misra1a_jac(x, b):
    return np.stack([1.0 - np.exp(-b[1] * x), b[0] * x * np.exp(-b[1] * x)], axis=1)


def decay(x, b):
    """y = b0 exp(-b1 x) + b2 (an exponential decay with offset)."""
    return b[0] * np.exp(-b[1] * x) + b[2]


def decay_jac(x, b):
    e = np.exp(-b[1] * x)
    return np.stack([e, -b[0] * x * e, np.ones_like(x)], axis=1)


DECAY_X = np.linspace(0.0, 5.0, 40)
DECAY_TRUTH = np.array([2.5, 1.3, 0.4])


def rational(x, b):
    """y = (b0 + b1 x) / (1 + b2 x) (a NIST-like rational)."""
    return (b[0] + b[1] * x) / (1.0 + b[2] * x)


RATIONAL_X = np.linspace(0.0, 4.0, 30)
RATIONAL_TRUTH = np.array([1.0, 3.0, 0.5])


def peak2d(xy, b):
    """y = b0 exp(-((x - b1)^2 + (y - b2)^2) / (2 b3^2)) on a 2-D grid."""
    x, y = xy
    return b[0] * np.exp(-((x - b[1]) ** 2 + (y - b[2]) ** 2) / (2.0 * b[3] ** 2))


_g = np.linspace(-2.0, 2.0, 9)
PEAK_XY = np.stack([a.ravel() for a in np.meshgrid(_g, _g)])
PEAK_TRUTH = np.array([2.0, 0.3, -0.5, 0.8])


class Counting(Objective):
    """Delegates to ``inner`` and records every point the objective is called at."""

    def __init__(self, inner: Objective) -> None:
        self.inner = inner
        self.calls: list[np.ndarray] = []
        for flag in ("has_gradient", "has_residuals", "has_residual_jacobian", "has_em_step"):
            setattr(self, flag, getattr(inner, flag))
        self.linear = inner.linear

    def _log(self, x):
        self.calls.append(np.array(x, dtype=np.float64))

    def value(self, x):
        self._log(x)
        return self.inner.value(x)

    def value_and_grad(self, x):
        self._log(x)
        return self.inner.value_and_grad(x)

    def residuals(self, x):
        self._log(x)
        return self.inner.residuals(x)

    def residuals_and_jacobian(self, x):
        self._log(x)
        return self.inner.residuals_and_jacobian(x)

    def em_step(self, x):
        return self.inner.em_step(x)
