"""The talk's findings, measured on fitted GGX IBL tables (issue 4, "What must be shown").

    python -m approxlab.cases.ggx_ibl_findings --out docs/figures/ibl-fitting [--work DIR]
        [--grid 16] [--samples 4096] [--eval-samples 8192] [--workers 2]

fits every variant with :func:`approxlab.cases.ggx_ibl_fit.fit_ibl_tables` on a ``grid`` x
``grid`` table (plus combined equal-energy tables for K = 1, 2, 8), then measures:

1. smoothness: the total variation of every parameter along each axis
   (:func:`total_variation`), and the error of the shader's bilinear LUT read at the cell
   midpoints against fitting those midpoints directly (:func:`midpoint_study`);
2. the whole-domain fit: one polynomial per parameter, all coefficients fitted together to the
   sum of the per-cell objectives (:class:`PolynomialDomainObjective`), from several realistic
   starts, against per-cell fits from the same starts;
3. equal-energy vs free amplitude error maps (one colour scale);
4. spread / lobe width per cell (``spread_ratio``, ``artifact`` of the tables);
5. error maps for K = 1, 2, 4, 8 and the median / 95th-percentile error of every variant.

Every error here is the relative L2 error sqrt(sum w (g - f)^2 / sum w f^2) on a point set
*independent* of the fit's (its own seeds, ``eval_samples`` directions), so that a fit cannot
look good by fitting its own Monte Carlo noise. Figures and ``findings.json`` go to ``--out``;
the tables and checkpoints to ``--work`` (a rerun resumes from them).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..domain import Axis, Domain
from ..errors import ApproxlabError, check_positive_int
from ..fitting.objectives import Objective

#: Variants whose midpoint interpolation is measured (finding 1).
MIDPOINT_VARIANTS = ("multilobe-independent", "combined-equal-energy")
#: Lobe counts of the combined equal-energy error maps (finding 5).
LOBE_COUNTS = (1, 2, 4, 8)
#: Seed of the independent evaluation point sets (the fits' cells use SeedSequence(0)).
EVAL_SEED = 20150812
#: Perturbation of the whole-domain starts, per parameter, in the polynomial's units (base and
#: spread in radians, sharpness as a log ratio to the guess, width in lobe-index units): a
#: realistic start error of ~3 degrees on the angles and ~30 % on sharpness and peak.
PERTURBATION = {"base": 0.05, "spread": 0.05, "sharpness": 0.3, "width": 0.5, "peak": 0.3}
#: Parameters the polynomial holds as log ratios to the guess (positive, spanning decades).
LOG_PARAMETERS = ("sharpness", "peak")


# --- 1. smoothness ---------------------------------------------------------------------------


def total_variation(values: np.ndarray, axis: int) -> float:
    """Mean over the lines along ``axis`` of sum |x_{i+1} - x_i|, over the range of ``values``.

    A monotone line spanning the whole range scores 1, a constant 0; a curve that jumps between
    two branches scores about 2 per jump, so values well above 1 mean inconsistent neighbours.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim < 1 or not -v.ndim <= axis < v.ndim:
        raise ApproxlabError(
            f"The 'axis' parameter of total_variation must be in [0, {v.ndim - 1}]; got {axis}."
        )
    if not np.all(np.isfinite(v)):
        raise ApproxlabError("The 'values' of total_variation must be finite.")
    span = float(v.max() - v.min())
    if span == 0.0:
        return 0.0
    tv = np.abs(np.diff(v, axis=axis)).sum(axis=axis)
    return float(np.mean(tv) / span)


def table_total_variation(table: xr.Dataset, names: Sequence[str]) -> dict[str, dict[str, float]]:
    """{parameter: {axis: total variation}} of a table's parameters (sharpness as log10, the
    quantity whose smoothness matters to a texture filter over decades)."""
    out = {}
    for name in names:
        da = table[name]
        v = np.log10(da.values) if name.startswith("sharpness") else da.values
        out[name] = {str(d): total_variation(v, i) for i, d in enumerate(da.dims)}
    return out


def sort_lobes(table: xr.Dataset, count: int) -> xr.Dataset:
    """An independent multi-lobe table with each cell's lobes relabelled by increasing angle:
    the interchangeable-lobe symmetry removed, the kindest ordering for interpolation."""
    fields = ("angle", "elevation", "sharpness", "amplitude")
    stack = np.stack([[table[f"{f}_{k}"].values for f in fields] for k in range(count)])
    order = np.argsort(stack[:, 0], axis=0)  # (K, ...) lobe order per cell
    sorted_stack = np.take_along_axis(stack, order[:, None], axis=0)
    out = table.copy()
    for k in range(count):
        for j, f in enumerate(fields):
            out[f"{f}_{k}"] = (table[f"{f}_{k}"].dims, sorted_stack[k, j])
    return out


