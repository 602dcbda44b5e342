"""Generated shader code: every variant validates with glslangValidator (GLSL and HLSL), the LUT
texcoord functions mirror Axis.to_index on a real GL driver, the chain constants are
prefilter.py's, and the code carries its constants, derivation and layout."""

import numpy as np
import pytest

from approxlab.domain import Axis, Domain, ibl_domain
from approxlab.errors import ApproxlabError
from approxlab.export.luts import write_lut
from approxlab.export.shaders import (
    ChainConstants,
    _axis_function,
    export_table,
    gaussian_chain_constants,
    ggx_chain_constants,
    hybrid_shader,
    lobe_shader,
    split_sum_shader,
    write_lobe_shader,
)
from approxlab.models import (
    AnisotropicSphericalGaussian,
    CombinedMultiLobe,
    IndependentMultiLobe,
    SphericalGaussian,
)
from approxlab.models.dfg_forms import FORM_NAMES
from approxlab.models.hybrid import HybridLobes
from approxlab.render.envmap import EnvMap
from approxlab.render.lobe_shaders import guess_table
from approxlab.render.prefilter import prefilter_gaussian, prefilter_ggx

from .conftest import glslang_check, needs_glslang

MODELS = {
    "combined-equal-energy": CombinedMultiLobe(4),
    "combined-free": CombinedMultiLobe(3, amplitude="free"),
    "combined-artifact-free": CombinedMultiLobe(4, amplitude="free", artifact_free=True),
    "combined-1": CombinedMultiLobe(1, amplitude="free"),
    "multilobe-independent": IndependentMultiLobe(3),
    "sg": SphericalGaussian(),  # SG tables export as one tap (the generic lobe shader)
    "sg-in-plane": SphericalGaussian(in_plane=True),
}


@needs_glslang
@pytest.mark.parametrize("lang", ["glsl", "hlsl"])
@pytest.mark.parametrize("name", sorted(MODELS))
def test_lobe_shaders_validate(tmp_path, name, lang):
    table = guess_table(MODELS[name], ibl_domain(3, 4), samples=64)
    path = tmp_path / f"s.{lang}"
    layout = write_lobe_shader(table, path, gaussian_chain_constants(128), lang=lang)
    glslang_check(path, lang, tmp_path)
    text = path.read_text()
    assert "SG_LAMBDA0 = 1024.0" in text and "SG_MAX_LEVEL = 7.0" in text
    for channel in layout["channels"]:  # the layout comment names every channel
        assert f"{channel['file']}.{channel['channel']} = {channel['variable']}" in text
    if lang == "hlsl":
        assert "vec3" not in text and "mix(" not in text and "uniform " not in text


HYBRID = {
    "hybrid-equal-energy": HybridLobes(3, amplitude="equal-energy"),
    "hybrid-free": HybridLobes(1, amplitude="free"),
    "hybrid-ggx-only": HybridLobes(0, amplitude="equal-energy"),
}


@needs_glslang
@pytest.mark.parametrize("lang", ["glsl", "hlsl"])
@pytest.mark.parametrize("name", sorted(HYBRID))
def test_hybrid_shaders_validate(tmp_path, name, lang):
    # export_table on the table file: a hybrid config_json gets the hybrid shader, with the
    # Gaussian chain of 256-texel faces (lambda_0 = 256^2 / 16, levels 256 .. 1) and the GGX
    # chain at half that size (alpha_0 = 2 / 128, levels until alpha_m = 2 / N_m reaches 2: N = 1)
    table = guess_table(HYBRID[name], ibl_domain(3, 4), samples=64)
    path = tmp_path / f"s.{lang}"
    files = export_table(table.table, path, lang)
    assert files[0] == path and all(f.is_file() for f in files)
    glslang_check(path, lang, tmp_path)
    text = path.read_text()
    assert "SG_LAMBDA0 = 4096.0" in text and "SG_MAX_LEVEL = 8.0" in text
    assert "GGX_ALPHA0 = 0.015625" in text and "GGX_MAX_LEVEL = 7.0" in text
    assert text.count("read_ggxChain(") == 2  # its definition and the one GGX tap
    assert f"LOBE_COUNT = {HYBRID[name].count};" in text
    for variable in table.variables:  # the layout comment names every channel
        assert f"= {variable} in" in text, variable


def _dfg_layout(tmp_path, fmt=".dds"):
    dom = ibl_domain(4, 4)
    ds = dom.empty_dataset()
    ds["scale"] = (dom.names, np.full((4, 4), 0.5))
    ds["bias"] = (dom.names, np.full((4, 4), 0.1))
    return write_lut(ds, tmp_path / f"dfg{fmt}", variables=["scale", "bias"])


@needs_glslang
@pytest.mark.parametrize("lang", ["glsl", "hlsl"])
@pytest.mark.parametrize("direction", ["reflection", "dominant"])
@pytest.mark.parametrize("dfg", ["lut", *FORM_NAMES])
def test_split_sum_shaders_validate(tmp_path, lang, direction, dfg):
    kwargs = {"layout": _dfg_layout(tmp_path)} if dfg == "lut" else {"dfg_form": dfg}
    text = split_sum_shader(ggx_chain_constants(128), direction=direction, lang=lang, **kwargs)
    path = tmp_path / f"s.{lang}"
    path.write_text(text)
    glslang_check(path, lang, tmp_path)
    assert ("getSpecularDominantDir" in text or "dominant direction" in text) == (
        direction == "dominant"
    )


def test_16_bit_png_luts_are_rescaled_in_the_shader(tmp_path):
    text = split_sum_shader(ggx_chain_constants(16), layout=_dfg_layout(tmp_path, ".png"))
    assert "scale = 0.5 + 1.0 * scale;" in text  # bias + scale * texel (constant channel)


