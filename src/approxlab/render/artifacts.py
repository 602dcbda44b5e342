"""Radial artifacts of multi-lobe models, measured in an image: angular high-frequency error energy.

When the lobes of a combined model spread further apart than one lobe's width, a highlight stops
being one smooth blob: the lobes read the bright source at separate places along the plane of
incidence, so the error image around the highlight breaks into streaks and rings instead of a
smooth halo. A smooth error (a lobe a little too wide, too bright, or shifted) varies slowly with
the angle phi around the highlight's centre: it lives at low angular frequencies m (m = 0 a halo,
m = 1 a shift, m = 2 an elongation). Streaks and broken rings are narrow in phi, so they put
energy at high m. The measure:

1. the signed luminance difference d = Y(test) - Y(reference) (linear, Rec. 709 weights), zero
   outside the scene's mask, optionally blurred by a small Gaussian so that the reference's
   per-pixel Monte Carlo noise (white, so spread evenly over every m) is damped;
2. resampled on ``n_radii`` rings of radius rho_j = (j + 1/2) R / n_radii around the centre c,
   ``n_angles`` points each (bilinear; zero outside the image);
3. per ring the angular power spectrum P_j(m) = |DFT_m|^2 / N^2 (both signs of m), so that
   sum_m P_j(m) = the mean of d^2 over the ring (Parseval);
4. the energies are the ring sums weighted by rho_j (the polar area element), so each is a
   Riemann sum of an area integral over the disc of radius R:

       energy   = sum_j rho_j sum_{|m| > cutoff} P_j^d(m)  /  sum_j rho_j sum_m P_j^Y(m)
       fraction = sum_j rho_j sum_{|m| > cutoff} P_j^d(m)  /  sum_j rho_j sum_m P_j^d(m)

``energy`` is the high-frequency error energy relative to the reference's own energy over the
disc (0 for a perfect or a smoothly wrong approximation; it grows with the artifacts' contrast);
``fraction`` says which part of the error is streaky. For d = a cos(k phi) on a constant
reference Y = 1, energy = a^2 / 2 when k > cutoff and 0 otherwise, and fraction = 1 or 0
(tests/test_render_artifacts.py checks these closed forms).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

from ..errors import ApproxlabError, check_positive_int, check_range
from .envmap import LUMINANCE_WEIGHTS
from .tonemap import check_image, check_image_pair


@dataclass(frozen=True)
class RadialArtifacts:
    """The angular high-frequency error energy around ``centre`` (row, col), see the module doc."""

    energy: float
    fraction: float
    centre: tuple[float, float]
    radius: float
    cutoff: int


def highlight_centre(
    image: Any, mask: Any | None = None, *, sigma: float = 2.0
) -> tuple[float, float]:
    """(row, col) of the highlight: the maximum of the luminance blurred by a Gaussian of ``sigma``
    pixels (so one noisy pixel cannot win), over ``mask``, refined to sub-pixel accuracy by a
    parabola through the maximum and its neighbours along each axis."""
    rgb = check_image("image", image, owner="highlight_centre")
    check_range("sigma", sigma, 0.0, 64.0, owner="highlight_centre")
    m = _mask(mask, rgb.shape, "highlight_centre")
    lum = ndimage.gaussian_filter(np.where(m, rgb @ LUMINANCE_WEIGHTS, 0.0), sigma, mode="constant")
    lum = np.where(m, lum, -np.inf)
    i, j = np.unravel_index(int(np.argmax(lum)), lum.shape)

    def vertex(left: float, mid: float, right: float) -> float:
        den = left - 2.0 * mid + right
        if not (np.isfinite(left) and np.isfinite(right)) or den >= 0.0:
            return 0.0
        return float(np.clip(0.5 * (left - right) / den, -0.5, 0.5))

    h, w = lum.shape
    di = vertex(lum[i - 1, j], lum[i, j], lum[i + 1, j]) if 0 < i < h - 1 else 0.0
    dj = vertex(lum[i, j - 1], lum[i, j], lum[i, j + 1]) if 0 < j < w - 1 else 0.0
    return float(i + di), float(j + dj)


def polar_samples(
    values: Any,
    centre: tuple[float, float],
    radius: float,
    *,
    n_radii: int = 48,
    n_angles: int = 256,
) -> tuple[np.ndarray, np.ndarray]:
    """A 2-D array (H, W) resampled on rings around ``centre`` (row, col): (rho (n_radii,),
    samples (n_radii, n_angles)). Ring j has radius (j + 1/2) radius / n_radii pixels; angle
    phi_k = 2 pi k / n_angles is measured from the image's +x (columns) towards +y (up, i.e.
    decreasing rows). Bilinear interpolation, zero outside the image."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 2:
        raise ApproxlabError(
            f"The 'values' parameter of polar_samples must be a 2-D array; got shape {arr.shape}."
        )
    check_range("radius", radius, 0.0, np.inf, owner="polar_samples", low_open=True, high_open=True)
    n_radii = check_positive_int("n_radii", n_radii, owner="polar_samples")
    n_angles = check_positive_int("n_angles", n_angles, owner="polar_samples", minimum=4)
    rho = (np.arange(n_radii) + 0.5) * (radius / n_radii)
    phi = 2.0 * np.pi * np.arange(n_angles) / n_angles
    rows = centre[0] - rho[:, None] * np.sin(phi)[None, :]
    cols = centre[1] + rho[:, None] * np.cos(phi)[None, :]
    samples = ndimage.map_coordinates(arr, [rows, cols], order=1, mode="constant", cval=0.0)
    return rho, samples


