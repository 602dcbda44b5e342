"""Scenes (geometry and shading frames) and the tone-mapped outputs they are saved as."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import OpenEXR
import pytest
from PIL import Image

from approxlab.errors import ApproxlabError
from approxlab.references.ggx import ALPHA_MIN
from approxlab.render.scenes import plane_scene, sphere_scene
from approxlab.render.tonemap import save_render, srgb_encode, to_ldr, tonemap, write_png


def _check_frames(scene):
    m = scene.mask
    R = scene.frame[m]
    # Rotations: orthonormal rows, determinant +1.
    assert np.allclose(np.einsum("pij,pkj->pik", R, R), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0, atol=1e-12)
    # n -> +z, v -> (sin theta_v, 0, cos theta_v) with sin >= 0.
    assert np.allclose(np.einsum("pij,pj->pi", R, scene.normal[m]), [0, 0, 1], atol=1e-12)
    v_local = np.einsum("pij,pj->pi", R, scene.view[m])
    assert np.allclose(v_local, scene.view_local[m], atol=1e-12)
    assert np.all(v_local[:, 0] >= 0) and np.allclose(v_local[:, 1], 0, atol=1e-12)
    assert np.allclose(scene.mu[m], np.cos(np.radians(scene.theta_v_deg[m])), atol=1e-12)


@pytest.mark.parametrize("camera", [(0, 0, 1), (1, 0.3, -0.5)])
def test_sphere_geometry(camera):
    n = 64
    scene = sphere_scene(n, 0.5, camera=camera)
    _check_frames(scene)
    back = np.asarray(camera, float) / np.linalg.norm(camera)
    m = scene.mask
    assert np.allclose(scene.normal[m], scene.position[m])  # unit sphere at the origin
    assert np.allclose(scene.view[m], back)
    assert np.allclose(scene.mu[m], scene.normal[m] @ back)
    # The mask is the inscribed disk: pi/4 of the square, up to the boundary pixels (~ 4/n).
    assert m.mean() == pytest.approx(np.pi / 4, rel=4 / n)
    assert scene.theta_v_deg[m].min() < 3 and scene.theta_v_deg[m].max() > 80
    # Orthographic image: the normal's component along the camera's right grows to the right.
    right = np.cross(-back, [0, 1, 0])
    row = scene.normal[n // 2] @ right
    assert np.all(np.diff(row[m[n // 2]]) > 0)


def test_default_sphere_orientation():
    # Looking along -z with +y up: the top of the image faces +y, the right +x.
    scene = sphere_scene(33, 0.2)
    assert np.allclose(scene.normal[16, 16], [0, 0, 1])
    assert scene.normal[1, 16, 1] > 0.9 and scene.normal[16, 31, 0] > 0.9
    assert np.allclose(scene.reflection[16, 16], [0, 0, 1])


def test_plane_geometry():
    h = 1.5
    scene = plane_scene(64, 40, 0.4, camera_height=h, pitch_deg=-10, fov_deg=40)
    _check_frames(scene)
    m = scene.mask
    assert np.allclose(scene.normal[m], [0, 1, 0])
    assert np.allclose(scene.position[m][:, 1], 0)
    # The view points back at the camera: position + distance * view = camera.
    cam = np.array([0, h, 0])
    dist = np.linalg.norm(cam - scene.position[m], axis=1)
    assert np.allclose(scene.position[m] + dist[:, None] * scene.view[m], cam)
    assert np.allclose(scene.mu[m], h / dist)
    # Rows above the image centre are at more grazing angles than rows below: theta_v falls
    # monotonically down each column, and most of the image is in the grazing band.
    col = scene.theta_v_deg[:, 32][m[:, 32]]
    assert np.all(np.diff(col) < 0)
    assert np.mean(scene.theta_v_deg[m] > 70) > 0.5


def test_material():
    scene = sphere_scene(8, 0.0)
    assert scene.alpha == ALPHA_MIN
    other = scene.with_material(0.5, f0=0.04)
    assert other.alpha == 0.25 and other.f0 == (0.04, 0.04, 0.04)
    assert other.mask is scene.mask


def test_bad_input():
    with pytest.raises(ApproxlabError, match="roughness"):
        sphere_scene(8, 1.5)
    with pytest.raises(ApproxlabError, match="size"):
        sphere_scene(0, 0.5)
    with pytest.raises(ApproxlabError, match="vertical"):
        sphere_scene(8, 0.5, camera=(0, 1, 0))
    with pytest.raises(ApproxlabError, match="f0"):
        plane_scene(8, 8, 0.5, f0=2.0)
    with pytest.raises(ApproxlabError, match="pitch_deg"):
        plane_scene(8, 8, 0.5, pitch_deg=95)


def test_tonemap_operators():
    x = np.array([0.0, 0.18, 1.0, 10.0])
    img = np.repeat(x[None, :, None], 3, axis=2)
    aces = x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14)
    assert np.allclose(tonemap(img, operator="aces")[0, :, 0], np.clip(aces, 0, 1))
    assert np.allclose(tonemap(img, operator="reinhard", exposure=1)[0, :, 1], 2 * x / (1 + 2 * x))
    assert np.allclose(tonemap(img, operator="clamp")[0, :, 2], np.clip(x, 0, 1))
    # sRGB: the two pieces meet at 0.0031308 -> 0.04045; 1 -> 1; 0.5 -> 0.7354.
    assert np.allclose(srgb_encode([0.0031308, 0.5, 1.0]), [0.04045, 0.735357, 1.0], atol=1e-5)
    with pytest.raises(ApproxlabError, match="operator"):
        tonemap(img, operator="filmic")


def test_png_and_exr_outputs(tmp_path):
    rng = np.random.default_rng(1)
    img = rng.gamma(1.0, 1.0, (12, 20, 3))
    png = write_png(tmp_path / "a.png", img, operator="reinhard", exposure=-1)
    back = mpimg.imread(png)[..., :3]
    assert back.shape == (12, 20, 3)
    assert np.allclose(back, to_ldr(img, operator="reinhard", exposure=-1), atol=0.5 / 255 + 1e-6)
    assert Image.open(png).text["Description"] == "tonemap=reinhard exposure=-1 transfer=srgb"
    exr, png2 = save_render(tmp_path / "render", img)
    assert exr.name == "render.exr" and png2.name == "render.png"
    with OpenEXR.File(str(exr)) as f:
        rgb = np.asarray(f.channels()["RGB"].pixels)
    assert np.array_equal(rgb, img.astype(np.float32))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png", "render.exr", "render.png"]
