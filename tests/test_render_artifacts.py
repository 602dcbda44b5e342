"""Radial-artifact measure: Parseval closed forms, streaks against smooth errors, invariances."""

from __future__ import annotations

import numpy as np
import pytest

from approxlab.errors import ApproxlabError
from approxlab.render.artifacts import (
    angular_power,
    highlight_centre,
    polar_samples,
    radial_artifacts,
)

N = 96
CENTRE = (47.3, 48.6)  # off the pixel grid on purpose


def _polar_grid(centre=CENTRE, n=N):
    rows, cols = np.mgrid[0:n, 0:n].astype(float)
    dy, dx = centre[0] - rows, cols - centre[1]  # +y is up (decreasing rows), as polar_samples
    return np.hypot(dx, dy), np.arctan2(dy, dx)


def _grey(y):
    return np.repeat(np.asarray(y, float)[..., None], 3, axis=-1)


def test_angular_power_is_parseval_normalized():
    rng = np.random.default_rng(1)
    for n in (16, 17):  # even n has an unpaired Nyquist term, odd n none
        s = rng.normal(size=(5, n))
        np.testing.assert_allclose(angular_power(s).sum(axis=1), np.mean(s * s, axis=1), rtol=1e-12)
    phi = 2 * np.pi * np.arange(64) / 64
    p = angular_power(3.0 * np.cos(5 * phi)[None])[0]
    assert p[5] == pytest.approx(4.5) and np.delete(p, 5).max() < 1e-24  # a^2 / 2 at m = 5


def test_polar_samples_follow_the_documented_angle_convention():
    rows, cols = np.mgrid[0:N, 0:N].astype(float)
    plane = cols - 2.0 * rows  # linear, so bilinear interpolation is exact
    rho, s = polar_samples(plane, CENTRE, 20.0, n_radii=4, n_angles=8)
    phi = 2 * np.pi * np.arange(8) / 8
    expected = (CENTRE[1] + rho[:, None] * np.cos(phi)) - 2.0 * (
        CENTRE[0] - rho[:, None] * np.sin(phi)
    )
    np.testing.assert_allclose(s, expected, atol=1e-9)
    np.testing.assert_allclose(rho, (np.arange(4) + 0.5) * 5.0)


@pytest.mark.parametrize("k", [3, 12, 16])
def test_energy_of_a_pure_angular_mode_is_its_closed_form(k):
    """Reference Y = 1, test = 1 + a w(rho) cos(k phi), w a smooth radial window (0 below 28 px,
    1 above 44): every ring holds the single mode k, so energy = (a^2 / 2) sum_j rho_j w_j^2 /
    sum_j rho_j when k > cutoff = 8 (else 0) and fraction = 1 (else 0). Tolerance 3 %: bilinear
    sampling keeps (2 + cos omega) / 3 ~ 1 - omega^2 / 6 of a sinusoid's power per axis, with
    omega = k / rho radians per pixel: 3.3 % at the window's inner edge for k = 16, less outside."""
    n, centre, radius, a = 192, (95.3, 96.6), 88.0, 0.2
    rho, phi = _polar_grid(centre, n)

    def window(r):
        t = np.clip((r - 28.0) / 16.0, 0.0, 1.0)
        return t * t * (3.0 - 2.0 * t)

    ref = _grey(np.ones((n, n)))
    test = _grey(1.0 + a * window(rho) * np.cos(k * phi))
    got = radial_artifacts(ref, test, centre=centre, radius=radius, cutoff=8, sigma=0.0)
    rings = (np.arange(48) + 0.5) * radius / 48
    expected = a * a / 2 * np.sum(rings * window(rings) ** 2) / np.sum(rings)
    if k > 8:
        assert got.energy == pytest.approx(expected, rel=0.03)
        assert got.fraction == pytest.approx(1.0, abs=1e-4)
    else:
        assert got.energy < 1e-5 * expected and got.fraction < 1e-5


def _highlight(radius_px=6.0):
    rho, _ = _polar_grid()
    return _grey(np.exp(-0.5 * (rho / radius_px) ** 2) + 0.05)


