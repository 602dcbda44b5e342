"""Rendering for validation: HDR environment maps, cubemaps, prefiltered chains, shaders, metrics.

Environment maps live in a y-up world (render/envmap.py documents the equirect mapping);
cubemaps use the OpenGL face layout (render/cubemap.py); prefiltered chains are in
render/prefilter.py.
"""

from .cubemap import (
    FACE_NAMES,
    Cubemap,
    MipChain,
    cube_texel_directions,
    cube_texel_solid_angles,
    direction_to_face,
    face_to_direction,
)
from .envmap import (
    BUILTIN_NAMES,
    WORLD_FROM_ZUP,
    EnvMap,
    direction_to_equirect,
    equirect_solid_angles,
    equirect_texel_directions,
    equirect_to_direction,
    load_builtin,
    read_envmap,
    world_to_zup,
    zup_to_world,
)
from .prefilter import (
    GaussianChain,
    GGXChain,
    convolve,
    convolve_brute_force,
    prefilter_gaussian,
    prefilter_ggx,
)
from .procedural import procedural_sky

__all__ = [
    "BUILTIN_NAMES",
    "FACE_NAMES",
    "WORLD_FROM_ZUP",
    "Cubemap",
    "EnvMap",
    "GGXChain",
    "GaussianChain",
    "MipChain",
    "convolve",
    "convolve_brute_force",
    "cube_texel_directions",
    "cube_texel_solid_angles",
    "direction_to_equirect",
    "direction_to_face",
    "equirect_solid_angles",
    "equirect_texel_directions",
    "equirect_to_direction",
    "face_to_direction",
    "load_builtin",
    "prefilter_gaussian",
    "prefilter_ggx",
    "procedural_sky",
    "read_envmap",
    "world_to_zup",
    "zup_to_world",
]
