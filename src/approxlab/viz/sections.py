"""Cross sections through any one or two dimensions of a table (a Dataset over a Domain).

The dimensions not plotted are fixed by the caller (``fixed={"roughness": 0.5}``, nearest cell)
or, when omitted, at their middle cell, so that every picture is a well-defined slice.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr

from ..errors import ApproxlabError
from .figures import save_figure


def _slice(
    ds: xr.Dataset, var: str, keep: Sequence[str], fixed: Mapping[str, float] | None
) -> tuple[xr.DataArray, dict[str, float]]:
    if var not in ds.data_vars:
        raise ApproxlabError(
            f"The 'var' parameter must name a variable of the table; got {var!r}, "
            f"the table has {sorted(map(str, ds.data_vars))}."
        )
    da = ds[var]
    for dim in keep:
        if dim not in da.dims:
            raise ApproxlabError(
                f"The dimension {dim!r} is not a dimension of {var!r}; its dims are "
                f"{list(map(str, da.dims))}."
            )
    fixed = dict(fixed or {})
    unknown = set(fixed) - set(map(str, da.dims))
    if unknown:
        raise ApproxlabError(
            f"The 'fixed' parameter names unknown dimension(s) {sorted(unknown)}; the dims are "
            f"{list(map(str, da.dims))}."
        )
    chosen: dict[str, float] = {}
    for dim in map(str, da.dims):
        if dim in keep:
            continue
        coord = da[dim].values
        value = fixed.get(dim, coord[len(coord) // 2])
        idx = int(np.argmin(np.abs(coord - value)))
        chosen[dim] = float(coord[idx])
        da = da.isel({dim: idx})
    return da, chosen


def _label(da: xr.DataArray, name: str) -> str:
    return str(da.attrs.get("long_name", name))


def plot_curves(
    ds: xr.Dataset,
    var: str | Sequence[str],
    x: str,
    *,
    over: str | None = None,
    fixed: Mapping[str, float] | None = None,
    count: int = 6,
    path: str | os.PathLike[str] | None = None,
    ax: plt.Axes | None = None,
) -> plt.Figure:
    """Curves of ``var`` against dimension ``x``: one curve per value of ``over`` (``count`` of
    them, evenly spread), the remaining dimensions fixed."""
    names = [var] if isinstance(var, str) else list(var)
    fig, ax = (ax.figure, ax) if ax is not None else plt.subplots(figsize=(5.5, 3.8))
    for name in names:
        keep = [x] + ([over] if over else [])
        da, chosen = _slice(ds, name, keep, fixed)
        if over:
            picks = np.unique(np.linspace(0, da.sizes[over] - 1, count).round().astype(int))
            cmap = plt.get_cmap("viridis")
            for j, k in enumerate(picks):
                c = da.isel({over: k})
                ax.plot(
                    c[x].values,
                    c.values,
                    color=cmap(j / max(1, len(picks) - 1)),
                    label=f"{name}, {over} = {float(da[over][k]):.3g}",
                )
        else:
            ax.plot(da[x].values, da.values, label=name)
    title = ", ".join(f"{k} = {v:.3g}" for k, v in chosen.items())
    ax.set_xlabel(x)
    ax.set_ylabel(", ".join(names))
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_heatmap(
    ds: xr.Dataset,
    var: str,
    x: str,
    y: str,
    *,
    fixed: Mapping[str, float] | None = None,
    cmap: str = "magma",
    log: bool = False,
    path: str | os.PathLike[str] | None = None,
    ax: plt.Axes | None = None,
) -> plt.Figure:
    """Heat map of ``var`` over dimensions ``x`` (horizontal) and ``y`` (vertical)."""
    da, chosen = _slice(ds, var, [x, y], fixed)
    da = da.transpose(y, x)
    fig, ax = (ax.figure, ax) if ax is not None else plt.subplots(figsize=(5.0, 4.2))
    values = np.asarray(da.values, dtype=float)
    norm = None
    if log:
        from matplotlib.colors import LogNorm

        pos = values[values > 0]
        norm = LogNorm(vmin=pos.min(), vmax=pos.max()) if pos.size else None
    mesh = ax.pcolormesh(
        da[x].values, da[y].values, values, cmap=cmap, shading="nearest", norm=norm
    )
    fig.colorbar(mesh, ax=ax, label=_label(da, var))
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    title = ", ".join(f"{k} = {v:.3g}" for k, v in chosen.items())
    ax.set_title(f"{var}" + (f" ({title})" if title else ""), fontsize=9)
    if path is not None:
        save_figure(fig, path)
    return fig
