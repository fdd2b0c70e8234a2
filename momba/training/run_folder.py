"""A run folder's life: new, started, finished (or diverged); created, locked, resumed.

:class:`RunFolder` is a :class:`~momba.training.run_layout.RunLayout` (where each file lives
and how it is read and written, and the folder's drawing) that also starts a run
(:meth:`RunFolder.create`), holds the writer lock (:meth:`RunFolder.lock`), says what the
folder holds (:meth:`RunFolder.state`) and what to do with it (:meth:`RunFolder.plan`): the
CLI, the sweep and the report all ask it. Importing this module loads no JAX, so the sweep
driver and the report use it too.

A multi-seed run (``momba train --seeds``) is a folder of single-seed run folders
``ROOT/seed_<k>`` (:func:`seed_folders`, :func:`seed_run_folders`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

import numpy as np

from momba.algorithms import can, refusal
from momba.config import Config, from_dict
from momba.overrides import flat_fields
from momba.provenance import provenance
from momba.training.files import LOCK_NAME, atomic_write, folder_lock, make_dirs

# the layout's names stay importable from here (the CLI, the sweep, the report, tests)
from momba.training.run_layout import BASELINE_LOG_NAME as BASELINE_LOG_NAME
from momba.training.run_layout import CONFIG_NAME as CONFIG_NAME
from momba.training.run_layout import EVALUATIONS_NAME as EVALUATIONS_NAME
from momba.training.run_layout import FRONT_GLOB as FRONT_GLOB
from momba.training.run_layout import FRONT_PLOT_NAME as FRONT_PLOT_NAME
from momba.training.run_layout import FRONTS_NAME as FRONTS_NAME
from momba.training.run_layout import METRIC_COLUMNS as METRIC_COLUMNS
from momba.training.run_layout import METRICS_NAME as METRICS_NAME
from momba.training.run_layout import NORMALISER_NAME as NORMALISER_NAME
from momba.training.run_layout import POLICIES_NAME as POLICIES_NAME
from momba.training.run_layout import TENSORBOARD_NAME as TENSORBOARD_NAME
from momba.training.run_layout import TIMING_COLUMNS as TIMING_COLUMNS
from momba.training.run_layout import TRAIN_COLUMNS as TRAIN_COLUMNS
from momba.training.run_layout import UTILITIES_JSON_NAME as UTILITIES_JSON_NAME
from momba.training.run_layout import UTILITIES_NPZ_NAME as UTILITIES_NPZ_NAME
from momba.training.run_layout import RunFolderError, RunLayout
from momba.training.run_layout import metric_columns as metric_columns
from momba.training.state_file import CHECKPOINT_NAME, FORMAT_VERSION, CheckpointMeta

#: Prefix of the seed folders of a multi-seed run: ``ROOT/seed_<k>``.
SEED_PREFIX = "seed_"


#: What a run folder holds: no run yet, a run short of its steps, or a finished run.
RunStateName = Literal["new", "started", "finished", "diverged"]
#: What to do with a run folder (:meth:`RunFolder.plan`).
RunPlan = Literal["train", "resume", "skip", "reset", "diverged"]


@dataclasses.dataclass(frozen=True)
class RunState:
    """What a run folder holds (:meth:`RunFolder.state`).

    Attributes:
        state: ``new`` (no run yet), ``started`` (a run that has not reached its steps),
            ``finished``, or ``diverged`` (a started run that stopped on a NaN or ±inf:
            its checkpoint, the last finite state, records it).
        step: the step of the latest checkpoint; for a run without a checkpoint, the step
            of its last evaluation when it is finished, else 0.
        diverged: the divergence's one-line report (``diverged`` only).
    """

    state: RunStateName
    step: int = 0
    diverged: str | None = None


def seed_folder_name(seed: int) -> str:
    """The name of seed ``seed``'s folder in a multi-seed run (or a sweep cell): ``seed_<k>``."""
    return f"{SEED_PREFIX}{int(seed)}"


def seed_folder(root: str | Path, seed: int) -> Path:
    """The run folder of seed ``seed`` of the multi-seed run in ``root``: ``root/seed_<k>``."""
    return Path(root) / seed_folder_name(seed)