def midpoint_domain(domain: Domain) -> Domain:
    """The midpoints between neighbouring cell centres, as a node-sampled domain of size - 1
    per axis: where the shader's bilinear read mixes four texels equally, farthest from any."""
    axes = []
    for a in domain.axes:
        if a.mapping != "linear" or a.sampling != "centre" or a.size < 2:
            raise ApproxlabError(
                f"midpoint_domain needs linear, centre-sampled axes of size >= 2; the axis "
                f"{a.name!r} has mapping={a.mapping!r}, sampling={a.sampling!r}, size={a.size}."
            )
        v = a.values
        axes.append(
            Axis(
                a.name,
                a.size - 1,
                float(v[0] + v[1]) / 2,
                float(v[-2] + v[-1]) / 2,
                sampling="node",
            )
        )
    return Domain(axes)


def cell_coords(domain: Domain) -> list[dict[str, float]]:
    """Every cell's {axis: value}, in C order."""
    return [coords for _, coords in domain.cells()]


def eval_point_sets(coords: Sequence[Mapping[str, float]], samples: int, seed: int) -> list:
    """Independent point sets (VNDF + 10 % uniform, as the fits use) at ``coords``."""
    from ..fitting.problem import LobeFitProblem
    from ..fitting.sweep import cell_seed
    from ..models.sg import SphericalGaussian

    problem = LobeFitProblem(SphericalGaussian(), samples=samples)  # the model is not used
    return [problem.point_set(c, cell_seed(seed, i)) for i, c in enumerate(coords)]


def lobe_errors(
    model: Any, params: np.ndarray, points: Sequence[Any], albedo: np.ndarray | None = None
) -> np.ndarray:
    """Relative L2 error of ``model`` at params (N, P) on the point sets; equal-energy models
    take each point's ``albedo`` (the value the shader scales the lobes to)."""
    from ..fitting.objectives import LobeObjective

    params = np.atleast_2d(np.asarray(params, dtype=np.float64))
    if len(points) != params.shape[0]:
        raise ApproxlabError(
            f"lobe_errors needs one point set per parameter vector; got {len(points)} point "
            f"sets for {params.shape[0]} vectors."
        )
    equal_energy = getattr(model, "amplitude", None) == "equal-energy"
    if equal_energy and albedo is None:
        raise ApproxlabError("lobe_errors needs the 'albedo' of an equal-energy model.")
    out = np.empty(params.shape[0])
    for i, (x, p) in enumerate(zip(params, points, strict=True)):
        m = model.with_albedo(float(albedo[i])) if equal_energy else model
        out[i] = LobeObjective(m, p, norm="relative-l2", closed_form=False).relative_l2(x)
    return out


def interpolated(table: xr.Dataset, model: Any, coords: Sequence[Mapping[str, float]]):
    """(params (N, P), albedo (N,) or None): the LUT read at ``coords`` exactly as the shader
    does (render.lobe_shaders.LobeTable.lookup: bilinear, clamp to edge)."""
    from ..render.lobe_shaders import LobeTable

    lut = LobeTable(model, table)
    r = np.array([c["roughness"] for c in coords])
    mu = np.array([c["cos_theta"] for c in coords])
    values = lut.lookup(r, mu)
    p = len(model.param_names)
    return values[:, :p], (values[:, p] if lut.equal_energy else None)


def table_params(table: xr.Dataset, names: Sequence[str]) -> np.ndarray:
    """The table's parameter vectors (cells in C order, P)."""
    return np.stack([table[n].values.ravel() for n in names], -1)


def midpoint_study(
    table: xr.Dataset, direct: xr.Dataset, model: Any, points: Sequence[Any], albedo: np.ndarray
) -> dict[str, Any]:
    """Errors at the midpoints: of the bilinear LUT read of ``table`` and of ``direct`` (the same
    fit run at the midpoints), both on the independent ``points``. ``albedo``: the accurate
    E(mu, alpha) at the midpoints (the direct fit's equal-energy target); the interpolated
    read uses the LUT's interpolated albedo, as the shader does."""
    from ..fitting.table import with_albedo

    domain = Domain.from_dataset(direct[[model.param_names[0]]])
    coords = cell_coords(domain)
    lut_table = with_albedo(table) if "albedo" not in table else table
    x_interp, e_interp = interpolated(lut_table, model, coords)
    x_direct = table_params(direct, model.param_names)
    err_interp = lobe_errors(model, x_interp, points, e_interp)
    err_direct = lobe_errors(model, x_direct, points, albedo)
    shape = domain.shape
    interp, direct_err = err_interp.reshape(shape), err_direct.reshape(shape)
    return {
        "interpolated": interp,
        "direct": direct_err,
        "summary": _midpoint_summary(interp, direct_err),
        # the first midpoint column sits between the two lowest-roughness texels, where the
        # sharpness (stored linearly) changes ~80x from texel to texel on a 16-cell grid
        "summary_without_lowest_roughness": _midpoint_summary(interp[1:], direct_err[1:]),
    }


