"""Image metrics: identities, closed-form cases, and the view-angle bands of the sphere scene."""

from __future__ import annotations

import numpy as np
import pytest

from approxlab.errors import ApproxlabError
from approxlab.render import metrics as M
from approxlab.render.scenes import sphere_scene
from approxlab.render.tonemap import to_ldr


@pytest.fixture(scope="module")
def images() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    ref = rng.gamma(2.0, 0.4, size=(40, 48, 3))
    test = ref * rng.uniform(0.8, 1.25, size=ref.shape)
    return ref, test


def test_identical_images_are_perfect(images):
    ref, _ = images
    assert M.flip(ref, ref.copy(), mode="hdr") == 0.0
    ldr = to_ldr(ref)
    assert M.flip(ldr, ldr.copy(), mode="ldr") == 0.0
    assert M.psnr(ldr, ldr.copy()) == np.inf
    assert M.ssim(ldr, ldr.copy()) == pytest.approx(1.0, abs=1e-12)
    assert M.rel_mse(ref, ref.copy()) == 0.0


def test_rel_mse_closed_form():
    # r = c everywhere, t = c (1 + k): (k c)^2 / (c^2 + eps) exactly.
    c, k = 0.3, 0.1
    ref = np.full((8, 8, 3), c)
    assert M.rel_mse(ref, ref * (1 + k)) == pytest.approx((k * c) ** 2 / (c * c + 1e-2), rel=1e-12)


def test_psnr_closed_form():
    # A uniform error d gives MSE d^2, PSNR = -20 log10 d (peak 1); masked pixels only count.
    ref = np.full((8, 8, 3), 0.5)
    test = ref + 0.01
    mask = np.zeros((8, 8), bool)
    mask[:4] = True
    test[~mask] = 0.0  # ignored by the mask
    assert M.psnr(ref, test, mask=mask) == pytest.approx(40.0, abs=1e-9)
    assert M.psnr(ref, ref * 0.5, peak=0.5) == pytest.approx(20 * np.log10(0.5 / 0.25), abs=1e-9)


def test_ssim_closed_form_for_constant_images():
    # Constant images have zero local variance, so SSIM = (2ab + C1) / (a^2 + b^2 + C1).
    a, b, c1 = 0.6, 0.4, (0.01) ** 2
    value = M.ssim(np.full((16, 16, 3), a), np.full((16, 16, 3), b))
    assert value == pytest.approx((2 * a * b + c1) / (a * a + b * b + c1), rel=1e-10)


def test_ssim_structure_term():
    # Zero-mean-preserving contrast inversion about the local mean: t = 2 m - r with r a fine
    # checkerboard around m gives s_xy = -s_x^2, so SSIM ~ (-2 s^2 + C2) / (2 s^2 + C2) < 0.
    m, amp = 0.5, 0.2
    checker = (np.indices((32, 32)).sum(0) % 2 * 2 - 1)[..., None] * np.ones(3)
    ref = m + amp * checker
    value = M.ssim(ref, 2 * m - ref)
    assert value < -0.9


def test_flip_grows_with_the_error(images):
    ref, _ = images
    small = M.flip(ref, ref * 1.02)
    large = M.flip(ref, ref * 1.5)
    assert 0.0 < small < large < 1.0


def test_band_masks_partition_the_sphere():
    scene = sphere_scene(256, 0.5)
    masks = M.band_masks(scene.theta_v_deg, scene.mask)
    stacked = np.stack([masks[b] for b in ("normal", "mid", "grazing")]).astype(int)
    assert np.array_equal(stacked.sum(0), scene.mask.astype(int))  # each pixel exactly once
    assert np.array_equal(masks["all"], scene.mask)
    # Orthographic sphere: the disk fraction with theta_v < t is sin^2 t; 256^2 pixels resolve it
    # to about (perimeter / area) / N ~ 1e-2 of a band's share.
    area = scene.mask.sum()
    expected = {
        "normal": np.sin(np.radians(45)) ** 2,
        "mid": np.sin(np.radians(70)) ** 2 - np.sin(np.radians(45)) ** 2,
        "grazing": 1 - np.sin(np.radians(70)) ** 2,
    }
    for band, share in expected.items():
        assert masks[band].sum() / area == pytest.approx(share, rel=0.02)


def test_image_metrics_records():
    scene = sphere_scene(48, 0.4)
    rng = np.random.default_rng(0)
    ref = rng.uniform(0.1, 2.0, (48, 48, 3)) * scene.mask[..., None]
    recs = M.image_metrics(ref, ref.copy(), scene, "split-sum", metrics=M.METRICS)
    assert len(recs) == 4 * len(M.METRICS)
    assert {r["band"] for r in recs} == {"all", "normal", "mid", "grazing"}
    for r in recs:
        assert set(r) == {"scene", "roughness", "method", "band", "metric", "value"}
        assert (r["scene"], r["roughness"], r["method"]) == ("sphere", 0.4, "split-sum")
        perfect = {"flip": 0.0, "flip-ldr": 0.0, "rel-mse": 0.0, "psnr": np.inf, "ssim": 1.0}
        assert r["value"] == pytest.approx(perfect[r["metric"]], abs=1e-12)
    # A band's rel-MSE is the mean over that band's pixels only.
    test = ref.copy()
    grazing = M.band_masks(scene.theta_v_deg, scene.mask)["grazing"]
    test[grazing] *= 1.1
    recs = M.image_metrics(ref, test, scene, "x", metrics=("rel-mse",))
    by_band = {r["band"]: r["value"] for r in recs}
    assert by_band["normal"] == 0.0 and by_band["mid"] == 0.0
    expected = np.mean((0.1 * ref[grazing]) ** 2 / (ref[grazing] ** 2 + 1e-2))
    assert by_band["grazing"] == pytest.approx(expected, rel=1e-12)


def test_bad_input_is_rejected(images):
    ref, test = images
    with pytest.raises(ApproxlabError, match="shape"):
        M.rel_mse(ref, test[:-1])
    with pytest.raises(ApproxlabError, match="mode"):
        M.flip(ref, test, mode="sdr")
    with pytest.raises(ApproxlabError, match="LDR"):
        M.flip(ref, test, mode="ldr")  # HDR values outside [0, 1]
    with pytest.raises(ApproxlabError, match="metrics"):
        M.image_metrics(ref, test, sphere_scene(40, 0.5), "m", metrics=("mse",))
    with pytest.raises(ApproxlabError, match="mask"):
        M.psnr(ref, test, mask=np.ones((3, 3), bool))
