"""An objective closer to image error: the expected squared shading error over random environments.

A pixel shaded with the approximation g instead of the lobe f errs by e = int L (f - g) dl for the
environment L it sees. Averaging e^2 over a family of environments with natural-image statistics
weighs the error d = f - g by what real lighting does to it, instead of by int d^2 alone.

**The family** (all isotropic on the sphere, i.e. statistically invariant under rotations):

- a log-normal field L_f = exp(G), G Gaussian with mean ``log_mean`` and a 1/f^2 angular power
  spectrum: the coefficients g_lm (l >= 1) have variance c_l = A / (l (l + 1)) (l (l + 1) is the
  sphere Laplacian's eigenvalue, the "f^2" of the sphere), A chosen so that Var G = ``log_sigma``^2
  (the sum runs to FIELD_DEGREE); its mean is M_f = exp(m + s^2 / 2) and, with
  K_G(t) = sum_l (2l + 1) / (4 pi) c_l P_l(t) (addition theorem), its covariance is
  K_f(t) = M_f^2 (exp(K_G(t)) - 1), t = x . y (log-normal moments);
- ``sources`` small bright sources (deltas) at independent uniform directions with log-normal
  intensities I (``source_log_mean``, ``source_log_sigma``): E[I] = exp(m_I + s_I^2 / 2),
  E[I^2] = exp(2 m_I + 2 s_I^2).

**The quadratic form.** With D = int d and ||d_l||^2 = sum_m d_lm^2 (d's power in degree l),
independence of the parts gives

    E[e^2] = M^2 D^2 + sum_l C_l ||d_l||^2 + n (E[I^2] / (4 pi) int d^2 - E[I]^2 D^2 / (4 pi)^2),

M = M_f + n E[I] / (4 pi) the total mean and C_l = 2 pi int_{-1}^{1} K_f(t) P_l(t) dt the field's
spectrum (Funk-Hecke; Gauss-Legendre quadrature). A delta source at a uniform direction w adds
I d(w) to e: its variance is E[I^2] int d^2 / (4 pi) - (E[I] D / (4 pi))^2, so the *bright small
sources alone give back the lobe-space L2 error* and the mean gives the albedo error; the field
weighs each frequency band of d by how much natural lighting has there.

**Truncation.** Degrees above ``degree`` L are folded into a white term at level C_(L+1): since
C_l decreases, sum_{l <= L} (C_l - C_(L+1)) ||d_l||^2 + C_(L+1) int d^2 is exact for l <= L and
bounds the tail from above (||d_l||^2 summed over all l is int d^2, Parseval). On the fixed point
set (weights w_i, differences d_i) ||d_l||^2 = sum_m (sum_i w_i Y_lm(l_i) d_i)^2 (real SH), so the
objective is a sum of squares: residuals r = [sqrt(q_l) Y^T (w d); sqrt(q_white) sqrt(w) d], and
least-squares methods and L-BFGS (with the model's Jacobian) both apply. It is divided by the same
form at g = 0, E[(int L f)^2], so the value is a relative expected image error, scale-free per cell.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
from scipy.special import eval_legendre, roots_legendre, sph_harm_y

from ..errors import ApproxlabError, check_positive_int, check_range
from .objectives import LobeObjective, Objective, PointSet
from .problem import LobeFitProblem

#: Degree of the field's 1/f^2 spectrum in the definition of G (its variance sum).
FIELD_DEGREE = 512
#: Gauss-Legendre nodes of the Funk-Hecke integrals (K_f is smooth at the degrees used).
_LEGENDRE_NODES = 2048


@dataclass(frozen=True)
class NaturalEnvironments:
    """The random-environment family of the module docstring (intensities in units of M_f)."""

    log_mean: float = 0.0
    log_sigma: float = 1.0
    sources: int = 3
    source_log_mean: float = 2.0
    source_log_sigma: float = 1.0

    def __post_init__(self) -> None:
        owner = "NaturalEnvironments"
        for name in ("log_mean", "source_log_mean"):
            check_range(name, getattr(self, name), -50.0, 50.0, owner=owner)
        for name in ("log_sigma", "source_log_sigma"):
            check_range(name, getattr(self, name), 0.0, 5.0, owner=owner)
        check_positive_int("sources", self.sources, owner=owner, minimum=0)

    def field_log_spectrum(self) -> np.ndarray:
        """c_l of G for l = 0..FIELD_DEGREE (c_0 = 0: the mean is m), Var G = log_sigma^2."""
        ell = np.arange(FIELD_DEGREE + 1, dtype=np.float64)
        c = np.zeros_like(ell)
        c[1:] = 1.0 / (ell[1:] * (ell[1:] + 1.0))
        variance = float(np.sum((2.0 * ell + 1.0) / (4.0 * np.pi) * c))
        return c * self.log_sigma**2 / variance

    def field_covariance(self, t: np.ndarray) -> np.ndarray:
        """K_f(t) = M_f^2 (exp(K_G(t)) - 1) at cosines t."""
        c = self.field_log_spectrum()
        ell = np.arange(c.size)
        t = np.asarray(t, dtype=np.float64)
        # K_G(t) = sum_l (2l + 1) / (4 pi) c_l P_l(t), by the three-term recurrence
        p_prev, p = np.ones_like(t), t.copy()
        k_g = (2 * ell[0] + 1) / (4 * np.pi) * c[0] * p_prev + 3.0 / (4 * np.pi) * c[1] * p
        for n in range(1, c.size - 1):
            p_prev, p = p, ((2 * n + 1) * t * p - n * p_prev) / (n + 1)
            k_g = k_g + (2 * n + 3) / (4 * np.pi) * c[n + 1] * p
        return self.field_mean**2 * np.expm1(k_g)

    @property
    def field_mean(self) -> float:
        return float(np.exp(self.log_mean + 0.5 * self.log_sigma**2))

    def spectrum(self, degree: int) -> np.ndarray:
        """C_l = 2 pi int K_f(t) P_l(t) dt for l = 0..degree + 1 (Gauss-Legendre)."""
        t, w = roots_legendre(_LEGENDRE_NODES)
        k = self.field_covariance(t)
        return np.array([2 * np.pi * w @ (k * eval_legendre(n, t)) for n in range(degree + 2)])

    def source_moments(self) -> tuple[float, float]:
        """(E[I], E[I^2]) of one source."""
        m, s = self.source_log_mean, self.source_log_sigma
        return float(np.exp(m + 0.5 * s * s)), float(np.exp(2 * m + 2 * s * s))

    @cache  # noqa: B019 - frozen (hashable) settings; one spectrum per family and degree
    def weights(self, degree: int) -> tuple[float, np.ndarray, float]:
        """(q_D, q_l for l = 1..degree, q_white) of E[e^2] = q_D D^2 + sum q_l ||d_l||^2 +
        q_white int d^2 (module docstring; C_0 ||d_0||^2 = C_0 D^2 / (4 pi) joins q_D)."""
        big_c = self.spectrum(degree)
        tail = big_c[degree + 1]
        e1, e2 = self.source_moments()
        n = self.sources
        mean = self.field_mean + n * e1 / (4 * np.pi)
        q_d = mean**2 + (big_c[0] - tail) / (4 * np.pi) - n * e1 * e1 / (4 * np.pi) ** 2
        q_white = tail + n * e2 / (4 * np.pi)
        return float(q_d), big_c[1 : degree + 1] - tail, float(q_white)


def real_sh(dirs: np.ndarray, degree: int) -> np.ndarray:
    """Orthonormal real spherical harmonics Y_lm (N, (degree + 1)^2 - 1) for l = 1..degree."""
    d = np.asarray(dirs, dtype=np.float64)
    theta = np.arccos(np.clip(d[:, 2], -1.0, 1.0))
    phi = np.arctan2(d[:, 1], d[:, 0])
    cols = []
    for n in range(1, degree + 1):
        for m in range(n + 1):
            y = sph_harm_y(n, m, theta, phi)
            if m == 0:
                cols.append(y.real)
            else:  # sqrt(2) Re and Im of Y_l^m: orthonormal with Y_l^0 (|Y_l^m| = |Y_l^-m|)
                cols += [np.sqrt(2.0) * y.real, np.sqrt(2.0) * y.imag]
    return np.stack(cols, -1)


class ImageObjective(Objective):
    """Relative expected image error E[(int L (f - g))^2] / E[(int L f)^2] on a fixed point set.

    Shares :class:`LobeObjective`'s point set and reported error (``relative_l2``, so tables of
    either objective report the same per-cell number); ``degree`` is L of the module docstring.
    """

    has_residuals = True

    def __init__(
        self,
        model: Any,
        points: PointSet,
        environments: NaturalEnvironments | None = None,
        *,
        degree: int = 8,
    ) -> None:
        self.model = model
        self.points = points
        self.environments = environments or NaturalEnvironments()
        self.degree = check_positive_int("degree", degree, owner="ImageObjective")
        q_d, q_l, q_white = self.environments.weights(self.degree)
        w = points.weights
        ell = np.concatenate([np.full(2 * n + 1, n) for n in range(1, self.degree + 1)])
        # rows: sqrt(q) times the linear functionals D = sum w d and d_lm = sum w Y_lm d
        self._rows = np.vstack(
            [
                np.sqrt(q_d) * w,
                (np.sqrt(q_l[ell - 1])[:, None] * (real_sh(points.dirs, degree).T * w)),
            ]
        )
        self._white = np.sqrt(q_white * w)
        self.has_gradient = hasattr(model, "eval_grad")
        self.has_residual_jacobian = self.has_gradient
        self.linear = False
        reference = self._residuals_of(np.zeros_like(points.f))
        self.scale = 1.0 / float(reference @ reference)
        if not np.isfinite(self.scale):
            raise ApproxlabError("The image objective needs a reference with E[(int L f)^2] > 0.")
        self._lobe = LobeObjective(model, points, norm="relative-l2", closed_form=False)

    def _residuals_of(self, g: np.ndarray) -> np.ndarray:
        d = g - self.points.f
        return np.concatenate([self._rows @ d, self._white * d])

    def residuals(self, x: np.ndarray) -> np.ndarray:
        g = np.asarray(self.model.eval(np.asarray(x, float), self.points.dirs), dtype=np.float64)
        return np.sqrt(self.scale) * self._residuals_of(g)

    def residuals_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        g, jac = self.model.eval_grad(np.asarray(x, float), self.points.dirs)
        s = np.sqrt(self.scale)
        return s * self._residuals_of(g), s * np.vstack(
            [self._rows @ jac, self._white[:, None] * jac]
        )

    def value(self, x: np.ndarray) -> float:
        r = self.residuals(x)
        return float(r @ r)

    def value_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        r, jac = self.residuals_and_jacobian(x)
        return float(r @ r), 2.0 * (r @ jac)

    def relative_l2(self, x: np.ndarray) -> float:
        """The lobe-space relative L2 error (what every table reports per cell)."""
        return self._lobe.relative_l2(x)


class ImageFitProblem(LobeFitProblem):
    """:class:`LobeFitProblem` with the image objective in place of the lobe-space norm
    (``norm`` is unused by the objective; the reported error stays the relative L2 error)."""

    def __init__(
        self,
        model: Any,
        *,
        environments: NaturalEnvironments | None = None,
        degree: int = 8,
        **kwargs: Any,
    ) -> None:
        super().__init__(model, **kwargs)
        self.environments = environments or NaturalEnvironments()
        self.degree = check_positive_int("degree", degree, owner="ImageFitProblem")

    def objective(self, coords: Mapping[str, float], seed: int) -> ImageObjective:
        points = self.point_set(coords, seed)
        model = self.cell_model(points.f1)
        return ImageObjective(model, points, self.environments, degree=self.degree)

    @property
    def config(self) -> dict[str, Any]:
        return {
            **super().config,
            "objective": "image",
            "environments": vars(self.environments),
            "degree": self.degree,
        }


__all__ = ["ImageFitProblem", "ImageObjective", "NaturalEnvironments", "real_sh"]
