"""Hybrid tap model: one split-sum-like GGX tap plus K spherical-Gaussian taps.

The lobe is the sum of what the shader reads (render/hybrid_shader.py):

    g(l) = w k_a(d . l) / N(a)  +  sum_k a_k exp(lambda (mu_k . l - 1)),

- the **GGX tap**: k_a is the n = v = r GGX kernel of the split-sum chain
  (:class:`approxlab.models.kernels.GGXKernel`, k(c) = D_a(h) max(c, 0) with (n.h)^2 = (1 + c) / 2)
  at kernel alpha ``ggx_alpha``, normalized by its closed-form sphere integral N(a) exactly as the
  chain's levels are (a level holds int L k / int k), and oriented along
  d = axis(``ggx_angle``) in the plane of incidence; ``ggx_weight`` w is the tap's weight, i.e.
  its sphere integral. One chain read: w Lp_ggx(d, a);
- K >= 0 **SG taps**: the combined model's row (models/combined.py, free amplitude): ``base``,
  ``spread`` (K >= 2), one ``sharpness``, ``peak`` and the envelope ``width`` (K >= 3), read from
  the Gaussian chain.

Why: at normal incidence GGX's lobe is nearly the split-sum kernel itself (long tails included),
which Gaussians lack; at grazing views the lobe stretches along the plane of incidence, which a row
of Gaussians follows and one isotropic kernel cannot. The fit decides per cell how the energy is
shared (w versus the SG amplitudes) and where each tap points, so every view angle gets what works
there; all parameters are continuous, and the sweep's continuation keeps them smooth.

``ggx_alpha_max`` (default 1, the roughness-1 kernel) bounds ``ggx_alpha``; up to
GGX_KERNEL_ALPHA_MAX = 2 lets the tap read the split-sum chain's last level, a kernel wider than
any roughness's (models/kernels.py): rough lobes want it, since the kernel weighs l by
max(d . l, 0) and the lobe does not.

Taps = 1 + K. ``lobes=0`` is a *fitted split-sum*: one GGX tap with fitted direction, width and
weight (split-sum fixes them to the reflection/dominant direction, a = alpha, w = E(mu, alpha)).

The kernel's derivative with respect to a needs dN/da; N's closed form is smooth, and it is
differentiated by a central difference in a (step 1e-6 a: truncation ~1e-12, rounding ~1e-10
relative), the only non-analytic piece of :meth:`HybridLobes.eval_grad`.
"""

from __future__ import annotations

import numpy as np

from ..errors import ApproxlabError, check_choice
from ..references.microfacet import ALPHA_MIN, ndf_cos2_den
from .base import (
    AMPLITUDE_HEADROOM,
    axis_from_angles,
    cell_context,
    check_dirs,
    check_params,
    check_target_albedo,
    clip_to_bounds,
    mirror_angle,
)
from .combined import AMPLITUDE_MODES, MIRROR_RELATIVE_BASE, CombinedMultiLobe
from .hybrid_runtime import HybridRuntime
from .kernels import GGX_KERNEL_ALPHA_MAX, GGXKernel

GGX_NAMES = ("ggx_angle", "ggx_alpha", "ggx_weight")
#: Share of the albedo the guess gives the GGX tap when there are SG taps.
GUESS_GGX_SHARE = 0.5
#: Relative step of the central difference of N(a) (module docstring).
_NORM_STEP = 1e-6
#: At most this many SG taps (taps = 1 + K <= 8, as the other lobe models).
MAX_SG_LOBES = 7


def dominant_angle(mu: float, alpha: float) -> float:
    """In-plane angle of Frostbite's dominant direction lerp(n, r, s (sqrt(s) + alpha)),
    s = 1 - alpha (render/splitsum.py), for the view of cos theta_v = mu."""
    s = 1.0 - alpha
    t = s * (np.sqrt(s) + alpha)
    theta = np.arccos(np.clip(mu, -1.0, 1.0))
    r = np.array([-np.sin(theta), 0.0, np.cos(theta)])
    d = np.array([0.0, 0.0, 1.0]) + t * (r - np.array([0.0, 0.0, 1.0]))
    return float(np.arctan2(-d[0], d[2]))


