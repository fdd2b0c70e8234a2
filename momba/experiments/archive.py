"""Copy the small files of finished runs into a results tree that can be committed.

A run folder holds small result files (``config.json``, ``metrics.csv``, ``fronts/*.npz``)
beside large resumption state (``checkpoint.npz``, ``buffer/``). :func:`archive` copies the
small files of every *finished* run under a results root into another root, in the same
run-folder layout, so that ``momba report`` reads the copy exactly as it reads the
original and the copy can live in a git repository (``results/`` in this project)::

    python -m momba.experiments.archive runs/learning-cpu results/learning

Unfinished runs are left out (they would change when resumed), and a run already in the
destination is only replaced when its files differ (the report is deterministic, so a
rerun of the same commit and config rewrites the same bytes).
"""

from __future__ import annotations

import argparse
import filecmp
import shutil
import sys
from pathlib import Path

from momba.experiments.cpu_load import LOG_NAME, merge_log
from momba.report.collect import find_run_folders
from momba.training.run_folder import (
    CONFIG_NAME,
    FRONT_GLOB,
    FRONTS_NAME,
    METRICS_NAME,
    RunFolder,
)

#: The files of a run folder that :func:`archive` copies (globs relative to the folder).
SMALL_FILES = (CONFIG_NAME, METRICS_NAME, f"{FRONTS_NAME}/{FRONT_GLOB}")


def archive(source: str | Path, dest: str | Path) -> list[Path]:
    """Copy the small files of each finished run under ``source`` to the same place in ``dest``.

    Args:
        source: a results root (a sweep's ``--root``, or any folder of run folders).
        dest: the results tree to copy into; created when absent.

    The sweep's load log (:data:`momba.experiments.cpu_load.LOG_NAME`) is merged into
    ``dest``'s (:func:`momba.experiments.cpu_load.merge_log`), so that it keeps the intervals
    of every session.

    Returns:
        The run folders in ``dest`` whose files were written or changed (unchanged ones are
        not listed), and the load log when it changed.

    Raises:
        ValueError: one line, when ``source`` is not a folder.
    """
    source, dest = Path(source), Path(dest)
    if not source.is_dir():
        raise ValueError(f"{source} is not a folder; allowed: a results root of run folders")
    changed = []
    for folder in find_run_folders(source):
        if RunFolder(folder).state().state != "finished":
            continue
        target = dest / folder.relative_to(source)
        wrote = False
        for pattern in SMALL_FILES:
            for path in sorted(folder.glob(pattern)):
                out = target / path.relative_to(folder)
                if out.is_file() and filecmp.cmp(path, out, shallow=False):
                    continue
                out.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(path, out)
                wrote = True
        if wrote:
            changed.append(target)
    if (source / LOG_NAME).is_file() and merge_log(source / LOG_NAME, dest / LOG_NAME):
        changed.append(dest / LOG_NAME)
    return changed


def main(argv: list[str] | None = None) -> int:
    """``python -m momba.experiments.archive SOURCE DEST``: print the run folders copied."""
    parser = argparse.ArgumentParser(
        prog="python -m momba.experiments.archive",
        description="Copy config.json, metrics.csv and fronts/*.npz of every finished run "
        "under SOURCE to the same place under DEST (never checkpoints or buffers).",
    )
    parser.add_argument("source", help="a results root, e.g. runs/learning-cpu")
    parser.add_argument("dest", help="the results tree to copy into, e.g. results/learning")
    args = parser.parse_args(argv)
    try:
        changed = archive(args.source, args.dest)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for path in changed:
        print(path)
    print(f"{len(changed)} run folder(s) written to {args.dest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
