"""Where each file of a run folder lives, and how it is read and written: :class:`RunLayout`.

Layout (format version :data:`FORMAT_VERSION`)::

    RUN/
      config.json          {"momba_format": 1, "momba_version": ..., "config": {...},
                            "provenance": {...}}  (commit, libraries, CPU: momba.provenance)
      metrics.csv          one row per evaluation (see :data:`METRIC_COLUMNS`; ``train_s``:
                           cumulative training seconds, evaluations excluded)
      fronts/step_000005000.npz   raw result of each evaluation (FrontEvaluation arrays)
      policies/step_000005000.npz the policy evaluated there: the actor's parameters and the
                           observation statistics (``agent/...`` arrays; momba runs only)
      front.png            the latest front
      checkpoint.npz       the latest checkpoint (agent and loop state; the commit point)
      checkpoint_boundary.npz  a finished run's last episode-boundary checkpoint (what
                           ``--resume RUN --steps N`` extends it from; momba.training.checkpoint)
      buffer/segment_*.npz the replay buffer of that checkpoint (momba.training.checkpoint)
      evaluations/step_000005000-p100-e5-s0.{npz,json}   re-evaluations (momba evaluate)
      tensorboard/         TensorBoard event files (momba train --tensorboard)
      baseline.log         a baseline's printed output (baselines only)
      utilities.{npz,json} DPMORL's utility functions (momba.baselines.utilities; dpmorl only)
      normaliser.json      DPMORL's return normaliser at the last evaluation (dpmorl only)

:class:`RunLayout` names every one of these paths; nothing else spells them. Every file is
written to a temporary name and renamed into place, so a crash or Ctrl-C never leaves a
half-written file. A run folder's life (create, lock, state, resume) is
:class:`momba.training.run_folder.RunFolder`, a :class:`RunLayout`. Importing this module
loads no JAX.
"""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from momba.evaluation import metric_registry
from momba.training.files import atomic_savez, atomic_write, make_dirs
from momba.training.state_file import (
    BOUNDARY_NAME,
    CHECKPOINT_NAME,
    FORMAT_VERSION,
    READ_ERRORS,
    corrupt_reason,
)

#: The run's record: format version, momba version, config, provenance (:meth:`RunFolder.create`).
CONFIG_NAME = "config.json"
#: One row per evaluation (:data:`METRIC_COLUMNS`).
METRICS_NAME = "metrics.csv"
#: Folder of a run folder that holds its re-evaluations (``momba evaluate``).
EVALUATIONS_NAME = "evaluations"
#: File of a baseline's run folder that receives the library's printed output.
BASELINE_LOG_NAME = "baseline.log"
#: Folder of a run folder that holds the evaluated fronts.
FRONTS_NAME = "fronts"
#: The names of the evaluated fronts in :data:`FRONTS_NAME` (``step_<N>.npz``), as a glob;
#: the re-evaluations in :data:`EVALUATIONS_NAME` (``step_<N>-p<P>-e<E>-s<S>.npz``) match it too.
FRONT_GLOB = "step_*.npz"
#: Folder of a run folder that holds the policy of each evaluation (``step_<N>.npz``).
POLICIES_NAME = "policies"
#: Folder of a run folder that holds the TensorBoard event files.
TENSORBOARD_NAME = "tensorboard"
#: The plot of the latest front.
FRONT_PLOT_NAME = "front.png"
#: A DPMORL run's utility functions: the arrays and the JSON description.
UTILITIES_NPZ_NAME, UTILITIES_JSON_NAME = "utilities.npz", "utilities.json"
#: A DPMORL run's return normaliser, as of its last evaluation.
NORMALISER_NAME = "normaliser.json"
#: A baseline run's record that it diverged (it keeps no checkpoint to mark): ``{"step",
#: "report"}``; the sweep does not run such a trial again (:meth:`RunFolder.state`).
DIVERGED_NAME = "diverged.json"