def seed_of(path: str | Path) -> int | None:
    """The seed ``k`` of a folder named ``seed_<k>``, else ``None``."""
    name = Path(path).name
    digits = name[len(SEED_PREFIX) :]
    return int(digits) if name.startswith(SEED_PREFIX) and digits.isdigit() else None


def seed_folders(root: str | Path, seeds: list[int]) -> list[Path]:
    """The run folders of a new multi-seed run: ``root/seed_<k>`` for each seed ``k``.

    Raises:
        RunFolderError: one line, when ``root`` is a file, holds a single-seed run or holds
            anything but ``seed_<k>`` folders (see :func:`check_seed_root`); nothing is written.
    """
    check_seed_root(root)
    return [seed_folder(root, seed) for seed in seeds]


def seed_run_folders(root: str | Path) -> list[Path]:
    """The ``seed_<k>`` run folders (holding a ``config.json``) in ``root``, by increasing ``k``."""
    found = [p.parent for p in Path(root).glob(f"{SEED_PREFIX}*/{CONFIG_NAME}")]
    return sorted((p for p in found if seed_of(p) is not None), key=seed_of)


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
    if (root / CONFIG_NAME).exists() or (root / CHECKPOINT_NAME).exists():
        raise RunFolderError(
            f"--out {root} already holds a single-seed momba run; {allowed} "
            f"(or continue it with --resume {root})"
        )
    others = sorted(p.name for p in root.iterdir() if not (p.is_dir() and seed_of(p) is not None))
    if others:
        raise RunFolderError(f"--out {root} already holds other files ({others[0]}); {allowed}")
    return root


def config_difference(stored: Any, config: Config) -> dict[str, tuple[Any, Any]]:
    """How a stored config dict differs from ``config``: ``{field: (stored, config)}``.

    The one config equality of run folders (``config.json``, a checkpoint's meta, a sweep's
    trial): ``from_dict(stored) == config``. So a config stored by an older momba, which
    lacks a field added since with a default, is still the same run. A stored dict that
    ``from_dict`` refuses (a field this momba does not know) differs in that field.

    Returns:
        The differing dotted fields (empty: the same run).
    """
    mine = flat_fields(config.to_dict())
    if not isinstance(stored, dict):
        return {"config": (stored, config.to_dict())}
    try:
        theirs = flat_fields(from_dict(stored).to_dict())
    except (ValueError, TypeError, AttributeError):
        theirs = flat_fields(stored)
    keys = sorted(k for k in mine.keys() | theirs.keys() if mine.get(k) != theirs.get(k))
    return {k: (theirs.get(k), mine.get(k)) for k in keys}


@contextlib.contextmanager
def lock_all(folders: Any, *, wait: bool = False) -> Iterator[None]:
    """Hold the writer lock (:meth:`RunFolder.lock`) of every folder, taken in sorted order."""
    with contextlib.ExitStack() as held:
        for path in sorted({str(Path(f).absolute()) for f in folders}):
            held.enter_context(RunFolder(path).lock(wait=wait))
        yield


