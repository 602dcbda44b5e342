"""Acquire: tabulate the GGX reference integrals over the (roughness, cos_theta) domain.

The tables have dims ``roughness`` (perceptual r; alpha = max(r^2, ALPHA_MIN)) and ``cos_theta``
(mu) with cell-centre coordinates, as the split-sum LUTs of engines are sampled.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np
import xarray as xr

from .domain import ibl_domain
from .errors import check_choice, check_positive_int
from .references import integrals
from .references.ggx import alpha_from_roughness
from .tables import tabulate

G2_KINDS = ("height-correlated", "separable")


def _by_rows(
    fn: Callable[..., dict[str, np.ndarray]], progress: Callable[[], None] | None
) -> Callable[..., dict[str, np.ndarray]]:
    """Evaluate ``fn`` one roughness row at a time so that long tabulations show progress."""

    def rows(roughness: np.ndarray, cos_theta: np.ndarray) -> dict[str, np.ndarray]:
        parts: list[dict[str, np.ndarray]] = []
        for i in range(roughness.shape[0]):
            parts.append(fn(roughness[i], cos_theta[i]))
            if progress is not None:
                progress()
        return {k: np.stack([p[k] for p in parts]) for k in parts[0]}

    return rows


def check_acquire_args(roughness_size: int, cos_size: int, samples: int, g2: str) -> None:
    """Validate acquisition settings (called before any work or progress output)."""
    check_positive_int("roughness_size", roughness_size, owner="acquire")
    check_positive_int("cos_size", cos_size, owner="acquire")
    check_positive_int("samples", samples, owner="acquire")
    check_choice("g2", g2, G2_KINDS, owner="acquire")


def acquire_albedo(
    roughness_size: int = 32,
    cos_size: int = 32,
    *,
    samples: int = 4096,
    g2: str = "height-correlated",
    seed: int = 0,
    path: str | os.PathLike[str] | None = None,
    cache_dir: str | os.PathLike[str] | None = None,
    progress: Callable[[], None] | None = None,
) -> xr.Dataset:
    """E(mu, alpha) = integral of the GGX lobe (F = 1) over the sphere, per cell."""
    check_acquire_args(roughness_size, cos_size, samples, g2)

    def row(roughness: np.ndarray, cos_theta: np.ndarray) -> dict[str, np.ndarray]:
        e = integrals.albedo(
            cos_theta, alpha_from_roughness(roughness), samples=samples, g2=g2, seed=seed
        )
        return {"albedo": e}

    config = {"quantity": "albedo", "samples": samples, "g2": g2, "seed": seed}
    ds = tabulate(
        _by_rows(row, progress),
        ibl_domain(roughness_size, cos_size),
        config,
        path=path,
        cache_dir=cache_dir,
        name="albedo",
        var_attrs={"albedo": {"long_name": "directional albedo of the GGX lobe, F = 1"}},
    )
    return ds


def acquire_dfg(
    roughness_size: int = 32,
    cos_size: int = 32,
    *,
    samples: int = 4096,
    g2: str = "height-correlated",
    seed: int = 0,
    path: str | os.PathLike[str] | None = None,
    cache_dir: str | os.PathLike[str] | None = None,
    progress: Callable[[], None] | None = None,
) -> xr.Dataset:
    """The split-sum pair: integral of f * F_schlick(f0) = f0 * scale + bias, per cell."""
    check_acquire_args(roughness_size, cos_size, samples, g2)

    def row(roughness: np.ndarray, cos_theta: np.ndarray) -> dict[str, np.ndarray]:
        scale, bias = integrals.dfg(
            cos_theta, alpha_from_roughness(roughness), samples=samples, g2=g2, seed=seed
        )
        return {"scale": scale, "bias": bias}

    config = {"quantity": "dfg", "samples": samples, "g2": g2, "seed": seed}
    ds = tabulate(
        _by_rows(row, progress),
        ibl_domain(roughness_size, cos_size),
        config,
        path=path,
        cache_dir=cache_dir,
        name="dfg",
        var_attrs={
            "scale": {"long_name": "split-sum scale (multiplies f0)"},
            "bias": {"long_name": "split-sum bias"},
        },
    )
    return ds
