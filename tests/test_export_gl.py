"""The exported GLSL on a real OpenGL driver (Mesa llvmpipe, headless EGL) against the software
shaders, for the same table, environment and G-buffer.

Why the two agree to ~1e-6 (the issue asks 1e-3 on 99.9 % of pixels; measured: worst pixel
1.2e-6 relative for the lobe models, see docs/export.md):
- geometry: the GL runner uploads the scene's float64 normals and views as float32, so both see
  the same pixels (0.6e-7 relative direction rounding);
- LUT texel centres: the shader's texcoord (to_index + 0.5) / N is LobeTable.lookup's index x,
  and llvmpipe filters LUTs with float weights (real GPUs use 8-bit sub-texel weights: an
  O(1 / 512) parameter error between texel centres, which would not pass 1e-3);
- cube seams and mip blending: render/cubemap.py emulates GL_TEXTURE_CUBE_MAP_SEAMLESS +
  LINEAR_MIPMAP_LINEAR to 4e-6 (tests/test_export_glrunner.py), the level is the same
  log_4(lambda_0 / lambda) rule;
- float32 arithmetic in the shader (exp, cos/sin of angles up to pi/2, log2): ~1e-6.
The environment is strictly positive, so every pixel's relative difference is defined.
"""

import numpy as np
import pytest

from approxlab.domain import ibl_domain
from approxlab.export.dds import read_dds
from approxlab.export.shaders import (
    ChainConstants,
    dfg_dataset,
    write_hybrid_shader,
    write_lobe_shader,
    write_split_sum_shader,
)
from approxlab.models import CombinedMultiLobe, IndependentMultiLobe, SphericalGaussian
from approxlab.models.hybrid import HybridLobes
from approxlab.render.hybrid_shader import shade_hybrid
from approxlab.render.lobe_shaders import guess_table, shade_lobes
from approxlab.render.prefilter import prefilter_gaussian, prefilter_ggx
from approxlab.render.scenes import sphere_scene
from approxlab.render.splitsum import dfg_table, shade_split_sum

from ._export_fixtures import procedural_env

#: The runner's G-buffer main, calling the exported function (the file's own main is off).
GBUFFER_MAIN = """
uniform float materialRoughness;
uniform vec3 materialF0;
void main()
{
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 v = texelFetch(g_view, p, 0);
    vec3 n = texelFetch(g_normal, p, 0).xyz;
    if (v.w < 0.5) { frag_color = vec4(0.0); return; }
    frag_color = vec4(CALL, 1.0);
}
"""
SIZE = 64
TOLERANCE, SHARE = 1e-3, 0.999


@pytest.fixture(scope="module")
def env():
    return procedural_env(64)


def _render(gl, path, layout, cube_name, chain, call, scene, uniforms, extra_cubes=None):
    """Shade ``scene`` with the exported file at ``path`` (its #version line is the runner's);
    ``extra_cubes``: further {sampler name: chain} the shader reads (the hybrid's GGX chain)."""
    text = path.read_text()
    assert text.startswith("#version 450 core\n")
    body = text.split("\n", 1)[1]
    source = "#define APPROXLAB_NO_MAIN\n" + body + GBUFFER_MAIN.replace("CALL", call)
    prefix = "lobeLut" if cube_name == "sgChain" else "dfgLut"
    textures = {
        f"{prefix}{k}": gl.texture2d(read_dds(path.with_name(f)))
        for k, f in enumerate(layout["files"])
    }
    for name, c in {cube_name: chain, **(extra_cubes or {})}.items():
        textures[name] = gl.cubemap([level.faces for level in c.chain.levels])
    uniforms = {k: v for k, v in uniforms.items() if k in source}
    try:
        out = gl.shade(
            source, scene.normal, scene.view, scene.mask.astype(float), textures=textures,
            uniforms=uniforms,
        )  # fmt: skip
    finally:
        for tex in textures.values():
            tex.release()
    return out[..., :3]


def _compare(gl_img, sw_img, mask):
    rel = np.abs(gl_img[mask] - sw_img[mask]) / np.abs(sw_img[mask])
    assert np.all(gl_img[~mask] == 0.0)
    assert np.mean(rel <= TOLERANCE) >= SHARE, np.quantile(rel, [0.5, 0.999, 1.0])
    return rel


@pytest.fixture(scope="module")
def sg_chain(env):
    return prefilter_gaussian(env, size=32)


LOBE_MODELS = {
    "combined-equal-energy": CombinedMultiLobe(4),
    "combined-free": CombinedMultiLobe(4, amplitude="free"),
    "combined-artifact-free": CombinedMultiLobe(3, amplitude="free", artifact_free=True),
    "multilobe-independent": IndependentMultiLobe(2),
    "sg": SphericalGaussian(),
    "sg-in-plane": SphericalGaussian(in_plane=True),
}


