"""The published closed forms of the split-sum environment BRDF (DFG), as expression models.

Each form maps perceptual roughness ``r`` and ``mu`` = n.v to (``scale``, ``bias``), so that the
pre-integrated specular is f0 * scale + bias. Their parameters start at the published coefficients
(as found in public shader code) and can be refitted; the formulas below are the published
structure, written scalar by scalar (a shader evaluates Karis' and Narkowicz' vec4 lines as one
instruction each, so their scalar op count overstates their GPU cost).

- ``course-notes``: Pesce & Iwanicki's notes, an exp2 transform and min/max segments:
  bias = 2^-(7 mu + 4 alpha), scale = 1 - bias - alpha max(bias, min(r, 0.739 + 0.323 mu) - 0.434).
- ``karis-2013``: Karis, "Physically Based Shading on Mobile" (2013), t = r c0 + c1,
  a = min(t.x^2, 2^(-9.28 mu)) t.x + t.y, (scale, bias) = (-1.04, 1.04) a + (t.z, t.w).
- ``narkowicz-2014``: Narkowicz, "Analytical DFG Term for IBL" (2014), gloss g = 1 - r, s = g^2,
  t = s p0 + p1, bias = sat(t.x min(t.y, 2^(-7.672 mu)) + t.z), scale = sat(t.w) - bias.
- ``lazarov-2013``: Lazarov, "Getting More Physical in Call of Duty: Black Ops II" (2013), as quoted
  by Karis (2013): polynomials in gloss x and mu = y joined by min,
  bias = sat(min(b1 x + b2 x^2, b3 + b4 y + b5 y^2 + b6 y^3)),
  delta = sat(d0 + d1 x + d2 y + d3 x^2 + d4 x y + d5 y^2 + d6 x^3), scale = delta - bias.
  Lazarov's gloss belongs to a Blinn-Phong specular-power mapping; here x = 1 - r (perceptual
  gloss), which is the convention assumption the ``dfg`` case checks against the data.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import check_choice
from .expression import ExpressionModel

INPUTS = ("r", "mu")
OUTPUTS = ("scale", "bias")

_COURSE_NOTES = """
alpha = r * r
bias = exp2(-(b_mu * mu + b_alpha * alpha))
scale = 1 - bias - alpha * max(bias, min(r, s0 + s1 * mu) - s2)
"""

_KARIS = """
tx = r * c0x + c1x
ty = r * c0y + c1y
tz = r * c0z + c1z
tw = r * c0w + c1w
a = min(tx ** 2, exp2(k * mu)) * tx + ty
scale = e_scale * a + tz
bias = e_bias * a + tw
"""

_NARKOWICZ = """
g = 1 - r
s = g * g
tx = s * p0x + p1x
ty = s * p0y + p1y
tz = s * p0z + p1z
tw = s * p0w + p1w
bias = sat(tx * min(ty, exp2(k * mu)) + tz)
scale = sat(tw) - bias
"""

_LAZAROV = """
x = 1 - r
bias = sat(min(b1 * x + b2 * x ** 2, b3 + mu * (b4 + mu * (b5 + mu * b6))))
delta = sat(d0 + d1 * x + d2 * mu + d3 * x ** 2 + d4 * x * mu + d5 * mu ** 2 + d6 * x ** 3)
scale = delta - bias
"""

#: name -> (formula, published coefficients, citation)
PUBLISHED: dict[str, tuple[str, dict[str, float], str]] = {
    "course-notes": (
        _COURSE_NOTES,
        {"b_mu": 7.0, "b_alpha": 4.0, "s0": 0.739, "s1": 0.323, "s2": 0.434},
        "Pesce & Iwanicki, SIGGRAPH 2015 course notes",
    ),
    "karis-2013": (
        _KARIS,
        {
            "c0x": -1.0,
            "c1x": 1.0,
            "c0y": -0.0275,
            "c1y": 0.0425,
            "c0z": -0.572,
            "c1z": 1.04,
            "c0w": 0.022,
            "c1w": -0.04,
            "k": -9.28,
            "e_scale": -1.04,
            "e_bias": 1.04,
        },
        "Karis, Physically Based Shading on Mobile (2013)",
    ),
    "narkowicz-2014": (
        _NARKOWICZ,
        {
            "p0x": 0.5745,
            "p1x": 0.5753,
            "p0y": 1.548,
            "p1y": -0.2511,
            "p0z": -0.02397,
            "p1z": -0.02066,
            "p0w": 1.301,
            "p1w": 0.4755,
            "k": -7.672,
        },
        "Narkowicz, Analytical DFG Term for IBL (2014)",
    ),
    "lazarov-2013": (
        _LAZAROV,
        {
            "b1": -0.1688,
            "b2": 1.895,
            "b3": 0.9903,
            "b4": -4.853,
            "b5": 8.404,
            "b6": -5.069,
            "d0": 0.6045,
            "d1": 1.699,
            "d2": -0.5228,
            "d3": -3.603,
            "d4": 1.404,
            "d5": 0.1939,
            "d6": 2.661,
        },
        "Lazarov, Getting More Physical in Call of Duty: Black Ops II (2013)",
    ),
}

FORM_NAMES = tuple(PUBLISHED)


class DFGForm(ExpressionModel):
    """A published (scale, bias) form over (r, mu); ``citation`` names its source."""

    def __init__(self, name: str) -> None:
        check_choice("name", name, FORM_NAMES, owner="DFGForm")
        formula, coefficients, citation = PUBLISHED[name]
        super().__init__(formula, INPUTS, outputs=OUTPUTS, start=coefficients, name=name)
        self.citation = citation


def dfg_form(name: str) -> DFGForm:
    """The published form ``name`` with its published coefficients as start values."""
    return DFGForm(name)


def specular(
    model: ExpressionModel, params: Any, inputs: Mapping[str, Any], f0: float
) -> np.ndarray:
    """The pre-integrated specular f0 * scale + bias of a (scale, bias) model."""
    values = model.evaluate(params, inputs)
    return f0 * values["scale"] + values["bias"]
