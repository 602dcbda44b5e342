"""Software shaders of the fitted lobe models: LUT lookup, then taps from the Gaussian chain.

A fitted table is a Dataset over (roughness, cos_theta) holding the model's parameters (the
FitTable layout of fitting/table.py; for the equal-energy combined variant also ``albedo``, the
GGX directional albedo E(mu, alpha) its amplitude is solved from). Per pixel the shader

1. reads the parameters at (roughness, mu) with bilinear filtering exactly as a GPU filters the
   uploaded LUT: texel coordinate x = axis.to_index(value) per axis (texel centres at integer x,
   the axis mapping's inverse), weights frac(x), CLAMP_TO_EDGE (x clamped to [0, N - 1]);
2. turns them into K SG lobes (axis in the shading frame, sharpness, amplitude) with the model's
   own rules, applied to the *interpolated* parameters (so the artifact-free variant's spread
   stays <= one lobe width and the equal-energy variant's integral equals the interpolated E at
   every pixel, not only at texel centres);
3. sums the taps (render/taps.py): lobe k contributes a_k 4 pi e(2 lambda_k) Lp(axis_k, lambda_k),
   Lp the Gaussian chain read trilinearly at level log_4(lambda_0 / lambda_k).

With a constant environment of 1 every tap reads exactly 1 (the chain's levels are normalized
sums), so the image is the model's sphere integral per pixel: the white-furnace test.

The single-ASG model (the talk's idea 1) has no isotropic chain to read; :func:`shade_asg_ideal`
gives it the *ideal* anisotropic convolution, the direct sum over the equirect texels
sum_s L(s) G(s) dOmega(s), which is what hardware anisotropic filtering would have to match.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import xarray as xr
from numba import njit, prange
from scipy.ndimage import map_coordinates

from ..domain import Domain
from ..errors import ApproxlabError
from ..models.asg import AnisotropicSphericalGaussian
from ..models.combined import CombinedMultiLobe
from ..models.hybrid import HybridLobes
from ..models.multilobe import IndependentMultiLobe
from ..models.sg import SphericalGaussian
from .envmap import EnvMap, check_envmap
from .prefilter import GaussianChain
from .scenes import Scene
from .taps import Tap, sg_lobe_weight

AXES = ("roughness", "cos_theta")
LOBE_MODELS = (CombinedMultiLobe, IndependentMultiLobe, SphericalGaussian)


@dataclass(frozen=True, eq=False)
class LobeTable:
    """A model plus its fitted parameters over (roughness, cos_theta), read as a GPU would."""

    model: Any
    table: xr.Dataset = field(repr=False)

    def __post_init__(self) -> None:
        self._check_model()
        self._check_variables()

    def _check_model(self) -> None:
        if not isinstance(self.model, (*LOBE_MODELS, AnisotropicSphericalGaussian)):
            raise ApproxlabError(
                "The 'model' parameter of LobeTable must be a CombinedMultiLobe, "
                "IndependentMultiLobe, SphericalGaussian or AnisotropicSphericalGaussian; got "
                f"{type(self.model).__name__}."
            )

    def _check_variables(self) -> None:
        model = self.model
        missing = [n for n in self.variables if n not in self.table.data_vars]
        if missing:
            raise ApproxlabError(
                f"The table for {model!r} lacks the variable(s) {missing}; it has "
                f"{sorted(map(str, self.table.data_vars))}."
            )
        for name in self.variables:
            dims = tuple(map(str, self.table[name].dims))
            if dims != AXES:
                raise ApproxlabError(
                    f"The table variable {name!r} must have dims {list(AXES)}; got {list(dims)}."
                )
            if not np.all(np.isfinite(self.table[name].values)):
                raise ApproxlabError(f"The table variable {name!r} holds non-finite values.")

    @property
    def equal_energy(self) -> bool:
        return getattr(self.model, "amplitude", None) == "equal-energy"

    @property
    def variables(self) -> tuple[str, ...]:
        """What the LUT holds: the parameters, plus ``albedo`` for the equal-energy variant."""
        names = tuple(self.model.param_names)
        return (*names, "albedo") if self.equal_energy else names

    @property
    def domain(self) -> Domain:
        return Domain.from_dataset(self.table[list(self.variables)])

    def texel_coordinates(self, roughness: Any, mu: Any) -> np.ndarray:
        """Fractional texel coordinates (2, ...) = (to_index(roughness), to_index(mu))."""
        dom = self.domain
        r, m = np.broadcast_arrays(np.asarray(roughness, float), np.asarray(mu, float))
        return np.stack([dom["roughness"].to_index(r), dom["cos_theta"].to_index(m)])

    def lookup(self, roughness: Any, mu: Any) -> np.ndarray:
        """The LUT's variables at (roughness, mu), (..., V) in :attr:`variables` order.

        Bilinear with clamp-to-edge, i.e. GL_LINEAR + CLAMP_TO_EDGE of the texture written by
        export/luts.py (map_coordinates order 1 with mode 'nearest' clamps the same way).
        """
        index = self.texel_coordinates(roughness, mu)
        flat = index.reshape(2, -1)
        values = [
            map_coordinates(self.table[v].values, flat, order=1, mode="nearest")
            for v in self.variables
        ]
        return np.stack(values, -1).reshape((*index.shape[1:], len(values)))


def model_lobes(model: Any, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-pixel SG lobes of a lobe model from LUT values (N, V) (:attr:`LobeTable.variables`).

    Returns local axes (N, K, 3), sharpness (N, K), amplitudes (N, K): the model's ``lobes``
    rules vectorized over pixels (tests/test_render_lobe_shaders.py checks them against
    ``model.lobes`` cell by cell).
    """
    values = np.atleast_2d(np.asarray(values, np.float64))
    if isinstance(model, CombinedMultiLobe):
        col = {n: values[:, i] for i, n in enumerate(model.param_names)}
        lam = col["sharpness"]
        if model.count == 1:
            spread = np.zeros_like(lam)
        elif model.artifact_free:
            spread = col["spread_fraction"] / np.sqrt(lam)
        else:
            spread = col["spread"]
        beta = col["base"][:, None] + model.offsets[None, :] * spread[:, None]
        if model.count >= 3:
            w = np.exp(-(model.offsets[None, :] ** 2) / (2.0 * col["width"][:, None] ** 2))
        else:
            w = np.ones((values.shape[0], model.count))
        if model.amplitude == "free":
            scale = col["peak"]
        else:  # A = E / (4 pi e(2 lambda) sum_k w_k): the integral equals the albedo E
            scale = values[:, -1] / (sg_lobe_weight(1.0, lam) * w.sum(axis=1))
        zeros = np.zeros_like(beta)
        axes = np.stack([-np.sin(beta), zeros, np.cos(beta)], -1)
        return axes, np.repeat(lam[:, None], model.count, 1), scale[:, None] * w
    count = model.count if isinstance(model, IndependentMultiLobe) else 1
    p = values.reshape(-1, count, 4)  # angle, elevation, sharpness, amplitude per lobe
    angle, elev = p[..., 0], p[..., 1]
    ce = np.cos(elev)
    axes = np.stack([-np.sin(angle) * ce, np.sin(elev), np.cos(angle) * ce], -1)
    return axes, p[..., 2], p[..., 3]


