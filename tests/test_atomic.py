"""Atomic writes and transactions: all of a command's files land together, or none."""

import errno
import os
import signal
import time
from pathlib import Path

import pytest

from approxlab import atomic
from approxlab.atomic import atomic_path, make_dirs, transaction, write_text


def test_a_write_replaces_the_file_whole(tmp_path):
    path = write_text(tmp_path / "a" / "b.txt", "one")
    write_text(path, "two")
    assert path.read_text() == "two"
    assert sorted(p.name for p in path.parent.iterdir()) == ["b.txt"]  # no temporaries left


def test_a_transaction_lands_every_file_at_its_end(tmp_path):
    with transaction():
        write_text(tmp_path / "x.txt", "x")
        write_text(tmp_path / "sub" / "y.txt", "y")
        assert not (tmp_path / "x.txt").exists()  # staged, under a hidden temporary name
        with transaction():  # nested: joins the outer one
            write_text(tmp_path / "z.txt", "z")
    assert {p.name for p in tmp_path.rglob("*.txt")} == {"x.txt", "y.txt", "z.txt"}
    assert [p for p in tmp_path.rglob(".*")] == []


def test_a_failed_transaction_leaves_the_folder_as_it_was(tmp_path):
    (tmp_path / "keep.txt").write_text("kept")
    write_text(tmp_path / "old.txt", "old")
    with pytest.raises(RuntimeError), transaction():
        write_text(tmp_path / "old.txt", "new")
        write_text(tmp_path / "a" / "b" / "c.txt", "c")
        make_dirs(tmp_path / "empty" / "folder")
        raise RuntimeError("refused after writing")
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["keep.txt", "old.txt"]
    assert (tmp_path / "old.txt").read_text() == "old"


def test_ctrl_c_during_the_renames_counts_as_after_the_last_one(tmp_path, monkeypatch):
    # Ctrl-C between two renames (the race a fault test once hit) must not leave half the
    # transaction at its names, nor report as interrupted a command whose files all landed:
    # the renames finish and the block ends normally, the handler restored.
    commit = atomic._commit_file
    renamed = []

    def commit_then_signal(tmp, path):
        commit(tmp, path)
        renamed.append(path.name)
        if len(renamed) == 1:
            signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(atomic, "_commit_file", commit_then_signal)
    with transaction():
        for name in "abc":
            write_text(tmp_path / f"{name}.txt", name)
    assert renamed == ["a.txt", "b.txt", "c.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt", "c.txt"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with pytest.raises(KeyboardInterrupt):  # and Ctrl-C works again at once
        signal.raise_signal(signal.SIGINT)


def test_a_failing_write_removes_its_temporary(tmp_path, monkeypatch):
    def full(tmp, path, staged):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(atomic, "_written", full)
    with pytest.raises(OSError), atomic_path(tmp_path / "t.bin") as tmp:
        tmp.write_bytes(b"partial")
    assert list(tmp_path.iterdir()) == []


def _write_forever(folder: str, ready) -> None:
    from approxlab.atomic import atomic_path

    with atomic_path(Path(folder) / "table.nc") as tmp:
        tmp.write_bytes(b"half a table")
        ready.set()
        time.sleep(60)


def test_a_killed_writers_temporary_file_is_removed_by_the_next_write_there(tmp_path):
    """SIGKILL leaves the hidden temporary file behind; the next process writing into that
    folder removes it, and keeps a live writer's and files that are not ours."""
    import multiprocessing
    import signal
    import subprocess
    import sys

    from approxlab.atomic import write_text

    ctx = multiprocessing.get_context("fork")
    ready = ctx.Event()
    writer = ctx.Process(target=_write_forever, args=(str(tmp_path), ready))
    writer.start()
    assert ready.wait(30)
    os.kill(writer.pid, signal.SIGKILL)
    writer.join()
    [stale] = tmp_path.glob(".table.nc.*.tmp")
    assert f".pid{writer.pid}." in stale.name
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / f".other.nc.pid{live.pid}.abc_12.tmp").write_bytes(b"being written")
        (tmp_path / ".notes.tmp").write_bytes(b"not ours")
        code = (
            "import sys; from approxlab.atomic import write_text; "
            "write_text(sys.argv[1] + '/report.txt', 'ok')"
        )
        subprocess.run([sys.executable, "-c", code, str(tmp_path)], check=True)
        names = sorted(p.name for p in tmp_path.iterdir())
        assert names == [".notes.tmp", f".other.nc.pid{live.pid}.abc_12.tmp", "report.txt"]
    finally:
        live.kill()
        live.wait()
    write_text(tmp_path / "again.txt", "x")  # the other writer is gone now too
    assert sorted(p.name for p in tmp_path.iterdir()) == [".notes.tmp", "again.txt", "report.txt"]


def test_a_final_transaction_holds_signals_until_released(tmp_path):
    # the command's last writes: once they landed, a Ctrl-C (its run record, its last lines)
    # counts as after the command, until the CLI releases the hold as it exits
    with transaction(final=True):
        write_text(tmp_path / "table.nc", "t")
    try:
        signal.raise_signal(signal.SIGINT)  # swallowed: the command is done
        signal.raise_signal(signal.SIGTERM)
        assert (tmp_path / "table.nc").read_text() == "t"
    finally:
        atomic.release_final_hold()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with pytest.raises(KeyboardInterrupt):
        signal.raise_signal(signal.SIGINT)
    # a plain transaction restores the handlers at once
    with transaction():
        write_text(tmp_path / "other.txt", "o")
    with pytest.raises(KeyboardInterrupt):
        signal.raise_signal(signal.SIGINT)
    # a final transaction that fails holds nothing
    with pytest.raises(RuntimeError), transaction(final=True):
        write_text(tmp_path / "never.txt", "n")
        raise RuntimeError("refused")
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_the_cli_releases_the_final_hold(tmp_path, capsys):
    # an in-process `approxlab fit` ends with its final transaction: main releases the hold
    from approxlab.cli import main

    config = tmp_path / "fit.toml"
    config.write_text(
        '[domain.roughness]\nsize = 2\n[domain.cos_theta]\nsize = 2\n[model]\nname = "sg"\n'
        "[objective]\nsamples = 64\n"
    )
    with pytest.raises(SystemExit) as info:
        main(["fit", str(config), "--out", str(tmp_path / "o"), "--workers", "1",
              "--store", str(tmp_path / "runs.sqlite")])  # fmt: skip
    assert info.value.code == 0, capsys.readouterr().err
    assert (tmp_path / "o" / "table.nc").is_file()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert not atomic._FINAL_HOLDS