def test_chain_constants_are_the_prefilter_chains():
    env = EnvMap.constant(1.0, 16)
    assert gaussian_chain_constants(8) == ChainConstants.of(prefilter_gaussian(env, size=8))
    assert ggx_chain_constants(8) == ChainConstants.of(prefilter_ggx(env, size=8))
    assert ggx_chain_constants(8, 4.0) == ChainConstants.of(
        prefilter_ggx(env, size=8, texels_per_width=4.0)
    )


AXES = [
    Axis("cos_theta", 7, mapping=m, sampling=s, low=lo, high=1.0)
    for m, lo in (
        ("linear", 0.0),
        ("square", 0.1),
        ("sqrt", 0.0),
        ("one-minus-square", 0.0),
        ("angle", 0.05),
    )
    for s in ("centre", "node")
]


def test_texcoord_functions_mirror_axis_to_index_on_gl(gl):
    # Values across (and beyond) each axis; the GL result must be (to_index + 0.5) / size.
    values = np.linspace(0.0, 1.0, 16)
    for axis in AXES:
        src = _axis_function(axis.to_dict(), "coord") + (
            "void main(){ float x = texelFetch(g_normal, ivec2(gl_FragCoord.xy), 0).x;"
            " frag_color = vec4(coord(x), 0.0, 0.0, 1.0); }"
        )
        n = np.zeros((1, values.size, 3))
        n[0, :, 0] = values
        out = gl.shade(src, n, n, np.ones((1, values.size)))[0, :, 0]
        x = np.clip(values, axis.low, axis.high)  # mappings are defined on [low, high]
        want = (axis.to_index(x) + 0.5) / axis.size
        inside = (values >= axis.low) & (values <= axis.high)
        # float32 (acos, sqrt) against float64: 1e-6 absolute in texcoord is 1e-5 texel.
        np.testing.assert_allclose(out[inside], want[inside], atol=2e-6, err_msg=str(axis))


def test_bad_input(tmp_path):
    layout = _dfg_layout(tmp_path)
    with pytest.raises(ApproxlabError, match="must be a model with Gaussian-chain taps in GLSL"):
        lobe_shader(HybridLobes(1), layout, gaussian_chain_constants(8))
    with pytest.raises(ApproxlabError, match="must hold"):  # SG tables export now
        lobe_shader(SphericalGaussian(), layout, gaussian_chain_constants(8))
    with pytest.raises(ApproxlabError, match="must hold"):
        lobe_shader(CombinedMultiLobe(2, amplitude="free"), layout, gaussian_chain_constants(8))
    with pytest.raises(ApproxlabError, match="must be a HybridLobes"):
        hybrid_shader(
            CombinedMultiLobe(2), layout, gaussian_chain_constants(8), ggx_chain_constants(8)
        )
    with pytest.raises(ApproxlabError, match="must hold"):
        hybrid_shader(HybridLobes(1), layout, gaussian_chain_constants(8), ggx_chain_constants(8))
    with pytest.raises(ApproxlabError, match="exactly one of"):
        split_sum_shader(ggx_chain_constants(8))
    with pytest.raises(ApproxlabError, match="'lang' parameter of split_sum_shader"):
        split_sum_shader(ggx_chain_constants(8), dfg_form="karis-2013", lang="msl")
    exr = _dfg_layout(tmp_path, ".exr")
    with pytest.raises(ApproxlabError, match="RGBA pages"):
        split_sum_shader(ggx_chain_constants(8), layout=exr)
    dom = Domain([Axis("cos_theta", 3), Axis("roughness", 3)])
    ds = dom.empty_dataset()
    ds["scale"] = (dom.names, np.ones((3, 3)))
    ds["bias"] = (dom.names, np.ones((3, 3)))
    swapped = write_lut(ds, tmp_path / "t.dds", variables=["scale", "bias"])
    with pytest.raises(ApproxlabError, match="rows 'roughness'"):
        split_sum_shader(ggx_chain_constants(8), layout=swapped)


@needs_glslang
@pytest.mark.parametrize("lang", ["glsl", "hlsl"])
def test_asg_shader_validates(tmp_path, lang):
    # The single ASG exports now: the ideal convolution over the map's texels (export/glsl_asg.py)
    table = guess_table(AnisotropicSphericalGaussian(), ibl_domain(3, 4), samples=64)
    path = tmp_path / f"s.{lang}"
    files = export_table(table.table, path, lang)
    assert files[0] == path and all(f.is_file() for f in files)
    glslang_check(path, lang, tmp_path)
    text = path.read_text()
    assert "asgIBL" in text and "envLatlong" in text and "sgChain" not in text
    if lang == "hlsl":
        assert "vec3" not in text and "ivec2" not in text and "uniform " not in text


@pytest.mark.parametrize(
    "option,value,message",
    [
        ("chain_size", 0, "'chain_size' parameter of export must be an integer >= 1; got 0"),
        ("texels_per_width", 0.0, "'texels_per_width' parameter of export must be in (0"),
    ],
)
def test_export_table_refuses_a_zero_chain_instead_of_reading_it_as_the_default(
    tmp_path, option, value, message
):
    # The library once read chain_size=0 as "no value" (``chain_size or 256``): the CLI refused
    # 0 but a Python caller got the 256-texel chain without a word.
    table = guess_table(SphericalGaussian(), ibl_domain(3, 4), samples=64)
    with pytest.raises(ApproxlabError, match=message.replace("(", r"\(")):
        export_table(table.table, tmp_path / "s.glsl", "glsl", **{option: value})
    assert list(tmp_path.iterdir()) == []
