"""The run folder: everything a run leaves on disk, in open formats.

Layout (format version :data:`FORMAT_VERSION`)::

    RUN/
      config.json          {"momba_format": 1, "momba_version": ..., "config": {...}}
      metrics.csv          one row per evaluation (see :data:`METRIC_COLUMNS`)
      fronts/step_000005000.npz   raw result of each evaluation (FrontEvaluation arrays)
      front.png            the latest front
      checkpoint.npz       the latest checkpoint (agent, replay buffer, loop state)

Every file is written to a temporary name and renamed into place, so a crash
or Ctrl-C never leaves a half-written file and never loses finished results.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from momba.training.checkpoint import CHECKPOINT_NAME, FORMAT_VERSION
from momba.training.files import atomic_savez, atomic_write

#: The training columns of :data:`METRIC_COLUMNS`: the last update's metrics, as the
#: training loop copies them from the update (the evaluation columns come first).
TRAIN_COLUMNS = (
    "critic_loss",
    "actor_loss",
    "alpha",
    "entropy",
    "q_mean",
    "target_mass_vmin",
    "target_mass_vmax",
    "soft_term",
    "reward_term",
)
#: Columns of ``metrics.csv``, in order. Losses are those of the last update before
#: the evaluation (empty before learning starts). ``sps``: environment steps per second
#: of training since the previous evaluation (evaluation time excluded). The last four
#: describe that update's critic target (:meth:`momba.agent.Agent.critic_target`):
#: ``target_mass_vmin``/``target_mass_vmax`` the batch-mean projected target mass on the
#: lowest/highest atom (MSE critics: the fraction of targets below ``v_min``/above
#: ``v_max``; vector critics: averaged over objectives), ``soft_term`` the mean entropy
#: bonus ``−α log π(a'|s', ω)`` and ``reward_term`` the mean ``ρ = ωᵀ r̃``, both in
#: scaled-return units. Baselines leave the training columns empty.
METRIC_COLUMNS = (
    "step",
    "hv",
    "eum",
    "sparsity",
    "cardinality",
    "episodes",
    "sps",
    "wall_s",
    "eval_s",
    *TRAIN_COLUMNS,
)


class RunFolderError(ValueError):
    """A folder that cannot be used for this run."""


def check_seed_root(root: str | Path) -> Path:
    """Check ``root`` can hold the ``seed_<k>`` folders of a multi-seed run (``--seeds``).

    Allowed: a new or empty folder, or one that holds only ``seed_<k>`` folders (more seeds of
    a multi-seed run; each seed folder is then checked by :meth:`RunFolder.check_new`).

    Raises:
        RunFolderError: one line, for a file, a single-seed run folder, or other files.
    """
    root = Path(root)
    allowed = "allowed: a new or empty folder, or one holding only seed_<k> run folders"
    if root.exists() and not root.is_dir():
        raise RunFolderError(f"--out {root} is a file; {allowed}")
    if not root.is_dir():
        return root
    if (root / "config.json").exists() or (root / CHECKPOINT_NAME).exists():
        raise RunFolderError(
            f"--out {root} already holds a single-seed momba run; {allowed} "
            f"(or continue it with --resume {root})"
        )
    others = sorted(
        p.name
        for p in root.iterdir()
        if not (p.is_dir() and p.name.startswith("seed_") and p.name[5:].isdigit())
    )
    if others:
        raise RunFolderError(f"--out {root} already holds other files ({others[0]}); {allowed}")
    return root


class RunFolder:
    """Reads and writes one run folder.

    Args:
        path: the folder.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)

    @property
    def config_path(self) -> Path:  # noqa: D102
        return self.path / "config.json"

    @property
    def metrics_path(self) -> Path:  # noqa: D102
        return self.path / "metrics.csv"

    @property
    def checkpoint_path(self) -> Path:  # noqa: D102
        return self.path / CHECKPOINT_NAME

    @property
    def fronts_dir(self) -> Path:  # noqa: D102
        return self.path / "fronts"

    def front_path(self, step: int) -> Path:
        """File of the raw front evaluated at ``step``."""
        return self.fronts_dir / f"step_{step:09d}.npz"

    # ------------------------------------------------------------------ create
    def create(
        self, config_dict: dict[str, Any], version: str, extra: dict[str, Any] | None = None
    ) -> None:
        """Start a new run here; refuse a folder that already holds files.

        Args:
            config_dict: the run's :meth:`momba.Config.to_dict`.
            version: the momba version writing the run.
            extra: more top-level keys for ``config.json`` (e.g. a baseline's own
                hyperparameters under ``"baseline"``); :meth:`read_config` ignores them.
        """
        self.check_new(config_dict)
        record = {"momba_format": FORMAT_VERSION, "momba_version": version, "config": config_dict}
        for key, value in (extra or {}).items():
            if key in record:
                raise ValueError(f"extra config.json key {key!r} is reserved; allowed: other keys")
            record[key] = value
        self.fronts_dir.mkdir(parents=True, exist_ok=True)
        atomic_write(self.config_path, json.dumps(record, indent=2, sort_keys=True).encode())

    def check_new(self, config_dict: dict[str, Any] | None = None) -> None:
        """Raise unless :meth:`create` can start a run here; reads a little, writes nothing.

        Args:
            config_dict: the new run's config; when the folder already holds a run, the
                message says whether it is this run (continue it with ``--resume``) or a run
                of another config, and which fields differ.

        Raises:
            RunFolderError: one line, for a file, or a folder that already holds files.
        """
        if self.path.exists() and not self.path.is_dir():
            raise RunFolderError(f"--out {self.path} is a file; allowed: a new or empty folder")
        if not self.path.is_dir() or not any(self.path.iterdir()):
            return
        allowed = "allowed: a new or empty folder"
        if not self.config_path.exists():
            raise RunFolderError(f"--out {self.path} already holds other files; {allowed}")
        try:
            old = json.loads(self.config_path.read_text()).get("config", {})
        except (OSError, ValueError, AttributeError):
            old = {}
        algo = old.get("algo", "momba") if isinstance(old, dict) else "momba"
        if algo != "momba":
            raise RunFolderError(
                f"--out {self.path} already holds a {algo!r} baseline run (baselines keep no "
                f"checkpoint and cannot be resumed); {allowed}"
            )
        if config_dict is not None and isinstance(old, dict) and old != config_dict:
            diff = sorted(k for k in {*old, *config_dict} if old.get(k) != config_dict.get(k))
            raise RunFolderError(
                f"--out {self.path} already holds a momba run of another config (it differs in "
                f"{', '.join(diff)}); {allowed}"
            )
        raise RunFolderError(
            f"--out {self.path} already holds a momba run; {allowed} "
            f"(or continue it with --resume {self.path})"
        )

    def read_config(self) -> dict[str, Any]:
        """The stored config dict; raise a one-line error for a foreign or old folder."""
        if not self.path.exists():
            raise RunFolderError(f"{self.path} does not exist; allowed: a momba run folder")
        if not self.config_path.is_file():
            raise RunFolderError(f"{self.path} is not a momba run folder (no config.json)")
        try:
            record = json.loads(self.config_path.read_text())
        except (OSError, ValueError) as e:
            raise RunFolderError(f"{self.config_path} is not valid JSON ({e})") from None
        fmt = record.get("momba_format") if isinstance(record, dict) else None
        if fmt != FORMAT_VERSION:
            raise RunFolderError(
                f"{self.path} was written with run-folder format {fmt!r}; this momba reads "
                f"format {FORMAT_VERSION}"
            )
        return record["config"]

    # ----------------------------------------------------------------- results
    def write_metrics(self, rows: list[dict[str, Any]]) -> None:
        """Rewrite ``metrics.csv`` from all rows so far (atomic)."""
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=METRIC_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if row.get(k) is None else row[k]) for k in METRIC_COLUMNS})
        atomic_write(self.metrics_path, buf.getvalue().encode())

    def read_metrics(self) -> list[dict[str, float]]:
        """Rows of ``metrics.csv`` as floats (empty cells become NaN)."""
        if not self.metrics_path.is_file():
            return []
        with open(self.metrics_path, newline="") as f:
            return [
                {k: float(v) if v != "" else float("nan") for k, v in row.items()}
                for row in csv.DictReader(f)
            ]

    def write_front(self, step: int, arrays: dict[str, np.ndarray]) -> Path:
        """Store the raw arrays of the evaluation at ``step`` (atomic)."""
        self.fronts_dir.mkdir(parents=True, exist_ok=True)
        path = self.front_path(step)
        atomic_savez(path, arrays)
        return path

    def read_front(self, step: int | None = None) -> dict[str, np.ndarray]:
        """The raw arrays of the evaluation at ``step`` (default: the latest)."""
        if step is None:
            files = sorted(self.fronts_dir.glob("step_*.npz"))
            if not files:
                raise RunFolderError(f"{self.path} holds no evaluated front yet")
            path = files[-1]
        else:
            path = self.front_path(step)
        with np.load(path) as data:
            return {k: data[k] for k in data.files}
