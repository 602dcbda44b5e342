"""Cubemaps in the OpenGL layout, equirect <-> cubemap conversion, and mip chains.

Faces are stored as one float32 array of shape (6, N, N, 3) in the OpenGL order
+X, -X, +Y, -Y, +Z, -Z (GL_TEXTURE_CUBE_MAP_POSITIVE_X + f), in the y-up world of envmap.py.
A direction d selects the face of its major axis (ties go to x, then y, then z) and the
face coordinates of the OpenGL specification (table 8.19 of the 4.6 core profile):

    face   major axis   sc     tc     ma
    +X     +x           -z     -y     x
    -X     -x           +z     -y     x
    +Y     +y           +x     +z     y
    -Y     -y           +x     -z     y
    +Z     +z           +x     -y     z
    -Z     -z           -x     -y     z

    s = (sc / |ma| + 1) / 2,   t = (tc / |ma| + 1) / 2.

Texel [f, i, j] (row i, column j) has its centre at s = (j + 0.5) / N, t = (i + 0.5) / N: rows run
along t and columns along s, so ``faces[f]`` uploads unchanged with glTexImage2D (its first row
is t = 0). Conversely the centre's direction is ma_f + sc s_f + tc t_f with the axis vectors of
:data:`GL_FACES`.

Lookups are bilinear between texel centres and seamless as GL_TEXTURE_CUBE_MAP_SEAMLESS is: each
face is padded by one texel taken from the neighbouring faces (the texel there that contains the
padding texel's centre direction), and a padding corner is the mean of the three texels that meet
at the cube's corner (the method the GL specification recommends).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import ApproxlabError, check_directions, check_positive_int
from .envmap import EnvMap, equirect_texel_directions, equirect_to_direction

FACE_NAMES = ("+X", "-X", "+Y", "-Y", "+Z", "-Z")

#: (ma, s axis, t axis) per face: a point (sc, tc) of face f lies along ma + sc * s + tc * t.
GL_FACES = np.array(
    [
        [[1, 0, 0], [0, 0, -1], [0, -1, 0]],
        [[-1, 0, 0], [0, 0, 1], [0, -1, 0]],
        [[0, 1, 0], [1, 0, 0], [0, 0, 1]],
        [[0, -1, 0], [1, 0, 0], [0, 0, -1]],
        [[0, 0, 1], [1, 0, 0], [0, -1, 0]],
        [[0, 0, -1], [-1, 0, 0], [0, -1, 0]],
    ],
    dtype=np.float64,
)


def face_to_direction(face: Any, s: Any, t: Any) -> np.ndarray:
    """Unit directions of face coordinates (s, t) in [0, 1]^2 (may lie outside) of ``face``."""
    axes = GL_FACES[np.asarray(face, np.intp)]
    sc = (2.0 * np.asarray(s, np.float64) - 1.0)[..., None]
    tc = (2.0 * np.asarray(t, np.float64) - 1.0)[..., None]
    d = axes[..., 0, :] + sc * axes[..., 1, :] + tc * axes[..., 2, :]
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def direction_to_face(dirs: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(face, s, t) of directions (..., 3) by the GL table; s, t in [0, 1]. Zero maps to +X."""
    d = check_directions("dirs", dirs, owner="direction_to_face")
    a = np.abs(d)
    axis = np.argmax(a, axis=-1)
    ma = np.take_along_axis(d, axis[..., None], -1)[..., 0]
    face = 2 * axis + (ma < 0)
    axes = GL_FACES[face]
    den = np.where(ma != 0.0, np.abs(ma), 1.0)
    s = 0.5 * (np.einsum("...i,...i->...", d, axes[..., 1, :]) / den + 1.0)
    t = 0.5 * (np.einsum("...i,...i->...", d, axes[..., 2, :]) / den + 1.0)
    return face, s, t


def cube_texel_directions(size: int) -> np.ndarray:
    """Unit texel-centre directions, shape (6, N, N, 3)."""
    size = check_positive_int("size", size, owner="cube_texel_directions")
    c = (np.arange(size) + 0.5) / size
    face = np.arange(6)[:, None, None]
    return face_to_direction(face, c[None, None, :], c[None, :, None])


def cube_texel_solid_angles(size: int) -> np.ndarray:
    """Exact solid angle of each texel of one face, (N, N); all faces alike, the sum is 4 pi.

    A rectangle [x0, x1] x [y0, y1] of the plane at unit distance subtends
    F(x1, y1) - F(x0, y1) - F(x1, y0) + F(x0, y0) with F(x, y) = atan(x y / sqrt(1 + x^2 + y^2)).
    """
    size = check_positive_int("size", size, owner="cube_texel_solid_angles")
    e = 2.0 * np.arange(size + 1) / size - 1.0
    x, y = np.meshgrid(e, e)
    f = np.arctan2(x * y, np.sqrt(1.0 + x * x + y * y))
    return f[1:, 1:] - f[1:, :-1] - f[:-1, 1:] + f[:-1, :-1]