class HybridLobes(HybridRuntime):
    """A GGX-kernel tap plus K in [0, 7] SG taps on the plane of incidence (module docstring)."""

    name = "HybridLobes"

    def __init__(
        self,
        lobes: int = 3,
        *,
        amplitude: str = "free",
        albedo: float | None = None,
        ggx_alpha_max: float = 1.0,
    ) -> None:
        if isinstance(lobes, bool) or not isinstance(lobes, int | np.integer):
            lobes = -1
        if not 0 <= lobes <= MAX_SG_LOBES:
            raise ApproxlabError(
                f"The 'lobes' parameter of {self.name} must be an integer in [0, "
                f"{MAX_SG_LOBES}] (the SG taps beside the GGX tap); got {lobes!r}."
            )
        self.count = int(lobes)
        if (
            isinstance(ggx_alpha_max, bool)
            or not isinstance(ggx_alpha_max, int | float)
            or not 1.0 <= ggx_alpha_max <= GGX_KERNEL_ALPHA_MAX
        ):
            raise ApproxlabError(
                f"The 'ggx_alpha_max' parameter of {self.name} must be a number in [1, "
                f"{GGX_KERNEL_ALPHA_MAX:g}] (the widest GGX kernel the chain holds); got "
                f"{ggx_alpha_max!r}."
            )
        self.ggx_alpha_max = float(ggx_alpha_max)
        self.amplitude = check_choice("amplitude", amplitude, AMPLITUDE_MODES, owner=self.name)
        self.albedo = check_target_albedo(self.name, albedo, self.amplitude)
        self.kernel = GGXKernel()
        equal = self.amplitude == "equal-energy"
        # equal energy: the SG row is the combined equal-energy model at unit albedo, scaled by
        # (1 - ggx_share) E, so the SG taps integrate to (1 - share) E and the GGX tap to share E
        self.sg = (
            CombinedMultiLobe(self.count, amplitude=self.amplitude, albedo=1.0 if equal else None)
            if self.count
            else None
        )
        self.sg_names = tuple(self.sg.param_names) if self.sg else ()
        ggx = GGX_NAMES if not equal else GGX_NAMES[:2] + (("ggx_share",) if self.count else ())
        self.param_names = (*ggx, *self.sg_names)
        self._n_ggx = len(ggx)

    def __repr__(self) -> str:
        wide = "" if self.ggx_alpha_max == 1.0 else f", ggx_alpha_max={self.ggx_alpha_max:g}"
        return (
            f"HybridLobes(lobes={self.count}, amplitude={self.amplitude!r}, "
            f"albedo={self.albedo!r}{wide})"
        )

    def with_albedo(self, albedo: float) -> HybridLobes:
        """The same model with another cell's target albedo (equal-energy only)."""
        return HybridLobes(
            self.count, amplitude=self.amplitude, albedo=albedo, ggx_alpha_max=self.ggx_alpha_max
        )

    def _target(self) -> float:
        if self.albedo is None:
            raise ApproxlabError(
                f"The 'albedo' parameter of {self.name} is required for amplitude='equal-energy'; "
                "give it to the constructor or use with_albedo(E)."
            )
        return self.albedo

    @property
    def tap_count(self) -> int:
        """Chain reads per pixel: the GGX tap plus the SG taps (``taps`` gives them)."""
        return 1 + self.count

    @property
    def config(self) -> dict[str, object]:
        """The constructor settings without the per-cell ``albedo`` (``ggx_alpha_max`` only when
        it is not the default 1, so the tables fitted before it keep their hash)."""
        out: dict[str, object] = {"lobes": self.count, "amplitude": self.amplitude}
        if self.ggx_alpha_max != 1.0:
            out["ggx_alpha_max"] = self.ggx_alpha_max
        return out

    @property
    def lut_meanings(self) -> dict[str, str]:
        """The LUT sidecar's words for the SG row's ``base``: the hybrid's LUT stores it relative
        to the mirror direction, as it does ``ggx_angle``."""
        return {"base": MIRROR_RELATIVE_BASE} if self.count else {}

    def _split(self, params: np.ndarray) -> tuple[float, float, float, np.ndarray]:
        """(angle, alpha, GGX weight w, SG parameters); equal energy: w = share E."""
        p = check_params(self.name, self.param_names, params)
        angle, alpha = float(p[0]), float(p[1])
        if self.amplitude == "free":
            weight = float(p[2])
        else:
            share = float(p[2]) if self.count else 1.0
            if not 0.0 <= share <= 1.0:
                raise ApproxlabError(
                    f"The 'ggx_share' parameter of {self.name} must be in [0, 1]; got {share}."
                )
            weight = share * self._target()
        if not (ALPHA_MIN <= alpha <= self.ggx_alpha_max):
            raise ApproxlabError(
                f"The 'ggx_alpha' parameter of {self.name} must be in [{ALPHA_MIN}, "
                f"{self.ggx_alpha_max:g}]; got {alpha}."
            )
        if weight < 0.0:
            raise ApproxlabError(
                f"The 'ggx_weight' parameter of {self.name} must be >= 0; got {weight}."
            )
        return angle, alpha, weight, p[self._n_ggx :]

    def ggx_axis(self, params: np.ndarray) -> np.ndarray:
        """The GGX tap's direction (3,) in the shading frame."""
        angle = self._split(params)[0]
        return axis_from_angles(np.float64(angle), np.float64(0.0))[0]

    def _ggx(self, angle: float, alpha: float, dirs: np.ndarray, grad: bool):
        """k_a(d . l) / N(a) at (N, 3) and, with ``grad``, its derivatives d/d(angle, alpha)."""
        axis, daxis = axis_from_angles(np.float64(angle), np.float64(0.0))
        c = np.clip(dirs @ axis, -1.0, 1.0)
        norm = float(self.kernel.norm(alpha))
        k = self.kernel.shape(alpha, c) / norm
        if not grad:
            return k, None, None
        a2 = alpha * alpha
        den = ndf_cos2_den(0.5 * (1.0 + c), a2)  # D = a2 / (pi den^2), GGXKernel.shape
        up = c > 0.0
        cp = np.maximum(c, 0.0)
        # dk/dc = a2 (den - c b) / (pi den^3) (b = a2 - 1); dk/d(a2) = c (den - 2 a2 x) / (pi den^3)
        dk_dc = np.where(up, a2 * (den - cp * (a2 - 1.0)) / (np.pi * den**3), 0.0)
        dk_da2 = np.where(up, cp * (den - a2 * (1.0 + c)) / (np.pi * den**3), 0.0)
        h = _NORM_STEP * alpha
        hi, lo = min(alpha + h, self.ggx_alpha_max), alpha - h
        dnorm = float(self.kernel.norm(hi) - self.kernel.norm(lo)) / (hi - lo)
        d_angle = dk_dc * (dirs @ daxis[0]) / norm
        d_alpha = dk_da2 * 2.0 * alpha / norm - k * dnorm / norm
        return k, d_angle, d_alpha

    def eval(self, params: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """g(l) at directions (..., 3) -> (...)."""
        angle, alpha, weight, rest = self._split(params)
        d, shape = check_dirs(self.name, dirs)
        k, _, _ = self._ggx(angle, alpha, d, grad=False)
        out = weight * k
        if self.sg is not None:
            out = out + self._sg_scale(weight) * self.sg.eval(rest, d)
        return out.reshape(shape)

    def _sg_scale(self, weight: float) -> float:
        """The SG row's factor: 1 (free) or (1 - share) E = E - w (equal energy, unit albedo)."""
        return 1.0 if self.amplitude == "free" else self._target() - weight

    def eval_grad(self, params: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values (N,) and Jacobian (N, P) at directions (N, 3)."""
        angle, alpha, weight, rest = self._split(params)
        d, _ = check_dirs(self.name, dirs)
        k, d_angle, d_alpha = self._ggx(angle, alpha, d, grad=True)
        jac = np.empty((d.shape[0], len(self.param_names)))
        jac[:, 0], jac[:, 1] = weight * d_angle, weight * d_alpha
        val = weight * k
        if self.sg is not None:
            v, j = self.sg.eval_grad(rest, d)
            scale = self._sg_scale(weight)
            val = val + scale * v
            jac[:, self._n_ggx :] = scale * j
            # d/d weight (free) or d/d share = E d/dw, where the row's scale is E - w
            jac[:, 2] = k if self.amplitude == "free" else self._target() * (k - v)
        elif self.amplitude == "free":
            jac[:, 2] = k
        return val, jac

    def integral(self, params: np.ndarray) -> float:
        """Sphere integral: w (the GGX tap is normalized) plus the SG taps' closed forms."""
        _, _, weight, rest = self._split(params)
        if self.sg is None:
            return weight
        return weight + self._sg_scale(weight) * float(self.sg.integral(rest))

    def default_bounds(self, **context) -> list[tuple[float, float]]:
        """ggx_angle in [-pi/2, pi/2], ggx_alpha in [max(ALPHA_MIN, alpha / 4), ggx_alpha_max],
        ggx_weight up to AMPLITUDE_HEADROOM x albedo; the SG row as the combined model's."""
        ctx = self._context(context)
        low = ALPHA_MIN if ctx.alpha is None else max(ALPHA_MIN, 0.25 * ctx.alpha)
        bounds = [(-np.pi / 2, np.pi / 2), (low, self.ggx_alpha_max)]
        if self.amplitude == "free":
            bounds.append((0.0, AMPLITUDE_HEADROOM * ctx.albedo))
        elif self.sg is not None:
            bounds.append((0.0, 1.0))
        if self.sg is not None:
            sg_context = {k: v for k, v in context.items() if k != "albedo"}
            bounds += self.sg.default_bounds(**sg_context, **self._sg_albedo(ctx.albedo))
        return bounds

    def _sg_albedo(self, albedo: float) -> dict[str, float]:
        """The albedo keyword for the SG row's own guess/bounds (none: its albedo is bound)."""
        return {"albedo": albedo} if self.amplitude == "free" else {}

    def _context(self, context: dict):
        """The cell context; an equal-energy model supplies its own albedo."""
        if self.amplitude == "equal-energy":
            context = {**context, "albedo": self._target()}
        return cell_context(self.name, **context)

    def guess(self, *, view: np.ndarray, alpha: float, **context) -> np.ndarray:
        """The GGX tap at the dominant direction with a = alpha, carrying the albedo (K = 0) or
        GUESS_GGX_SHARE of it; the SG row as the combined model's guess for the rest."""
        ctx = self._context({"view": view, "alpha": alpha, **context})
        mirror_angle(ctx, self.name)  # requires the view
        share = GUESS_GGX_SHARE if self.sg is not None else 1.0
        x = [dominant_angle(float(ctx.mu), float(ctx.alpha)), ctx.alpha]
        if self.amplitude == "free":
            x.append(share * ctx.albedo)
        elif self.sg is not None:
            x.append(share)
        if self.sg is not None:
            sg_context = {k: v for k, v in context.items() if k != "albedo"}
            extra = self._sg_albedo((1.0 - share) * ctx.albedo)
            x += list(self.sg.guess(view=view, alpha=alpha, **sg_context, **extra))
        return clip_to_bounds(x, self.default_bounds(view=view, alpha=alpha, **context))


__all__ = ["GGX_NAMES", "HybridLobes", "dominant_angle"]
