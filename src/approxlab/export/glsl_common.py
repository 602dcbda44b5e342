"""The shared pieces of the exported shaders: languages, chain constants, LUT reads, helpers.

Every generated file is a complete fragment shader: named constants, the LUT layout and the
derivation in a comment, the resource declarations, the shading function, and a small ``main``
(behind ``#ifndef APPROXLAB_NO_MAIN``) that shows how to call it. The writers (export/glsl_lobes.py,
export/glsl_splitsum.py) assemble them from what is here:

- LUT lookup: texcoord = (axis.to_index(value) + 0.5) / size per axis (the axis mapping's inverse
  of approxlab.domain, written out per axis), u along cos_theta (columns), v along roughness
  (rows), GL_LINEAR + CLAMP_TO_EDGE (render/lobe_shaders.py ``LobeTable.lookup``);
- chain constants: level 0's parameter and the level count of the prefiltered chains of
  render/prefilter.py, from which the shaders pick a tap's level;
- HLSL is produced from the same text by a fixed token map (vecN -> floatN, mix -> lerp, ...);
  texture reads are isolated in small per-language wrapper functions, the only code that
  differs.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

from ..errors import ApproxlabError, check_positive_int, check_range
from ..models.glsl_taps import glsl_float as _num
from ..models.kernels import GGX_KERNEL_ALPHA_MAX

LANGUAGES = ("glsl", "hlsl")
DIRECTIONS = ("reflection", "dominant")
#: Where |v - (v.n) n| is below this the tangent falls back to Duff et al.'s basis (scenes.py).
TANGENT_EPS = 1e-9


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
    """prefilter_ggx's rule: alpha_m = k / N_m, ending at the first level with alpha_m >=
    GGX_KERNEL_ALPHA_MAX."""
    size = check_positive_int("size", size, owner="ggx_chain_constants")
    k = float(check_range("texels_per_width", texels_per_width, 0.5, 64.0))
    levels, n = 1, size
    while n > 1 and k / n < GGX_KERNEL_ALPHA_MAX:
        n //= 2
        levels += 1
    return ChainConstants(k / size, levels)


# --- language -----------------------------------------------------------------------------------

_HLSL_TOKENS = {
    "vec2": "float2",
    "vec3": "float3",
    "vec4": "float4",
    "ivec2": "int2",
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
