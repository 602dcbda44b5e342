"""Shader code for the fitted IBL models, GLSL 4.50 and HLSL (SM 5), from a LUT's layout.

Every generated file is a complete fragment shader: named constants, the LUT layout and the
derivation in a comment, the resource declarations, the shading function, and a small ``main``
(behind ``#ifndef APPROXLAB_NO_MAIN``) that shows how to call it. The code mirrors the software
shaders exactly, so that tests/test_export_gl.py can hold the two to 1e-3:

- LUT lookup: texcoord = (axis.to_index(value) + 0.5) / size per axis (the axis mapping's inverse
  of approxlab.domain, written out per axis), u along cos_theta (columns), v along roughness
  (rows), GL_LINEAR + CLAMP_TO_EDGE (render/lobe_shaders.py ``LobeTable.lookup``);
- combined multi-lobe (render/lobe_shaders.py ``shade_lobes``): lobe k at angle
  beta_k = base + o_k spread in the plane of (n, t), t = normalize(v - (v.n) n), with
  o_k = k - (K - 1) / 2; weight a_k 4 pi e(2 lambda), e(x) = (1 - exp(-x)) / x, read with
  textureLod(sgChain, axis_k, log_4(lambda_0 / lambda)) from the Gaussian chain of
  render/prefilter.py (level m holds the normalized-SG convolution of sharpness lambda_0 / 4^m);
- split-sum (render/splitsum.py ``shade_split_sum``): textureLod(ggxChain, d, log_2(alpha /
  alpha_0)) times f0 scale + bias from the DFG LUT or from a published DFG form
  (models/dfg_forms.py, emitted by models/expression.py's GLSL writer);
- hybrid (render/hybrid_shader.py ``shade_hybrid``): the LUT's mirror-relative angles plus
  acos(mu), one GGX-chain read at log_2(max(ggx_alpha, ALPHA_MIN) / alpha_0) times the tap's
  weight, then the combined row's SG taps.

HLSL is produced from the same text by a fixed token map (vecN -> floatN, mix -> lerp, ...);
texture reads are isolated in small per-language wrapper functions, the only code that differs.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..atomic import write_text
from ..errors import ApproxlabError, check_choice, check_positive_int, check_range
from ..models.combined import CombinedMultiLobe
from ..models.multilobe import IndependentMultiLobe
from ..references.ggx import ALPHA_MIN
from .luts import write_lut

LANGUAGES = ("glsl", "hlsl")
DIRECTIONS = ("reflection", "dominant")
#: Where |v - (v.n) n| is below this the tangent falls back to Duff et al.'s basis (scenes.py).
TANGENT_EPS = 1e-9


def _num(x: float) -> str:
    """A float literal that round-trips float32 (9 significant digits) and always has a dot."""
    text = f"{float(x):.9g}"
    return text if any(c in text for c in ".en") else text + ".0"


# --- chain constants ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ChainConstants:
    """What a shader needs of a prefiltered chain: level 0's parameter, ratio, level count."""

    param0: float
    levels: int

    @classmethod
    def of(cls, chain: Any) -> ChainConstants:
        """From a GaussianChain or GGXChain (render/prefilter.py)."""
        return cls(float(chain.param0), len(chain))


def gaussian_chain_constants(size: int, texels_per_width: float = 2.0) -> ChainConstants:
    """prefilter_gaussian's rule: lambda_0 = N^2 / (4 k^2), levels down to 1 x 1."""
    size = check_positive_int("size", size, owner="gaussian_chain_constants")
    k = float(check_range("texels_per_width", texels_per_width, 0.5, 64.0))
    return ChainConstants(size * size / (4.0 * k * k), int(math.log2(size)) + 1)


def ggx_chain_constants(size: int, texels_per_width: float = 2.0) -> ChainConstants:
    """prefilter_ggx's rule: alpha_m = k / N_m, ending at the first level with alpha_m >= 1."""
    size = check_positive_int("size", size, owner="ggx_chain_constants")
    k = float(check_range("texels_per_width", texels_per_width, 0.5, 64.0))
    levels, n = 1, size
    while n > 1 and k / n < 1.0:
        n //= 2
        levels += 1
    return ChainConstants(k / size, levels)


# --- language -----------------------------------------------------------------------------------

_HLSL_TOKENS = {
    "vec2": "float2",
    "vec3": "float3",
    "vec4": "float4",
    "mix": "lerp",
    "fract": "frac",
    "inversesqrt": "rsqrt",
}


def _to_hlsl(text: str) -> str:
    text = re.sub(r"\b(" + "|".join(_HLSL_TOKENS) + r")\b", lambda m: _HLSL_TOKENS[m[1]], text)
    text = re.sub(r"^const ", "static const ", text, flags=re.M)
    text = text.replace("atan(sqrt(", "atan2(sqrt(")  # the two-argument arc tangent
    # float[N](a, b) array initializers -> {a, b}
    return re.sub(r"float\[\d+\]\(([^)]*)\)", r"{\1}", text)