@pytest.mark.parametrize("name", sorted(LOBE_MODELS))
@pytest.mark.parametrize("roughness", [0.2, 0.6])
def test_lobe_models_gl_match_software(gl, sg_chain, tmp_path, name, roughness):
    table = guess_table(LOBE_MODELS[name], ibl_domain(6, 8), samples=128)
    scene = sphere_scene(SIZE, roughness)
    path = tmp_path / "lobes.frag"
    layout = write_lobe_shader(table, path, ChainConstants.of(sg_chain))
    img = _render(
        gl, path, layout, "sgChain", sg_chain, "lobeIBL(n, v.xyz, materialRoughness)", scene,
        {"materialRoughness": roughness},
    )  # fmt: skip
    rel = _compare(img, shade_lobes(scene, sg_chain, table), scene.mask)
    assert rel.max() < 1e-4  # measured 1.2e-6: far inside, a convention error shows as O(1)


HYBRID_MODELS = {
    "hybrid-equal-energy": HybridLobes(3, amplitude="equal-energy"),
    "hybrid-free": HybridLobes(2, amplitude="free"),
    "hybrid-ggx-only": HybridLobes(0, amplitude="equal-energy"),
}


@pytest.mark.parametrize("name", sorted(HYBRID_MODELS))
@pytest.mark.parametrize("roughness", [0.2, 0.6])
def test_hybrid_gl_matches_software(gl, env, sg_chain, tmp_path, name, roughness):
    # The GGX tap reads the split-sum chain at the kernel's own level rule and the SG taps the
    # Gaussian chain, as shade_hybrid does; the LUT holds mirror-relative angles, which both add
    # acos(mu) back to (the shader by atan(sqrt(1 - mu^2), mu), ~2e-6 rad in float32).
    ggx_chain = prefilter_ggx(env, size=16)
    table = guess_table(HYBRID_MODELS[name], ibl_domain(6, 8), samples=128)
    scene = sphere_scene(SIZE, roughness)
    path = tmp_path / "hybrid.frag"
    layout = write_hybrid_shader(
        table, path, ChainConstants.of(sg_chain), ChainConstants.of(ggx_chain)
    )
    img = _render(
        gl, path, layout, "sgChain", sg_chain, "hybridIBL(n, v.xyz, materialRoughness)", scene,
        {"materialRoughness": roughness}, extra_cubes={"ggxChain": ggx_chain},
    )  # fmt: skip
    rel = _compare(img, shade_hybrid(scene, sg_chain, ggx_chain, table), scene.mask)
    assert rel.max() < 1e-4  # measured 1.4e-5; dropping the mirror angle gives 0.6-4 (O(1))


def test_a_wide_ggx_tap_reads_the_chains_last_level_on_gl(gl, env, sg_chain, tmp_path):
    # GGX kernels past alpha 1 (ggx_alpha_max = 2) read the chain's 1 x 1 level of alpha 2: the
    # exported shader's level rule and the chain's length agree with the software shader's.
    ggx_chain = prefilter_ggx(env, size=16)
    assert ggx_chain.alpha[-1] == 2.0
    model = HybridLobes(1, amplitude="equal-energy", ggx_alpha_max=2.0)

    def with_alpha(values):  # the guess table with other kernel alphas (already LUT-encoded)
        out = guess_table(model, ibl_domain(6, 8), samples=128)
        ds = out.table.copy()
        ds["ggx_alpha"] = ds["ggx_alpha"] * 0 + values
        object.__setattr__(out, "table", ds)
        return out

    table = with_alpha(np.linspace(1.1, 2.0, 8))  # along cos_theta
    scene = sphere_scene(SIZE, 0.9)
    path = tmp_path / "hybrid.frag"
    layout = write_hybrid_shader(
        table, path, ChainConstants.of(sg_chain), ChainConstants.of(ggx_chain)
    )
    img = _render(
        gl, path, layout, "sgChain", sg_chain, "hybridIBL(n, v.xyz, materialRoughness)", scene,
        {"materialRoughness": 0.9}, extra_cubes={"ggxChain": ggx_chain},
    )  # fmt: skip
    want = shade_hybrid(scene, sg_chain, ggx_chain, table)
    rel = _compare(img, want, scene.mask)
    assert rel.max() < 1e-4
    # and the wide levels are read: the same table clamped to alpha 1 renders differently
    other = shade_hybrid(scene, sg_chain, ggx_chain, with_alpha(1.0))
    assert np.abs(other - want)[scene.mask].max() > 1e-2 * np.abs(want)[scene.mask].max()


