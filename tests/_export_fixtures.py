"""Shared fixtures of the export / lobe-shader tests: a procedural sky and hand-made tables.

No render/procedural.py exists yet, so the environment is built here: a sky gradient (horizon to
zenith), a small bright sun and two emissive strips, all strictly positive so that relative
differences are defined at every pixel; smooth enough to prefilter at small sizes.
"""

from __future__ import annotations

import numpy as np

from approxlab.render.envmap import EnvMap, equirect_texel_directions


def procedural_env(height: int = 64) -> EnvMap:
    d = equirect_texel_directions(height)
    y = d[..., 1]
    sky = np.where(
        y[..., None] > 0, [0.3, 0.5, 1.0] * (0.4 + 0.6 * y[..., None]), [0.25, 0.2, 0.15]
    )
    sun_dir = np.array([0.5, 0.6, -0.62])
    sun_dir /= np.linalg.norm(sun_dir)
    sun = 40.0 * np.exp(60.0 * (d @ sun_dir - 1.0))[..., None] * np.array([1.0, 0.9, 0.7])
    strip = np.exp(-(((d[..., 2] - 0.3) / 0.06) ** 2)) * (np.abs(d[..., 0]) < 0.7)
    strip2 = np.exp(-(((d[..., 0] + 0.5) / 0.05) ** 2)) * (d[..., 1] > -0.2)
    lights = (4.0 * strip + 2.0 * strip2)[..., None] * np.array([1.0, 0.95, 0.9])
    return EnvMap(sky + sun + lights + 0.02, name="procedural")