@dataclass(frozen=True)
class _Resources:
    """Declarations and read wrappers for 2-D LUT pages and one cube chain, per language."""

    lang: str

    def lut(self, name: str, slot: int) -> str:
        if self.lang == "glsl":
            return (
                f"uniform sampler2D {name};  // GL_LINEAR, CLAMP_TO_EDGE, no mipmaps\n"
                f"vec4 read_{name}(vec2 uv) {{ return textureLod({name}, uv, 0.0); }}\n"
            )
        return (
            f"Texture2D<float4> {name} : register(t{slot});\n"
            f"SamplerState {name}Sampler : register(s{slot});  // linear, clamp\n"
            f"float4 read_{name}(float2 uv) {{ return {name}.SampleLevel({name}Sampler, uv, 0.0); "
            "}\n"
        )

    def cube(self, name: str, slot: int) -> str:
        if self.lang == "glsl":
            return (
                f"uniform samplerCube {name};  // LINEAR_MIPMAP_LINEAR, seamless\n"
                f"vec3 read_{name}(vec3 d, float lod) {{ return textureLod({name}, d, lod).rgb; "
                "}\n"
            )
        return (
            f"TextureCube<float4> {name} : register(t{slot});\n"
            f"SamplerState {name}Sampler : register(s{slot});  // trilinear\n"
            f"float3 read_{name}(float3 d, float lod) {{ return {name}.SampleLevel({name}Sampler, "
            "d, lod).rgb; }\n"
        )


# --- shared snippets ----------------------------------------------------------------------------

_UNIT = {
    "linear": "(x - {lo}) / ({hi} - {lo})",
    "square": "sqrt(max(0.0, (x - {lo}) / ({hi} - {lo})))",
    "sqrt": "((x - {lo}) / ({hi} - {lo})) * ((x - {lo}) / ({hi} - {lo}))",
    "one-minus-square": "sqrt(max(0.0, ({hi} - x) / ({hi} - {lo})))",
    # acos(x) as atan(sqrt(1 - x^2), x): llvmpipe's acos is off by 1.6e-4 rad, this by 2e-6.
    "angle": "({alo} - atan(sqrt(max(0.0, 1.0 - x * x)), clamp(x, -1.0, 1.0))) / ({alo} - {ahi})",
}


def _axis_function(axis: dict[str, Any], fname: str) -> str:
    """float fname(float x): the texture coordinate of value x on this LUT axis."""
    lo, hi = float(axis["low"]), float(axis["high"])
    acos = {"alo": _num(math.acos(max(-1.0, min(1.0, lo))))}
    acos["ahi"] = _num(math.acos(max(-1.0, min(1.0, hi))))
    unit = _UNIT[axis["mapping"]].format(lo=_num(lo), hi=_num(hi), **acos)
    size = int(axis["size"])
    if axis["sampling"] == "centre":
        # index = u N - 0.5, so (index + 0.5) / N = u: the mapped value is the texcoord itself.
        coord = "u"
        note = "centre sampling: texcoord = u"
    else:
        coord = f"(u * {_num(size - 1)} + 0.5) / {_num(size)}"
        note = "node sampling: index = u (N - 1)"
    return (
        f"// {axis['name']}: {axis['mapping']} mapping on [{axis['low']:g}, {axis['high']:g}], "
        f"{size} texels, {note}\n"
        f"float {fname}(float x)\n{{\n    float u = {unit};\n    return {coord};\n}}\n"
    )


_COMMON = """\
const float FOUR_PI = 12.5663706;
const float TANGENT_EPS = {tangent_eps};

// e(x) = (1 - exp(-x)) / x, stable near 0 (series below 0.5; float32 has no expm1).
float exprel(float x)
{{
    if (x < 0.5)
        return 1.0 - x * (1.0 / 2.0 - x * (1.0 / 6.0 - x * (1.0 / 24.0 - x * (1.0 / 120.0
               - x * (1.0 / 720.0 - x * (1.0 / 5040.0))))));
    return (1.0 - exp(-x)) / x;
}}

// The tangent towards the view in the plane of (n, v): normalize(v - (v.n) n); where v = n,
// Duff et al. 2017's branchless basis (approxlab.sphere.orthonormal_basis), as the scenes use.
vec3 viewTangent(vec3 N, vec3 V)
{{
    vec3 T = V - dot(V, N) * N;
    float len = length(T);
    if (len > TANGENT_EPS)
        return T / len;
    float s = N.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (s + N.z);
    return vec3(1.0 + s * N.x * N.x * a, s * N.x * N.y * a, -s * N.x);
}}
"""


def _layout_table(layout: dict[str, Any]) -> str:
    """The LUT layout of a sidecar as comment lines."""
    lines = [f"LUT '{layout['name']}': {layout['width']} x {layout['height']} texels, "
             f"{layout['format']}; {layout['texel_centres']}"]  # fmt: skip
    for a in layout["axes"]:
        lines.append(
            f"  {a['texture_axis']}: {a['name']}, {a['size']} samples, {a['mapping']} mapping "
            f"on [{a['low']:g}, {a['high']:g}], {a['sampling']} sampling"
        )
    for c in layout["channels"]:
        lines.append(
            f"  {c['file']}.{c['channel']} = {c['variable']} in [{c['min']:.6g}, {c['max']:.6g}]"
            f": {c['meaning']}"
        )
    return "\n".join("// " + line for line in lines)


def _check_layout(layout: Any, variables: tuple[str, ...], owner: str) -> dict[str, Any]:
    if not isinstance(layout, dict) or "channels" not in layout or "axes" not in layout:
        raise ApproxlabError(f"The 'layout' parameter of {owner} must be a write_lut layout.")
    names = [a["name"] for a in layout["axes"]]
    if names != ["roughness", "cos_theta"]:
        raise ApproxlabError(
            f"The LUT of {owner} must have rows 'roughness' and columns 'cos_theta'; got {names}."
        )
    have = [c["variable"] for c in layout["channels"]]
    if have[: len(variables)] != list(variables):
        raise ApproxlabError(
            f"The LUT of {owner} must hold {list(variables)} in that order; got {have}."
        )
    if layout["format"] == "exr":
        raise ApproxlabError(
            f"The LUT of {owner} must be written as RGBA pages (dds, png, ...); EXR keeps named "
            "channels in one file."
        )
    return layout