def _check_faces(faces: Any, owner: str) -> np.ndarray:
    arr = np.asarray(faces)
    if arr.ndim != 4 or arr.shape[0] != 6 or arr.shape[3] != 3 or arr.shape[1] != arr.shape[2]:
        raise ApproxlabError(
            f"The 'faces' parameter of {owner} must be an array of shape (6, N, N, 3); "
            f"got shape {arr.shape}."
        )
    if arr.shape[1] < 1:
        raise ApproxlabError(f"The 'faces' parameter of {owner} must have N >= 1; got 0.")
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    if not np.all(np.isfinite(arr)):
        raise ApproxlabError(f"The 'faces' parameter of {owner} must be finite.")
    return arr


def _sub_offsets(n: int) -> np.ndarray:
    """Centres of an n x n grid of sub-samples in the unit square, as fractions (n,)."""
    return (np.arange(n) + 0.5) / n


class Cubemap:
    """Six square float32 RGB faces in the OpenGL layout (module docstring)."""

    def __init__(self, faces: Any) -> None:
        arr = _check_faces(faces, "Cubemap").copy()
        arr.flags.writeable = False
        self.faces = arr
        self._padded: np.ndarray | None = None

    def __repr__(self) -> str:
        return f"Cubemap(size={self.size})"

    @property
    def size(self) -> int:
        return self.faces.shape[1]

    def texel_directions(self) -> np.ndarray:
        """Texel-centre directions, (6, N, N, 3)."""
        return cube_texel_directions(self.size)

    def texel_solid_angles(self) -> np.ndarray:
        """Solid angle per texel of a face, (N, N)."""
        return cube_texel_solid_angles(self.size)

    def integral(self) -> np.ndarray:
        """Sum of radiance times texel solid angle over all faces, RGB (3,)."""
        return np.einsum("fijc,ij->c", self.faces.astype(np.float64), self.texel_solid_angles())

    @classmethod
    def from_equirect(cls, env: EnvMap, size: int, *, supersample: int | None = None) -> Cubemap:
        """Resample ``env`` onto faces of ``size`` texels.

        Each texel is the solid-angle-weighted mean of ``supersample``^2 bilinear lookups on a
        regular grid over the texel (weights 1 / (1 + sc^2 + tc^2)^(3/2), the Jacobian of the
        face parametrization). The default ceil(2 H / (pi N)) puts about one sub-sample per
        equirect texel at the face centre, so a coarse cubemap averages instead of aliasing.
        """
        size = check_positive_int("size", size, owner="Cubemap.from_equirect")
        ss = max(1, int(np.ceil(2.0 * env.height / (np.pi * size))))
        if supersample is not None:
            ss = check_positive_int("supersample", supersample, owner="Cubemap.from_equirect")
        c = ((np.arange(size)[:, None] + _sub_offsets(ss)[None, :]) / size).ravel()
        sc = 2.0 * c - 1.0
        jac = (1.0 + sc[None, :] ** 2 + sc[:, None] ** 2) ** -1.5  # (t, s)
        faces = np.empty((6, size, size, 3), np.float64)
        for f in range(6):
            dirs = face_to_direction(f, c[None, :], c[:, None])
            vals = env.lookup(dirs) * jac[..., None]
            num = vals.reshape(size, ss, size, ss, 3).sum(axis=(1, 3))
            den = jac.reshape(size, ss, size, ss).sum(axis=(1, 3))
            faces[f] = num / den[..., None]
        return cls(faces)

    def to_equirect(self, height: int, *, supersample: int | None = None) -> EnvMap:
        """Resample onto an H x 2H equirect map (sub-samples weighted by sin theta).

        The default ``supersample`` ceil(pi N / (2 H)) matches the sub-sample spacing to the
        cube texels at the face centres.
        """
        height = check_positive_int("height", height, owner="Cubemap.to_equirect")
        ss = max(1, int(np.ceil(np.pi * self.size / (2.0 * height))))
        if supersample is not None:
            ss = check_positive_int("supersample", supersample, owner="Cubemap.to_equirect")
        if ss == 1:
            return EnvMap(self.lookup(equirect_texel_directions(height)))
        off = _sub_offsets(ss)
        v = ((np.arange(height)[:, None] + off) / height).ravel()
        u = ((np.arange(2 * height)[:, None] + off) / (2 * height)).ravel()
        w = np.sin(np.pi * v)[:, None]
        vals = self.lookup(equirect_to_direction(u[None, :], v[:, None])) * w[..., None]
        num = vals.reshape(height, ss, 2 * height, ss, 3).sum(axis=(1, 3))
        den = np.broadcast_to(w, (v.size, u.size)).reshape(height, ss, 2 * height, ss)
        return EnvMap(num / den.sum(axis=(1, 3))[..., None])

    def padded(self) -> np.ndarray:
        """Faces with a one-texel seamless border, (6, N + 2, N + 2, 3) float64 (cached)."""
        if self._padded is None:
            self._padded = _pad_faces(self.faces.astype(np.float64))
        return self._padded

    def lookup(self, dirs: Any) -> np.ndarray:
        """Seamless bilinear radiance (..., 3) float64 in world directions (..., 3)."""
        face, s, t = direction_to_face(check_directions("dirs", dirs, owner="Cubemap.lookup"))
        n = self.size
        p = self.padded()
        # Padded coordinates: texel centre j sits at j + 1; s * N - 0.5 + 1 lies in [0.5, N + 0.5].
        x = np.clip(s * n + 0.5, 0.5, n + 0.5)
        y = np.clip(t * n + 0.5, 0.5, n + 0.5)
        x0 = np.minimum(np.floor(x), n).astype(np.intp)
        y0 = np.minimum(np.floor(y), n).astype(np.intp)
        fx = (x - x0)[..., None]
        fy = (y - y0)[..., None]
        top = p[face, y0, x0] * (1.0 - fx) + p[face, y0, x0 + 1] * fx
        bottom = p[face, y0 + 1, x0] * (1.0 - fx) + p[face, y0 + 1, x0 + 1] * fx
        return top * (1.0 - fy) + bottom * fy


