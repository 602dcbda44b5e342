"""Software shader of the hybrid tap model: one GGX-chain tap plus K Gaussian-chain taps.

Per pixel, as the GLSL would (models/hybrid.py gives the lobe, models/hybrid_runtime.py its taps):

1. read the table's parameters at (roughness, mu) by the GPU's bilinear, clamp-to-edge filtering
   of the LUT (:meth:`LobeTable.lookup` of render/lobe_shaders.py) and add the mirror angle back
   to the LUT's mirror-relative angles (models/lut.py);
2. the GGX tap: direction axis(ggx_angle) in the shading frame, one read of the split-sum chain
   at level log2(ggx_alpha / alpha_0), times ggx_weight (render/taps.py: the chain holds
   int L k_a / int k_a, so the tap is int L (w k_a / N(a)), the model's first term exactly);
3. the SG taps: the combined row's lobes from the interpolated parameters, each
   a_k 4 pi e(2 lambda) Lp_gauss(axis_k, lambda).

This is :func:`approxlab.render.lobe_shaders.shade_taps` with the two chains. With a constant
environment of 1 every read is 1, so the image is the model's sphere integral
w + sum_k a_k 4 pi e(2 lambda) per pixel (the white-furnace test).
"""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from ..errors import ApproxlabError
from ..models import registry
from ..models.hybrid import HybridLobes
from ..models.lut import ANGLES, MIRROR_RELATIVE_ATTR, mirror_relative
from .lobe_shaders import LobeTable, _check_table, shade_taps
from .prefilter import GaussianChain, GGXChain
from .scenes import Scene

MIRROR_RELATIVE = MIRROR_RELATIVE_ATTR


class HybridTable(LobeTable):
    """A :class:`LobeTable` whose model must be the hybrid family (kept for its callers; any
    LobeTable of a hybrid model holds the mirror-relative encoding of models/lut.py)."""

    def _check_model(self) -> None:
        if _entry_or_none(self.model) is not registry.entry("hybrid"):
            raise ApproxlabError(
                "The 'model' parameter of HybridTable must be a HybridLobes; got "
                f"{type(self.model).__name__}."
            )


def _entry_or_none(model: object) -> registry.ModelEntry | None:
    try:
        return registry.entry_of(model)
    except ApproxlabError:
        return None


def hybrid_table(table: xr.Dataset, lobes: int | None = None) -> LobeTable:
    """A hybrid :class:`LobeTable` from a fitted Dataset; K from ``lobes`` or the table's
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
        return HybridTable(
            HybridLobes(lobes, ggx_alpha_max=section.get("ggx_alpha_max", 1.0)), table
        )
    return HybridTable(HybridLobes(lobes), table)


def shade_hybrid(
    scene: Scene, gaussian: GaussianChain | None, ggx: GGXChain, table: LobeTable
) -> np.ndarray:
    """Image (H, W, 3) of a hybrid table (module docstring); F = 1, 0 outside the mask.

    ``gaussian`` may be None for K = 0 (the fitted split-sum reads the GGX chain only).
    """
    table = _check_table(table, "shade_hybrid")
    if table.entry.name != "hybrid":
        raise ApproxlabError(
            f"The 'table' parameter of shade_hybrid must be a HybridTable; got a table of "
            f"{type(table.model).__name__}."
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
    return shade_taps(scene, None, {"gaussian": gaussian, "ggx": ggx}, table)


__all__ = ["ANGLES", "HybridTable", "hybrid_table", "mirror_relative", "shade_hybrid"]
