"""Tone mapping of linear HDR renders to display values, and writing them as 8-bit PNG.

Every LDR image this project writes names its operator and exposure (in the PNG's text chunks),
so a picture in a report can be reproduced. The operators, applied per channel to
x = image * 2^exposure (linear Rec. 709 / sRGB primaries):

- ``"aces"``: Narkowicz's 2015 fit of the ACES filmic curve (the curve FLIP's HDR mode also
  assumes by default), x (2.51 x + 0.03) / (x (2.43 x + 0.59) + 0.14), clipped to [0, 1];
- ``"reinhard"``: Reinhard et al. 2002, x / (1 + x);
- ``"clamp"``: no curve, clip to [0, 1].

The result is display-linear; :func:`srgb_encode` applies the sRGB transfer function (IEC
61966-2-1) that an 8-bit PNG expects.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_path
from ..errors import ApproxlabError, check_choice, check_range

TONEMAPS = ("aces", "reinhard", "clamp")


def check_image(name: str, image: Any, *, owner: str) -> np.ndarray:
    """``image`` as a float64 (H, W, 3) array with finite entries, or raise."""
    arr = np.asarray(image, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ApproxlabError(
            f"The '{name}' parameter of {owner} must be an RGB image of shape (H, W, 3); "
            f"got shape {arr.shape}."
        )
    if not np.all(np.isfinite(arr)):
        raise ApproxlabError(
            f"The '{name}' parameter of {owner} must be finite; got "
            f"{int(np.sum(~np.isfinite(arr)))} non-finite value(s)."
        )
    return arr


def check_image_pair(reference: Any, test: Any, *, owner: str) -> tuple[np.ndarray, np.ndarray]:
    """``reference`` and ``test`` checked by :func:`check_image` and of one shape, or raise."""
    ref = check_image("reference", reference, owner=owner)
    tst = check_image("test", test, owner=owner)
    if ref.shape != tst.shape:
        raise ApproxlabError(
            f"The 'test' parameter of {owner} must have the reference's shape {ref.shape}; "
            f"got {tst.shape}."
        )
    return ref, tst


def tonemap(image: Any, *, operator: str = "aces", exposure: float = 0.0) -> np.ndarray:
    """Display-linear values in [0, 1] of a linear HDR ``image`` (H, W, 3); exposure in stops."""
    check_choice("operator", operator, TONEMAPS, owner="tonemap")
    check_range("exposure", exposure, -64.0, 64.0, owner="tonemap")
    x = np.maximum(check_image("image", image, owner="tonemap"), 0.0) * 2.0**exposure
    if operator == "aces":
        y = x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14)
    elif operator == "reinhard":
        y = x / (1.0 + x)
    else:
        y = x
    return np.clip(y, 0.0, 1.0)


def srgb_encode(linear: Any) -> np.ndarray:
    """The sRGB transfer function: 12.92 c below 0.0031308, else 1.055 c^(1/2.4) - 0.055."""
    c = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


def to_ldr(image: Any, *, operator: str = "aces", exposure: float = 0.0) -> np.ndarray:
    """Tone-mapped, sRGB-encoded values in [0, 1]: what a PNG of ``image`` shows."""
    return srgb_encode(tonemap(image, operator=operator, exposure=exposure))


def write_png(
    path: str | os.PathLike[str],
    image: Any,
    *,
    operator: str = "aces",
    exposure: float = 0.0,
) -> Path:
    """Write ``image`` (linear HDR, (H, W, 3)) as an 8-bit sRGB PNG, atomically.

    The tone mapping is recorded in the PNG's "Description" text chunk.
    """
    import matplotlib.image as mpimg

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ApproxlabError(f"The 'path' parameter of write_png must end in .png; got {path}.")
    ldr = to_ldr(image, operator=operator, exposure=exposure)
    rgb8 = np.round(ldr * 255.0).astype(np.uint8)
    description = f"tonemap={operator} exposure={exposure:g} transfer=srgb"
    with atomic_path(path) as tmp:
        mpimg.imsave(tmp, rgb8, format="png", metadata={"Description": description})
    return path


def save_render(
    stem: str | os.PathLike[str],
    image: Any,
    *,
    operator: str = "aces",
    exposure: float = 0.0,
) -> tuple[Path, Path]:
    """Write a render as ``stem.exr`` (linear float32 RGB) and ``stem.png`` (tone-mapped).

    Returns the two paths. The EXR goes through the env-map module's OpenEXR writer.
    """
    from .envmap import _write_exr  # the project's one OpenEXR writer (float32 RGB, ZIP)

    hdr = check_image("image", image, owner="save_render")
    stem = Path(stem)
    exr_path, png_path = stem.with_name(stem.name + ".exr"), stem.with_name(stem.name + ".png")
    with atomic_path(exr_path) as tmp:
        _write_exr(tmp, hdr.astype(np.float32))
    write_png(png_path, hdr, operator=operator, exposure=exposure)
    return exr_path, png_path
