"""``approxlab run NAME --out DIR --preset quick|full``: a built-in case study end to end."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..cases import PRESETS, get_case
from ..errors import check_choice


def register(app: typer.Typer) -> None:
    @app.command("run")
    def run_cmd(
        name: Annotated[str, typer.Argument(help="A built-in case (see `approxlab cases`).")],
        out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("out/run"),
        preset: Annotated[str, typer.Option("--preset", help="quick or full.")] = "quick",
    ) -> None:
        """Run a case study through the whole cycle and print where its result is."""
        check_choice("preset", preset, PRESETS)
        result = get_case(name)(out, preset=preset)
        typer.echo(f"result: {result}")

    @app.command("cases")
    def cases_cmd() -> None:
        """List the built-in case studies."""
        from ..cases import CASES

        for case in sorted(CASES):
            typer.echo(case)
