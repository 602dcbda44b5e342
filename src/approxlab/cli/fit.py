"""``approxlab fit CONFIG.toml|NAME --out DIR``: sweep a lobe fit over its domain, write its table.

DIR also receives ``config.json`` (the validated config, defaults filled in) and ``checkpoint/``
(one row per finished cell; ``--resume`` continues from it). The run is recorded in the run store.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from . import interrupt

if TYPE_CHECKING:
    import xarray as xr
    from rich.progress import Progress

TABLE_NAME = "table.nc"
CONFIG_NAME = "config.json"
CHECKPOINT_NAME = "checkpoint"


def table_metrics(table: xr.Dataset) -> dict[str, Any]:
    """The summary figures a run records (per-cell error statistics, success, evaluations)."""
    import numpy as np

    error = table["error"].values
    return {
        "cells": int(error.size),
        "error_mean": float(np.mean(error)),
        "error_median": float(np.median(error)),
        "error_max": float(np.max(error)),
        "success_fraction": float(np.mean(table["success"].values)),
        "nfev_total": int(table["nfev"].values.sum()),
        "table_config_hash": table.attrs["config_hash"],
    }


class _LazyBar:
    """A progress callback whose bar appears at the first report, i.e. once the checkpoint has
    been accepted (so a refused checkpoint prints its one-line error and nothing else)."""

    def __init__(self, total: int, checkpoint: Path, resume: bool) -> None:
        self.total = total
        self.done = 0
        self.checkpoint = checkpoint
        self.resume = resume
        self.bar: Progress | None = None

    def __call__(self, done: int, total: int) -> None:
        self.done = done
        if self.bar is None:
            from .progress import progress_bar

            if self.resume:  # the first report counts the cells the checkpoint holds
                print(
                    f"resume: reused {done} of {total} finished cells from {self.checkpoint}; "
                    f"fitting {total - done}",
                    file=sys.stderr,
                    flush=True,
                )
            self.bar = progress_bar()
            self.task = self.bar.add_task("fit", total=total)
            self.bar.start()
        self.bar.update(self.task, completed=done)

    def __enter__(self) -> _LazyBar:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.stop()

    def note(self) -> str:
        """The line an interruption prints: what the checkpoint keeps and how to resume."""
        return (
            f"kept {self.done} of {self.total} finished cells in {self.checkpoint}; resume with: "
            + interrupt.command_line(add=("--resume",))
        )


_CONFIG = typer.Argument(
    help="The fit's TOML config, or a built-in name (ggx-sg, ggx-asg, ggx-multilobe-independent, "
    "ggx-combined-equal-energy, ggx-combined-free, ggx-combined-artifact-free, ggx-hybrid)."
)
_OUT = typer.Option("--out", help="Output folder (table.nc, checkpoint).")
_WORKERS = typer.Option(
    "--workers", help="Local processes; 1 = in-process.", show_default="all cores"
)
_SCHEDULER = typer.Option(
    "--scheduler",
    help="Dask scheduler address tcp://HOST:PORT, or 'local' for a LocalCluster of --workers "
    "processes.",
    show_default="local processes",
)
_RESUME = typer.Option("--resume", help="Continue the sweep checkpointed in --out.")
_SEED = typer.Option("--seed", help="Override the config's seed.", show_default="the config's")
_PRESET = typer.Option(
    "--preset", help="quick or full (built-in configs only).", show_default="full"
)
_STORE = typer.Option(
    "--store",
    help="Run store database.",
    show_default="$APPROXLAB_STORE or ~/.cache/approxlab/runs.sqlite",
)
_FORCE = typer.Option("--force", help="Overwrite a table.nc already in --out.")


def fit_cmd(
    config: Annotated[str, _CONFIG],
    out: Annotated[Path, _OUT],
    workers: Annotated[int | None, _WORKERS] = None,
    scheduler: Annotated[str | None, _SCHEDULER] = None,
    resume: Annotated[bool, _RESUME] = False,
    seed: Annotated[int | None, _SEED] = None,
    preset: Annotated[str | None, _PRESET] = None,
    store: Annotated[Path | None, _STORE] = None,
    force: Annotated[bool, _FORCE] = False,
) -> None:
    """Fit the config's model at every cell of its domain and record the run."""
    from ..cases.ggx_ibl_fit import resolve_config
    from ..fitting.config import build_job
    from ..fitting.executors import make_executor
    from ..fitting.sweep import check_sweep_memory
    from .checks import check_count, check_out_dir, check_seed

    # a checkpoint in --out speaks for itself (resume it or not); a table alone is work lost
    keep = force or resume or (out / CHECKPOINT_NAME).exists()
    check_out_dir("--out", out, force=keep, keeps=(TABLE_NAME,))
    check_count("workers", workers)
    cfg = resolve_config(config, preset)
    if seed is not None:
        cfg["seed"] = check_seed(seed, "seed")
    job = build_job(cfg)
    check_sweep_memory(job.domain, len(job.problem.param_names), owner="fit")
    executor = make_executor(workers, scheduler)  # checks --scheduler before the store
    with executor:
        _fit(job, cfg, executor, out=out, store=store, resume=resume)


def _fit(
    job: Any, cfg: dict[str, Any], executor: Any, *, out: Path, store: Path | None, resume: bool
) -> None:
    """The sweep, recorded in the run store; the table and its config written together."""
    from ..atomic import transaction, write_text
    from ..fitting.reference_spec import reference_albedo
    from ..fitting.table import with_albedo, write_table
    from ..store import RunStore

    bar = _LazyBar(job.domain.size, out / CHECKPOINT_NAME, resume)
    interrupt.set_note(bar.note)
    runs = RunStore(store)
    with runs.run("fit", cfg, seed=job.seed) as run:
        run.metrics["executor"] = repr(executor)
        started = time.perf_counter()
        with bar as progress:
            table = job.run(
                executor, checkpoint=out / CHECKPOINT_NAME, resume=resume, progress=progress
            )
        run.metrics.update(table_metrics(table))
        run.metrics["sweep_seconds"] = time.perf_counter() - started
        if set(job.domain.names) == {"roughness", "cos_theta"}:
            # the equal-energy shaders read E from the LUT: the fitted reference's own albedo
            # (None for GGX, which with_albedo integrates as before)
            table = with_albedo(table, reference_albedo(cfg.get("reference", {}), table))
        # the table and its config land together; then the command is done, so a signal from
        # here on (the run record, the last lines) counts as after it (atomic.py, final)
        with transaction(final=True):
            table_path = write_table(table, out / TABLE_NAME)
            config_path = write_text(
                out / CONFIG_NAME, json.dumps(cfg, indent=2, sort_keys=True) + "\n"
            )
        run.artifacts.update(table=table_path, config=config_path)
    typer.echo(f"{out / TABLE_NAME}")
    typer.echo(
        f"run {run.id}: {job.domain.size} cells, max error {run.metrics['error_max']:.4g}, "
        f"recorded in {runs.path}",
        err=True,
    )


def register(app: typer.Typer) -> None:
    app.command("fit")(fit_cmd)