def _reads(layout: dict[str, Any], variables: tuple[str, ...], prefix: str) -> tuple[str, str]:
    """(resource declarations, statements reading each variable) for the layout's pages."""
    pages = layout["files"]
    fetch = [f"    vec4 page{k} = read_{prefix}{k}(uv);" for k in range(len(pages))]
    stmts = []
    for c in layout["channels"]:
        if c["variable"] in variables:
            k = pages.index(c["file"])
            comp = "xyzw"["RGBA".index(c["channel"])]
            stmts.append(f"    float {c['variable']} = page{k}.{comp};")
    scale = [c for c in layout["channels"] if "scale" in c and c["variable"] in variables]
    for c in scale:  # 16-bit PNG: value = bias + scale * texel
        stmts.append(
            f"    {c['variable']} = {_num(c['bias'])} + {_num(c['scale'])} * {c['variable']};"
        )
    return "\n".join(fetch), "\n".join(stmts)


def _assemble(lang: str, header: str, resources: str, body: str, main: str) -> str:
    code = resources + body
    if lang == "hlsl":
        code = _to_hlsl(code)
        main = _to_hlsl(main)
    version = "#version 450 core\n" if lang == "glsl" else ""
    return f"{version}{header}\n{code}\n#ifndef APPROXLAB_NO_MAIN\n{main}#endif\n"


def _main(lang: str, call: str, extra_uniforms: str = "") -> str:
    """An example entry point: interpolated world normal and view in, radiance out."""
    if lang == "glsl":
        return (
            f"in vec3 worldNormal;\nin vec3 worldView;   // towards the camera\n{extra_uniforms}"
            "uniform float materialRoughness;\nout vec4 fragColor;\n"
            "void main()\n{\n    vec3 N = normalize(worldNormal);\n"
            "    vec3 V = normalize(worldView);\n"
            f"    fragColor = vec4({call}, 1.0);\n}}\n"
        )
    return (
        f"cbuffer Material : register(b0)\n{{\n    float materialRoughness;\n{extra_uniforms}}};\n"
        "float4 main(float3 worldNormal : TEXCOORD0, float3 worldView : TEXCOORD1) : SV_Target\n"
        "{\n    float3 N = normalize(worldNormal);\n    float3 V = normalize(worldView);\n"
        f"    return float4({call}, 1.0);\n}}\n"
    )


_SG_LEVEL = """
// Fractional chain level of sharpness lambda: log_4(lambda_0 / lambda), clamped.
float sgLevel(float lambda)
{
    return clamp(0.5 * log2(SG_LAMBDA0 / lambda), 0.0, SG_MAX_LEVEL);
}

"""


# --- lobe models --------------------------------------------------------------------------------


def _lobe_variables(model: Any, equal_energy: bool) -> tuple[str, ...]:
    names = tuple(model.param_names)
    return (*names, "albedo") if equal_energy else names


def _lobe_prelude(consts: list[str], axes: dict[str, Any]) -> str:
    """What every LUT-driven lobe shader starts with: its constants, the shared helpers, the
    LUT texcoord functions of its axes and the SG chain's level rule."""
    return (
        "\n".join(consts)
        + "\n"
        + _COMMON.format(tangent_eps=_num(TANGENT_EPS))
        + _axis_function(axes["roughness"], "roughnessTexcoord")
        + _axis_function(axes["cos_theta"], "cosThetaTexcoord")
        + _SG_LEVEL
    )


def lobe_shader(
    model: Any, layout: dict[str, Any], chain: ChainConstants, *, lang: str = "glsl"
) -> str:
    """Shader for a combined or independent multi-lobe LUT (the ``layout`` of its write_lut).

    The function is ``vec3 lobeIBL(vec3 N, vec3 V, float roughness)`` (world space, V towards
    the camera), F = 1 as the tables are fitted; resources ``lobeLut0..`` (the LUT pages) and
    ``sgChain`` (the Gaussian chain with ``chain`` = its lambda_0 and level count).
    """
    check_choice("lang", lang, LANGUAGES, owner="lobe_shader")
    if not isinstance(model, CombinedMultiLobe | IndependentMultiLobe):
        raise ApproxlabError(
            "The 'model' parameter of lobe_shader must be a CombinedMultiLobe or "
            f"IndependentMultiLobe; got {type(model).__name__}."
        )
    equal = getattr(model, "amplitude", None) == "equal-energy"
    variables = _lobe_variables(model, equal)
    layout = _check_layout(layout, variables, "lobe_shader")
    res = _Resources(lang)
    pages = len(layout["files"])
    resources = "".join(res.lut(f"lobeLut{k}", k) for k in range(pages))
    resources += res.cube("sgChain", pages)
    fetch, reads = _reads(layout, variables, "lobeLut")
    axes = {a["name"]: a for a in layout["axes"]}
    k_count = model.count
    consts = [
        f"const int LOBE_COUNT = {k_count};",
        f"const float SG_LAMBDA0 = {_num(chain.param0)};  // sharpness of chain level 0",
        f"const float SG_MAX_LEVEL = {_num(chain.levels - 1)};  // lambda_m = lambda_0 / 4^m",
    ]
    if isinstance(model, CombinedMultiLobe):
        offsets = ", ".join(_num(o) for o in model.offsets)
        consts.append(f"const float LOBE_OFFSETS[{k_count}] = float[{k_count}]({offsets});")
        derivation = _combined_derivation(model)
        body_loop = _combined_loop(model, equal)
    else:
        derivation = _independent_derivation(model)
        body_loop = _independent_loop(model)
    header = (
        f"// approxlab: {model!r}\n"
        f"// Image-based lighting by K = {k_count} taps of the Gaussian-prefiltered cube chain\n"
        "// (render/lobe_shaders.py shade_lobes); generated by approxlab.export.shaders.\n"
        f"{derivation}\n{_layout_table(layout)}\n"
        "// Resources: lobeLut<k> = LUT page k (GL_LINEAR, CLAMP_TO_EDGE); sgChain = the chain\n"
        "// of render/prefilter.py prefilter_gaussian (LINEAR_MIPMAP_LINEAR, seamless cube).\n"
    )
    body = (
        _lobe_prelude(consts, axes) + "vec3 lobeIBL(vec3 N, vec3 V, float roughness)\n{\n"
        "    float mu = clamp(dot(N, V), 0.0, 1.0);\n"
        "    vec3 T = viewTangent(N, V);\n"
        "    vec3 B = cross(N, T);\n"
        "    vec2 uv = vec2(cosThetaTexcoord(mu), roughnessTexcoord(roughness));\n"
        f"{fetch}\n{reads}\n{body_loop}"
        "}\n"
    )
    return _assemble(lang, header, resources, body, _main(lang, "lobeIBL(N, V, materialRoughness)"))


