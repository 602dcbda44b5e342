"""``approxlab validate TABLE [TABLE ...] --out DIR``: fitted tables rendered against the reference.

For every environment, scene and roughness it renders the importance-sampled reference (of the
reference the tables were fitted to, which they record: GGX, Beckmann, Charlie, a measured BRDF
or a user's function; tables of two references are refused), the split-sum baselines
(reflection and dominant direction) and each table's lobe model, and writes under DIR the
images (EXR + tone-mapped PNG), difference images, flip-books and ``metrics.json`` (flat records
``{env, scene, roughness, method, band, metric, value}``); see :mod:`approxlab.render.validate`.
Every input is checked before the first render.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from . import interrupt

if TYPE_CHECKING:
    from rich.progress import Progress

METRICS_NAME = "metrics.json"

_TABLES = typer.Argument(help="Fitted lobe tables (NetCDF), at most one per model variant.")
_ENV = typer.Option(
    "--env",
    help="'procedural', a built-in map (studio) or an EXR/HDR file; repeat for more.",
    show_default="procedural",
)
_ROUGHNESS = typer.Option(
    "--roughness",
    help="Perceptual roughness in [0, 1]; repeat for more.",
    show_default="0.3 0.6 0.9",
)
_SCENE = typer.Option("--scene", help="sphere or plane; repeat for both.", show_default="sphere")
_SIZE = typer.Option("--size", help="Image height in pixels (the plane is twice as wide).")
_SPP = typer.Option("--spp", help="Samples per pixel of the reference render.")
_ENV_HEIGHT = typer.Option(
    "--env-height",
    help="Box-filter the maps down to this height (the map's / a power of two; at least 16).",
    show_default="the map's own",
)
_SEED = typer.Option("--seed", help="Seed of the reference's sampler (an integer >= 0).")
_OUT = typer.Option("--out", help="Output folder.")
_FORCE = typer.Option("--force", help="Overwrite the metrics.json of an earlier validation.")
_ALLOW = typer.Option(
    "--allow-extrapolation",
    help="Validate at roughness values outside a table's range (warns instead of refusing).",
)

DEFAULT_ROUGHNESS = (0.3, 0.6, 0.9)


class _LazyBar:
    """Progress over the (env, scene, roughness) renders; the bar appears at the first report,
    i.e. after every input has been checked, so a bad input prints its one line and nothing else.
    """

    def __init__(self, total: int) -> None:
        self.total = total
        self.done = 0
        self.bar: Progress | None = None

    def __call__(self, label: str) -> None:
        if self.bar is None:
            from .progress import progress_bar

            self.bar = progress_bar()
            self.task = self.bar.add_task("validate", total=self.total)
            self.bar.start()
        # validate reports a scene when it starts it: the ones before it are finished
        self.bar.update(self.task, completed=self.done, description=label)
        self.done += 1

    def __enter__(self) -> _LazyBar:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if self.bar is not None:
            if exc_type is None:
                self.bar.update(self.task, completed=self.total, description="validate")
            self.bar.stop()


def _interrupt_note(out: Path) -> str:
    """What an interrupted validation leaves: its files land together, with metrics.json last."""
    if (out / METRICS_NAME).exists():
        return f"it had finished: its files are in {out}"
    rerun = interrupt.command_line(add=("--force",))
    return f"none of its files were written (they land together at the end); rerun with: {rerun}"


def register(app: typer.Typer) -> None:
    @app.command("validate")
    def validate_cmd(
        tables: Annotated[list[Path], _TABLES],
        out: Annotated[Path, _OUT],
        env: Annotated[list[str] | None, _ENV] = None,
        roughness: Annotated[list[float] | None, _ROUGHNESS] = None,
        scene: Annotated[list[str] | None, _SCENE] = None,
        size: Annotated[int, _SIZE] = 128,
        spp: Annotated[int, _SPP] = 256,
        env_height: Annotated[int | None, _ENV_HEIGHT] = None,
        seed: Annotated[int, _SEED] = 0,
        force: Annotated[bool, _FORCE] = False,
        allow_extrapolation: Annotated[bool, _ALLOW] = False,
    ) -> None:
        """Render reference, split-sum and TABLE's models; write images and metrics.json to DIR."""
        from ..atomic import transaction
        from ..cases.ggx_ibl_verdict import (
            VERDICT_NAME,
            print_summary,
            validation_costs,
            write_verdict,
        )
        from ..errors import check_memory, check_positive_int, check_range
        from ..fitting.reference_spec import tables_reference
        from ..render.validate import validate, write_metrics
        from ..tables import read_dataset
        from .checks import check_out_dir, check_seed
        from .domain_guard import check_roughness_inside

        check_out_dir("--out", out, force=force, keeps=(METRICS_NAME,))
        interrupt.set_note(lambda: _interrupt_note(out))
        envs = env or ["procedural"]
        roughs = roughness or list(DEFAULT_ROUGHNESS)
        scenes = scene or ["sphere"]
        # the library's own checks, in its words, before the estimate and the domain guard below
        for r in roughs:
            check_range("roughness", r, 0.0, 1.0, owner="validate")
        check_positive_int("size", size, owner="validate")
        # ~40 float64 RGB images of size x 2 size alive per render (the renders, their
        # differences and tone-mapped copies, FLIP's working set)
        check_memory(
            40 * 8 * 3 * 2 * size * size,
            f"Rendering at --size {size}",
            hint="Use a smaller --size.",
        )
        check_seed(seed, "seed")
        datasets = [read_dataset(t) for t in tables]
        # the reference the tables were fitted to (one for all; None: GGX, the kernel's)
        spec = tables_reference(datasets, [str(t) for t in tables])
        for line in check_roughness_inside(datasets, tables, roughs, allow=allow_extrapolation):
            typer.echo(line, err=True)
        # before the transaction: the costs export shaders to a scratch folder of their own
        costs, note = validation_costs(datasets)
        # final: once the images, metrics and verdict landed, a signal no longer interrupts
        with transaction(final=True), _LazyBar(len(envs) * len(roughs) * len(scenes)) as bar:
            result = validate(
                datasets,
                envs,
                roughs,
                out,
                scenes=scenes,
                size=size,
                spp=spp,
                env_height=env_height,
                seed=seed,
                progress=bar,
                reference=None if spec is None else spec.at,
            )
            metrics = write_metrics(out / METRICS_NAME, result.records)
            verdict = write_verdict(out / VERDICT_NAME, result.records, costs, note)
        print_summary(verdict, {"images": out, "verdict": out / VERDICT_NAME, "metrics": metrics})
