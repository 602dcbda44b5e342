"""A mixture of von Mises-Fisher lobes and its expectation-maximization fit to weighted directions.

vMF(l; mu, kappa) = C(kappa) exp(kappa (mu.l - 1)),  C(kappa) = kappa / (2 pi (1 - exp(-2 kappa))),
a unit-mass spherical Gaussian: an SG with sharpness kappa and amplitude w C(kappa) has mass w. The
mixture g(l) = sum_k w_k vMF_k(l) is an unnormalized lobe with int g = sum_k w_k.

EM fits g to a lobe f given as a :class:`PointSet` (directions l_i, quadrature weights q_i) by
maximizing the extended (Poisson) log-likelihood of the weighted directions, omega_i = q_i f_i:

    L(x) = sum_i omega_i log g(l_i) - int g,

whose maximum over a global scale has int g = sum_i omega_i ~ int f. One EM step (Banerjee et al.
2005, "Clustering on the unit hypersphere using von Mises-Fisher distributions", with sample
weights): responsibilities r_ik = w_k vMF_k(l_i) / g(l_i); N_k = sum_i omega_i r_ik;
w_k = N_k; R_k = sum_i omega_i r_ik l_i; mu_k = R_k / |R_k|; kappa_k solves
A(kappa) = coth(kappa) - 1/kappa = |R_k| / N_k (Newton from Banerjee's approximation).
"""

from __future__ import annotations

import numpy as np

from ..errors import check_positive_int
from ..sphere import to_world
from .objectives import Objective, PointSet


def _log_norm(kappa: np.ndarray) -> np.ndarray:
    """log C(kappa), stable for small and large kappa."""
    return np.log(kappa) - np.log(2.0 * np.pi) - np.log(-np.expm1(-2.0 * kappa))


def _dlog_norm(kappa: np.ndarray) -> np.ndarray:
    """d log C / d kappa = 1/kappa - 2 / (exp(2 kappa) - 1), written without overflow."""
    e = np.exp(-2.0 * kappa)
    return 1.0 / kappa - 2.0 * e / (-np.expm1(-2.0 * kappa))


def mean_resultant_kappa(rbar: np.ndarray, *, iterations: int = 20) -> np.ndarray:
    """The kappa with coth(kappa) - 1/kappa = rbar (0 < rbar < 1), by Newton's method."""
    rbar = np.clip(np.asarray(rbar, dtype=np.float64), 1e-12, 1.0 - 1e-12)
    kappa = rbar * (3.0 - rbar**2) / (1.0 - rbar**2)
    for _ in range(iterations):
        e = np.exp(-2.0 * kappa)
        coth = (1.0 + e) / (1.0 - e)
        value = coth - 1.0 / kappa - rbar
        slope = 1.0 / kappa**2 - 4.0 * e / (1.0 - e) ** 2  # d/dk (coth k - 1/k)
        kappa = np.maximum(kappa - value / slope, 0.5 * kappa)
    return kappa