def _combined_derivation(model: CombinedMultiLobe) -> str:
    spread = (
        "spread = spread_fraction / sqrt(lambda) (artifact-free: <= one lobe width)"
        if model.artifact_free
        else "spread"
    )
    amp = (
        "a_k = E w_k / (4 pi e(2 lambda) sum_j w_j) (equal energy: the lobes integrate to E)"
        if model.amplitude == "equal-energy"
        else "a_k = peak w_k"
    )
    return (
        "// int L(l) sum_k a_k exp(lambda (axis_k.l - 1)) dl = sum_k a_k 4 pi e(2 lambda)\n"
        "//     Lp(axis_k, lambda), Lp = the chain read at level log_4(lambda_0 / lambda);\n"
        f"// axis_k = cos(beta_k) N - sin(beta_k) T, beta_k = base + o_k {spread};\n"
        f"// w_k = exp(-o_k^2 / (2 width^2)) (1 for K <= 2); {amp}."
    )


def _combined_loop(
    model: CombinedMultiLobe,
    equal: bool,
    energy: str = "albedo",
    start: str = "vec3(0.0, 0.0, 0.0)",
) -> str:
    """The SG row's taps; equal energy scales them to integrate to ``energy``, and the radiance
    starts at ``start`` (the hybrid shader's GGX tap)."""
    lines = []
    if model.count == 1:
        lines.append("    float spreadAngle = 0.0;")
    elif model.artifact_free:
        lines.append("    float spreadAngle = spread_fraction * inversesqrt(sharpness);")
    else:
        lines.append("    float spreadAngle = spread;")
    envelope = (
        "exp(-LOBE_OFFSETS[k] * LOBE_OFFSETS[k] / (2.0 * width * width))"
        if model.count >= 3
        else "1.0"
    )
    lines += [
        "    float lod = sgLevel(sharpness);",
        "    float weights[LOBE_COUNT];",
        "    float weightSum = 0.0;",
        "    for (int k = 0; k < LOBE_COUNT; ++k)",
        "    {",
        f"        weights[k] = {envelope};",
        "        weightSum += weights[k];",
        "    }",
    ]
    if equal:
        lines.append(
            f"    float scale = {energy} / weightSum;  // tap weight = a_k 4 pi e(2 lambda)"
        )
    else:
        lines.append("    float scale = peak * FOUR_PI * exprel(2.0 * sharpness);")
    lines += [
        f"    vec3 radiance = {start};",
        "    for (int k = 0; k < LOBE_COUNT; ++k)",
        "    {",
        "        float beta = base + LOBE_OFFSETS[k] * spreadAngle;",
        "        vec3 axis = cos(beta) * N - sin(beta) * T;",
        "        radiance += (scale * weights[k]) * read_sgChain(axis, lod);",
        "    }",
        "    return radiance;",
    ]
    return "\n".join(lines) + "\n"


def _independent_derivation(model: IndependentMultiLobe) -> str:
    return (
        "// int L(l) sum_k a_k exp(lambda_k (axis_k.l - 1)) dl = sum_k a_k 4 pi e(2 lambda_k)\n"
        "//     Lp(axis_k, lambda_k); axis_k = cos(el) (cos(angle) N - sin(angle) T) + sin(el) B\n"
        "// with B = N x T (models/base.py axis_from_angles in the shading frame)."
    )


def _independent_loop(model: IndependentMultiLobe) -> str:
    lines = ["    vec3 radiance = vec3(0.0, 0.0, 0.0);"]
    for k in range(model.count):
        a, e, s, w = (f"{p}_{k}" for p in ("angle", "elevation", "sharpness", "amplitude"))
        lines += [
            f"    vec3 axis{k} = cos({e}) * (cos({a}) * N - sin({a}) * T) + sin({e}) * B;",
            f"    radiance += ({w} * FOUR_PI * exprel(2.0 * {s})) * "
            f"read_sgChain(axis{k}, sgLevel({s}));",
        ]
    lines.append("    return radiance;")
    return "\n".join(lines) + "\n"


