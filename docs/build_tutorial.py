"""Build docs/tutorial.ipynb from docs/tutorial.py, the diffable source of the tutorial.

    .venv/bin/python docs/build_tutorial.py          # rewrite docs/tutorial.ipynb
    .venv/bin/python docs/build_tutorial.py --check  # exit 1 if the notebook is stale

The source uses the "percent" cell format (as jupytext and editors read it): a line ``# %%``
starts a code cell and ``# %% [markdown]`` a markdown cell whose lines are comments (``# text``).
Everything before the first marker is the file's own header, not part of the notebook. In code
cells a commented IPython magic (``# %matplotlib inline``) becomes the magic, so the source stays
a plain Python script that runs without Jupyter. The notebook is written without outputs and with
fixed cell ids, so rebuilding an unchanged source gives the same bytes;
tests/test_docs_tutorial.py executes it and checks that it matches this source.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import nbformat

from approxlab.atomic import write_text

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "tutorial.py"
NOTEBOOK = HERE / "tutorial.ipynb"

_MARKER = re.compile(r"^# %%(?: \[(?P<kind>markdown)\])?\s*$")
_MAGIC = re.compile(r"^# (%[A-Za-z].*)$")


def _trim(lines: list[str]) -> list[str]:
    while lines and not lines[0].strip():
        lines = lines[1:]
    while lines and not lines[-1].strip():
        lines = lines[:-1]
    return lines


def _markdown(lines: list[str], number: int) -> str:
    out = []
    for line in lines:
        if line == "#":
            out.append("")
        elif line.startswith("# "):
            out.append(line[2:])
        else:
            raise ValueError(
                f"{SOURCE.name}: markdown cell {number} has a line that is not a comment: {line!r}"
            )
    return "\n".join(out)


def cells(text: str) -> list[tuple[str, str]]:
    """The (kind, source) of every cell of a percent-format script, in order."""
    found: list[tuple[str, list[str]]] = []
    for line in text.splitlines():
        match = _MARKER.match(line)
        if match:
            found.append((match["kind"] or "code", []))
        elif found:
            found[-1][1].append(line)
    out = []
    for number, (kind, lines) in enumerate(found, start=1):
        lines = _trim(lines)
        if kind == "markdown":
            out.append((kind, _markdown(lines, number)))
        else:
            out.append((kind, "\n".join(_MAGIC.sub(r"\1", line) for line in lines)))
    return out


def build(text: str) -> nbformat.NotebookNode:
    """The notebook (nbformat 4, no outputs, ids cell-01, cell-02, ...) of a percent script."""
    nb = nbformat.v4.new_notebook()
    nb.metadata = {
        "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
        "language_info": {"name": "python"},
    }
    for number, (kind, source) in enumerate(cells(text), start=1):
        make = nbformat.v4.new_markdown_cell if kind == "markdown" else nbformat.v4.new_code_cell
        nb.cells.append(make(source, id=f"cell-{number:02d}"))
    nbformat.validate(nb)
    return nb


def render(text: str) -> str:
    """The notebook file's text for a percent script."""
    return nbformat.writes(build(text)) + "\n"


def main(argv: list[str]) -> int:
    wanted = render(SOURCE.read_text())
    if argv == ["--check"]:
        if NOTEBOOK.read_text() != wanted:
            print(f"{NOTEBOOK} is stale; run: python {Path(__file__).name}", file=sys.stderr)
            return 1
        return 0
    if argv:
        print(__doc__, file=sys.stderr)
        return 2
    write_text(NOTEBOOK, wanted)
    print(f"wrote {NOTEBOOK}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
