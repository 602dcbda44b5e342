"""Run exported GLSL on a real OpenGL driver (headless EGL; Mesa llvmpipe needs no GPU).

The runner shades a G-buffer: the scene's per-pixel world normal, view direction and mask are
uploaded as float textures and a full-screen triangle runs the fragment shader once per pixel, so
the GL image and the library's software shader see bit-identical geometry and only the shading
code differs. Cubemaps upload face by face in the OpenGL order of :mod:`approxlab.render.cubemap`
(whose faces are laid out exactly as glTexImage2D expects), every mip level explicitly, with
GL_TEXTURE_CUBE_MAP_SEAMLESS on (the software lookup emulates seamless filtering). The target is an
RGBA32F framebuffer read back as float32.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import ApproxlabError

GL_TEXTURE_CUBE_MAP_SEAMLESS = 0x884F

VERTEX_SHADER = """
#version 450 core
out vec2 uv;
void main() {
    // One triangle covering the viewport: (-1,-1), (3,-1), (-1,3).
    vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
    uv = p;
    gl_Position = vec4(2.0 * p - 1.0, 0.0, 1.0);
}
"""

#: Prepended to every fragment shader: the G-buffer inputs and the output.
FRAGMENT_PRELUDE = """
#version 450 core
in vec2 uv;
out vec4 frag_color;
uniform sampler2D g_normal;   // world normal, xyz (0 outside the mask)
uniform sampler2D g_view;     // world view direction, xyz; w = mask
"""


def create_context() -> Any:
    """A headless OpenGL 4.5 core context through EGL, or a clear error."""
    import moderngl

    try:
        return moderngl.create_standalone_context(backend="egl", require=450)
    except Exception as exc:  # moderngl raises plain Exceptions for missing drivers
        raise ApproxlabError(
            f"Cannot create a headless OpenGL 4.5 context through EGL ({exc}); install Mesa's "
            "EGL driver (Debian: libegl1 libegl-mesa0 libgl1-mesa-dri)."
        ) from None


_GL_TEXTURE_CUBE_MAP_POSITIVE_X = 0x8515
_GL_RGB, _GL_FLOAT = 0x1907, 0x1406


def _gl_function(name: str, *argtypes: Any) -> Any:
    """A GL entry point of the current EGL context (moderngl exposes no per-level cube upload)."""
    import ctypes

    egl = ctypes.CDLL("libEGL.so.1")
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    addr = egl.eglGetProcAddress(name.encode())
    if not addr:
        raise ApproxlabError(f"The OpenGL driver has no entry point {name}.")
    return ctypes.CFUNCTYPE(None, *argtypes)(addr)


def _write_cube_level(tex: Any, level: int, faces: np.ndarray) -> None:
    """glTexSubImage2D of mip ``level`` of every face of the bound cube texture."""
    import ctypes

    sub_image = _gl_function(
        "glTexSubImage2D",
        ctypes.c_uint,
        ctypes.c_int,
        ctypes.c_int,
        ctypes.c_int,
        ctypes.c_int,
        ctypes.c_int,
        ctypes.c_uint,
        ctypes.c_uint,
        ctypes.c_void_p,
    )
    tex.use(location=0)
    size = faces.shape[1]
    for f in range(6):
        data = np.ascontiguousarray(faces[f], np.float32)
        sub_image(
            _GL_TEXTURE_CUBE_MAP_POSITIVE_X + f,
            level,
            0,
            0,
            size,
            size,
            _GL_RGB,
            _GL_FLOAT,
            data.ctypes.data,
        )


class GLRunner:
    """Owns one headless context; uploads textures; shades G-buffers with fragment shaders."""

    def __init__(self) -> None:
        self.ctx = create_context()
        self.ctx.enable_direct(GL_TEXTURE_CUBE_MAP_SEAMLESS)
        self._vao = None

    @property
    def renderer(self) -> str:
        return str(self.ctx.info["GL_RENDERER"])

    def has_extension(self, name: str) -> bool:
        return name in self.ctx.extensions

    def release(self) -> None:
        self.ctx.release()

    def __enter__(self) -> GLRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def texture2d(self, data: np.ndarray, *, filter_linear: bool = True) -> Any:
        """An RGBA32F (or fewer channels) 2-D texture, clamped at the edges."""
        import moderngl

        arr = np.ascontiguousarray(data, np.float32)
        if arr.ndim != 3 or arr.shape[-1] not in (1, 2, 3, 4):
            raise ApproxlabError(
                f"The 'data' parameter of texture2d must have shape (H, W, 1..4); got {arr.shape}."
            )
        h, w, c = arr.shape
        tex = self.ctx.texture((w, h), c, arr.tobytes(), dtype="f4")
        f = moderngl.LINEAR if filter_linear else moderngl.NEAREST
        tex.filter = (f, f)
        tex.repeat_x = tex.repeat_y = False
        return tex

    def cubemap(self, levels: Sequence[np.ndarray]) -> Any:
        """A float RGB cube map from per-level face arrays (6, N_m, N_m, 3), N_m = N >> m."""
        import moderngl

        base = np.asarray(levels[0])
        n = base.shape[1]
        tex = self.ctx.texture_cube((n, n), 3, None, dtype="f4")
        # Allocate every level of the chain, then fill them; GL needs levels down to the
        # count we sample (textureLod clamps to the max level we set below).
        tex.build_mipmaps(0, len(levels) - 1)
        for m, faces in enumerate(levels):
            faces = np.ascontiguousarray(faces, np.float32)
            expected = (6, max(n >> m, 1), max(n >> m, 1), 3)
            if faces.shape != expected:
                raise ApproxlabError(
                    f"Cube level {m} must have shape {expected}; got {faces.shape}."
                )
            if m == 0:
                for f in range(6):
                    tex.write(f, faces[f].tobytes())
            else:
                _write_cube_level(tex, m, faces)
        tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        return tex

    def shade(
        self,
        fragment_source: str,
        normal: np.ndarray,
        view: np.ndarray,
        mask: np.ndarray,
        *,
        textures: Mapping[str, Any] | None = None,
        uniforms: Mapping[str, Any] | None = None,
    ) -> np.ndarray:
        """Run ``FRAGMENT_PRELUDE + fragment_source`` over the G-buffer; returns (H, W, 4)."""
        import moderngl

        h, w = mask.shape
        g_n = self.texture2d(np.concatenate([normal, np.zeros((h, w, 1))], -1), filter_linear=False)
        g_v = self.texture2d(np.concatenate([view, mask[..., None]], -1), filter_linear=False)
        try:
            prog = self.ctx.program(
                vertex_shader=VERTEX_SHADER, fragment_shader=FRAGMENT_PRELUDE + fragment_source
            )
        except moderngl.Error as exc:
            g_n.release()
            g_v.release()
            raise ApproxlabError(f"The fragment shader does not compile: {exc}") from None
        bound = {"g_normal": g_n, "g_view": g_v, **(textures or {})}
        for unit, (name, tex) in enumerate(bound.items()):
            tex.use(location=unit)
            if name in prog:
                prog[name].value = unit
        for name, value in (uniforms or {}).items():
            if name not in prog:
                raise ApproxlabError(f"The shader has no active uniform {name!r}.")
            prog[name].value = value
        target = self.ctx.texture((w, h), 4, dtype="f4")
        fbo = self.ctx.framebuffer(color_attachments=[target])
        fbo.use()
        self.ctx.viewport = (0, 0, w, h)
        vao = self.ctx.vertex_array(prog, [])
        vao.render(moderngl.TRIANGLES, vertices=3)
        pixels = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32).reshape(h, w, 4)
        for obj in (vao, fbo, target, prog, g_n, g_v):
            obj.release()
        return pixels.copy()