# --- hybrid: a GGX-chain tap plus SG taps (issue 10) ----------------------------------------------


def hybrid_shader(
    model: Any,
    layout: dict[str, Any],
    sg_chain: ChainConstants,
    ggx_chain: ChainConstants,
    *,
    lang: str = "glsl",
) -> str:
    """Shader ``vec3 hybridIBL(vec3 N, vec3 V, float roughness)`` of a hybrid LUT (the ``layout``
    of write_lut of a render.hybrid_shader.HybridTable: angles relative to the mirror angle).

    Mirrors render/hybrid_shader.py ``shade_hybrid``: the LUT read as the lobe shaders', the
    mirror angle acos(mu) added back to ``ggx_angle`` and ``base``, one tap of ``ggxChain`` at
    level clamp(log_2(max(ggx_alpha, ALPHA_MIN) / alpha_0), 0, L - 1) (GGXKernel.level in
    models/kernels.py) times its weight, then the K SG taps of ``sgChain`` as the combined model's.
    """
    from ..models.hybrid import HybridLobes

    owner = "hybrid_shader"
    check_choice("lang", lang, LANGUAGES, owner=owner)
    if not isinstance(model, HybridLobes):
        raise ApproxlabError(
            f"The 'model' parameter of {owner} must be a HybridLobes; got {type(model).__name__}."
        )
    equal = model.amplitude == "equal-energy"
    variables = _lobe_variables(model, equal)
    layout = _check_layout(layout, variables, owner)
    res = _Resources(lang)
    pages = len(layout["files"])
    resources = "".join(res.lut(f"lobeLut{k}", k) for k in range(pages))
    resources += res.cube("ggxChain", pages) + res.cube("sgChain", pages + 1)
    fetch, reads = _reads(layout, variables, "lobeLut")
    axes = {a["name"]: a for a in layout["axes"]}
    consts = [
        f"const float ALPHA_MIN = {_num(ALPHA_MIN)};",
        f"const float GGX_ALPHA0 = {_num(ggx_chain.param0)};  // alpha of ggxChain level 0",
        f"const float GGX_MAX_LEVEL = {_num(ggx_chain.levels - 1)};  // alpha_m = alpha_0 2^m",
        f"const int LOBE_COUNT = {model.count};",
        f"const float SG_LAMBDA0 = {_num(sg_chain.param0)};  // sharpness of sgChain level 0",
        f"const float SG_MAX_LEVEL = {_num(sg_chain.levels - 1)};  // lambda_m = lambda_0 / 4^m",
    ]
    if model.count:
        offsets = ", ".join(_num(o) for o in model.sg.offsets)
        consts.append(f"const float LOBE_OFFSETS[{model.count}] = float[{model.count}]({offsets});")
    if not equal:
        weight = "ggx_weight"
    else:  # w = share E; the SG row integrates to (1 - share) E
        weight = "ggx_share * albedo" if model.count else "albedo"
    # acos(mu) as atan(sqrt(1 - mu^2), mu): llvmpipe's acos is off by 1.6e-4 rad (see _UNIT)
    lines = [
        "    float mirror = atan(sqrt(max(0.0, 1.0 - mu * mu)), mu);  // acos(mu)",
        "    ggx_angle += mirror;  // the LUT holds angles relative to the mirror angle",
        "    float ggxLod = clamp(log2(max(ggx_alpha, ALPHA_MIN) / GGX_ALPHA0), 0.0, "
        "GGX_MAX_LEVEL);",
        "    vec3 ggxAxis = cos(ggx_angle) * N - sin(ggx_angle) * T;",
        f"    vec3 ggxTap = ({weight}) * read_ggxChain(ggxAxis, ggxLod);",
    ]
    if model.count:
        lines.append("    base += mirror;")
        energy = "sgEnergy"
        if equal:
            lines.append("    float sgEnergy = (1.0 - ggx_share) * albedo;")
        loop = _combined_loop(model.sg, equal, energy=energy, start="ggxTap")
    else:
        loop = "    return ggxTap;\n"
    derivation = (
        "// int L(l) [w k_a(d.l) / N(a) + sum_k a_k exp(lambda (axis_k.l - 1))] dl\n"
        "//     = w Lp_ggx(d, a) + sum_k a_k 4 pi e(2 lambda) Lp_sg(axis_k, lambda): k_a the\n"
        "// n = v = r GGX kernel of split-sum's chain, d = cos(ggx_angle) N - sin(ggx_angle) T;\n"
        + (
            "// equal energy: w = ggx_share E, the SG row integrates to (1 - ggx_share) E.\n"
            if equal
            else "// w = ggx_weight.\n"
        )
        + (_combined_derivation(model.sg) + "\n" if model.count else "")
    )
    header = (
        f"// approxlab: {model!r}\n"
        f"// Image-based lighting by one GGX-chain tap plus K = {model.count} Gaussian-chain taps\n"
        "// (render/hybrid_shader.py shade_hybrid); generated by approxlab.export.shaders.\n"
        f"{derivation}{_layout_table(layout)}\n"
        "// Resources: lobeLut<k> = LUT page k (GL_LINEAR, CLAMP_TO_EDGE); ggxChain and sgChain =\n"
        "// render/prefilter.py prefilter_ggx and prefilter_gaussian (LINEAR_MIPMAP_LINEAR,\n"
        "// seamless cubes).\n"
    )
    body = (
        _lobe_prelude(consts, axes) + "vec3 hybridIBL(vec3 N, vec3 V, float roughness)\n{\n"
        "    float mu = clamp(dot(N, V), 0.0, 1.0);\n"
        "    vec3 T = viewTangent(N, V);\n"
        "    vec2 uv = vec2(cosThetaTexcoord(mu), roughnessTexcoord(roughness));\n"
        f"{fetch}\n{reads}\n" + "\n".join(lines) + "\n" + loop + "}\n"
    )
    return _assemble(
        lang, header, resources, body, _main(lang, "hybridIBL(N, V, materialRoughness)")
    )