def _midpoint_summary(interp: np.ndarray, direct: np.ndarray) -> dict[str, float]:
    excess = (interp - direct).ravel()
    return {
        "interpolated_median": float(np.median(interp)),
        "interpolated_p95": float(np.percentile(interp, 95)),
        "direct_median": float(np.median(direct)),
        "direct_p95": float(np.percentile(direct, 95)),
        "excess_median": float(np.median(excess)),
        "excess_p95": float(np.percentile(excess, 95)),
        "share_interpolated_over_1.25x_direct": float(np.mean(interp > 1.25 * direct)),
    }


# --- 2. the whole-domain fit -----------------------------------------------------------------


def poly_basis(roughness: np.ndarray, mu: np.ndarray, degree: int) -> np.ndarray:
    """Monomials s^i t^j, i + j <= degree, of s = 2 r - 1, t = 2 mu - 1 (in [-1, 1], so the
    coefficients are comparably scaled): shape (N, (degree + 1)(degree + 2) / 2)."""
    degree = check_positive_int("degree", degree, owner="poly_basis", minimum=0)
    s = 2.0 * np.asarray(roughness, dtype=np.float64).ravel() - 1.0
    t = 2.0 * np.asarray(mu, dtype=np.float64).ravel() - 1.0
    cols = [s**i * t ** (d - i) for d in range(degree + 1) for i in range(d, -1, -1)]
    return np.stack(cols, -1)


class PolynomialDomainObjective(Objective):
    """Sum over cells of the per-cell objectives, with every parameter one polynomial over
    the domain: x_cj = clip(T_j(guess_cj, (B C)_cj)) with B the :func:`poly_basis` at the cells
    and C the (basis, parameter) coefficients (flattened, parameter-major). T_j is the offset
    from the model's own per-cell guess, a log ratio for sharpness and peak, so C = 0 is the
    per-cell guess everywhere and the polynomial need not represent the 1 / alpha^2 growth of
    the sharpness, only the smooth correction to it. The clip to the cell's bounds keeps every
    parameter valid (its derivative is 0 outside, as for any projected parametrization).

    ``objectives``: one LobeObjective per cell (each with its cell's albedo-bound model), so
    the value is exactly the sum the per-cell fits minimize term by term: the per-cell optima
    are a lower bound that any polynomial can only reach.
    """

    has_gradient = True

    def __init__(
        self,
        objectives: Sequence[Any],
        coords: Sequence[Mapping[str, float]],
        degree: int,
    ) -> None:
        from ..references.ggx import alpha_from_roughness
        from ..sphere import view_direction

        if len(objectives) != len(coords) or not objectives:
            raise ApproxlabError(
                "PolynomialDomainObjective needs one objective per cell; got "
                f"{len(objectives)} objectives for {len(coords)} cells."
            )
        self.objectives = list(objectives)
        self.names = tuple(objectives[0].model.param_names)
        r = np.array([c["roughness"] for c in coords])
        mu = np.array([c["cos_theta"] for c in coords])
        self.basis = poly_basis(r, mu, degree)
        guesses, lows, highs = [], [], []
        for obj, rr, m in zip(self.objectives, r, mu, strict=True):
            ctx = {"view": view_direction(float(m)), "alpha": float(alpha_from_roughness(rr))}
            guesses.append(obj.model.guess(**ctx))
            lo, hi = zip(*obj.model.default_bounds(**ctx), strict=True)
            lows.append(lo)
            highs.append(hi)
        self.guess = np.asarray(guesses, dtype=np.float64)
        self.lower, self.upper = np.asarray(lows), np.asarray(highs)
        self.log = np.array([n in LOG_PARAMETERS for n in self.names])

    @property
    def size(self) -> int:
        return self.basis.shape[1] * len(self.names)

    def _coefficients(self, c: np.ndarray) -> np.ndarray:
        c = np.asarray(c, dtype=np.float64)
        if c.shape != (self.size,):
            raise ApproxlabError(
                f"The coefficients must be a vector of length {self.size}; got shape {c.shape}."
            )
        return c.reshape(len(self.names), -1).T  # (basis, parameter)

    def cell_params(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x (cells, P), dx/dpoly (cells, P)) at coefficients ``c``."""
        poly = self.basis @ self._coefficients(c)
        raw = np.where(
            self.log, self.guess * np.exp(np.where(self.log, poly, 0.0)), self.guess + poly
        )
        x = np.clip(raw, self.lower, self.upper)
        inside = (raw > self.lower) & (raw < self.upper)
        return x, np.where(self.log, raw, 1.0) * inside

    def coefficients_for(self, params: np.ndarray) -> np.ndarray:
        """Least-squares coefficients whose polynomials best match per-cell ``params`` (cells, P)
        in the transformed units (the projection of a per-cell table onto the family)."""
        params = np.asarray(params, dtype=np.float64)
        target = np.where(
            self.log, np.log(np.maximum(params, 1e-300) / self.guess), params - self.guess
        )
        coef, *_ = np.linalg.lstsq(self.basis, target, rcond=None)
        return coef.T.ravel()

    def cell_values(self, c: np.ndarray) -> np.ndarray:
        """Each cell's objective at the polynomial parameters."""
        x, _ = self.cell_params(c)
        return np.array([obj.value(xi) for obj, xi in zip(self.objectives, x, strict=True)])

    def value(self, c: np.ndarray) -> float:
        return float(self.cell_values(c).sum())

    def value_and_grad(self, c: np.ndarray) -> tuple[float, np.ndarray]:
        x, dx = self.cell_params(c)
        total, grads = 0.0, np.empty_like(x)
        for i, (obj, xi) in enumerate(zip(self.objectives, x, strict=True)):
            v, g = obj.value_and_grad(xi)
            total += v
            grads[i] = g
        dpoly = grads * dx  # (cells, P): d total / d poly_cj
        return total, (self.basis.T @ dpoly).T.ravel()


