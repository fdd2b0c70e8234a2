"""Atomic, versioned checkpoints in one ``.npz`` file.

A checkpoint holds the agent-state pytree (one array per leaf, keyed by its
path), the replay buffer's filled part and a JSON ``meta`` record (format
version, the run's config, loop counters, generator states, metrics so far).
It is written to a temporary file, flushed to disk and renamed over the old one,
so a crash at any moment leaves either the previous or the new checkpoint.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import jax
import numpy as np

from momba.training.files import atomic_open

#: Version of the checkpoint and run-folder layout; bump on incompatible change.
FORMAT_VERSION = 1
CHECKPOINT_NAME = "checkpoint.npz"


class CheckpointError(ValueError):
    """A checkpoint that cannot be used (corrupt, foreign or from another version)."""


def _leaf_key(path) -> str:
    return "agent/" + jax.tree_util.keystr(path)


def flatten_state(state: Any) -> dict[str, np.ndarray]:
    """Agent-state pytree → ``{"agent/<path>": array}``."""
    leaves = jax.tree_util.tree_flatten_with_path(state)[0]
    return {_leaf_key(path): np.asarray(leaf) for path, leaf in leaves}


def unflatten_state(template: Any, arrays: dict[str, np.ndarray], where: str) -> Any:
    """Fill ``template``'s structure with ``arrays``; shapes and dtypes must match."""
    leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    out = []
    for path, leaf in leaves:
        key = _leaf_key(path)
        if key not in arrays:
            raise CheckpointError(
                f"checkpoint {where} lacks {key}; it was written for another config"
            )
        value = arrays[key]
        if value.shape != np.shape(leaf) or value.dtype != np.asarray(leaf).dtype:
            raise CheckpointError(
                f"checkpoint {where} has {key} of shape {value.shape} {value.dtype}; this config "
                f"needs {np.shape(leaf)} {np.asarray(leaf).dtype}"
            )
        out.append(jax.numpy.asarray(value))
    return jax.tree_util.tree_unflatten(treedef, out)


def save_checkpoint(path: Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """Write ``arrays`` and ``meta`` (JSON) atomically to ``path``."""
    payload = dict(arrays)
    meta = {"format_version": FORMAT_VERSION, **meta}
    payload["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    with atomic_open(path) as f:  # streamed: the buffer can be gigabytes
        np.savez(f, **payload)


def load_checkpoint(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a checkpoint; raise :class:`CheckpointError` (one line) if it is unusable."""
    return _read(Path(path), meta_only=False)


def read_checkpoint_meta(path: Path) -> dict[str, Any]:
    """Only the JSON ``meta`` record of a checkpoint (its arrays, e.g. the buffer, stay unread).

    Raises:
        CheckpointError: one line, as :func:`load_checkpoint`.
    """
    return _read(Path(path), meta_only=True)[1]


def _corrupt_reason(error: BaseException) -> str:
    """Our own words for why a checkpoint could not be read (never numpy's pickle advice)."""
    if isinstance(error, zipfile.BadZipFile | EOFError):
        return "not a complete .npz archive: truncated, e.g. by a full disk or a copy cut short"
    text = str(error).splitlines()[0] if str(error) else type(error).__name__
    if "pickle" in text:  # np.load's guess for a file that is no .npz at all
        return "not an .npz archive"
    if isinstance(error, KeyError):
        return "no meta record"
    return text


def _read(path: Path, meta_only: bool) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    if not path.is_file():
        raise CheckpointError(
            f"no checkpoint at {path}; allowed: a run folder written by momba train"
        )
    try:
        if meta_only:  # np.load of a zip reads members lazily: only `meta` is decompressed
            with np.load(path, allow_pickle=False) as data:
                arrays = {"meta": data["meta"]}
        else:
            with open(path, "rb") as f:
                raw = f.read()
            with np.load(io.BytesIO(raw), allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        meta = json.loads(arrays.pop("meta").tobytes().decode())
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError, UnicodeDecodeError) as e:
        reason = _corrupt_reason(e)
        raise CheckpointError(
            f"checkpoint {path} is corrupt or not a momba checkpoint ({reason})"
        ) from None
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {path} has format version {version!r}; this momba reads version "
            f"{FORMAT_VERSION}"
        )
    return arrays, meta