# --- split-sum ----------------------------------------------------------------------------------


def split_sum_shader(
    chain: ChainConstants,
    *,
    layout: dict[str, Any] | None = None,
    dfg_form: str | None = None,
    direction: str = "reflection",
    lang: str = "glsl",
) -> str:
    """Split-sum shader ``vec3 splitSumIBL(vec3 N, vec3 V, float roughness, vec3 f0)``.

    The DFG pair comes from a LUT (``layout`` of write_lut with variables ``scale``, ``bias``
    over (roughness, cos_theta)) or from a published form (``dfg_form``, one of
    models/dfg_forms.py FORM_NAMES, with its published coefficients), exactly one of the two.
    ``direction``: 'reflection' or 'dominant' (Frostbite's getSpecularDominantDir).
    """
    owner = "split_sum_shader"
    check_choice("lang", lang, LANGUAGES, owner=owner)
    check_choice("direction", direction, DIRECTIONS, owner=owner)
    if (layout is None) == (dfg_form is None):
        raise ApproxlabError(f"{owner} needs exactly one of 'layout' (a DFG LUT) or 'dfg_form'.")
    res = _Resources(lang)
    header = [
        "// approxlab: split-sum image-based lighting (Karis 2013), render/splitsum.py:",
        "// int L f F dl ~ Lp(d, alpha) (f0 scale(mu, alpha) + bias(mu, alpha)), Lp the GGX chain",
        "// of prefilter_ggx (n = v = r, level m at alpha_0 2^m) read at log_2(alpha / alpha_0);",
        "// alpha = max(roughness^2, ALPHA_MIN); d = reflect(-V, N)"
        + (" leaned to N by Frostbite's dominant direction." if direction == "dominant" else "."),
    ]
    consts = [
        f"const float ALPHA_MIN = {_num(ALPHA_MIN)};",
        f"const float GGX_ALPHA0 = {_num(chain.param0)};  // alpha of chain level 0",
        f"const float GGX_MAX_LEVEL = {_num(chain.levels - 1)};  // alpha_m = alpha_0 2^m",
    ]
    if layout is not None:
        layout = _check_layout(layout, ("scale", "bias"), owner)
        resources = res.lut("dfgLut0", 0) + res.cube("ggxChain", 1)
        fetch, reads = _reads(layout, ("scale", "bias"), "dfgLut")
        axes = {a["name"]: a for a in layout["axes"]}
        dfg_code = _axis_function(axes["roughness"], "roughnessTexcoord") + _axis_function(
            axes["cos_theta"], "cosThetaTexcoord"
        )
        dfg_call = (
            "    vec2 uv = vec2(cosThetaTexcoord(mu), roughnessTexcoord(roughness));\n"
            f"{fetch}\n{reads}\n"
        )
        header.append(_layout_table(layout))
    else:
        from ..models.dfg_forms import dfg_form as make_form

        form = make_form(dfg_form)
        start = np.array(_form_start(form))
        resources = res.cube("ggxChain", 0)
        dfg_code = f"// DFG: {dfg_form} ({form.citation})\n" + form.glsl(start, function="dfgForm")
        dfg_call = "    float scale, bias;\n    dfgForm(roughness, mu, scale, bias);\n"
    dominant = (
        "    float s = 1.0 - alpha;\n    d = normalize(mix(N, d, s * (sqrt(s) + alpha)));\n"
        if direction == "dominant"
        else ""
    )
    body = (
        "\n".join(consts)
        + "\n"
        + dfg_code
        + "\nvec3 splitSumIBL(vec3 N, vec3 V, float roughness, vec3 f0)\n{\n"
        "    float alpha = max(roughness * roughness, ALPHA_MIN);\n"
        "    float mu = clamp(dot(N, V), 0.0, 1.0);\n"
        "    vec3 d = 2.0 * dot(N, V) * N - V;  // the mirror direction\n"
        f"{dominant}"
        "    float lod = clamp(log2(alpha / GGX_ALPHA0), 0.0, GGX_MAX_LEVEL);\n"
        f"{dfg_call}"
        "    return read_ggxChain(d, lod) * (f0 * scale + bias);\n}\n"
    )
    extra = "uniform vec3 materialF0;\n" if lang == "glsl" else "    float3 materialF0;\n"
    main = _main(lang, "splitSumIBL(N, V, materialRoughness, materialF0)", extra)
    return _assemble(lang, "\n".join(header) + "\n", resources, body, main)


def _form_start(form: Any) -> list[float]:
    """The published coefficients of a DFG form, in its parameter order."""
    from ..models.dfg_forms import PUBLISHED

    coefficients = PUBLISHED[form.name][1]
    return [float(coefficients[n]) for n in form.param_names]


# --- files --------------------------------------------------------------------------------------