def domain_fit(
    objective: PolynomialDomainObjective,
    start: np.ndarray,
    method: str,
    *,
    max_nfev: int,
) -> Any:
    """Minimize the whole-domain objective from ``start`` with a registered method. Nelder-Mead
    gets an initial simplex of one PERTURBATION step per coefficient (scipy's default, 0.025 %
    of a zero coordinate, would crawl from the guess's zero polynomial)."""
    from ..fitting import Parameters, minimize

    names = [f"c{j}" for j in range(objective.size)]
    params = Parameters.from_values(names, start)
    options: dict[str, Any] = {}
    if method == "nelder-mead":
        steps = np.repeat(
            [PERTURBATION[_family(n)] for n in objective.names], objective.basis.shape[1]
        )
        simplex = np.vstack([start, start + np.diag(steps)])
        options = {
            "xatol": 1e-6,
            "fatol": 1e-12,
            "maxiter": 10 * max_nfev,
            "initial_simplex": simplex,
        }
    return minimize(objective, params, method, options=options, max_nfev=max_nfev)


def _family(name: str) -> str:
    return "spread" if name == "spread_fraction" else name


def perturbed_starts(objective: PolynomialDomainObjective, count: int, seed: int) -> np.ndarray:
    """``count`` starts: the zero polynomial (the per-cell guess everywhere) and ``count - 1``
    perturbations of it, each coefficient drawn N(0, (PERTURBATION / sqrt(basis size))^2) so
    that the per-cell perturbation has about the PERTURBATION standard deviation."""
    count = check_positive_int("count", count, owner="perturbed_starts")
    rng = np.random.default_rng(seed)
    nb = objective.basis.shape[1]
    sigma = np.repeat([PERTURBATION[_family(n)] for n in objective.names], nb) / np.sqrt(nb)
    starts = [np.zeros(objective.size)]
    starts += [rng.normal(0.0, sigma) for _ in range(count - 1)]
    return np.array(starts)