class VMFMixture:
    """Mixture of ``components`` vMF lobes; parameters per lobe: weight, theta, phi, kappa
    (axis mu = (sin theta cos phi, sin theta sin phi, cos theta))."""

    def __init__(self, components: int) -> None:
        self.components = check_positive_int("components", components, owner="VMFMixture")
        self.param_names = tuple(
            f"{n}_{k}" for k in range(self.components) for n in ("weight", "theta", "phi", "kappa")
        )

    def unpack(self, params: np.ndarray) -> tuple[np.ndarray, ...]:
        """(weights, axes (K,3), kappas) of a flat vector."""
        w, axes, _, _, kappa = self.geometry(params)
        return w, axes, kappa

    def pack(self, weights: np.ndarray, axes: np.ndarray, kappas: np.ndarray) -> np.ndarray:
        theta = np.arccos(np.clip(axes[:, 2], -1.0, 1.0))
        phi = np.arctan2(axes[:, 1], axes[:, 0])
        return np.stack([weights, theta, phi, kappas], axis=1).ravel()

    def log_terms(self, params: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """log(w_k vMF_k(l_i)), shape (N, K) (-inf where w_k = 0)."""
        w, axes, kappa = self.unpack(params)
        with np.errstate(divide="ignore"):
            log_w = np.log(w)
        return log_w + _log_norm(kappa) + kappa * (dirs @ axes.T - 1.0)

    def eval(self, params: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        return np.exp(self.log_terms(params, dirs)).sum(axis=1)

    def geometry(self, params: np.ndarray) -> tuple[np.ndarray, ...]:
        """(weights, axes, d axes / d theta, d axes / d phi, kappas) of a flat vector."""
        p = np.asarray(params, dtype=np.float64).reshape(self.components, 4)
        w, theta, phi, kappa = p.T
        st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
        axes = np.stack([st * cp, st * sp, ct], -1)
        d_theta = np.stack([ct * cp, ct * sp, -st], -1)
        d_phi = np.stack([-st * sp, st * cp, 0.0 * st], -1)
        return w, axes, d_theta, d_phi, kappa

    def log_unit_and_slopes(self, params: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, ...]:
        """log vMF_k(l_i) and the derivatives of log(w_k vMF_k(l_i)) w.r.t. theta, phi, kappa,
        each (N, K): kappa l.dmu/dtheta, kappa l.dmu/dphi, dlogC/dkappa + mu.l - 1."""
        _, axes, d_theta, d_phi, kappa = self.geometry(params)
        cos = dirs @ axes.T
        log_unit = _log_norm(kappa) + kappa * (cos - 1.0)
        slopes = (kappa * (dirs @ d_theta.T), kappa * (dirs @ d_phi.T), _dlog_norm(kappa) + cos - 1)
        return (log_unit, *slopes)

    def eval_grad(self, params: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values and d/d(weight, theta, phi, kappa) per lobe, shape (N, 4K)."""
        w = self.geometry(params)[0]
        log_unit, s_theta, s_phi, s_kappa = self.log_unit_and_slopes(params, dirs)
        unit = np.exp(log_unit)
        terms = w * unit
        jac = np.stack([unit, terms * s_theta, terms * s_phi, terms * s_kappa], axis=-1)
        return terms.sum(axis=1), jac.reshape(dirs.shape[0], -1)

    def integral(self, params: np.ndarray) -> float:
        return float(np.sum(self.unpack(params)[0]))

    def integral_grad(self, params: np.ndarray) -> np.ndarray:
        g = np.zeros((self.components, 4))
        g[:, 0] = 1.0
        return g.ravel()

    def pdf(self, params: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        return self.eval(params, dirs) / self.integral(params)

    def sample(self, params: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Pick a lobe with u0 (stretched back to [0,1) inside it), then invert the vMF cdf of
        cos: cos = 1 + log(u + (1 - u) exp(-2 kappa)) / kappa, azimuth 2 pi u1."""
        w, axes, kappa = self.unpack(params)
        cdf = np.cumsum(w) / np.sum(w)
        k = np.minimum(np.searchsorted(cdf, u[:, 0], side="right"), self.components - 1)
        lo = np.where(k > 0, cdf[k - 1], 0.0)
        v = np.clip((u[:, 0] - lo) / np.maximum(cdf[k] - lo, 1e-300), 0.0, 1.0)
        kk = kappa[k]
        cos = 1.0 + np.log(v + (1.0 - v) * np.exp(-2.0 * kk)) / kk
        cos = np.clip(cos, -1.0, 1.0)
        sin = np.sqrt(1.0 - cos * cos)
        phi = 2.0 * np.pi * u[:, 1]
        local = np.stack([sin * np.cos(phi), sin * np.sin(phi), cos], -1)
        return to_world(local, axes[k])

    def default_bounds(self, **context) -> list[tuple[float, float]]:
        """Weights in [0, 4 pi] (a lobe's mass), axes anywhere, kappa in [0.01, 1e4]."""
        return [(0.0, 4.0 * np.pi), (0.0, np.pi), (-np.pi, np.pi), (1e-2, 1e4)] * self.components


class MixtureLikelihood(Objective):
    """Negative extended log-likelihood -sum_i omega_i log g(l_i) + int g of a :class:`VMFMixture`
    for the weighted directions of a point set (omega_i = q_i f_i), with an EM step."""

    has_em_step = True

    def __init__(self, model: VMFMixture, points: PointSet) -> None:
        self.model = model
        self.dirs = points.dirs
        self.omega = points.weights * points.f
        self.has_gradient = True

    def _log_g(self, logs: np.ndarray) -> np.ndarray:
        top = logs.max(axis=1, keepdims=True)
        return (top + np.log(np.exp(logs - top).sum(axis=1, keepdims=True)))[:, 0]

    def value(self, x: np.ndarray) -> float:
        log_g = self._log_g(self.model.log_terms(x, self.dirs))
        return float(-(self.omega @ log_g) + self.model.integral(x))

    def value_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        # In the log domain, so that lobes far from a direction (g underflowing) stay finite:
        # d log g / d p_k = (vMF_k / g) * d(w_k vMF_k)/d p_k / vMF_k.
        w = self.model.geometry(x)[0]
        log_unit, s_theta, s_phi, s_kappa = self.model.log_unit_and_slopes(x, self.dirs)
        with np.errstate(divide="ignore"):
            log_g = self._log_g(np.log(w) + log_unit)
        ratio = np.exp(log_unit - log_g[:, None])  # vMF_k / g
        resp = w * ratio
        grad = np.stack(
            [
                -(self.omega @ ratio) + 1.0,
                -(self.omega @ (resp * s_theta)),
                -(self.omega @ (resp * s_phi)),
                -(self.omega @ (resp * s_kappa)),
            ],
            axis=1,
        )
        return float(-(self.omega @ log_g) + np.sum(w)), grad.ravel()

    def em_step(self, x: np.ndarray) -> np.ndarray:
        logs = self.model.log_terms(x, self.dirs)
        top = logs.max(axis=1, keepdims=True)
        resp = np.exp(logs - top)
        resp /= resp.sum(axis=1, keepdims=True)
        weighted = self.omega[:, None] * resp  # (N, K)
        mass = weighted.sum(axis=0)
        resultant = weighted.T @ self.dirs  # (K, 3)
        length = np.linalg.norm(resultant, axis=1)
        w_old, axes_old, kappa_old = self.model.unpack(x)
        ok = (mass > 0) & (length > 0)
        axes = np.where(ok[:, None], resultant / np.where(ok, length, 1.0)[:, None], axes_old)
        kappa = np.where(ok, mean_resultant_kappa(length / np.where(ok, mass, 1.0)), kappa_old)
        return self.model.pack(np.where(ok, mass, w_old * 0.0), axes, kappa)
