"""Atomic file writes: every file of a run folder is written through these.

Data goes to ``NAME.tmp``, is flushed and fsynced, then renamed over ``NAME``,
so a reader (or a crash) sees either the old file or the new one, never half.
"""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np


@contextlib.contextmanager
def atomic_open(path: str | Path) -> Iterator[BinaryIO]:
    """Open ``path`` for binary writing; it appears under its name only on success."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_open(path) as f:
        f.write(data)


def atomic_savez(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """``np.savez`` to ``path`` atomically (the ``.npz`` suffix is not added)."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write(path, buf.getvalue())


def check_writable(path: str | Path, flag: str, directory: bool = False) -> Path:
    """Check, before any work starts, that ``path`` can be written; create nothing.

    The path may not exist yet: its nearest existing ancestor must then be a folder this
    process may write into (parents are created at write time).

    Args:
        path: the output file (or folder, with ``directory``).
        flag: the flag that gave it, for the message (``--out``, ``--video``, ...).
        directory: ``path`` is a folder to create or fill, not a file.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ValueError: one line naming ``flag``, the path and the reason.
    """
    path = Path(path)
    if path.exists():
        if path.is_dir() != directory:
            kind = "a folder" if path.is_dir() else "a file"
            raise ValueError(f"{flag} {path} is {kind}; allowed: a writable {_kind(directory)}")
        if not os.access(path, os.W_OK):
            raise ValueError(f"{flag} {path} is not writable; allowed: a writable path")
        return path
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ValueError(
            f"{flag} {path} cannot be written: {ancestor} is a file, not a folder; allowed: "
            f"a {_kind(directory)} under a writable folder"
        )
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ValueError(
            f"{flag} {path} cannot be written: {ancestor} is not writable; allowed: a "
            f"{_kind(directory)} under a writable folder"
        )
    return path


def _kind(directory: bool) -> str:
    return "folder" if directory else "file path"