def _masked(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(scene, Scene):
        raise ApproxlabError(f"The 'scene' parameter must be a Scene; got {type(scene).__name__}.")
    flat = np.flatnonzero(scene.mask.ravel())
    return flat, scene.frame.reshape(-1, 3, 3)[flat]


def _image(scene: Scene, flat: np.ndarray, values: np.ndarray) -> np.ndarray:
    out = np.zeros((*scene.shape, 3))
    out.reshape(-1, 3)[flat] = values
    return out


def _check_table(table: Any, owner: str) -> LobeTable:
    if not isinstance(table, LobeTable):
        raise ApproxlabError(
            f"The 'table' parameter of {owner} must be a LobeTable; got {type(table).__name__}."
        )
    return table


def shade_lobes(scene: Scene, chain: GaussianChain, table: LobeTable) -> np.ndarray:
    """Image (H, W, 3) of a combined / independent multi-lobe / SG table under a Gaussian chain.

    F = 1 (the lobe the tables were fitted to); 0 outside the scene's mask.
    """
    table = _check_table(table, "shade_lobes")
    if not isinstance(table.model, LOBE_MODELS):
        raise ApproxlabError(
            "shade_lobes reads SG lobes from a Gaussian chain; use shade_asg_ideal for "
            f"{type(table.model).__name__}."
        )
    if not isinstance(chain, GaussianChain):
        raise ApproxlabError(
            "The 'chain' parameter of shade_lobes must be a GaussianChain (prefilter_gaussian); "
            f"got {type(chain).__name__}."
        )
    flat, frames = _masked(scene)
    mu = scene.mu.ravel()[flat]
    axes, lam, amp = model_lobes(table.model, table.lookup(scene.roughness, mu))
    world = np.einsum("nki,nij->nkj", axes, frames)  # frame rows (t, b, n): world = local @ R
    tap = Tap(chain)
    radiance = tap.lobe(world, lam, sg_lobe_weight(amp, lam)).sum(axis=1)
    return _image(scene, flat, radiance)


def asg_frames(values: np.ndarray) -> np.ndarray:
    """Per-pixel ASG frames (N, 3, 3), columns (x, y, z), from (angle, elevation, twist, ...).

    Vectorized :func:`approxlab.models.asg.frame`: z = axis(angle, elevation), x the in-plane
    tangent (-cos angle, 0, -sin angle) rotated by twist about z, y = z x x.
    """
    v = np.atleast_2d(np.asarray(values, np.float64))
    sa, ca = np.sin(v[:, 0]), np.cos(v[:, 0])
    se, ce = np.sin(v[:, 1]), np.cos(v[:, 1])
    st, ct = np.sin(v[:, 2])[:, None], np.cos(v[:, 2])[:, None]
    z = np.stack([-sa * ce, se, ca * ce], -1)
    x0 = np.stack([-ca, np.zeros_like(sa), -sa], -1)
    y0 = -np.stack([sa * se, ce, -ca * se], -1)
    x, y = ct * x0 + st * y0, -st * x0 + ct * y0
    return np.stack([x, y, z], -1)


@njit(cache=True, parallel=True)
def _asg_sum(frames, lam, mu, amp, dirs, radiance, omega, out):  # pragma: no cover - compiled
    """out_p = sum_s L(s) c max(z, 0) exp(-lam x^2 - mu y^2) dOmega_s, (x, y, z) = s in frame p.

    Texels with exponent below -ln(1e9) are skipped (their weight is < 1e-9 of the peak).
    """
    cut = -np.log(1e9)
    for p in prange(frames.shape[0]):
        f = frames[p]
        acc = np.zeros(3)
        for s in range(dirs.shape[0]):
            z = dirs[s, 0] * f[0, 2] + dirs[s, 1] * f[1, 2] + dirs[s, 2] * f[2, 2]
            if z <= 0.0:
                continue
            x = dirs[s, 0] * f[0, 0] + dirs[s, 1] * f[1, 0] + dirs[s, 2] * f[2, 0]
            y = dirs[s, 0] * f[0, 1] + dirs[s, 1] * f[1, 1] + dirs[s, 2] * f[2, 1]
            e = -lam[p] * x * x - mu[p] * y * y
            if e < cut:
                continue
            w = amp[p] * z * np.exp(e) * omega[s]
            for c in range(3):
                acc[c] += w * radiance[s, c]
        for c in range(3):
            out[p, c] = acc[c]


def shade_asg_ideal(scene: Scene, env: EnvMap, table: LobeTable) -> np.ndarray:
    """Image (H, W, 3) of a single-ASG table by the ideal anisotropic convolution.

    Per pixel, sum_s L(s) G(s) dOmega(s) over every texel s of the equirect ``env`` with its
    exact solid angle: exact up to the map's own quadrature (resolve the lobe: its narrower
    standard deviation 1 / sqrt(2 bandwidth) should span a few texels of pi / H).
    """
    table = _check_table(table, "shade_asg_ideal")
    if not isinstance(table.model, AnisotropicSphericalGaussian):
        raise ApproxlabError(
            "shade_asg_ideal needs an AnisotropicSphericalGaussian table; got "
            f"{type(table.model).__name__}."
        )
    env = check_envmap(env, "shade_asg_ideal")
    flat, frames = _masked(scene)
    values = table.lookup(scene.roughness, scene.mu.ravel()[flat])
    local = asg_frames(values)  # columns x, y, z in the shading frame
    world = np.einsum("nji,njk->nik", frames, local)  # R^T @ local: columns in world space
    omega = np.repeat(env.texel_solid_angles(), env.width)
    out = np.empty((flat.size, 3))
    _asg_sum(
        np.ascontiguousarray(world),
        np.ascontiguousarray(values[:, 3]),
        np.ascontiguousarray(values[:, 4]),
        np.ascontiguousarray(values[:, 5]),
        np.ascontiguousarray(env.texel_directions().reshape(-1, 3)),
        np.ascontiguousarray(env.pixels.reshape(-1, 3), dtype=np.float64),
        omega,
        out,
    )
    return _image(scene, flat, out)


def model_of_config(config: Any) -> Any:
    """The lobe model named by a table's config (``config_json``: its ``[model]`` section).

    The names of ``approxlab fit`` (fitting/config.py MODELS: 'sg', 'multi-lobe', 'combined',
    with their constructors' keywords), plus 'asg' for the single-ASG model.
    """
    from ..fitting.config import MODELS, make_model

    if isinstance(config, str):
        config = json.loads(config)
    if "problem" in config:  # a sweep's table: its config wraps the fit config
        config = config["problem"]
    if isinstance(config.get("model"), str):  # a LobeFitProblem's own config (sweep default)
        return _model_of_problem_config(config)
    section = dict(config.get("model", config))
    name = section.get("name")
    if name == "asg" and len(section) == 1:
        return AnisotropicSphericalGaussian()
    if name not in MODELS:
        allowed = ", ".join(map(repr, (*MODELS, "asg")))
        raise ApproxlabError(f"The table's model name must be one of {allowed}; got {name!r}.")
    try:
        return make_model(section)
    except TypeError as exc:
        raise ApproxlabError(f"The table's [model] section {section} is invalid: {exc}") from None


def _model_of_problem_config(config: dict) -> Any:
    """The model of ``LobeFitProblem.config``: its class name plus constructor settings."""
    classes = {c.__name__: c for c in (*LOBE_MODELS, AnisotropicSphericalGaussian)}
    name = config["model"]
    if name not in classes:
        allowed = ", ".join(map(repr, classes))
        raise ApproxlabError(f"The table's model class must be one of {allowed}; got {name!r}.")
    settings = config.get("model_config") or {}
    if not isinstance(settings, dict):
        raise ApproxlabError(f"The table's model settings must be a mapping; got {settings!r}.")
    try:
        return classes[name](**settings)
    except TypeError as exc:
        raise ApproxlabError(f"The table's model settings {settings} are invalid: {exc}") from None


def lobe_table(table: xr.Dataset) -> LobeTable:
    """A :class:`LobeTable` for a fitted table whose attrs carry its config (``config_json``);
    a hybrid model's is a render.hybrid_shader.HybridTable (a LobeTable subclass)."""
    if "config_json" not in table.attrs:
        raise ApproxlabError(
            "The table has no 'config_json' attribute naming its model; build a LobeTable "
            "with the model explicitly."
        )
    model = model_of_config(table.attrs["config_json"])
    if isinstance(model, HybridLobes):  # its shader also reads the GGX chain (hybrid_shader.py)
        from .hybrid_shader import HybridTable

        return HybridTable(model, table)
    return LobeTable(model, table)


def guess_table(model: Any, domain: Domain, *, samples: int = 1024, seed: int = 0) -> LobeTable:
    """A hand-made but realistic table: ``model.guess`` at every cell of ``domain``.

    The guesses follow GGX's mirror direction, sharpness from alpha and the cell's albedo
    E(mu, alpha) (QMC with ``samples`` points), so they vary over the domain as a fit does;
    used by the tests and demos before fitted tables exist. The Dataset records the model in
    ``config_json`` as a fit would, so :func:`lobe_table` reads it back.
    """
    from ..references.ggx import alpha_from_roughness
    from ..references.integrals import albedo
    from ..sphere import view_direction

    if tuple(domain.names) != AXES:
        raise ApproxlabError(
            f"The 'domain' parameter of guess_table must have the axes {list(AXES)}; got "
            f"{list(domain.names)}."
        )
    grid = domain.grid()
    alpha = alpha_from_roughness(grid["roughness"])
    energy = albedo(grid["cos_theta"], alpha, samples=samples, seed=seed)
    equal = getattr(model, "amplitude", None) == "equal-energy"
    params = np.empty((*domain.shape, len(model.param_names)))
    for index, cell in domain.cells():
        e, a, view = float(energy[index]), float(alpha[index]), view_direction(cell["cos_theta"])
        if equal:
            params[index] = model.with_albedo(e).guess(view=view, alpha=a)
        else:
            params[index] = model.guess(view=view, alpha=a, albedo=e)
    config = {"model": _model_section(model)}
    ds = domain.empty_dataset({"config_json": json.dumps(config), "source": "guess_table"})
    for i, name in enumerate(model.param_names):
        ds[name] = (domain.names, params[..., i])
    ds["albedo"] = (domain.names, energy)
    return lobe_table(ds)  # a HybridTable for a hybrid model


def _model_section(model: Any) -> dict[str, Any]:
    """The [model] config section that :func:`model_of_config` turns back into ``model``."""
    if isinstance(model, HybridLobes):
        return {"name": "hybrid", **model.config}
    if isinstance(model, CombinedMultiLobe):
        return {
            "name": "combined",
            "lobes": model.count,
            "amplitude": model.amplitude,
            "artifact_free": model.artifact_free,
        }
    if isinstance(model, IndependentMultiLobe):
        return {"name": "multi-lobe", "lobes": model.count}
    if isinstance(model, SphericalGaussian):
        return {"name": "sg"}
    return {"name": "asg"}


__all__ = [
    "LobeTable",
    "asg_frames",
    "guess_table",
    "lobe_table",
    "model_lobes",
    "model_of_config",
    "shade_asg_ideal",
    "shade_lobes",
]