def test_streaks_score_far_above_a_smooth_error_of_equal_energy():
    """Twelve thin radial streaks (the lobes reading the source apart) against an elongated,
    brighter smooth halo (a lobe a bit too wide): scaled to the same squared error, the
    streaks' high-frequency energy is over 100x the halo's (about half of the streaks' energy
    is their angular mean, m = 0; the halo's spectrum falls off like a Gaussian's in m)."""
    rho, phi = _polar_grid()
    ref = _highlight()
    streaks = np.exp(-0.5 * (np.angle(np.exp(12j * phi)) / 0.17) ** 2) * np.exp(-rho / 15.0)
    halo = np.exp(-0.5 * ((rho * np.cos(phi)) ** 2 / 10.0**2 + (rho * np.sin(phi)) ** 2 / 5.0**2))
    halo *= np.sqrt(np.sum(streaks**2) / np.sum(halo**2))  # equal total squared error
    a_streak = radial_artifacts(ref, ref + _grey(0.3 * streaks), centre=CENTRE, radius=40.0)
    a_halo = radial_artifacts(ref, ref + _grey(0.3 * halo), centre=CENTRE, radius=40.0)
    assert a_streak.fraction > 0.4 and a_halo.fraction < 1e-3
    assert a_streak.energy > 100 * a_halo.energy


def test_the_measure_is_rotation_invariant_and_quadratic_in_the_error():
    rho, phi = _polar_grid()
    ref = _highlight()
    values = []
    for turn in (0.0, 0.37, 1.9):
        streaks = np.exp(-0.5 * (np.angle(np.exp(6j * (phi - turn))) / 0.2) ** 2) * (rho < 30)
        values.append(radial_artifacts(ref, ref + _grey(0.1 * streaks), centre=CENTRE).energy)
    # 2 %: the pixel grid is not rotation invariant; the sigma = 1 blur and bilinear sampling
    # keep the grid's imprint on a streak of angular width 0.2 rad to about a percent
    np.testing.assert_allclose(values, values[0], rtol=0.02)
    twice = radial_artifacts(ref, ref + _grey(0.2 * streaks), centre=CENTRE).energy
    assert twice == pytest.approx(4 * values[-1], rel=1e-9)  # linear blur + resampling


def test_identical_images_score_zero_and_noise_is_damped_by_the_blur():
    ref = _highlight()
    assert radial_artifacts(ref, ref, centre=CENTRE).energy == 0.0
    noisy = ref + _grey(np.random.default_rng(0).normal(0, 0.01, (N, N)))
    raw = radial_artifacts(ref, noisy, centre=CENTRE, sigma=0.0).energy
    blurred = radial_artifacts(ref, noisy, centre=CENTRE, sigma=1.0).energy
    # a sigma = 1 Gaussian passes 1 / (4 pi sigma^2) = 8 % of white noise power
    assert blurred < 0.15 * raw


def test_highlight_centre_finds_a_blob_off_the_grid_and_respects_the_mask():
    rho, _ = _polar_grid()
    image = _grey(np.exp(-0.5 * (rho / 3.0) ** 2))
    r, c = highlight_centre(image)
    assert abs(r - CENTRE[0]) < 0.15 and abs(c - CENTRE[1]) < 0.15  # parabola on a Gaussian
    far = image.copy()
    far[5, 5] = 100.0  # a brighter spot outside the mask is ignored
    mask = np.ones((N, N), bool)
    mask[:20, :20] = False
    assert highlight_centre(far, mask) == pytest.approx((r, c), abs=1e-9)


def test_a_default_centre_is_the_reference_highlight():
    ref = _highlight()
    a = radial_artifacts(ref, ref * 1.1)
    assert a.centre == pytest.approx(CENTRE, abs=0.2) and a.radius == N / 4


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"cutoff": 128}, "'cutoff' parameter of radial_artifacts must be below n_angles / 2"),
        ({"cutoff": -1}, "'cutoff' parameter of radial_artifacts must be an integer >= 0"),
        ({"radius": 0.0}, "'radius' parameter of polar_samples must be in (0, inf)"),
        ({"mask": np.zeros((N, N), bool)}, "selects no pixel"),
        ({"mask": np.ones((3, 3), bool)}, "must have shape (96, 96)"),
    ],
)
def test_bad_arguments_raise(kwargs, message):
    ref = _highlight()
    with pytest.raises(ApproxlabError) as info:
        radial_artifacts(ref, ref, **kwargs)
    assert message in str(info.value)


def test_mismatched_images_raise():
    with pytest.raises(ApproxlabError, match="must have the reference's shape"):
        radial_artifacts(_highlight(), np.ones((4, 4, 3)))