def lut_path_for(shader_path: str | os.PathLike[str]) -> Path:
    """Where a shader's LUT goes: ``<shader>.lut.dds`` beside it (pages ``.lut.page<k>.dds``)."""
    shader_path = Path(shader_path)
    return shader_path.with_name(shader_path.name + ".lut.dds")


def write_lobe_shader(
    table: Any,
    path: str | os.PathLike[str],
    chain: ChainConstants,
    *,
    lang: str = "glsl",
) -> dict[str, Any]:
    """Write a lobe table's shader to ``path`` and its LUT (DDS RGBA32F pages + sidecar) beside.

    ``table`` is a render.lobe_shaders.LobeTable; returns the LUT layout (with ``shader``).
    """
    from ..render.lobe_shaders import LobeTable

    if not isinstance(table, LobeTable):
        raise ApproxlabError(
            f"The 'table' parameter of write_lobe_shader must be a LobeTable; got "
            f"{type(table).__name__}."
        )
    check_choice("lang", lang, LANGUAGES, owner="write_lobe_shader")
    meanings = _lobe_meanings(table.model)
    layout = write_lut(
        table.table,
        lut_path_for(path),
        variables=list(table.variables),
        meanings=meanings,
        name="lobe_lut",
    )
    write_text(path, lobe_shader(table.model, layout, chain, lang=lang))
    return {**layout, "shader": str(path)}


def write_hybrid_shader(
    table: Any,
    path: str | os.PathLike[str],
    sg_chain: ChainConstants,
    ggx_chain: ChainConstants,
    *,
    lang: str = "glsl",
) -> dict[str, Any]:
    """Write a render.hybrid_shader.HybridTable's shader to ``path`` and its LUT (DDS RGBA32F
    pages + sidecar, the mirror-relative angles the shader expects) beside it; returns the
    layout (with ``shader``)."""
    from ..render.hybrid_shader import HybridTable

    if not isinstance(table, HybridTable):
        raise ApproxlabError(
            f"The 'table' parameter of write_hybrid_shader must be a HybridTable; got "
            f"{type(table).__name__}."
        )
    check_choice("lang", lang, LANGUAGES, owner="write_hybrid_shader")
    layout = write_lut(
        table.table,
        lut_path_for(path),
        variables=list(table.variables),
        meanings=_lobe_meanings(table.model),
        name="hybrid_lut",
    )
    write_text(path, hybrid_shader(table.model, layout, sg_chain, ggx_chain, lang=lang))
    return {**layout, "shader": str(path)}


def _lobe_meanings(model: Any) -> dict[str, str]:
    text = {
        "base": "signed angle (rad) of the lobe row's middle from N towards -T (mirror side)",
        "spread": "angle (rad) between neighbouring lobes",
        "spread_fraction": "spread / lobe width, in [0, 1] (spread = fraction / sqrt(sharpness))",
        "sharpness": "SG sharpness lambda (1/rad^2) shared by the lobes: picks the chain level",
        "peak": "envelope peak amplitude A",
        "width": "Gaussian envelope width over the lobe index offsets",
        "albedo": "GGX directional albedo E(mu, alpha): the lobes' total integral",
        "ggx_angle": "signed angle (rad) of the GGX tap from the mirror direction towards -T",
        "ggx_alpha": "GGX kernel alpha of the tap: picks the GGX chain level",
        "ggx_share": "share of the albedo the GGX tap carries (the SG taps carry the rest)",
        "ggx_weight": "GGX tap weight (its sphere integral)",
    }
    out = {n: text[n] for n in (*model.param_names, "albedo") if n in text}
    for n in model.param_names:
        if n not in out:
            kind = n.rsplit("_", 1)[0]
            out[n] = f"lobe {n.rsplit('_', 1)[-1]}: {kind} (models/multilobe.py)"
    return out


def dfg_dataset(table: Any) -> xr.Dataset:
    """A render.splitsum.DFGTable as a LUT Dataset: rows roughness, columns cos_theta."""
    from ..domain import ibl_domain

    domain = ibl_domain(table.size, table.size)
    ds = domain.empty_dataset({"g2": table.g2, "samples": table.samples})
    ds["scale"] = (domain.names, table.scale.T)  # DFGTable rows are mu, columns roughness
    ds["bias"] = (domain.names, table.bias.T)
    ds["scale"].attrs["long_name"] = "DFG scale: int f F = f0 scale + bias"
    ds["bias"].attrs["long_name"] = "DFG bias"
    return ds


def write_split_sum_shader(
    path: str | os.PathLike[str],
    chain: ChainConstants,
    *,
    dfg: xr.Dataset | None = None,
    dfg_form: str | None = None,
    direction: str = "reflection",
    lang: str = "glsl",
) -> dict[str, Any]:
    """Write the split-sum shader to ``path``, with the DFG LUT (``dfg``: variables scale and
    bias over (roughness, cos_theta)) beside it unless a published ``dfg_form`` is used."""
    layout = None
    if dfg is not None:
        layout = write_lut(dfg, lut_path_for(path), variables=["scale", "bias"], name="dfg_lut")
    text = split_sum_shader(chain, layout=layout, dfg_form=dfg_form, direction=direction, lang=lang)
    write_text(path, text)
    return {**(layout or {}), "shader": str(path)}


# --- a table file, whatever it holds ---------------------------------------------------------

EXPORT_FORMATS = ("glsl", "hlsl", "exr", "dds", "png", "h")
_LUT_SUFFIX = {"exr": ".exr", "dds": ".dds", "png": ".png", "h": ".h"}


