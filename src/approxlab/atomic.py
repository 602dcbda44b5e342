"""Atomic file writes: a temporary file in the same folder, then ``os.replace``.

An interrupted run never leaves a half-written table, image or report behind: readers see either
the old file or the complete new one.

A temporary file is named ``.<name>.pid<PID>.<random>.tmp``: a process killed by SIGKILL cannot
remove its own, so the first write of a later process into a folder removes the temporary files
there whose process is gone (:func:`remove_stale_temporaries`).

A command that writes several files wraps its work in :func:`transaction`: inside it every
:func:`atomic_path` keeps its finished temporary file instead of renaming it, and the renames all
happen when the block ends without an exception. A block that fails (a refused export after its
LUT was written, Ctrl-C, a full disk) removes its temporary files and the folders it created, so
the output folder is left exactly as it was.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import re
import signal
import tempfile
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class _Staged:
    """The files and folders of one open transaction, in the order they were made."""

    renames: list[tuple[Path, Path]] = field(default_factory=list)
    folders: list[Path] = field(default_factory=list)


_TRANSACTION: contextvars.ContextVar[_Staged | None] = contextvars.ContextVar(
    "approxlab_atomic_transaction", default=None
)


_TEMP_NAME = re.compile(r"^\..+\.pid(\d+)\.[^.]+\.tmp$")
_SWEPT: set[Path] = set()  # folders this process already cleaned


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: someone else's process, alive
        return True
    return True


def remove_stale_temporaries(folder: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporary files in ``folder`` left by processes that no longer run (a process
    with a reused pid keeps its files: harmless); returns what was removed."""
    removed = []
    with contextlib.suppress(OSError):
        for entry in os.scandir(folder):
            match = _TEMP_NAME.match(entry.name)
            if match and int(match.group(1)) != os.getpid() and not _alive(int(match.group(1))):
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)
                    removed.append(Path(entry.path))
    return removed


def _sweep_once(folder: Path) -> None:
    key = folder.resolve()
    if key not in _SWEPT:
        _SWEPT.add(key)
        remove_stale_temporaries(folder)


def _make_parents(folder: Path, staged: _Staged | None) -> None:
    """``mkdir -p`` that remembers (in an open transaction) which folders it created."""
    missing = []
    for parent in (folder, *folder.parents):
        if parent.exists():
            break
        missing.append(parent)
    folder.mkdir(parents=True, exist_ok=True)
    if staged is not None:
        staged.folders.extend(reversed(missing))


def _commit_file(tmp: Path, path: Path) -> None:
    """fsync the finished temporary file, give it a plain file's mode and rename it."""
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    # mkstemp creates the file 0600; give it the mode a plain open() would have.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, path)


def _written(tmp: Path, path: Path, staged: _Staged | None) -> None:
    """The temporary file of ``path`` is complete: rename it now, or at the end of the open
    transaction. (One call per file written: the fault tests make the N-th call fail.)"""
    if staged is None:
        _commit_file(tmp, path)
    else:
        staged.renames.append((tmp, path))


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed onto ``path`` (at the end
    of the enclosing :func:`transaction`, if there is one)."""
    path = Path(path)
    staged = _TRANSACTION.get()
    _make_parents(path.parent, staged)
    _sweep_once(path.parent)
    prefix = f".{path.name}.pid{os.getpid()}."
    fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        _written(tmp_path, path, staged)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    finally:
        if staged is None and tmp_path.exists():
            tmp_path.unlink()


@contextlib.contextmanager
def transaction(*, final: bool = False) -> Iterator[None]:
    """All atomic writes of the block land together, or none of them (see the module doc).

    Nested transactions join the outer one. Code inside must not read back a file it wrote in
    the same block (the file appears at its name only when the block ends).

    ``final``: the command's last writes. Once they have landed the command is done, so the
    signals held during the renames stay held for the rest of it (its run-store record and its
    last lines), and a Ctrl-C or SIGTERM there cannot report as interrupted a command whose
    files are all in place; :func:`release_final_hold` (the CLI calls it as it exits) restores
    the handlers.
    """
    if _TRANSACTION.get() is not None:
        yield
        return
    staged = _Staged()
    token = _TRANSACTION.set(staged)
    try:
        yield
    except BaseException:
        _TRANSACTION.reset(token)
        _rollback(staged)
        raise
    _TRANSACTION.reset(token)
    with _signals_held(keep=final):  # a Ctrl-C here counts as after the last rename
        try:
            for tmp, path in staged.renames:
                _commit_file(tmp, path)
        except BaseException:
            _rollback(staged)
            raise


_HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)


#: Handlers that final transactions replaced, restored by :func:`release_final_hold`.
_FINAL_HOLDS: list[dict[int, Any]] = []


def release_final_hold() -> None:
    """Restore the signal handlers that ``transaction(final=True)`` left holding, where the hold
    is still installed (an outer block that put its own handlers back meanwhile wins)."""
    while _FINAL_HOLDS:
        previous = _FINAL_HOLDS.pop()
        held = {
            s: h for s, h in previous.items() if signal.getsignal(s) is _taken_as_after_the_commit
        }
        _restore(held)


def _restore(previous: dict[int, Any]) -> None:
    for signum, handler in previous.items():
        if handler is not None:  # None: a handler set outside Python, left as it is
            signal.signal(signum, handler)


@contextlib.contextmanager
def _signals_held(keep: bool = False) -> Iterator[None]:
    """Hold off Ctrl-C and SIGTERM while a transaction renames its files: a signal in the middle
    of the renames would leave half the files renamed, and one after them would report as
    interrupted a command whose files are all in place. A signal that arrives here is taken as
    having come just after the command's last write: the renames finish and the command goes on
    (for every command but ``run`` it is at its end; a second Ctrl-C stops a ``run``). (A Python
    handler swap, not a thread signal mask: the kernel gives a process's signal to any thread
    that does not block it, and numba or executor threads do not.)"""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _taken_as_after_the_commit) for s in _HELD_SIGNALS}
    try:
        yield
    except BaseException:
        _restore(previous)
        raise
    if keep:  # a final transaction: held until release_final_hold
        _FINAL_HOLDS.append(previous)
    else:
        _restore(previous)


def _taken_as_after_the_commit(signum: int, frame: object) -> None:
    """The handler of :func:`_signals_held`: the signal came after the command's last write."""


@contextlib.contextmanager
def scratch() -> Iterator[None]:
    """Writes of the block land at once even inside a :func:`transaction`: for scratch files
    that the block reads back (a temporary folder's exports whose sizes are measured)."""
    token = _TRANSACTION.set(None)
    try:
        yield
    finally:
        _TRANSACTION.reset(token)


def _rollback(staged: _Staged) -> None:
    """Remove the staged temporary files and the folders the block created (if empty)."""
    for tmp, _ in staged.renames:
        tmp.unlink(missing_ok=True)
    for folder in reversed(staged.folders):
        with contextlib.suppress(OSError):  # not empty: someone else wrote there
            folder.rmdir()


def make_dirs(path: str | os.PathLike[str]) -> Path:
    """``mkdir -p path``; inside a :func:`transaction` the folders it creates are removed again
    if the block fails."""
    path = Path(path)
    _make_parents(path, _TRANSACTION.get())
    return path


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)