#: The columns of :data:`METRIC_COLUMNS` that measure time: they differ between two runs of one
#: seed and config, every other column is equal (determinism on CPU).
TIMING_COLUMNS = ("sps", "wall_s", "train_s", "eval_s")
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
#: of training since the previous evaluation (evaluation time excluded). ``wall_s``: seconds
#: since the run started, all sessions of a resumed run, evaluations included; ``train_s``:
#: the training seconds of ``wall_s``, every evaluation's seconds excluded (cumulative across
#: resumes; folders written before it existed lack the column: readers treat it as missing);
#: ``eval_s``: this evaluation's seconds (:mod:`momba.training.evaluations`). The last four
#: describe that update's critic target (:meth:`momba.agent.Agent.critic_target`):
#: ``target_mass_vmin``/``target_mass_vmax`` the batch-mean projected target mass on the
#: lowest/highest atom (MSE critics: the fraction of targets below ``v_min``/above
#: ``v_max``; vector critics: averaged over objectives), ``soft_term`` the mean entropy
#: bonus ``−α log π(a'|s', ω)`` (without the bootstrap's ``γ(1 − term)`` factor, which the
#: target applies to it) and ``reward_term`` the mean ``ρ = ωᵀ r̃``, both in
#: scaled-return units. Baselines leave the training columns (:data:`TRAIN_COLUMNS`) empty
#: and fill the others, ``train_s`` included.
#: The columns are the declared metrics: the evaluator's (:data:`momba.evaluation.
#: metric_registry.METRICS`), the recorder's timing (:data:`TIMING_COLUMNS`) and the agent's
#: (:data:`TRAIN_COLUMNS`); :meth:`RunFolder.write_metrics` refuses any other key.
#: :func:`metric_columns` reads the registry anew (this tuple is its value at import).


def metric_columns() -> tuple[str, ...]:
    """The columns of ``metrics.csv``, in order, from the metric registry as it is now."""
    return ("step", *metric_registry.names(), "episodes", *TIMING_COLUMNS, *TRAIN_COLUMNS)


METRIC_COLUMNS = metric_columns()


class RunFolderError(ValueError):
    """A folder that cannot be used for this run."""


