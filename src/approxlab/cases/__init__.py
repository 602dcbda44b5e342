"""Built-in case studies: each a function ``run(out_dir, preset) -> Path`` (its report or summary).

A case registers itself under a name; ``approxlab run NAME`` looks it up here.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path

from ..errors import check_choice

PRESETS = ("quick", "full")

CaseRunner = Callable[..., Path]

#: name -> "module:function" (imported lazily, so the CLI starts fast)
CASES: dict[str, str] = {
    "acquire-preview": "approxlab.cases.acquire_preview:run",
}


def get_case(name: str) -> CaseRunner:
    check_choice("case", name, sorted(CASES))
    module, func = CASES[name].split(":")
    return getattr(importlib.import_module(module), func)
