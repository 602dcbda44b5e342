"""Image metrics between a reference render and an approximation, overall and per view-angle band.

Metrics (``test`` against ``reference``, both linear HDR RGB of shape (H, W, 3)):

- ``"flip"``: HDR-FLIP (Andersson et al. 2021, NVIDIA's flip-evaluator) on the linear images; its
  exposure range comes from the reference, its tone mapper is FLIP's default (ACES).
- ``"flip-ldr"``: LDR-FLIP (Andersson et al. 2020) on the tone-mapped sRGB images.
- ``"rel-mse"``: relative MSE, mean over pixels and channels of (t - r)^2 / (r^2 + eps) with
  eps = 1e-2 (Rousselle et al. 2011), on the linear images: it weighs dark and bright regions alike.
- ``"psnr"``: 10 log10(1 / MSE) of the tone-mapped sRGB images (peak 1); +inf when identical.
- ``"ssim"``: SSIM (Wang et al. 2004: Gaussian window sigma 1.5, K1 = 0.01, K2 = 0.03, data
  range 1), per channel of the tone-mapped sRGB images and averaged over the channels.

FLIP and SSIM are maps computed over the whole image (so their windows see the real
neighbourhood); a band's value is the map's mean over the band's pixels. rel-MSE and PSNR pool
squared errors over the band's pixels. Bands partition the scene's mask by view angle theta_v:
``normal`` [0, 45), ``mid`` [45, 70), ``grazing`` [70, 90] degrees; ``all`` is the whole mask.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import ndimage

from ..errors import ApproxlabError, check_choice, check_range
from .tonemap import TONEMAPS, check_image_pair, to_ldr

if TYPE_CHECKING:
    from .scenes import Scene

METRICS = ("flip", "flip-ldr", "rel-mse", "psnr", "ssim")
#: What :func:`image_metrics` computes unless told otherwise (the validate command's set).
DEFAULT_METRICS = ("flip", "rel-mse", "psnr", "ssim")
#: Band name -> [low, high) in degrees of view angle theta_v (the last band includes 90).
BANDS: dict[str, tuple[float, float]] = {
    "normal": (0.0, 45.0),
    "mid": (45.0, 70.0),
    "grazing": (70.0, 90.0),
}
REL_MSE_EPS = 1e-2
FLIP_DEFAULT_PPD = 67.0206  # flip-evaluator's default: 0.7 m from a 0.7 m wide 3840-pixel screen


def band_masks(theta_v_deg: Any, mask: Any | None = None) -> dict[str, np.ndarray]:
    """Boolean masks ``{"all", "normal", "mid", "grazing"}`` of pixels by view angle (degrees).

    The three angle bands partition ``mask`` (every masked pixel is in exactly one of them).
    """
    theta = np.asarray(theta_v_deg, dtype=np.float64)
    base = np.ones(theta.shape, bool) if mask is None else np.asarray(mask, bool)
    if base.shape != theta.shape:
        raise ApproxlabError(
            f"The 'mask' parameter of band_masks must have the shape of theta_v_deg {theta.shape};"
            f" got {base.shape}."
        )
    check_range("theta_v_deg", theta[base], 0.0, 90.0, owner="band_masks")
    out = {"all": base.copy()}
    for name, (low, high) in BANDS.items():
        upper = theta <= high if high >= 90.0 else theta < high
        out[name] = base & (theta >= low) & upper
    return out


def _mask(mask: Any | None, shape: tuple[int, ...], owner: str) -> np.ndarray:
    m = np.ones(shape[:2], bool) if mask is None else np.asarray(mask, bool)
    if m.shape != shape[:2]:
        raise ApproxlabError(
            f"The 'mask' parameter of {owner} must have shape {shape[:2]}; got {m.shape}."
        )
    return m


def _mean_over(values: np.ndarray, mask: np.ndarray) -> float:
    """Mean of a per-pixel map (H, W) or (H, W, C) over the masked pixels; NaN if none."""
    if not mask.any():
        return float("nan")
    return float(np.mean(values[mask]))


def flip_map(reference: Any, test: Any, *, mode: str = "hdr", ppd: float = FLIP_DEFAULT_PPD):
    """FLIP error map (H, W) in [0, 1]. ``mode`` "hdr": linear inputs; "ldr": sRGB in [0, 1].

    Arrays only: flip-evaluator given a bad *path* calls exit(), so paths are never passed on.
    """
    import flip_evaluator

    check_choice("mode", mode, ("hdr", "ldr"), owner="flip_map")
    check_range("ppd", ppd, 0.0, np.inf, owner="flip_map", low_open=True, high_open=True)
    ref, tst = check_image_pair(reference, test, owner="flip_map")
    if mode == "hdr":
        if ref.min() < 0 or tst.min() < 0:
            raise ApproxlabError("HDR-FLIP needs non-negative images; got negative values.")
        if not ref.max() > 0:
            raise ApproxlabError("HDR-FLIP needs a reference with some light; got all zeros.")
    elif ref.min() < 0 or tst.min() < 0 or ref.max() > 1 or tst.max() > 1:
        raise ApproxlabError("LDR-FLIP needs sRGB images with values in [0, 1].")
    err, _, _ = flip_evaluator.evaluate(
        np.ascontiguousarray(ref, np.float32),
        np.ascontiguousarray(tst, np.float32),
        mode.upper(),
        applyMagma=False,
        computeMeanError=False,
        parameters={"ppd": float(ppd)},
    )
    return np.asarray(err, dtype=np.float64)[..., 0]


def flip(reference: Any, test: Any, *, mode: str = "hdr", mask: Any | None = None) -> float:
    """Mean FLIP error over ``mask`` (0 for identical images)."""
    err = flip_map(reference, test, mode=mode)
    return _mean_over(err, _mask(mask, err.shape, "flip"))


def rel_mse(reference: Any, test: Any, *, mask: Any | None = None, eps: float = REL_MSE_EPS):
    """Mean of (t - r)^2 / (r^2 + eps) over masked pixels and channels."""
    ref, tst = check_image_pair(reference, test, owner="rel_mse")
    check_range("eps", eps, 0.0, np.inf, owner="rel_mse", low_open=True, high_open=True)
    return _mean_over((tst - ref) ** 2 / (ref * ref + eps), _mask(mask, ref.shape, "rel_mse"))


def psnr(reference: Any, test: Any, *, mask: Any | None = None, peak: float = 1.0) -> float:
    """10 log10(peak^2 / MSE) over masked pixels and channels; +inf for identical images."""
    ref, tst = check_image_pair(reference, test, owner="psnr")
    check_range("peak", peak, 0.0, np.inf, owner="psnr", low_open=True, high_open=True)
    mse = _mean_over((tst - ref) ** 2, _mask(mask, ref.shape, "psnr"))
    if mse == 0.0:
        return float("inf")
    return float(10.0 * np.log10(peak * peak / mse))


def ssim_map(reference: Any, test: Any, *, data_range: float = 1.0, sigma: float = 1.5):
    """Per-pixel SSIM (H, W), averaged over channels (Wang et al. 2004, Gaussian window).

    SSIM = (2 mu_x mu_y + C1)(2 s_xy + C2) / ((mu_x^2 + mu_y^2 + C1)(s_x^2 + s_y^2 + C2)) with
    local Gaussian-weighted means and (co)variances, C1 = (0.01 L)^2, C2 = (0.03 L)^2. The window
    is truncated at 3.5 sigma (11 x 11 for sigma 1.5, as in the paper); borders are reflected.
    """
    ref, tst = check_image_pair(reference, test, owner="ssim_map")
    check_range("data_range", data_range, 0.0, np.inf, owner="ssim_map", low_open=True)
    check_range("sigma", sigma, 0.0, np.inf, owner="ssim_map", low_open=True, high_open=True)
    c1, c2 = (0.01 * data_range) ** 2, (0.03 * data_range) ** 2

    def blur(x: np.ndarray) -> np.ndarray:
        return ndimage.gaussian_filter(x, sigma=(sigma, sigma, 0), truncate=3.5, mode="reflect")

    mx, my = blur(ref), blur(tst)
    sxx = blur(ref * ref) - mx * mx
    syy = blur(tst * tst) - my * my
    sxy = blur(ref * tst) - mx * my
    num = (2 * mx * my + c1) * (2 * sxy + c2)
    den = (mx * mx + my * my + c1) * (sxx + syy + c2)
    return np.mean(num / den, axis=-1)


def ssim(reference: Any, test: Any, *, mask: Any | None = None, data_range: float = 1.0) -> float:
    """Mean SSIM over ``mask`` (1 for identical images)."""
    s = ssim_map(reference, test, data_range=data_range)
    return _mean_over(s, _mask(mask, s.shape, "ssim"))


def image_metrics(
    reference: Any,
    test: Any,
    scene: Scene,
    method: str,
    *,
    metrics: tuple[str, ...] = DEFAULT_METRICS,
    tonemap: str = "aces",
    exposure: float = 0.0,
) -> list[dict[str, Any]]:
    """Flat records ``{scene, roughness, method, band, metric, value}`` for every band and metric.

    ``reference`` and ``test`` are linear HDR renders of ``scene``; the LDR metrics see them
    through ``to_ldr(..., operator=tonemap, exposure=exposure)``. A band without pixels gets NaN.
    """
    for m in metrics:
        check_choice("metrics", m, METRICS, owner="image_metrics")
    check_choice("tonemap", tonemap, TONEMAPS, owner="image_metrics")
    ref, tst = check_image_pair(reference, test, owner="image_metrics")
    masks = band_masks(scene.theta_v_deg, scene.mask)
    ldr_ref = to_ldr(ref, operator=tonemap, exposure=exposure)
    ldr_tst = to_ldr(tst, operator=tonemap, exposure=exposure)
    maps: dict[str, np.ndarray] = {}
    if "flip" in metrics:
        maps["flip"] = flip_map(ref, tst, mode="hdr")
    if "flip-ldr" in metrics:
        maps["flip-ldr"] = flip_map(ldr_ref, ldr_tst, mode="ldr")
    if "ssim" in metrics:
        maps["ssim"] = ssim_map(ldr_ref, ldr_tst)
    records = []
    for band, mask in masks.items():
        for m in metrics:
            if m in maps:
                value = _mean_over(maps[m], mask)
            elif m == "rel-mse":
                value = rel_mse(ref, tst, mask=mask)
            else:
                value = psnr(ldr_ref, ldr_tst, mask=mask) if mask.any() else float("nan")
            records.append(
                {
                    "scene": scene.name,
                    "roughness": float(scene.roughness),
                    "method": method,
                    "band": band,
                    "metric": m,
                    "value": float(value),
                }
            )
    return records