class RunLayout:
    """Where each file of one run folder lives, and how it is read and written.

    Args:
        path: the folder.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)

    # ------------------------------------------------------------------- paths
    @property
    def config_path(self) -> Path:  # noqa: D102
        return self.path / CONFIG_NAME

    @property
    def metrics_path(self) -> Path:  # noqa: D102
        return self.path / METRICS_NAME

    @property
    def checkpoint_path(self) -> Path:  # noqa: D102
        return self.path / CHECKPOINT_NAME

    @property
    def boundary_checkpoint_path(self) -> Path:
        """A finished run's last episode-boundary state file (:data:`BOUNDARY_NAME`)."""
        return self.path / BOUNDARY_NAME

    @property
    def fronts_dir(self) -> Path:  # noqa: D102
        return self.path / FRONTS_NAME

    def front_path(self, step: int) -> Path:
        """File of the raw front evaluated at ``step``."""
        return self.fronts_dir / f"step_{step:09d}.npz"

    @property
    def policies_dir(self) -> Path:
        """The folder of the evaluated policies (:data:`POLICIES_NAME`)."""
        return self.path / POLICIES_NAME

    def policy_path(self, step: int) -> Path:
        """File of the policy evaluated at ``step``: ``policies/step_<N>.npz``."""
        return self.policies_dir / f"step_{step:09d}.npz"

    @property
    def evaluations_dir(self) -> Path:  # noqa: D102
        return self.path / EVALUATIONS_NAME

    def evaluation_stem(self, step: int, prefs: int, episodes: int, seed: int) -> Path:
        """Path without suffix of a re-evaluation: ``evaluations/step_<N>-p<P>-e<E>-s<S>``."""
        return self.evaluations_dir / f"step_{step:09d}-p{prefs}-e{episodes}-s{seed}"

    @property
    def front_plot_path(self) -> Path:
        """The plot of the latest front (:data:`FRONT_PLOT_NAME`)."""
        return self.path / FRONT_PLOT_NAME

    @property
    def tensorboard_dir(self) -> Path:
        """The TensorBoard event folder (:data:`TENSORBOARD_NAME`)."""
        return self.path / TENSORBOARD_NAME

    @property
    def baseline_log_path(self) -> Path:  # noqa: D102
        return self.path / BASELINE_LOG_NAME

    @property
    def diverged_path(self) -> Path:  # noqa: D102
        return self.path / DIVERGED_NAME

    @property
    def utilities_paths(self) -> tuple[Path, Path]:
        """A DPMORL run's utility files: ``(utilities.npz, utilities.json)``."""
        return self.path / UTILITIES_NPZ_NAME, self.path / UTILITIES_JSON_NAME

    @property
    def normaliser_path(self) -> Path:
        """A DPMORL run's return normaliser (:data:`NORMALISER_NAME`)."""
        return self.path / NORMALISER_NAME

    @staticmethod
    def step_of(path: str | Path) -> int | None:
        """The step ``N`` of a front or re-evaluation file named ``step_<N>...``, else ``None``."""
        match = re.match(r"step_(\d+)", Path(path).name)
        return int(match.group(1)) if match else None

    # ------------------------------------------------------------------ config
    def read_config(self) -> dict[str, Any]:
        """The stored config dict; raise a one-line error for a foreign or old folder."""
        if not self.path.exists():
            raise RunFolderError(f"{self.path} does not exist; allowed: a momba run folder")
        if not self.config_path.is_file():
            raise RunFolderError(
                f"{self.path} is not a momba run folder (no config.json){self.repair_hint()}"
            )
        try:
            record = json.loads(self.config_path.read_text())
        except (OSError, ValueError) as e:
            raise RunFolderError(
                f"{self.config_path} is damaged: not valid JSON ({e}){self.repair_hint()}"
            ) from None
        if not isinstance(record, dict):
            raise RunFolderError(
                f"{self.config_path} is damaged: not a JSON object{self.repair_hint()}"
            )
        fmt = record.get("momba_format")
        if fmt != FORMAT_VERSION:
            raise RunFolderError(
                f"{self.path} was written with run-folder format {fmt!r}; this momba reads "
                f"format {FORMAT_VERSION}"
            )
        if not isinstance(record.get("config"), dict):
            raise RunFolderError(
                f'{self.config_path} is damaged: it has no "config" record; allowed: the '
                f"config.json momba train wrote{self.repair_hint()}"
            )
        return record["config"]

    def repair_hint(self) -> str:
        """``; ... momba repair RUN`` where a checkpoint holds the config, else ``""``."""
        if not self.checkpoint_path.is_file():
            return ""
        return f"; its checkpoint holds the config: repair it with momba repair {self.path}"

    def read_extra(self, key: str) -> Any:
        """A top-level key of ``config.json`` beside the config (:meth:`create`'s ``extra``).

        Returns ``None`` when this folder's ``config.json`` has none (older folders).
        """
        self.read_config()  # the same one-line errors for a foreign folder
        return json.loads(self.config_path.read_text()).get(key)

    # ----------------------------------------------------------------- metrics
    def write_metrics(self, rows: list[dict[str, Any]]) -> None:
        """Rewrite ``metrics.csv`` from all rows so far (atomic).

        A row may leave columns out (written empty), never add one.

        Raises:
            ValueError: one line naming a key that is not a declared column
                (:data:`METRIC_COLUMNS`), before anything is written.
        """
        columns = metric_columns()
        known = set(columns)
        for row in rows:
            if unknown := [k for k in row if k not in known]:
                raise ValueError(
                    f"metrics row of step {row.get('step')} has the undeclared column "
                    f"{unknown[0]!r}; allowed: {', '.join(columns)} (a new metric is "
                    "declared in the metric registry, TIMING_COLUMNS or TRAIN_COLUMNS)"
                )
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if row.get(k) is None else row[k]) for k in columns})
        atomic_write(self.metrics_path, buf.getvalue().encode())

    def read_metrics(self) -> list[dict[str, float]]:
        """Rows of ``metrics.csv`` as floats (empty cells become NaN).

        Raises:
            RunFolderError: one line naming the file and the line, for a row with another
                number of fields than the header or a cell that is not a number.
        """
        path = self.metrics_path
        if not path.is_file():
            return []
        try:
            with open(path, newline="") as f:
                lines = list(csv.reader(f))
        except (OSError, UnicodeDecodeError, csv.Error) as e:
            raise RunFolderError(f"{path} is unreadable ({e})") from None
        if not lines:
            return []
        header, rows = lines[0], []
        for number, cells in enumerate(lines[1:], start=2):
            if not cells:
                continue
            if len(cells) != len(header):
                raise RunFolderError(
                    f"{path} is damaged: line {number} has {len(cells)} fields, its header "
                    f"{len(header)}"
                )
            row = {}
            for key, cell in zip(header, cells, strict=True):
                try:
                    row[key] = float(cell) if cell != "" else float("nan")
                except ValueError:
                    raise RunFolderError(
                        f"{path} is damaged: line {number} has {cell!r} in column {key}; "
                        "allowed: a number or an empty cell"
                    ) from None
            rows.append(row)
        return rows

    # ------------------------------------------------------------------ fronts
    def front_paths(self) -> list[Path]:
        """The stored front files (``fronts/step_<N>.npz``), sorted by name (so by step)."""
        return sorted(self.fronts_dir.glob(FRONT_GLOB))

    def front_steps(self) -> list[int]:
        """The steps of the stored fronts (``fronts/step_<N>.npz``), increasing."""
        steps = []
        for path in self.front_paths():
            digits = path.stem.removeprefix("step_")
            if digits.isdigit():
                steps.append(int(digits))
        return sorted(steps)

    def write_front(self, step: int, arrays: dict[str, np.ndarray]) -> Path:
        """Store the raw arrays of the evaluation at ``step`` (atomic)."""
        make_dirs(self.fronts_dir)
        path = self.front_path(step)
        atomic_savez(path, arrays)
        return path

    def read_front(self, step: int | None = None) -> dict[str, np.ndarray]:
        """The raw arrays of the evaluation at ``step`` (default: the latest).

        Raises:
            RunFolderError: one line naming the file, for no front (at ``step``) or a
                damaged one.
        """
        if step is None:
            steps = self.front_steps()
            if not steps:
                raise RunFolderError(f"{self.path} holds no evaluated front yet")
            step = steps[-1]
        path = self.front_path(step)
        if not path.is_file():
            raise RunFolderError(f"{self.path} holds no front of step {step} ({path})")
        return _read_arrays(path)

    # ---------------------------------------------------------------- policies
    def policy_steps(self) -> list[int]:
        """The steps whose evaluated policy is kept (``policies/step_<N>.npz``), increasing."""
        steps = (self.step_of(p) for p in self.policies_dir.glob(FRONT_GLOB))
        return sorted(s for s in steps if s is not None)

    def write_policy(self, step: int, arrays: dict[str, np.ndarray]) -> Path:
        """Store the policy evaluated at ``step`` (actor and observation statistics; atomic).

        Args:
            step: the evaluation's environment step.
            arrays: ``{"agent/<path>": array}`` of the policy's leaves
                (:func:`momba.training.checkpoint.flatten_state` of a state holding only
                :data:`momba.policy.POLICY_LEAVES`).
        """
        make_dirs(self.policies_dir)
        path = self.policy_path(step)
        atomic_savez(path, arrays)
        return path

    def read_policy(self, step: int) -> dict[str, np.ndarray]:
        """The arrays of the policy evaluated at ``step`` (:meth:`write_policy`).

        Raises:
            RunFolderError: one line naming the file, for a missing or damaged one.
        """
        path = self.policy_path(step)
        if not path.is_file():
            raise RunFolderError(f"{self.path} holds no policy of step {step} ({path})")
        return _read_arrays(path)

    # ---------------------------------------------------------- re-evaluations
    def evaluation_paths(self) -> list[Path]:
        """The stored re-evaluations' fronts (``evaluations/step_*.npz``), sorted by name."""
        return sorted(self.evaluations_dir.glob(FRONT_GLOB))

    def write_evaluation(
        self,
        step: int,
        prefs: int,
        episodes: int,
        seed: int,
        arrays: dict[str, np.ndarray],
        record: dict[str, Any],
    ) -> Path:
        """Store a re-evaluation: its raw front (``.npz``) and its metrics (``.json``, atomic).

        Args:
            step: the evaluated checkpoint's step.
            prefs: evaluation preferences.
            episodes: episodes per preference.
            seed: base seed of the evaluation episodes.
            arrays: the front's arrays (:meth:`momba.evaluation.FrontEvaluation.to_arrays`).
            record: the JSON record (``{"step": ..., **metrics}``).

        Returns:
            The path of the ``.npz``.
        """
        stem = self.evaluation_stem(step, prefs, episodes, seed)
        make_dirs(self.evaluations_dir)
        atomic_savez(stem.with_name(stem.name + ".npz"), arrays)
        atomic_write(stem.with_name(stem.name + ".json"), json.dumps(record).encode())
        return stem.with_name(stem.name + ".npz")

    def read_evaluation(self, path: str | Path) -> dict[str, np.ndarray]:
        """The raw arrays of the re-evaluation file ``path`` (:meth:`write_evaluation`'s ``.npz``).

        Raises:
            RunFolderError: one line naming the file, for a damaged one.
        """
        return _read_arrays(Path(path))


def _read_arrays(path: Path) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` at ``path``; a one-line :class:`RunFolderError` if damaged."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except READ_ERRORS as e:
        raise RunFolderError(f"{path} is damaged ({corrupt_reason(e)})") from None
