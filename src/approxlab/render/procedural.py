"""A deterministic procedural environment: sky gradient, a small bright sun, emissive strips.

It needs no files and makes the elongated highlights of rough surfaces at grazing views obvious
(the sun and the thin vertical strips). Angles use the equirect convention of envmap.py:
azimuth phi = 0 looks along -z, phi = 90 degrees along +x; elevation is the angle above the
horizon (y = sin elevation).

Every texel is the mean over ``supersample``^2 sub-samples weighted by their solid angle
(sin theta), so the sun disc and the strips have anti-aliased edges and the map's integral of
the sun is its radiance times its solid angle 2 pi (1 - cos r) up to the coverage error of the
sub-sampling (tests/test_render_envmap.py checks it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import check_positive_int, check_range
from .envmap import EnvMap, equirect_to_direction

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class Strip:
    """A vertical emissive strip: |angle to the vertical half-plane at ``azimuth``| <= half_width
    (radians), elevation in [elevation_low, elevation_high] (radians), constant ``radiance``."""

    azimuth: float
    half_width: float
    elevation_low: float
    elevation_high: float
    radiance: RGB


def _deg(x: float) -> float:
    return float(np.deg2rad(x))


@dataclass(frozen=True)
class SkyParams:
    """Parameters of :func:`procedural_sky` (radiance in linear RGB, angles in radians).

    Sky above the horizon: horizon + (zenith - horizon) sqrt(y); ground below it:
    horizon + (ground - horizon) sqrt(-y) (continuous at the horizon, y = sin elevation).
    """

    zenith: RGB = (0.15, 0.3, 0.8)
    horizon: RGB = (0.9, 0.9, 1.0)
    ground: RGB = (0.18, 0.16, 0.14)
    sun_azimuth: float = _deg(30.0)
    sun_elevation: float = _deg(25.0)
    sun_angular_radius: float = _deg(1.5)
    sun_radiance: RGB = (3000.0, 2800.0, 2500.0)
    strips: tuple[Strip, ...] = field(
        default_factory=lambda: tuple(
            Strip(_deg(a), _deg(1.5), _deg(5.0), _deg(60.0), (40.0, 40.0, 40.0))
            for a in (135.0, 180.0, 225.0)
        )
    )

    @property
    def sun_direction(self) -> np.ndarray:
        """World direction (3,) of the sun's centre."""
        return _direction(self.sun_azimuth, self.sun_elevation)

    @property
    def sun_solid_angle(self) -> float:
        """2 pi (1 - cos r) of the disc of angular radius r."""
        return float(2.0 * np.pi * (1.0 - np.cos(self.sun_angular_radius)))


def _direction(azimuth: float, elevation: float) -> np.ndarray:
    ce = np.cos(elevation)
    return np.array([ce * np.sin(azimuth), np.sin(elevation), -ce * np.cos(azimuth)])


def _radiance(d: np.ndarray, p: SkyParams, sun: bool) -> np.ndarray:
    y = d[..., 1:2]
    zen, hor, gnd = (np.asarray(c, np.float64) for c in (p.zenith, p.horizon, p.ground))
    out = np.where(
        y >= 0.0,
        hor + (zen - hor) * np.sqrt(np.maximum(y, 0.0)),
        hor + (gnd - hor) * np.sqrt(np.maximum(-y, 0.0)),
    )
    for s in p.strips:
        front = np.array([np.sin(s.azimuth), 0.0, -np.cos(s.azimuth)])
        side = np.array([np.cos(s.azimuth), 0.0, np.sin(s.azimuth)])  # normal of the plane
        elev = np.arcsin(np.clip(d[..., 1], -1.0, 1.0))
        inside = (
            (d @ front > 0.0)
            & (np.abs(d @ side) <= np.sin(s.half_width))
            & (elev >= s.elevation_low)
            & (elev <= s.elevation_high)
        )
        out = np.where(inside[..., None], np.asarray(s.radiance, np.float64), out)
    if sun:
        disc = d @ p.sun_direction >= np.cos(p.sun_angular_radius)
        out = np.where(disc[..., None], np.asarray(p.sun_radiance, np.float64), out)
    return out


def procedural_sky(
    height: int = 256,
    params: SkyParams | None = None,
    *,
    supersample: int = 8,
    sun: bool = True,
) -> EnvMap:
    """The procedural environment as an H x 2H equirect map (``sun=False`` leaves it out)."""
    height = check_positive_int("height", height, owner="procedural_sky")
    supersample = check_positive_int("supersample", supersample, owner="procedural_sky")
    p = SkyParams() if params is None else params
    check_range(
        "sun_angular_radius", p.sun_angular_radius, 0.0, np.pi / 2, owner="SkyParams", low_open=True
    )
    ss, w = supersample, 2 * height
    off = (np.arange(ss) + 0.5) / ss
    u = ((np.arange(w)[:, None] + off) / w).ravel()
    pixels = np.empty((height, w, 3))
    for i in range(height):  # one texel row at a time keeps memory at W ss^2 sub-samples
        v = (i + off) / height
        d = equirect_to_direction(u[None, :], v[:, None])
        wt = np.sin(np.pi * v)[:, None, None]
        vals = (_radiance(d, p, sun) * wt).reshape(ss, w, ss, 3).sum(axis=(0, 2))
        pixels[i] = vals / (wt.sum() * ss)
    return EnvMap(pixels, name="procedural")
