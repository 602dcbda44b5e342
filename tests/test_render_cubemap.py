"""Cubemaps: the GL face table, solid angles, seamless lookup, conversions, mip chains."""

import numpy as np
import pytest
from scipy import integrate

from approxlab.errors import ApproxlabError
from approxlab.render import (
    Cubemap,
    EnvMap,
    MipChain,
    cube_texel_directions,
    cube_texel_solid_angles,
    direction_to_face,
    equirect_texel_directions,
    face_to_direction,
)


def _unit(n, seed):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _smooth(w):
    """A smooth radiance with l <= 2 content and distinct channels."""
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    return np.stack([1 + 0.5 * x, 1 + 0.3 * y * y + 0.2 * z, 1 + 0.4 * x * z], -1)


def test_gl_face_table():
    # Hand-applied OpenGL table: face, then s = (sc/|ma| + 1)/2, t = (tc/|ma| + 1)/2.
    cases = [
        ([2, 0.5, -1], 0, (1 + 1 / 2) / 2, (-0.25 + 1) / 2),  # +X: sc = -z, tc = -y
        ([-2, 0.5, -1], 1, (-0.5 + 1) / 2, (-0.25 + 1) / 2),  # -X: sc = +z, tc = -y
        ([0.5, 2, -1], 2, (0.25 + 1) / 2, (-0.5 + 1) / 2),  # +Y: sc = +x, tc = +z
        ([0.5, -2, -1], 3, (0.25 + 1) / 2, (0.5 + 1) / 2),  # -Y: sc = +x, tc = -z
        ([0.5, -1, 2], 4, (0.25 + 1) / 2, (0.5 + 1) / 2),  # +Z: sc = +x, tc = -y
        ([0.5, -1, -2], 5, (-0.25 + 1) / 2, (0.5 + 1) / 2),  # -Z: sc = -x, tc = -y
    ]
    for d, face, s, t in cases:
        f, ss, tt = direction_to_face(np.array(d, float))
        assert (int(f), float(ss), float(tt)) == pytest.approx((face, s, t))


def test_face_round_trip_and_texel_centres():
    d = _unit(3000, 0)
    f, s, t = direction_to_face(d)
    np.testing.assert_allclose(face_to_direction(f, s, t), d, atol=1e-14)
    c = cube_texel_directions(4)
    f, s, t = direction_to_face(c)
    np.testing.assert_array_equal(f, np.arange(6)[:, None, None] + np.zeros((4, 4), int))
    np.testing.assert_allclose(s, ((np.arange(4) + 0.5) / 4)[None, None, :] + 0 * s)
    np.testing.assert_allclose(t, ((np.arange(4) + 0.5) / 4)[None, :, None] + 0 * t)


def test_texel_solid_angles_closed_form():
    for n in (1, 3, 32):
        assert 6 * cube_texel_solid_angles(n).sum() == pytest.approx(4 * np.pi, rel=1e-12)
    # One texel against quadrature of the face Jacobian (1 + x^2 + y^2)^(-3/2).
    n, i, j = 5, 1, 3
    y0, x0 = 2 * i / n - 1, 2 * j / n - 1
    q, _ = integrate.dblquad(
        lambda y, x: (1 + x * x + y * y) ** -1.5, x0, x0 + 2 / n, y0, y0 + 2 / n, epsabs=1e-13
    )
    assert cube_texel_solid_angles(n)[i, j] == pytest.approx(q, rel=1e-10)


def test_equirect_cubemap_round_trip():
    h = 128
    env = EnvMap(_smooth(equirect_texel_directions(h)))
    cube = Cubemap.from_equirect(env, 64)
    d = _unit(4000, 1)
    # Bilinear error of a function with |f''| <= ~1 over texels of <= 2/64 rad: h^2 f''/8 ~ 1e-4
    # per resampling; the supersampled averages add a comparable blur.
    np.testing.assert_allclose(cube.lookup(d), _smooth(d), atol=2e-3)
    back = cube.to_equirect(h)
    np.testing.assert_allclose(back.pixels, env.pixels, atol=3e-3)
    np.testing.assert_allclose(cube.integral(), env.integral(), rtol=1e-4)


def test_lookup_is_seamless_at_edges_and_corners():
    cube = Cubemap.from_equirect(EnvMap(_smooth(equirect_texel_directions(64))), 8)
    # Directions straddling every edge and corner: both sides agree to first order in eps.
    eps = 1e-6
    pts = []
    for a in (-1, 1):
        for b in (-1, 1):
            pts += [[a, b, 0.3], [a, 0.3, b], [0.3, a, b], [a, b, b * 0.999]]
    pts = np.array(pts, float)
    for axis in range(3):
        off = np.zeros(3)
        off[axis] = eps
        np.testing.assert_allclose(cube.lookup(pts + off), cube.lookup(pts - off), atol=1e-4)
    # and close to the function itself (coarse faces of 8: texels of 0.25 rad)
    d = _unit(2000, 2)
    np.testing.assert_allclose(cube.lookup(d), _smooth(d), atol=0.05)


def test_constant_and_exact_texel_values():
    faces = np.random.default_rng(3).random((6, 4, 4, 3))
    cube = Cubemap(faces)
    np.testing.assert_allclose(cube.lookup(cube.texel_directions()), faces, rtol=1e-6)
    const = Cubemap(np.ones((6, 1, 1, 3)))
    np.testing.assert_allclose(const.lookup(_unit(100, 4)), 1.0, rtol=1e-6)


def test_mip_chain_lookup_is_linear_in_lod():
    rng = np.random.default_rng(5)
    levels = [Cubemap(rng.random((6, n, n, 3))) for n in (8, 4, 2, 1)]
    chain = MipChain(levels)
    d = _unit(50, 6)
    for m, c in enumerate(levels):
        np.testing.assert_allclose(chain.lookup(d, float(m)), c.lookup(d))
    mid = chain.lookup(d, 1.25)
    np.testing.assert_allclose(mid, 0.75 * levels[1].lookup(d) + 0.25 * levels[2].lookup(d))
    np.testing.assert_allclose(chain.lookup(d, -3.0), levels[0].lookup(d))
    np.testing.assert_allclose(chain.lookup(d, 9.0), levels[3].lookup(d))
    lods = np.linspace(0, 3, 50)
    per = chain.lookup(d, lods)
    for k in (0, 17, 49):
        np.testing.assert_allclose(per[k], chain.lookup(d[k : k + 1], lods[k])[0])


def test_bad_input_messages():
    with pytest.raises(ApproxlabError) as e:
        Cubemap(np.zeros((6, 4, 5, 3)))
    assert str(e.value) == (
        "The 'faces' parameter of Cubemap must be an array of shape (6, N, N, 3); "
        "got shape (6, 4, 5, 3)."
    )
    with pytest.raises(ApproxlabError) as e:
        MipChain([Cubemap(np.zeros((6, 4, 4, 3))), Cubemap(np.zeros((6, 1, 1, 3)))])
    assert str(e.value) == (
        "The 'levels' parameter of MipChain must halve in size from level to level down to "
        "at least 1; got sizes [4, 1]."
    )
    with pytest.raises(ApproxlabError, match=r"The 'size' parameter of Cubemap\.from_equirect"):
        Cubemap.from_equirect(EnvMap.constant(1.0), 0)