def table_kind(table: xr.Dataset) -> str:
    """'lobe' (a fitted lobe table, hybrid ones included: config_json names its model), 'dfg'
    (scale, bias) or 'ltc'."""
    if "config_json" in table.attrs and "model" in str(table.attrs["config_json"]):
        return "lobe"
    if {"scale", "bias"} <= set(map(str, table.data_vars)):
        return "dfg"
    if {"M", "magnitude"} <= set(map(str, table.data_vars)):
        return "ltc"
    raise ApproxlabError(
        "The table is neither a fitted lobe table (config_json naming a model), a DFG table "
        "(scale, bias) nor an LTC table (M, magnitude); it has "
        f"{sorted(map(str, table.data_vars))}."
    )


def export_table(
    table: xr.Dataset,
    out: str | os.PathLike[str],
    fmt: str,
    *,
    chain_size: int | None = None,
    texels_per_width: float | None = None,
    direction: str | None = None,
    dds_format: str = "rgba32f",
) -> list[Path]:
    """Export a table file's contents; returns the files written (shader first, then LUTs).

    ``fmt`` 'glsl' / 'hlsl': the shader at ``out`` and its LUT beside it (lobe and DFG tables;
    LTC tables: GLSL only, export/ltc_glsl.py with ltc_1.dds and ltc_2.dds beside it). The
    shaders' chain constants follow prefilter.py's rules for faces of ``chain_size`` texels at
    ``texels_per_width`` (defaults: 256 for the Gaussian chain, 128 for the GGX chain, the
    prefilter defaults of a 1024 x 512 map; a hybrid table's GGX chain is half the Gaussian
    chain's size, as render/validate.py builds them). ``direction`` (split-sum only): 'reflection'
    (default) or 'dominant'. Other formats write the LUT itself (export/luts.py), ``out``'s
    extension matching the format.
    """
    from ..render.hybrid_shader import HybridTable
    from ..render.lobe_shaders import lobe_table

    out = Path(out)
    check_choice("format", fmt, EXPORT_FORMATS, owner="export")
    kind = table_kind(table)
    if direction is not None and not (kind == "dfg" and fmt in LANGUAGES):
        raise ApproxlabError(
            "The 'direction' option applies to the split-sum shader of a DFG table (--format "
            f"glsl or hlsl) only; got it for a {kind} table with format {fmt!r}."
        )
    for option, value in (("chain_size", chain_size), ("texels_per_width", texels_per_width)):
        if value is not None and fmt not in LANGUAGES:
            raise ApproxlabError(
                f"The '{option}' option applies to shader formats only; got format {fmt!r}."
            )
    if dds_format != "rgba32f" and fmt != "dds":
        raise ApproxlabError(
            f"The 'dds_format' option applies to format 'dds' only; got format {fmt!r}."
        )
    k = 2.0 if texels_per_width is None else texels_per_width
    if fmt in _LUT_SUFFIX and out.suffix.lower() != _LUT_SUFFIX[fmt]:
        raise ApproxlabError(
            f"The output file of format {fmt!r} must end in {_LUT_SUFFIX[fmt]}; got {str(out)!r}."
        )
    if kind == "ltc":
        return _export_ltc(table, out, fmt)
    lobes = lobe_table(table) if kind == "lobe" else None
    if fmt not in LANGUAGES:
        variables = list(lobes.variables) if lobes is not None else ["scale", "bias"]
        source = lobes.table if lobes is not None else table
        layout = write_lut(source, out, variables=variables, dds_format=dds_format, name=kind)
        return [out.with_name(f) for f in layout["files"]]
    if isinstance(lobes, HybridTable):  # validate's chains: the GGX chain at half the size
        sg_chain = gaussian_chain_constants(chain_size or 256, k)
        ggx_chain = ggx_chain_constants(max(1, (chain_size or 256) // 2), k)
        layout = write_hybrid_shader(lobes, out, sg_chain, ggx_chain, lang=fmt)
    elif lobes is not None:
        chain = gaussian_chain_constants(chain_size or 256, k)
        layout = write_lobe_shader(lobes, out, chain, lang=fmt)
    else:
        chain = ggx_chain_constants(chain_size or 128, k)
        layout = write_split_sum_shader(
            out, chain, dfg=table, direction=direction or "reflection", lang=fmt
        )
    return [out, *(out.with_name(f) for f in layout["files"])]


def _export_ltc(table: xr.Dataset, out: Path, fmt: str) -> list[Path]:
    """H9's LTC shader functions and its two textures (export/ltc_glsl.py, export/ltc.py)."""
    from .ltc import write_ltc_textures
    from .ltc_glsl import write_ltc_glsl

    if fmt != "glsl":
        raise ApproxlabError(
            "An LTC table exports as --format glsl (the shader functions with ltc_1.dds and "
            f"ltc_2.dds beside it); got format {fmt!r}."
        )
    paths = write_ltc_textures(table, out.parent)
    size = int(table["M"].shape[0])
    write_ltc_glsl(out, lut_size=size)
    return [out, *paths]


__all__ = [
    "DIRECTIONS",
    "EXPORT_FORMATS",
    "LANGUAGES",
    "ChainConstants",
    "dfg_dataset",
    "export_table",
    "gaussian_chain_constants",
    "ggx_chain_constants",
    "hybrid_shader",
    "lobe_shader",
    "lut_path_for",
    "split_sum_shader",
    "table_kind",
    "write_hybrid_shader",
    "write_lobe_shader",
    "write_split_sum_shader",
]
