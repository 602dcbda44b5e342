"""The GL runner against the software conventions: G-buffer pass-through and cubemap lookups."""

import numpy as np

from approxlab.render.cubemap import Cubemap, MipChain


def _gbuffer(h=24, w=32, seed=0):
    rng = np.random.default_rng(seed)
    n = rng.normal(size=(h, w, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return n, n[..., ::-1].copy(), np.ones((h, w))


def test_context_is_core_45(gl):
    assert gl.ctx.version_code >= 450


def test_gbuffer_reaches_every_pixel_unchanged(gl):
    n, v, m = _gbuffer()
    out = gl.shade(
        "void main(){ ivec2 p = ivec2(gl_FragCoord.xy);"
        " frag_color = vec4(texelFetch(g_normal, p, 0).xyz, texelFetch(g_view, p, 0).w); }",
        n,
        v,
        m,
    )
    np.testing.assert_array_equal(out[..., :3], n.astype(np.float32))
    np.testing.assert_array_equal(out[..., 3], 1.0)


def test_cubemap_lookup_matches_software_seamless_bilinear(gl):
    rng = np.random.default_rng(1)
    levels = [Cubemap(rng.uniform(0.1, 2.0, size=(6, s, s, 3))) for s in (8, 4, 2, 1)]
    chain = MipChain(levels)
    n, _, m = _gbuffer(40, 40, seed=2)
    # textureLod at fractional levels exercises bilinear + seams + the linear mip blend.
    lod = 1.3
    src = (
        "uniform samplerCube env; uniform float lod;"
        "void main(){ vec3 d = texelFetch(g_normal, ivec2(gl_FragCoord.xy), 0).xyz;"
        " frag_color = vec4(textureLod(env, d, lod).rgb, 1.0); }"
    )
    cube = gl.cubemap([c.faces for c in levels])
    out = gl.shade(src, n, n, m, textures={"env": cube}, uniforms={"lod": lod})
    cube.release()
    ref = chain.lookup(n, lod)
    rel = np.abs(out[..., :3] - ref) / np.abs(ref)
    # Measured: llvmpipe filters in float (median 5e-8, max 4e-6 relative on this random
    # texture, seams and cube corners included), i.e. the software lookup emulates
    # GL_TEXTURE_CUBE_MAP_SEAMLESS + LINEAR_MIPMAP_LINEAR exactly up to float32 rounding of the
    # weights. 1e-4 leaves room for other drivers' rounding while any convention error (a face
    # flipped, a seam unhandled, a level off by one) shows as O(1).
    assert rel.max() < 1e-4
    assert np.median(rel) < 1e-6
