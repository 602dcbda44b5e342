"""``approxlab export TABLE --format F --out FILE``: shader code and LUT files of a table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

_FORMAT = typer.Option(
    "--format", help="glsl | hlsl (shader + LUT beside it) or exr | dds | png | h (the LUT)."
)
_OUT = typer.Option("--out", help="Output file (the shader, or the LUT for LUT formats).")
_CHAIN = typer.Option(
    "--chain-size",
    help="Face size of level 0 of the prefiltered cube chain the shader reads "
    "[256 Gaussian, 128 GGX].",
)
_TEXELS = typer.Option("--texels-per-width", help="The chain's texels per kernel width k [2].")
_DIRECTION = typer.Option(
    "--direction", help="Split-sum lookup direction: reflection [default] or dominant."
)
_DDS = typer.Option("--dds-format", help="DDS texel format: rgba32f or rgba16f.")


def register(app: typer.Typer) -> None:
    @app.command("export")
    def export_cmd(
        table: Annotated[Path, typer.Argument(help="A table file (NetCDF): fitted, DFG or LTC.")],
        fmt: Annotated[str, _FORMAT],
        out: Annotated[Path, _OUT],
        chain_size: Annotated[int | None, _CHAIN] = None,
        texels_per_width: Annotated[float | None, _TEXELS] = None,
        direction: Annotated[str | None, _DIRECTION] = None,
        dds_format: Annotated[str, _DDS] = "rgba32f",
    ) -> None:
        """Write shader code and LUTs for TABLE; prints every file written."""
        from ..export.shaders import export_table
        from ..tables import read_dataset

        written = export_table(
            read_dataset(table),
            out,
            fmt,
            chain_size=chain_size,
            texels_per_width=texels_per_width,
            direction=direction,
            dds_format=dds_format,
        )
        for path in written:
            typer.echo(str(path))
