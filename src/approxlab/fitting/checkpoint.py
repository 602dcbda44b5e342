"""Per-cell checkpoints of a domain sweep: one SQLite database, one row committed per finished cell.

Design. ``DIR/checkpoint.sqlite`` holds a ``meta`` table (format version, the sweep's config hash,
parameter names, domain shape) and a ``cells`` table with one row per finished cell, keyed by the
cell's flat (C-order) index. Each row is inserted in its own transaction, so a cell is either
recorded completely or not at all: SQLite's write-ahead log (``journal_mode=WAL``) makes a commit
atomic, and a process killed at any instant (SIGKILL included) leaves the database at its last
commit; the next open rolls the log forward or back. ``synchronous=NORMAL`` skips the fsync per
commit: it is still safe against a killed process, and a power loss can cost only the last few
cells (refitted on resume), never consistency.

Values are stored exactly: the parameter vector as the little-endian bytes of its float64 array,
scalars as SQLite REAL (an IEEE double; NaN, which SQLite stores as NULL, reads back as NaN). A
resumed sweep therefore continues a chain from bit-identical hints, and its table equals the table
of an uninterrupted run.

A checkpoint belongs to one sweep configuration: opening it with another config hash, other
parameter names or another domain shape is refused, and so is opening a non-empty checkpoint
without ``resume=True`` (a fresh run never silently discards finished work).
"""

from __future__ import annotations

import json
import os
import sqlite3
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import ApproxlabError
from .result import CellResult

FILENAME = "checkpoint.sqlite"
FORMAT_VERSION = "1"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS cells (
    flat_index INTEGER PRIMARY KEY,
    x BLOB NOT NULL,
    fun REAL,
    error REAL,
    nfev INTEGER NOT NULL,
    nit INTEGER NOT NULL,
    status INTEGER NOT NULL,
    success INTEGER NOT NULL,
    start TEXT NOT NULL,
    method TEXT NOT NULL,
    message TEXT NOT NULL,
    starts TEXT NOT NULL
);
"""


def _float(value: float | None) -> float:
    return float("nan") if value is None else float(value)


class Checkpoint:
    """The finished cells of one sweep, on disk. Use :meth:`open`."""

    def __init__(self, path: Path, connection: sqlite3.Connection) -> None:
        self.path = path
        self._db = connection

    @classmethod
    def open(
        cls,
        directory: str | os.PathLike[str],
        *,
        config_hash: str,
        param_names: Sequence[str],
        shape: Sequence[int],
        resume: bool,
    ) -> Checkpoint:
        """Open (or create) ``directory/checkpoint.sqlite`` for the sweep described."""
        directory = Path(directory)
        if directory.exists() and not directory.is_dir():
            raise ApproxlabError(
                f"The 'checkpoint' parameter must be a directory; {str(directory)!r} is a file."
            )
        directory.mkdir(parents=True, exist_ok=True)
        path = directory / FILENAME
        try:
            db = sqlite3.connect(path, isolation_level=None)  # autocommit; we open transactions
            db.execute("PRAGMA journal_mode=WAL")
            db.execute("PRAGMA synchronous=NORMAL")
            db.executescript(_SCHEMA)
        except sqlite3.DatabaseError as exc:
            raise ApproxlabError(f"The checkpoint {str(path)!r} is not readable: {exc}") from None
        ckpt = cls(path, db)
        try:
            ckpt._claim(config_hash, list(param_names), [int(s) for s in shape], resume)
        except BaseException:
            db.close()
            raise
        return ckpt

    def _claim(self, config_hash: str, names: list[str], shape: list[int], resume: bool) -> None:
        expected = {
            "format_version": FORMAT_VERSION,
            "config_hash": config_hash,
            "param_names": json.dumps(names),
            "shape": json.dumps(shape),
        }
        meta = dict(self._db.execute("SELECT key, value FROM meta").fetchall())
        if not meta:
            with self._db:
                self._db.execute("BEGIN IMMEDIATE")
                self._db.executemany("INSERT INTO meta VALUES (?, ?)", expected.items())
            return
        for key, value in expected.items():
            if meta.get(key) != value:
                raise ApproxlabError(
                    f"The checkpoint {str(self.path)!r} belongs to another sweep: its {key} is "
                    f"{meta.get(key)!r}, this sweep's is {value!r}. Use another checkpoint "
                    "directory, or delete this one to start over."
                )
        count = len(self)
        if count and not resume:
            raise ApproxlabError(
                f"The checkpoint {str(self.path)!r} already holds {count} finished cell(s); pass "
                "resume=True (--resume) to continue that sweep, or use another directory."
            )

    def __len__(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM cells").fetchone()[0])

    def load(self) -> dict[int, CellResult]:
        """Every recorded cell, by flat index."""
        out = {}
        for row in self._db.execute("SELECT * FROM cells ORDER BY flat_index"):
            (flat, x, fun, error, nfev, nit, status, success, start, method, message, starts) = row
            out[int(flat)] = CellResult(
                x=np.frombuffer(x, dtype="<f8").copy(),
                fun=_float(fun),
                error=_float(error),
                nfev=int(nfev),
                nit=int(nit),
                status=int(status),
                success=bool(success),
                start=start,
                method=method,
                message=message,
                starts=tuple(json.loads(starts)),
            )
        return out

    def record(self, flat_index: int, result: CellResult) -> None:
        """Commit one finished cell (atomically: all of its row or nothing)."""
        x = np.ascontiguousarray(result.x, dtype="<f8").tobytes()
        row = (
            int(flat_index),
            x,
            float(result.fun),
            float(result.error),
            int(result.nfev),
            int(result.nit),
            int(result.status),
            int(bool(result.success)),
            str(result.start),
            str(result.method),
            str(result.message),
            json.dumps(list(result.starts)),
        )
        with self._db:
            self._db.execute("BEGIN IMMEDIATE")
            self._db.execute(f"INSERT INTO cells VALUES ({', '.join('?' * len(row))})", row)

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> Checkpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