@pytest.mark.parametrize("roughness", [0.3, 0.7])
def test_asg_gl_matches_ideal_convolution(gl, tmp_path, roughness):
    # The exported ASG shader sums the map's texels as shade_asg_ideal does (same frames, exact
    # solid angles, the same 1e-9 cut); float32 sums of 2048 terms against float64.
    from approxlab.export.dds import read_dds
    from approxlab.export.shaders import export_table
    from approxlab.models import AnisotropicSphericalGaussian
    from approxlab.render.lobe_shaders import shade_asg_ideal

    env32 = procedural_env(32)
    table = guess_table(AnisotropicSphericalGaussian(), ibl_domain(6, 8), samples=128)
    scene = sphere_scene(SIZE, roughness)
    path = tmp_path / "asg.frag"
    files = export_table(table.table, path, "glsl")
    body = path.read_text().split("\n", 1)[1]
    source = (
        "#define APPROXLAB_NO_MAIN\n"
        + body
        + GBUFFER_MAIN.replace("CALL", "asgIBL(n, v.xyz, materialRoughness)")
    )
    textures = {f"lobeLut{k}": gl.texture2d(read_dds(f)) for k, f in enumerate(files[1:])}
    textures["envLatlong"] = gl.texture2d(env32.pixels, filter_linear=False)
    try:
        img = gl.shade(
            source, scene.normal, scene.view, scene.mask.astype(float), textures=textures,
            uniforms={"materialRoughness": roughness},
        )[..., :3]  # fmt: skip
    finally:
        for tex in textures.values():
            tex.release()
    rel = _compare(img, shade_asg_ideal(scene, env32, table), scene.mask)
    assert rel.max() < 1e-4  # measured 8.5e-6 (r = 0.3) and 3.5e-6 (r = 0.7)


@pytest.mark.slow
def test_fitted_hybrid_runtime_table_gl_matches_software(gl, env, sg_chain, tmp_path):
    # The main job's path: the built-in ggx-hybrid config fitted (3 x 3 cells, 256 directions),
    # its runtime table (resampled, with E) through export_table, on GL against shade_hybrid.
    from approxlab.cases.ggx_ibl_fit import builtin_config, lut_domain, runtime_table
    from approxlab.export.shaders import export_table
    from approxlab.fitting.config import build_job, make_model
    from approxlab.render.lobe_shaders import lobe_table

    config = builtin_config("ggx-hybrid", "quick", grid=3, samples=256)
    fitted = build_job(config).run(None)
    table = runtime_table(fitted, make_model(config["model"]), lut_domain(3))
    ggx_chain = prefilter_ggx(env, size=16)
    path = tmp_path / "hybrid.frag"
    files = export_table(table, path, "glsl", chain_size=32)
    layout = {"files": [f.name for f in files[1:]]}
    scene = sphere_scene(SIZE, 0.45)
    img = _render(
        gl, path, layout, "sgChain", sg_chain, "hybridIBL(n, v.xyz, materialRoughness)", scene,
        {"materialRoughness": 0.45}, extra_cubes={"ggxChain": ggx_chain},
    )  # fmt: skip
    want = shade_hybrid(scene, sg_chain, ggx_chain, lobe_table(table))
    assert _compare(img, want, scene.mask).max() < 1e-4


@pytest.mark.parametrize("direction", ["reflection", "dominant"])
def test_split_sum_gl_matches_software(gl, env, tmp_path, direction):
    chain = prefilter_ggx(env, size=16)
    dfg = dfg_table(16, samples=256)
    scene = sphere_scene(SIZE, 0.5)
    path = tmp_path / "split.frag"
    layout = write_split_sum_shader(
        path, ChainConstants.of(chain), dfg=dfg_dataset(dfg), direction=direction
    )
    img = _render(
        gl, path, layout, "ggxChain", chain,
        "splitSumIBL(n, v.xyz, materialRoughness, materialF0)", scene,
        {"materialRoughness": 0.5, "materialF0": (1.0, 1.0, 1.0)},
    )  # fmt: skip
    sw = shade_split_sum(scene, chain, direction=direction, table=dfg)
    rel = _compare(img, sw, scene.mask)
    assert rel.max() < 1e-4


def test_asg_hardware_filtering_white_furnace(gl):
    # A constant latlong mipmaps to the constant, so whatever the footprint the hardware path
    # returns the ASG's exact integral: checks the frames, integrals and texture plumbing.
    from approxlab.export.aniso import shade_asg_hardware
    from approxlab.models import AnisotropicSphericalGaussian
    from approxlab.render.envmap import EnvMap

    table = guess_table(AnisotropicSphericalGaussian(), ibl_domain(3, 4), samples=64)
    scene = sphere_scene(24, 0.5)
    img = shade_asg_hardware(gl, scene, EnvMap.constant(1.0, 32), table, max_anisotropy=1.0)
    m = scene.mask
    want = [table.model.integral(v) for v in table.lookup(0.5, scene.mu[m])]
    np.testing.assert_allclose(img[m][:, 0], want, rtol=1e-5)  # float32 texture and maths