def angular_power(samples: Any) -> np.ndarray:
    """Per-ring angular power P(m) for m = 0 .. N/2 of samples (R, N), positive and negative m
    folded together, normalized so that each row sums to the ring's mean square (Parseval)."""
    s = np.asarray(samples, dtype=np.float64)
    n = s.shape[-1]
    power = np.abs(np.fft.rfft(s, axis=-1)) ** 2 / n**2
    power[..., 1 : (n + 1) // 2] *= 2.0  # m and -m; m = 0 and (even n) m = n/2 appear once
    return power


def radial_artifacts(
    reference: Any,
    test: Any,
    mask: Any | None = None,
    *,
    centre: tuple[float, float] | None = None,
    radius: float | None = None,
    cutoff: int = 8,
    sigma: float = 1.0,
    n_radii: int = 48,
    n_angles: int = 256,
) -> RadialArtifacts:
    """The angular high-frequency error energy of ``test`` against ``reference`` (module doc).

    ``centre`` defaults to :func:`highlight_centre` of the reference, ``radius`` to a quarter of
    the image's smaller side; ``sigma`` (pixels, 0 for none) blurs the difference first.
    """
    owner = "radial_artifacts"
    ref, tst = check_image_pair(reference, test, owner=owner)
    m = _mask(mask, ref.shape, owner)
    n_angles = check_positive_int("n_angles", n_angles, owner=owner, minimum=4)
    check_positive_int("cutoff", cutoff, owner=owner, minimum=0)
    if cutoff >= n_angles // 2:
        raise ApproxlabError(
            f"The 'cutoff' parameter of {owner} must be below n_angles / 2 = {n_angles // 2}; "
            f"got {cutoff}."
        )
    check_range("sigma", sigma, 0.0, 64.0, owner=owner)
    if centre is None:
        centre = highlight_centre(ref, m)
    if radius is None:
        radius = min(ref.shape[:2]) / 4.0
    y_ref = np.where(m, ref @ LUMINANCE_WEIGHTS, 0.0)
    diff = np.where(m, (tst - ref) @ LUMINANCE_WEIGHTS, 0.0)
    if sigma > 0:
        diff = ndimage.gaussian_filter(diff, sigma, mode="constant")
    kwargs = {"n_radii": n_radii, "n_angles": n_angles}
    rho, d_samples = polar_samples(diff, centre, radius, **kwargs)
    _, y_samples = polar_samples(y_ref, centre, radius, **kwargs)
    p_diff = angular_power(d_samples)
    high = float(rho @ p_diff[:, cutoff + 1 :].sum(axis=1))
    total_diff = float(rho @ p_diff.sum(axis=1))
    total_ref = float(rho @ angular_power(y_samples).sum(axis=1))
    if not total_ref > 0.0:
        raise ApproxlabError(
            f"The reference is black within {radius:g} pixels of {centre}: nothing to measure."
        )
    fraction = high / total_diff if total_diff > 0.0 else 0.0
    return RadialArtifacts(
        high / total_ref, fraction, (float(centre[0]), float(centre[1])), float(radius), cutoff
    )


def _mask(mask: Any | None, shape: tuple[int, ...], owner: str) -> np.ndarray:
    m = np.ones(shape[:2], bool) if mask is None else np.asarray(mask, bool)
    if m.shape != shape[:2]:
        raise ApproxlabError(
            f"The 'mask' parameter of {owner} must have shape {shape[:2]}; got {m.shape}."
        )
    if not m.any():
        raise ApproxlabError(f"The 'mask' parameter of {owner} selects no pixel.")
    return m


__all__ = [
    "RadialArtifacts",
    "angular_power",
    "highlight_centre",
    "polar_samples",
    "radial_artifacts",
]