def domain_fit_study(
    problem: Any,
    table: xr.Dataset,
    seed: int,
    *,
    stride: int = 3,
    degree: int = 3,
    starts: int = 4,
    methods: Sequence[str] = ("nelder-mead", "lbfgsb"),
    max_nfev: int = 3000,
) -> dict[str, Any]:
    """The whole-domain polynomial fit against per-cell fits on every ``stride``-th cell of
    ``table`` (fitted by ``problem`` with sweep seed ``seed``; the cells' objectives are the
    sweep's own point sets, so the table's parameters are the per-cell optima of these very
    terms). Per start: each method's final total, the per-cell errors it leaves, and per-cell
    fits (``problem``'s method, started from the same polynomial's cell values alone)."""
    from ..fitting.starts import StartPlan
    from ..fitting.sweep import cell_seed

    domain = Domain.from_dataset(table[[problem.param_names[0]]])
    shape = domain.shape
    picks = [
        np.unique(np.linspace(0, n - 1, (n + stride - 1) // stride).round().astype(int))
        for n in shape
    ]
    flat = [int(np.ravel_multi_index((i, j), shape)) for i in picks[0] for j in picks[1]]
    coords_all = cell_coords(domain)
    coords = [coords_all[i] for i in flat]
    objectives = [problem.objective(coords_all[i], cell_seed(seed, i)) for i in flat]
    obj = PolynomialDomainObjective(objectives, coords, degree)
    per_cell = table_params(table, problem.param_names)[flat]
    per_cell_values = np.array([o.value(x) for o, x in zip(objectives, per_cell, strict=True)])
    per_cell_err = np.array([o.relative_l2(x) for o, x in zip(objectives, per_cell, strict=True)])
    oracle = obj.coefficients_for(per_cell)
    local = copy.copy(problem)  # the same cell problem, started from the given point alone
    local.starts = StartPlan(guess=False, scan=0, continuation=True)
    runs = []
    for s, c0 in enumerate(perturbed_starts(obj, starts, seed)):
        x0, _ = obj.cell_params(c0)
        row: dict[str, Any] = {
            "start": "guess" if s == 0 else f"perturbed {s}",
            "start_total": obj.value(c0),
        }
        for method in methods:
            t0 = time.perf_counter()
            res = domain_fit(obj, c0, method, max_nfev=max_nfev)
            x, _ = obj.cell_params(res.x)
            err = np.array([o.relative_l2(xi) for o, xi in zip(objectives, x, strict=True)])
            row[method] = {
                "total": float(res.fun),
                "nfev": int(res.nfev),
                "status": int(res.status),
                "seconds": time.perf_counter() - t0,
                "error_median": float(np.median(err)),
                "error_p95": float(np.percentile(err, 95)),
                "error_max": float(err.max()),
                "cells_worse_than_per_cell_x1.1": float(np.mean(err > 1.1 * per_cell_err)),
            }
        cell_fits = [
            local.fit_cell(coords_all[i], x0[k], cell_seed(seed, i)) for k, i in enumerate(flat)
        ]
        cell_x = np.array([r.x for r in cell_fits])
        cell_vals = np.array([o.value(xi) for o, xi in zip(objectives, cell_x, strict=True)])
        cell_err = np.array([o.relative_l2(xi) for o, xi in zip(objectives, cell_x, strict=True)])
        row["per_cell_from_start"] = {
            "total": float(cell_vals.sum()),
            "nfev_total": int(sum(r.nfev for r in cell_fits)),
            "error_median": float(np.median(cell_err)),
            "error_p95": float(np.percentile(cell_err, 95)),
            "cells_worse_than_per_cell_x1.1": float(np.mean(cell_err > 1.1 * per_cell_err)),
        }
        runs.append(row)
    oracle_fits = {}
    for method in methods:
        res = domain_fit(obj, oracle, method, max_nfev=max_nfev)
        oracle_fits[method] = {"total": float(res.fun), "nfev": int(res.nfev)}
    return {
        "cells": len(flat),
        "degree": degree,
        "coefficients": obj.size,
        "parameters": list(obj.names),
        "max_nfev": max_nfev,
        "per_cell_total": float(per_cell_values.sum()),
        "per_cell_error_median": float(np.median(per_cell_err)),
        "per_cell_error_p95": float(np.percentile(per_cell_err, 95)),
        "oracle_start_total": obj.value(oracle),
        "oracle_fits": oracle_fits,
        "runs": runs,
    }


# --- 3.-5. maps and summaries ----------------------------------------------------------------


def spread_summary(table: xr.Dataset) -> dict[str, float | None]:
    """The share of cells flagged ``artifact`` (spread > lobe width), the largest ratio and
    the lowest roughness of a flagged cell (None when none is: findings.json is strict JSON)."""
    ratio, flag = table["spread_ratio"].values, table["artifact"].values.astype(bool)
    r = xr.broadcast(table["roughness"], table["cos_theta"])[0].values
    return {
        "artifact_share": float(flag.mean()),
        "ratio_max": float(ratio.max()),
        "ratio_median": float(np.median(ratio)),
        "lowest_flagged_roughness": float(r[flag].min()) if flag.any() else None,
    }


def error_quantiles(errors: np.ndarray) -> dict[str, float]:
    e = np.asarray(errors, dtype=np.float64).ravel()
    return {"median": float(np.median(e)), "p95": float(np.percentile(e, 95))}


def _panels(
    maps: Sequence[tuple[str, xr.DataArray]],
    path: str | os.PathLike[str],
    *,
    label: str,
    log: bool = False,
    contour: float | None = None,
    cmap: str = "magma",
) -> None:
    """Heat maps side by side (roughness across, cos_theta up) on one colour scale."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, Normalize

    from ..viz.figures import save_figure

    values = np.concatenate([np.asarray(m.values, float).ravel() for _, m in maps])
    lo, hi = float(values.min()), float(values.max())
    norm = LogNorm(max(lo, 1e-4), hi) if log else Normalize(lo, hi)
    fig, axes = plt.subplots(
        1, len(maps), figsize=(2.9 * len(maps) + 0.8, 2.9), squeeze=False, constrained_layout=True
    )
    for ax, (title, da) in zip(axes[0], maps, strict=True):
        da = da.transpose("cos_theta", "roughness")
        x, y = da["roughness"].values, da["cos_theta"].values
        mesh = ax.pcolormesh(x, y, da.values, cmap=cmap, norm=norm, shading="nearest")
        if contour is not None and da.values.min() < contour < da.values.max():
            ax.contour(x, y, da.values, levels=[contour], colors="cyan", linewidths=1.0)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("roughness")
    axes[0][0].set_ylabel("cos_theta")
    fig.colorbar(mesh, ax=axes[0].tolist(), label=label, shrink=0.9)
    save_figure(fig, path, dpi=90)


def _curves(tables: Mapping[str, tuple[xr.Dataset, Sequence[str]]], path: Path) -> None:
    """Parameter curves over cos_theta at a few roughness values, one panel per parameter."""
    import matplotlib.pyplot as plt

    from ..viz.figures import save_figure
    from ..viz.sections import plot_curves

    panels = [(t, n) for t, (ds, names) in tables.items() for n in names]
    fig, axes = plt.subplots(2, (len(panels) + 1) // 2, figsize=(13, 6.4), squeeze=False)
    for ax, (title, name) in zip(axes.ravel(), panels, strict=False):
        ds = tables[title][0]
        var = name
        if name.startswith("sharpness"):
            var = f"log10_{name}"
            ds = ds.assign({var: np.log10(ds[name])})
        plot_curves(ds, var, "cos_theta", over="roughness", count=4, ax=ax)
        ax.set_title(f"{title}: {var}", fontsize=9)
        ax.legend(fontsize=6)
    for ax in axes.ravel()[len(panels) :]:
        ax.axis("off")
    fig.tight_layout()
    save_figure(fig, path, dpi=72)


def _bars(study: Mapping[str, Any], path: Path) -> None:
    """Final whole-domain objective per start and method, against the per-cell optimum."""
    import matplotlib.pyplot as plt

    from ..viz.figures import save_figure

    runs = study["runs"]
    labels = [r["start"] for r in runs]
    series = {m: [r[m]["total"] for r in runs] for m in ("nelder-mead", "lbfgsb") if m in runs[0]}
    series["per-cell fits, same start"] = [r["per_cell_from_start"]["total"] for r in runs]
    fig, ax = plt.subplots(figsize=(9.0, 3.6))
    width = 0.8 / len(series)
    for k, (name, vals) in enumerate(series.items()):
        ax.bar(np.arange(len(runs)) + k * width, vals, width, label=name)
    ax.axhline(study["per_cell_total"], color="k", ls="--", lw=1, label="per-cell table (optimum)")
    ax.axhline(
        study["oracle_start_total"],
        color="gray",
        ls=":",
        lw=1,
        label="polynomial projection of the per-cell table",
    )
    ax.set_xticks(np.arange(len(runs)) + 0.4 - width / 2, labels, fontsize=8)
    ax.set_ylabel("sum over cells of relative L2^2")
    ax.plot(
        np.arange(len(runs)) + 0.4 - width / 2,
        [r["start_total"] for r in runs],
        "kv",
        label="start",
    )
    ax.set_yscale("log")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    save_figure(fig, path, dpi=90)


# --- the run ---------------------------------------------------------------------------------


def _tables(work: Path, grid: int, samples: int, workers: int | None, seed: int, progress):
    """Fit (or resume) every talk variant at K = 4 and combined equal-energy at the other K."""
    from ..cases.ggx_ibl_fit import TALK_VARIANTS, fit_ibl_tables
    from ..fitting.table import read_table

    size = {"grid": grid, "samples": samples}
    paths = fit_ibl_tables(
        "quick",
        work / "tables" / "K4",
        models=TALK_VARIANTS,
        workers=workers,
        seed=seed,
        progress=progress,
        **size,
    )
    tables = {v: read_table(paths[v]) for v in TALK_VARIANTS}
    lobes = {4: tables["combined-equal-energy"]}
    for k in LOBE_COUNTS:
        if k != 4:
            p = fit_ibl_tables(
                "quick",
                work / "tables" / f"K{k}",
                models=["combined-equal-energy"],
                workers=workers,
                seed=seed,
                progress=progress,
                lobes=k,
                **size,
            )
            lobes[k] = read_table(p["combined-equal-energy"])
    return tables, lobes


def _job(variant: str, grid: int, samples: int, seed: int, **overrides: Any):
    from ..cases.ggx_ibl_fit import builtin_config
    from ..fitting.config import build_job

    return build_job(
        builtin_config(variant, "quick", grid=grid, samples=samples, seed=seed, **overrides)
    )


def _midpoint_tables(work, grid, samples, workers, seed, progress) -> dict[str, xr.Dataset]:
    """The same fits as the tables', run at the midpoints (checkpointed; resumes)."""
    from ..fitting.executors import make_executor
    from ..fitting.table import write_table

    out = {}
    for variant in MIDPOINT_VARIANTS:
        job = _job(variant, grid, samples, seed)
        job = dataclasses.replace(job, domain=midpoint_domain(job.domain))

        def report(done: int, total: int, variant: str = variant) -> None:
            if progress is not None:
                progress(f"midpoints {variant}", done, total)

        with make_executor(workers) as executor:
            table = job.run(
                executor,
                checkpoint=work / "midpoints" / "checkpoints" / variant,
                resume=True,
                progress=report,
            )
        write_table(table, work / "midpoints" / f"{variant}.nc")
        out[variant] = table
    return out


def _model(table: xr.Dataset) -> Any:
    from ..fitting.config import make_model

    return make_model(json.loads(table.attrs["config_json"])["problem"]["model"])


def run_findings(
    out: str | os.PathLike[str],
    work: str | os.PathLike[str],
    *,
    grid: int = 16,
    samples: int = 4096,
    eval_samples: int = 8192,
    workers: int | None = 2,
    seed: int = 0,
    domain_fit_nfev: int = 8000,
    progress: Any = None,
) -> dict[str, Any]:
    """Fit, measure, draw; returns the numbers written to ``out/findings.json``."""
    import approxlab.fitting  # noqa: F401  (scipy before the BLAS limit: docs/ibl-fitting.md)

    from ..fitting.executors import single_threaded_blas

    grid = check_positive_int("grid", grid, owner="run_findings", minimum=3)
    out, work = Path(out), Path(work)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    tables, lobes = _tables(work, grid, samples, workers, seed, progress)
    timings["fit_tables"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    direct = _midpoint_tables(work, grid, samples, workers, seed, progress)
    timings["fit_midpoints"] = time.perf_counter() - t0
    limits = single_threaded_blas()
    try:
        result = _measure(tables, lobes, direct, eval_samples, seed, domain_fit_nfev, timings, out)
    finally:
        limits.restore_original_limits()
    result["sizes"] = {
        "grid": [grid, grid],
        "fit_samples": samples,
        "eval_samples": eval_samples,
        "midpoints": [grid - 1, grid - 1],
        "workers": workers,
        "seed": seed,
    }
    result["timings_s"] = timings
    from ..atomic import write_text

    write_text(
        out / "findings.json", json.dumps(result, indent=1, sort_keys=True, allow_nan=False) + "\n"
    )
    return result


def _measure(tables, lobes, direct, eval_samples, seed, domain_fit_nfev, timings, out):
    from ..cases.ggx_ibl_fit import summary
    from ..fitting.table import ALBEDO_SAMPLES, with_albedo
    from ..references.ggx import alpha_from_roughness as alpha_of
    from ..references.integrals import albedo

    res: dict[str, Any] = {}
    t0 = time.perf_counter()
    domain = Domain.from_dataset(tables["sg"][["error"]])
    centres = cell_coords(domain)
    points = eval_point_sets(centres, eval_samples, EVAL_SEED)
    e_centres = with_albedo(tables["sg"])["albedo"].values.ravel()
    errors: dict[str, xr.DataArray] = {}
    for name, t in [
        *tables.items(),
        *((f"combined-equal-energy K={k}", t) for k, t in lobes.items()),
    ]:
        model = _model(t)
        x = table_params(t, model.param_names)
        e = lobe_errors(model, x, points, e_centres).reshape(domain.shape)
        errors[name] = xr.DataArray(e, dims=domain.names, coords=domain.coords())
    res["summary_fit_points"] = summary(tables)
    res["summary_independent_points"] = {n: error_quantiles(e) for n, e in errors.items()}
    timings["evaluate_tables"] = time.perf_counter() - t0

    # 1. total variation and midpoints
    t0 = time.perf_counter()
    tv = {}
    for name in (
        "multilobe-independent",
        "combined-equal-energy",
        "combined-free",
        "combined-artifact-free",
        "sg",
    ):
        model = _model(tables[name])
        tv[name] = table_total_variation(tables[name], model.param_names)
    indep = tables["multilobe-independent"]
    count = _model(indep).count
    tv["multilobe-independent (lobes sorted by angle)"] = table_total_variation(
        sort_lobes(indep, count), _model(indep).param_names
    )
    res["total_variation"] = tv
    res["total_variation_summary"] = {
        name: {
            axis: {
                "median": float(np.median([v[axis] for v in per.values()])),
                "max": float(np.max([v[axis] for v in per.values()])),
            }
            for axis in ("roughness", "cos_theta")
        }
        for name, per in tv.items()
    }
    mid_domain = Domain.from_dataset(next(iter(direct.values()))[["error"]])
    mids = cell_coords(mid_domain)
    mid_points = eval_point_sets(mids, eval_samples, EVAL_SEED + 1)
    g = mid_domain.grid()
    e_mid = np.asarray(
        albedo(g["cos_theta"], alpha_of(g["roughness"]), samples=ALBEDO_SAMPLES)
    ).ravel()
    res["midpoints"] = {}
    mid_maps = []
    for variant, d in direct.items():
        study = midpoint_study(tables[variant], d, _model(d), mid_points, e_mid)
        res["midpoints"][variant] = {
            "all": study["summary"],
            "without_lowest_roughness": study["summary_without_lowest_roughness"],
        }
        ratio = study["interpolated"] / study["direct"]
        mid_maps.append(
            (variant, xr.DataArray(ratio, dims=mid_domain.names, coords=mid_domain.coords()))
        )
    timings["smoothness"] = time.perf_counter() - t0
    _panels(
        mid_maps,
        out / "midpoint-ratio.png",
        log=True,
        cmap="viridis",
        label="interpolated / direct error at midpoints",
    )
    _curves(
        {
            "independent K=4": (indep, ["angle_0", "sharpness_0", "amplitude_0"]),
            "combined equal-energy K=4": (
                tables["combined-equal-energy"],
                ["base", "sharpness", "spread"],
            ),
        },
        out / "parameter-curves.png",
    )

    # 2. the whole-domain fit
    t0 = time.perf_counter()
    grid, samples = (
        domain.shape[0],
        int(json.loads(tables["sg"].attrs["config_json"])["problem"]["objective"]["samples"]),
    )
    job = _job("combined-equal-energy", grid, samples, seed)
    res["domain_fit"] = domain_fit_study(
        job.problem, tables["combined-equal-energy"], job.seed, max_nfev=domain_fit_nfev
    )
    timings["domain_fit"] = time.perf_counter() - t0
    _bars(res["domain_fit"], out / "domain-fit.png")

    # 3.-5. maps
    _panels(
        [
            ("equal energy", errors["combined-equal-energy"]),
            ("free amplitude", errors["combined-free"]),
            ("artifact-free", errors["combined-artifact-free"]),
        ],
        out / "energy-vs-free.png",
        label="relative L2 error",
        log=True,
    )
    ee, free = errors["combined-equal-energy"].values, errors["combined-free"].values
    res["energy_vs_free"] = {
        "share_free_better": float(np.mean(free < ee)),
        "median_ratio_free_over_equal": float(np.median(free / ee)),
    }
    spread = {
        v: spread_summary(tables[v])
        for v in ("combined-equal-energy", "combined-free", "combined-artifact-free")
    }
    spread.update(
        {f"combined-equal-energy K={k}": spread_summary(t) for k, t in lobes.items() if k >= 2}
    )
    res["spread"] = spread
    _panels(
        [
            (v, tables[v]["spread_ratio"])
            for v in ("combined-equal-energy", "combined-free", "combined-artifact-free")
        ],
        out / "spread-ratio.png",
        label="spread / lobe width",
        contour=1.0,
        cmap="viridis",
        log=True,
    )
    _panels(
        [(f"K = {k}", errors[f"combined-equal-energy K={k}"]) for k in sorted(lobes)],
        out / "error-by-lobes.png",
        label="relative L2 error",
        log=True,
    )
    return res


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="figures and findings.json")
    parser.add_argument("--work", default="out/ibl-findings", help="tables and checkpoints")
    parser.add_argument("--grid", type=int, default=16)
    parser.add_argument("--samples", type=int, default=4096, help="directions per fitted cell")
    parser.add_argument("--eval-samples", type=int, default=8192, help="independent directions")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    t0 = time.perf_counter()

    def progress(label: str, done: int, total: int) -> None:
        if done == total:
            print(f"{time.perf_counter() - t0:7.0f} s  {label}: {done}/{total}", flush=True)

    res = run_findings(
        args.out,
        args.work,
        grid=args.grid,
        samples=args.samples,
        eval_samples=args.eval_samples,
        workers=args.workers,
        seed=args.seed,
        progress=progress,
    )
    print(json.dumps(res["timings_s"], indent=1))


if __name__ == "__main__":
    main()
