import os
import random
import signal
import sqlite3
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from approxlab.domain import Axis, Domain
from approxlab.errors import ApproxlabError
from approxlab.fitting.checkpoint import FILENAME, Checkpoint
from approxlab.fitting.executors import LocalExecutor
from approxlab.fitting.result import CellResult
from approxlab.fitting.sweep import sweep
from tests._sweep_problems import ExpDecayProblem, read_log

ROOT = Path(__file__).resolve().parents[1]
DOMAIN = Domain([Axis("a", 6), Axis("b", 4, low=0.1, high=0.9)])


def open_ckpt(path, *, config_hash="h1", names=("p", "q"), shape=(2, 3), resume=False):
    return Checkpoint.open(
        path, config_hash=config_hash, param_names=names, shape=shape, resume=resume
    )


def result(x, **kw):
    fields = dict(
        fun=0.5, error=0.1, nfev=3, nit=2, status=0, success=True, start="guess", method="m"
    )
    fields.update(kw)
    return CellResult(x=np.asarray(x, dtype=float), **fields)


def test_cells_round_trip_exactly(tmp_path):
    x = np.array([np.pi, np.nextafter(1.0, 2.0)])
    with open_ckpt(tmp_path) as ck:
        ck.record(4, result(x, fun=float("nan"), error=float("inf"), starts=("guess", "scan-0")))
        ck.record(1, result([0.0, -1e-310], success=False, status=3, message="no"))
    with open_ckpt(tmp_path, resume=True) as ck:
        assert len(ck) == 2
        cells = ck.load()
    assert sorted(cells) == [1, 4]
    assert cells[4].x.tobytes() == x.tobytes()  # bit-exact, so resumed chains get exact hints
    assert np.isnan(cells[4].fun) and cells[4].error == float("inf")
    assert cells[4].starts == ("guess", "scan-0")
    assert cells[1].x[1] == -1e-310 and not cells[1].success and cells[1].message == "no"


def test_checkpoint_of_another_sweep_is_refused(tmp_path):
    with open_ckpt(tmp_path) as ck:
        ck.record(0, result([1.0, 2.0]))
    with pytest.raises(ApproxlabError, match="its config_hash is 'h1', this sweep's is 'h2'"):
        open_ckpt(tmp_path, config_hash="h2", resume=True)
    with pytest.raises(ApproxlabError, match="its shape is"):
        open_ckpt(tmp_path, shape=(3, 2), resume=True)
    with pytest.raises(ApproxlabError, match=r"already holds 1 finished cell\(s\); pass resume"):
        open_ckpt(tmp_path)


def test_unreadable_checkpoint_is_an_error(tmp_path):
    (tmp_path / FILENAME).write_bytes(b"this is not a database" * 100)
    with pytest.raises(ApproxlabError, match="is not readable"):
        open_ckpt(tmp_path)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ApproxlabError, match="must be a directory"):
        open_ckpt(tmp_path / "file")


def test_sweep_refuses_a_checkpoint_made_with_another_config(tmp_path):
    sweep(ExpDecayProblem(), DOMAIN, seed=1, executor=LocalExecutor(1), checkpoint=tmp_path)
    with pytest.raises(ApproxlabError, match="belongs to another sweep: its config_hash"):
        sweep(
            ExpDecayProblem(),
            DOMAIN,
            seed=2,
            executor=LocalExecutor(1),
            checkpoint=tmp_path,
            resume=True,
        )


SCRIPT = """
import sys
from approxlab.domain import Axis, Domain
from approxlab.fitting.executors import LocalExecutor
from approxlab.fitting.sweep import sweep
from tests._sweep_problems import ExpDecayProblem

log, ckpt, continuation = sys.argv[1], sys.argv[2], sys.argv[3] or None
domain = Domain([Axis("a", 6), Axis("b", 4, low=0.1, high=0.9)])
problem = ExpDecayProblem(log_path=log, delay=0.04)
sweep(problem, domain, seed=5, executor=LocalExecutor(2), continuation=continuation,
      checkpoint=ckpt)
print("finished")
"""


@pytest.mark.slow
@pytest.mark.parametrize("continuation", [None, "b"])
def test_resume_after_sigkill_gives_the_uninterrupted_table(tmp_path, continuation):
    log, ckpt = tmp_path / "fits.jsonl", tmp_path / "ck"
    n = DOMAIN.size
    kill_after = random.Random(f"resume-{continuation}").randint(3, n - 8)
    proc = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, str(log), str(ckpt), continuation or ""],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep + str(ROOT)},
        start_new_session=True,  # its own process group: the kill takes the workers with it
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 60
    while len(read_log(str(log))) < kill_after:
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "the sweep did not start"
        time.sleep(0.002)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL

    first = read_log(str(log))
    with sqlite3.connect(ckpt / FILENAME) as db:  # the killed run left a readable checkpoint
        recorded = {row[0] for row in db.execute("SELECT flat_index FROM cells")}
    flat = {(c["a"], c["b"]): i for i, (_, c) in enumerate(DOMAIN.cells())}
    first_fits = Counter(flat[(e["a"], e["b"])] for e in first)
    assert max(first_fits.values()) == 1
    assert recorded <= set(first_fits)  # recorded cells were really fitted
    assert kill_after - 2 <= len(recorded) < n  # killed mid-sweep (at most 2 cells in flight)

    problem = ExpDecayProblem(log_path=str(log))
    resumed = sweep(
        problem,
        DOMAIN,
        seed=5,
        executor=LocalExecutor(2),
        continuation=continuation,
        checkpoint=ckpt,
        resume=True,
    )
    second_fits = Counter(flat[(e["a"], e["b"])] for e in read_log(str(log))[len(first) :])
    # the resume fits exactly the cells the checkpoint lacked, each once: none lost, none twice
    assert set(second_fits) == set(range(n)) - recorded
    assert max(second_fits.values()) == 1
    uninterrupted = sweep(
        ExpDecayProblem(), DOMAIN, seed=5, executor=LocalExecutor(1), continuation=continuation
    )
    xr.testing.assert_identical(resumed, uninterrupted)

    # a second resume finds everything done and fits nothing
    again = sweep(
        problem,
        DOMAIN,
        seed=5,
        executor=LocalExecutor(1),
        continuation=continuation,
        checkpoint=ckpt,
        resume=True,
    )
    assert len(read_log(str(log))) == len(first) + sum(second_fits.values())
    xr.testing.assert_identical(again, uninterrupted)
