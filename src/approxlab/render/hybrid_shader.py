"""Software shader of the hybrid tap model: one GGX-chain tap plus K Gaussian-chain taps.

Per pixel, as the GLSL would (models/hybrid.py gives the lobe):

1. read the table's parameters at (roughness, mu) by the GPU's bilinear, clamp-to-edge filtering
   of the LUT (:meth:`LobeTable.lookup` of render/lobe_shaders.py, inherited);
2. the GGX tap: direction axis(ggx_angle) in the shading frame, one read of the split-sum chain
   at level log2(ggx_alpha / alpha_0), times ggx_weight (render/taps.py: the chain holds
   int L k_a / int k_a, so the tap is int L (w k_a / N(a)), the model's first term exactly);
3. the SG taps: the combined row's lobes from the interpolated parameters
   (:func:`model_lobes`), each a_k 4 pi e(2 lambda) Lp_gauss(axis_k, lambda).

With a constant environment of 1 every read is 1, so the image is the model's sphere integral
w + sum_k a_k 4 pi e(2 lambda) per pixel (the white-furnace test).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr

from ..errors import ApproxlabError
from ..models.hybrid import HybridLobes
from .lobe_shaders import LobeTable, _image, _masked, model_lobes
from .prefilter import GaussianChain, GGXChain
from .scenes import Scene
from .taps import Tap, sg_lobe_weight

#: The in-plane angles of the model, stored in the LUT relative to the mirror angle theta_v.
ANGLES = ("ggx_angle", "base")
MIRROR_RELATIVE = "mirror-relative"


def mirror_relative(table: xr.Dataset) -> xr.Dataset:
    """The LUT encoding of a fitted table: ANGLES minus each cell's mirror angle acos(mu).

    The tap directions follow the mirror direction, whose angle acos(mu) is far from linear in
    mu (d theta / d mu diverges at mu = 1): bilinear filtering of absolute angles over a linear mu
    axis bends the taps away from it between texels, by up to ~5 degrees on a 16-cell axis near
    normal incidence. Offsets vary slowly, and the shader adds the pixel's exact acos(mu) back.
    """
    if table.attrs.get("angles") == MIRROR_RELATIVE:
        return table
    theta = np.arccos(np.clip(table["cos_theta"], -1.0, 1.0))
    out = table.copy()
    for name in ANGLES:
        if name in out:
            out[name] = out[name] - theta
    out.attrs["angles"] = MIRROR_RELATIVE
    return out


@dataclass(frozen=True, eq=False)
class HybridTable(LobeTable):
    """A :class:`HybridLobes` model plus its fitted parameters over (roughness, cos_theta); the
    table is held in the LUT encoding of :func:`mirror_relative`."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "table", mirror_relative(self.table))
        super().__post_init__()

    def _check_model(self) -> None:
        if not isinstance(self.model, HybridLobes):
            raise ApproxlabError(
                "The 'model' parameter of HybridTable must be a HybridLobes; got "
                f"{type(self.model).__name__}."
            )


def hybrid_table(table: xr.Dataset, lobes: int | None = None) -> HybridTable:
    """A :class:`HybridTable` from a fitted Dataset; K from ``lobes`` or the table's
    ``config_json`` (a fit config's ``[model]`` section ``{"name": "hybrid", "lobes": K}``)."""
    if lobes is None:
        if "config_json" not in table.attrs:
            raise ApproxlabError(
                "The table has no 'config_json' attribute naming its model; give 'lobes'."
            )
        config = json.loads(table.attrs["config_json"])
        config = config.get("problem", config)
        section = config.get("model_config") or config.get("model", {})
        if not isinstance(section, dict) or "lobes" not in section:
            raise ApproxlabError(f"The table's config names no hybrid lobe count: {section!r}.")
        lobes = section["lobes"]
    return HybridTable(HybridLobes(lobes), table)


def _check(scene: Any, gaussian: Any, ggx: Any, table: Any) -> None:
    if not isinstance(table, HybridTable):
        raise ApproxlabError(
            f"The 'table' parameter of shade_hybrid must be a HybridTable; got "
            f"{type(table).__name__}."
        )
    if not isinstance(ggx, GGXChain):
        raise ApproxlabError(
            "The 'ggx' parameter of shade_hybrid must be a GGXChain (prefilter_ggx); got "
            f"{type(ggx).__name__}."
        )
    if table.model.count and not isinstance(gaussian, GaussianChain):
        raise ApproxlabError(
            "The 'gaussian' parameter of shade_hybrid must be a GaussianChain "
            f"(prefilter_gaussian) for SG taps; got {type(gaussian).__name__}."
        )


def shade_hybrid(
    scene: Scene, gaussian: GaussianChain | None, ggx: GGXChain, table: HybridTable
) -> np.ndarray:
    """Image (H, W, 3) of a hybrid table (module docstring); F = 1, 0 outside the mask.

    ``gaussian`` may be None for K = 0 (the fitted split-sum reads the GGX chain only).
    """
    _check(scene, gaussian, ggx, table)
    flat, frames = _masked(scene)
    mu = scene.mu.ravel()[flat]
    values = table.lookup(scene.roughness, mu)
    model = table.model
    theta = np.arccos(np.clip(mu, 0.0, 1.0))
    for name in ANGLES:  # back from the LUT's mirror-relative encoding
        if name in model.param_names:
            values[:, model.param_names.index(name)] += theta
    angle, alpha = values[:, 0], values[:, 1]
    if model.amplitude == "free":
        weight, sg_values = values[:, 2], values[:, 3:]
    else:  # equal energy: w = share E, the SG row integrates to (1 - share) E
        energy = values[:, -1]
        share = values[:, 2] if model.count else np.ones_like(energy)
        weight = share * energy
        sg_values = np.column_stack([values[:, 3:-1], (1.0 - share) * energy])
    local = np.stack([-np.sin(angle), np.zeros_like(angle), np.cos(angle)], -1)
    world = np.einsum("ni,nij->nj", local, frames)  # frame rows (t, b, n): world = local @ R
    radiance = Tap(ggx).lobe(world, alpha, weight)
    if model.sg is not None:
        axes, lam, amp = model_lobes(model.sg, sg_values)
        sg_world = np.einsum("nki,nij->nkj", axes, frames)
        radiance = radiance + Tap(gaussian).lobe(sg_world, lam, sg_lobe_weight(amp, lam)).sum(1)
    return _image(scene, flat, radiance)


__all__ = ["HybridTable", "hybrid_table", "shade_hybrid"]