class RunFolder(RunLayout):
    """Reads and writes one run folder, and carries it through its life.

    Args:
        path: the folder.
    """

    # -------------------------------------------------------------------- lock
    @contextlib.contextmanager
    def lock(self, *, wait: bool = False) -> Iterator[RunFolder]:
        """Hold this folder's writer lock (:func:`momba.training.files.folder_lock`).

        Every command that writes a run folder holds it (``train``, ``--resume``,
        ``evaluate``, a baseline's session, a sweep's task), so a second writer is refused
        at once with one line naming the folder and the holder's pid.

        Args:
            wait: wait for the holder instead (a sweep's retried task).

        Raises:
            momba.training.files.FolderLockedError: one line, when another process holds it.
        """
        with folder_lock(self.path, wait=wait):
            yield self

    def clear(self) -> None:
        """Delete everything in the folder but its lock file (a baseline run started again).

        Call it while holding :meth:`lock`: the lock file stays, so no other writer can
        take the folder in between.
        """
        if not self.path.is_dir():
            return
        for path in self.path.iterdir():
            if path.name == LOCK_NAME:
                continue
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink()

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

        ``config.json`` also records where the run was made (:func:`momba.provenance.provenance`:
        git commit, library versions, CPU model and instruction set) under ``"provenance"``.
        """
        self.check_new(config_dict)
        record = {
            "momba_format": FORMAT_VERSION,
            "momba_version": version,
            "config": config_dict,
            "provenance": provenance(),
        }
        for key, value in (extra or {}).items():
            if key in record:
                raise ValueError(f"extra config.json key {key!r} is reserved; allowed: other keys")
            record[key] = value
        make_dirs(self.fronts_dir)  # each new folder fsynced in its parent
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
        if not self.path.is_dir() or not any(p.name != LOCK_NAME for p in self.path.iterdir()):
            return
        allowed = "allowed: a new or empty folder"
        if not self.config_path.exists():
            raise RunFolderError(f"--out {self.path} already holds other files; {allowed}")
        old = self.read_config()  # a damaged config.json is named as damaged
        algo = old.get("algo", "momba")
        if not can(algo, "resume"):
            raise RunFolderError(refusal(algo, "reuse", self.path))
        diff = [] if config_dict is None else config_difference(old, from_dict(config_dict))
        if diff:
            raise RunFolderError(
                f"--out {self.path} already holds a momba run of another config (it differs in "
                f"{', '.join(diff)}); {allowed}"
            )
        raise RunFolderError(
            f"--out {self.path} already holds a momba run; {allowed} "
            f"(or continue it with --resume {self.path})"
        )

    # ------------------------------------------------------------------- state
    def state(self, steps: int | None = None) -> RunState:
        """Whether this folder holds no run yet, a started run or a finished one.

        A run of an algorithm that resumes (momba) is *finished* only when its checkpoint
        says ``finished`` at ``steps`` (the trainer writes that checkpoint last): without it
        the trained agent is not in the folder, whatever ``metrics.csv`` holds. A run of an
        algorithm that keeps no checkpoint (a baseline) is finished when its last evaluation
        in ``metrics.csv`` is at ``steps``. Anything else with a ``config.json`` is
        *started*; a folder that is absent or holds only temporaries, its lock file and
        empty folders is *new*. Only the checkpoint's meta record is read, never its arrays.

        Args:
            steps: the run's step budget; ``None`` reads it from ``config.json``.

        Raises:
            RunFolderError: one line, for a folder that holds files but no ``config.json``,
                a foreign ``config.json`` or a damaged ``metrics.csv``.
            momba.training.checkpoint.CheckpointError: one line, for an unreadable checkpoint.
        """
        if not self.config_path.is_file():
            leftovers = self._leftovers()
            if leftovers:
                raise RunFolderError(
                    f"{self.path} holds {leftovers[0].name} but no config.json; allowed: a "
                    "momba run folder or an absent/empty folder (move it away to run this trial"
                    f"{self.repair_hint().replace(';', ', or', 1)})"
                )
            return RunState("new")
        config = self.read_config()
        if steps is None:
            steps = int(config.get("steps", 0))
        if self.checkpoint_path.is_file():
            meta = CheckpointMeta.read(self.checkpoint_path)
            if meta.finished and meta.step >= steps:
                return RunState("finished", meta.step)
            if meta.diverged:
                return RunState("diverged", meta.step, meta.diverged)
            return RunState("started", meta.step)
        if can(str(config.get("algo", "momba")), "resume"):
            return RunState("started")  # no agent on disk: never finished by its metrics
        if self.diverged_path.is_file():  # a baseline that diverged (no checkpoint to mark)
            record = self._read_diverged()
            return RunState("diverged", record["step"], record["report"])
        evaluated = [r["step"] for r in self.read_metrics() if np.isfinite(r.get("step", np.nan))]
        if evaluated and max(evaluated) >= steps:
            return RunState("finished", int(max(evaluated)))
        return RunState("started")

    def plan(self, config: Config, *, rerun_diverged: bool = True) -> RunPlan:
        """What to do with this folder to get a finished run of ``config``: the one decision.

        ``train`` a new folder, ``resume`` a started run from its checkpoint (or from step 0
        when it has none yet), ``skip`` a finished one, ``reset`` a started run of an
        algorithm that keeps no checkpoint (a baseline: trained again from step 0 in the
        emptied folder). :func:`momba.training.runs.ensure_runs` carries it out, for the
        CLI's ``--resume`` and the sweep alike. A run that diverged is resumed from its last
        finite checkpoint (``--resume``, once the cause is fixed), or, with
        ``rerun_diverged=False`` (the sweep), left as it is: ``diverged``.

        Raises:
            RunFolderError: one line, when the folder holds a run of another config
                (:func:`config_difference`), foreign files or a damaged file.
            momba.training.checkpoint.CheckpointError: one line, for an unreadable checkpoint.
        """
        if self.config_path.is_file():
            diff = config_difference(self.read_config(), config)
            if diff:
                shown = ", ".join(f"{k}: {a!r} there, {b!r} here" for k, (a, b) in diff.items())
                raise RunFolderError(
                    f"{self.path} holds a run of another config ({shown}); allowed: a folder "
                    "of this config, or a new one"
                )
        state = self.state(config.steps).state
        if state == "new":
            return "train"
        if state == "finished":
            return "skip"
        if state == "diverged" and not rerun_diverged:
            return "diverged"
        return "resume" if can(config.algo, "resume") else "reset"

    def mark_diverged(self, step: int, report: str) -> None:
        """Record (atomically) that this baseline run diverged at ``step``: ``report`` is its line.

        A baseline keeps no checkpoint to mark, so the record is ``diverged.json``; with it,
        :meth:`state` says ``diverged`` and a sweep reports the trial instead of training it
        into the same divergence again. The finished rows and fronts stay.
        """
        record = {"step": int(step), "report": str(report)}
        atomic_write(self.diverged_path, (json.dumps(record) + "\n").encode())

    def _read_diverged(self) -> dict[str, Any]:
        """``diverged.json``'s ``{"step": int, "report": str}``; a damaged one is named."""
        try:
            record = json.loads(self.diverged_path.read_text())
            return {"step": int(record["step"]), "report": str(record["report"])}
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise RunFolderError(
                f"{self.diverged_path} is damaged ({type(e).__name__}); allowed: the record a "
                "diverged baseline run writes (delete it to train the run again)"
            ) from None

    def _leftovers(self) -> list[Path]:
        """Files here other than temporaries and empty folders (of a folder without a run)."""
        if not self.path.is_dir():
            return []
        return [
            p
            for p in self.path.rglob("*")
            if not (p.is_dir() or p.name.endswith(".tmp") or p.name in (CONFIG_NAME, LOCK_NAME))
        ]

    # ------------------------------------------------------------------ resume
    def check_restartable(self) -> None:
        """Raise unless this folder, which has no checkpoint, may start over from step 0.

        Starting over deletes its fronts and metrics rows; that is allowed only when they
        hold nothing past step 0 (a run interrupted before its first checkpoint).

        Raises:
            RunFolderError: one line saying what to do, for evaluations past step 0.
        """
        evaluated = [int(r["step"]) for r in self.read_metrics() if r["step"] > 0]
        evaluated += [s for s in self.front_steps() if s > 0]
        if evaluated:
            raise RunFolderError(
                f"{self.path} holds evaluations up to step {max(evaluated)} but no "
                f"{CHECKPOINT_NAME}, and resuming it would retrain from step 0 over them; "
                f"allowed: put its {CHECKPOINT_NAME} and buffer/ back, or train afresh with "
                "--out NEW_DIR"
            )

    def drop_after(self, step: int, rows: list[dict[str, Any]]) -> None:
        """Remove the fronts evaluated after ``step`` and rewrite ``metrics.csv`` as ``rows``.

        What a restore from the checkpoint at ``step`` does (``rows``: the checkpoint's), so
        the folder's newest front, metrics row and agent are of the same step.
        """
        for later in (s for s in self.front_steps() if s > step):
            self.front_path(later).unlink(missing_ok=True)
        for later in (s for s in self.policy_steps() if s > step):
            self.policy_path(later).unlink(missing_ok=True)
        self.write_metrics(rows)