def _pad_faces(faces: np.ndarray) -> np.ndarray:
    n = faces.shape[1]
    padded = np.zeros((6, n + 2, n + 2, 3))
    padded[:, 1:-1, 1:-1] = faces
    k = np.arange(n + 2)
    ii, jj = np.meshgrid(k, k, indexing="ij")
    rim_i = (ii == 0) | (ii == n + 1)
    rim_j = (jj == 0) | (jj == n + 1)
    edge = rim_i ^ rim_j  # border texels that are not corners
    ei, ej = ii[edge], jj[edge]
    for f in range(6):
        # The padding texel's centre, (j_pad - 0.5) / N in s, lies just beyond the face.
        d = face_to_direction(f, (ej - 0.5) / n, (ei - 0.5) / n)
        g, s, t = direction_to_face(d)
        col = np.clip(np.floor(s * n), 0, n - 1).astype(np.intp)
        row = np.clip(np.floor(t * n), 0, n - 1).astype(np.intp)
        padded[f, ei, ej] = faces[g, row, col]
    for ci, ni in ((0, 1), (n + 1, n)):
        for cj, nj in ((0, 1), (n + 1, n)):
            padded[:, ci, cj] = (padded[:, ni, nj] + padded[:, ci, nj] + padded[:, ni, cj]) / 3.0
    return padded


class MipChain:
    """Cubemap levels 0..L-1 whose sizes halve as a GL mip chain does (N, N/2, ..., >= 1).

    :meth:`lookup` mirrors GLSL ``textureLod(cube, dir, lod)`` with linear-mipmap-linear
    filtering: bilinear on levels floor(lod) and floor(lod) + 1, blended linearly by the
    fraction; lod is clamped to [0, L - 1].
    """

    def __init__(self, levels: Sequence[Cubemap]) -> None:
        levels = tuple(levels)
        if not levels or not all(isinstance(c, Cubemap) for c in levels):
            raise ApproxlabError(
                "The 'levels' parameter of MipChain must be a non-empty sequence of Cubemap."
            )
        sizes = tuple(c.size for c in levels)
        expected = tuple(max(sizes[0] >> m, 1) for m in range(len(sizes)))
        if sizes != expected or (len(sizes) > 1 and sizes[-2] == 1):
            raise ApproxlabError(
                f"The 'levels' parameter of MipChain must halve in size from level to level "
                f"down to at least 1; got sizes {list(sizes)}."
            )
        self.levels = levels

    def __len__(self) -> int:
        return len(self.levels)

    @property
    def sizes(self) -> tuple[int, ...]:
        return tuple(c.size for c in self.levels)

    def lookup(self, dirs: Any, lod: Any) -> np.ndarray:
        """Trilinear radiance (..., 3) at directions (..., 3) and fractional levels ``lod``."""
        d = check_directions("dirs", dirs, owner="MipChain.lookup")
        lod = np.asarray(lod, np.float64)
        if not np.all(np.isfinite(lod)):
            raise ApproxlabError("The 'lod' parameter of MipChain.lookup must be finite.")
        lod = np.clip(np.broadcast_to(lod, d.shape[:-1]), 0.0, len(self) - 1.0)
        lo = np.floor(lod).astype(np.intp)
        frac = lod - lo
        out = np.zeros(d.shape)
        for m, cube in enumerate(self.levels):
            w = np.where(lo == m, 1.0 - frac, 0.0) + np.where(lo == m - 1, frac, 0.0)
            sel = w > 0.0
            if np.any(sel):
                out[sel] += w[sel][:, None] * cube.lookup(d[sel])
        return out


__all__ = [
    "FACE_NAMES",
    "GL_FACES",
    "Cubemap",
    "MipChain",
    "cube_texel_directions",
    "cube_texel_solid_angles",
    "direction_to_face",
    "face_to_direction",
]
