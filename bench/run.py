"""Run every benchmark under bench/ and print its figures; write them to out/bench/results.json.

Each ``bench/bench_*.py`` defines ``main() -> dict``: raw rates plus ratios to a baseline
measured in the same run (these machines are shared and noisy, so only ratios are comparable).
``python bench/run.py NAME ...`` runs only the named ones (``ggx_lobe`` for bench_ggx_lobe.py).
"""

from __future__ import annotations

import importlib.util
import json
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv: list[str]) -> int:
    wanted = set(argv)
    results: dict[str, dict] = {}
    for path in sorted(HERE.glob("bench_*.py")):
        name = path.stem.removeprefix("bench_")
        if wanted and name not in wanted:
            continue
        print(f"== {name}", flush=True)
        start = time.perf_counter()
        figures = _load(path).main()
        figures["bench_wall_s"] = round(time.perf_counter() - start, 2)
        results[name] = figures
        for key, value in figures.items():
            print(f"   {key}: {value}")
    out = Path("out/bench")
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=2))
    print(f"wrote {out / 'results.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
