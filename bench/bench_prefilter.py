"""Prefiltered chains: the whole SG and GGX chains of a 1024 x 512 map, and the fast summation
against a straightforward numpy brute-force convolution measured in the same run.

The baseline is ``convolve_brute_force``: for each output direction, the kernel over every texel
of the source, as dense numpy matrix products. Both compute the same normalized sums (the fast
path truncates the SG kernel at 1e-6 and splits the GGX kernel into radial pieces), on the same
256 x 128 map and 1536 output directions (a level of 16-texel faces); the figures are output
directions per second and their ratio. The chain times are wall seconds of ``prefilter_gaussian``
and ``prefilter_ggx`` on the built-in studio map (numba threads = all cores of the machine), with
the CPU seconds they took (the wall time on idle cores is about cpu / threads).
"""

from __future__ import annotations

import time

import numba

from approxlab.render import (
    convolve,
    convolve_brute_force,
    cube_texel_directions,
    load_builtin,
    prefilter_gaussian,
    prefilter_ggx,
)


def _best(fn, repeats: int = 3) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> dict:
    env = load_builtin("studio")
    small = env.downsample().downsample()
    dirs = cube_texel_directions(16).reshape(-1, 3)
    figures: dict = {"threads": numba.get_num_threads()}
    convolve(small, dirs[:4], "gaussian", 64.0)  # compile (cached on disk after the first run)
    convolve(small, dirs[:4], "ggx", 0.125)
    prefilter_gaussian(small)
    for kernel, param in (("gaussian", 64.0), ("ggx", 0.125)):
        fast = _best(lambda k=kernel, p=param: convolve(small, dirs, k, p))
        brute = _best(lambda k=kernel, p=param: convolve_brute_force(small, dirs, k, p), 1)
        figures[f"{kernel}_fast_dirs_per_s"] = round(len(dirs) / fast)
        figures[f"{kernel}_brute_dirs_per_s"] = round(len(dirs) / brute)
        figures[f"{kernel}_speedup_vs_numpy_brute_force"] = round(brute / fast, 1)
    for name, build in (("gaussian", prefilter_gaussian), ("ggx", prefilter_ggx)):
        cpu = time.process_time()
        figures[f"{name}_chain_1024x512_s"] = round(_best(lambda b=build: b(env), 2), 2)
        # CPU seconds per build: on a shared machine the wall time above includes waiting for
        # other processes; cpu / threads is the wall time on idle cores.
        figures[f"{name}_chain_1024x512_cpu_s"] = round((time.process_time() - cpu) / 2, 2)
    return figures


if __name__ == "__main__":
    print(main())
