"""Reference-shader throughput: a 256 x 256 GGX sphere at 1024 spp under a 1024 x 512 map.

One sample = one MIS iteration (one VNDF and one emitter sample), counted over the sphere's
pixels (51 472 of the 65 536). The baseline is the same estimator vectorized in numpy
(shade_reference_numpy), measured in the same run on a 48 x 48 sphere at 256 spp (it runs at a
rate independent of the image size, and the full render would take minutes). Target (issue 5):
>= 18 million samples per second on 2 cores, what Mitsuba 3's LLVM variant reaches here.
"""

from __future__ import annotations

import time

import numpy as np
from numba import get_num_threads

from approxlab.render.envmap import EnvMap, equirect_texel_directions
from approxlab.render.reference import shade_reference, shade_reference_numpy
from approxlab.render.scenes import sphere_scene


def _map(height: int = 512) -> EnvMap:
    """Sky gradient, dark ground, a small sun and texture noise (so lookups are not uniform)."""
    d = equirect_texel_directions(height)
    rng = np.random.default_rng(0)
    sky = np.where(d[..., 1:2] > 0, 0.4 + 0.6 * d[..., 1:2] * [0.5, 0.7, 1.0], 0.08)
    sky = sky * rng.uniform(0.8, 1.2, sky.shape)
    sun_dir = np.array([0.45, 0.55, 0.7]) / np.linalg.norm([0.45, 0.55, 0.7])
    sun = (d @ sun_dir > np.cos(np.radians(0.5)))[..., None] * np.array([1.0, 0.9, 0.7])
    return EnvMap(sky + 50_000.0 * sun, name="bench-sun")


def _rate(fn, samples: int, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return samples / best


def main() -> dict:
    env = _map()
    roughness = 0.4
    scene = sphere_scene(256, roughness)
    spp = 1024
    shade_reference(sphere_scene(8, roughness), env, spp=4)  # compile / load the cache
    fast = _rate(lambda: shade_reference(scene, env, spp=spp), int(scene.mask.sum()) * spp, 2)
    small = sphere_scene(48, roughness)
    slow_spp = 256
    slow = _rate(
        lambda: shade_reference_numpy(small, env, spp=slow_spp),
        int(small.mask.sum()) * slow_spp,
        1,
    )
    return {
        "numba_threads": get_num_threads(),
        "numba_msamples_per_s": round(fast / 1e6, 2),
        "numpy_msamples_per_s": round(slow / 1e6, 3),
        "speedup_vs_numpy": round(fast / slow, 1),
        "target_msamples_per_s": 18.0,
        "fraction_of_target": round(fast / 1e6 / 18.0, 3),
    }


if __name__ == "__main__":
    print(main())
