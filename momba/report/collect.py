"""Reading run folders into groups of seeds: what the report is computed from.

A *run folder* is any folder under the results root holding a ``config.json``
with a ``"momba_format"`` key; it is read with :class:`momba.training.run_folder.RunFolder`
only (nothing is ever re-run). Runs are grouped by ``(env_id, label)``, the seeds
of a group are ``config.seed`` (a task is an env id with its ``env_kwargs``, so two settings
of one env are two tasks; a task's runs must share one HV reference point), and a run is
*finished* when its results are complete:
its run folder says so (:meth:`momba.training.run_folder.RunFolder.state`, which the sweep
and ``momba train --resume`` ask: its checkpoint is finished at its budget
``config.steps``, or, for a baseline, its last evaluation is at that budget), or the
folder is a results copy without a checkpoint (``results/``, made by
:mod:`momba.experiments.archive`) whose last evaluation is at the budget. The report
needs the evaluations only, not the agent. Unfinished runs are left out by
default (and listed); a group's *final* evaluation is the largest step that all
of its runs evaluated.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from momba.envs.interface import INTERFACE_KEY
from momba.evaluation import metric_registry
from momba.training.evaluations import run_objective_names, run_ref_point
from momba.training.run_folder import CONFIG_NAME, RunFolder, RunStateName


def reported() -> tuple[str, ...]:
    """The names of the metrics the report reads, tabulates and draws, from the registry now."""
    return tuple(m.name for m in metric_registry.reported())


@dataclasses.dataclass(frozen=True, eq=False)
class Run:
    """One run folder's results.

    Attributes:
        path: the run folder.
        env_id: the task runs are grouped by: ``config.env_id``, followed by its
            ``env_kwargs`` when it has any (``userenv:Point-v0 scale=10``), so that two
            settings of one env are two tasks (:func:`task_name`).
        label: ``config.label``, the variant name (a preset's name by default).
        algo: ``config.algo`` (``momba`` or a baseline).
        seed: ``config.seed``.
        budget: ``config.steps``, the environment steps the run was asked for.
        steps: ``(m,)`` environment steps of the evaluations (rows of ``metrics.csv``).
        metrics: ``{name: (m,)}`` each reported metric at each evaluation (:func:`reported`;
            ``hv``: objective units to the power d, ``eum``: objective units).
        train_s: ``(m,)`` training seconds before each evaluation, evaluations excluded and
            summed over the sessions of a resumed run (``metrics.csv``'s ``train_s``); NaN
            where the folder lacks it (written before the column existed).
        eval_s: ``(m,)`` seconds each evaluation took (``metrics.csv``'s ``eval_s``); NaN
            where the folder lacks it.
        config: the stored config dict.
        state: the run folder's state, ``started`` or ``finished``
            (:meth:`momba.training.run_folder.RunFolder.state`).
        ref_point: ``(d,)`` the HV reference point of its evaluations
            (:func:`momba.training.evaluations.run_ref_point`; ``0_d`` for older folders);
            ``()`` when ``d`` is unknown (a folder with neither env interface nor front).
        objectives: the ``d`` objective names (:func:`momba.training.evaluations.
            run_objective_names`); ``()`` when ``d`` is unknown.
    """

    path: Path
    env_id: str
    label: str
    algo: str
    seed: int
    budget: int
    steps: np.ndarray
    metrics: dict[str, np.ndarray]
    train_s: np.ndarray
    config: dict[str, Any]
    state: RunStateName = "started"
    eval_s: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    ref_point: tuple[float, ...] = ()
    objectives: tuple[str, ...] = ()

    @property
    def hv(self) -> np.ndarray:
        """``(m,)`` hypervolume at each evaluation."""
        return self.metrics["hv"]

    @property
    def eum(self) -> np.ndarray:
        """``(m,)`` expected utility at each evaluation."""
        return self.metrics["eum"]

    @property
    def last_step(self) -> int | None:
        """Step of the latest evaluation, ``None`` before the first."""
        return int(self.steps[-1]) if len(self.steps) else None

    @property
    def finished(self) -> bool:
        """Whether the run is finished (its run folder's :attr:`state`)."""
        return self.state == "finished"

    def front(self, step: int) -> dict[str, np.ndarray] | None:
        """The raw front arrays evaluated at ``step`` (``None`` if that file is missing)."""
        folder = RunFolder(self.path)
        if not folder.front_path(step).is_file():
            return None
        return folder.read_front(step)


@dataclasses.dataclass(frozen=True, eq=False)
class Group:
    """The seeds of one variant on one task, aligned on their common evaluation steps.

    Attributes:
        env_id: the task.
        label: the variant.
        runs: the runs, sorted by seed.
        steps: ``(T,)`` steps evaluated by every run, increasing.
        metrics: ``{name: (num_seeds, T)}`` each reported metric of each run at each common
            step.
    """

    env_id: str
    label: str
    runs: tuple[Run, ...]
    steps: np.ndarray
    metrics: dict[str, np.ndarray]

    @property
    def hv(self) -> np.ndarray:
        """``(num_seeds, T)`` hypervolume of each run at each common step."""
        return self.metrics["hv"]

    @property
    def eum(self) -> np.ndarray:
        """``(num_seeds, T)`` expected utility of each run at each common step."""
        return self.metrics["eum"]

    @property
    def seeds(self) -> list[int]:  # noqa: D102
        return [r.seed for r in self.runs]

    @property
    def final_step(self) -> int:
        """The largest step every run of the group evaluated."""
        return int(self.steps[-1])

    @property
    def algo(self) -> str:
        """The runs' algorithm(s), joined by ``+`` if they differ."""
        return "+".join(sorted({r.algo for r in self.runs}))

    def final(self, metric: str) -> np.ndarray:
        """``(num_seeds,)`` final ``metric`` of each seed (at :attr:`final_step`)."""
        return self.metrics[metric][:, -1]


@dataclasses.dataclass
class Collection:
    """Everything read from one results root.

    Attributes:
        root: the results root.
        runs: every run folder found, sorted by path.
        left_out: runs not in any group (unfinished, or no evaluation yet).
        groups: ``{(env_id, label): Group}``.
        notes: human-readable remarks for the report (skipped groups, ...).
        include_incomplete: whether unfinished runs were kept in their groups.
    """

    root: Path
    runs: list[Run]
    left_out: list[Run]
    groups: dict[tuple[str, str], Group]
    notes: list[str]
    include_incomplete: bool = False

    @property
    def env_ids(self) -> list[str]:
        """Tasks with at least one group, sorted."""
        return sorted({env for env, _ in self.groups})

    @property
    def labels(self) -> list[str]:
        """Labels of every run found (grouped or not), sorted."""
        return sorted({r.label for r in self.runs})


def find_run_folders(root: str | Path) -> list[Path]:
    """Every folder under ``root`` (itself included) holding a momba ``config.json``.

    A ``config.json`` counts when it is a JSON object with a ``"momba_format"`` key,
    whatever its version (:func:`read_run` then refuses a foreign version).
    """
    root = Path(root)
    found = []
    for path in sorted(root.rglob(CONFIG_NAME)):
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(record, dict) and "momba_format" in record:
            found.append(path.parent)
    return found


def task_name(config: dict[str, Any]) -> str:
    """The task of a stored config: its env id, then its ``env_kwargs`` as ``NAME=VALUE``.

    >>> task_name({"env_id": "userenv:Point-v0", "env_kwargs": {"scale": 10}})
    'userenv:Point-v0 scale=10'
    """
    env_id = str(config.get("env_id", "?"))
    kwargs = config.get("env_kwargs") or {}
    if not kwargs:
        return env_id
    shown = " ".join(f"{k}={json.dumps(v)}" for k, v in sorted(kwargs.items()))
    return f"{env_id} {shown}"


def _num_objectives(folder: RunFolder, record: dict[str, Any]) -> int | None:
    """``d`` of a run folder: its env interface's, else its last front's, else ``None``."""
    interface = record.get(INTERFACE_KEY) or {}
    if "objectives" in interface:
        return len(interface["objectives"])
    steps = folder.front_steps()
    return int(folder.read_front(steps[-1])["returns"].shape[1]) if steps else None


def read_run(path: str | Path) -> Run:
    """Read one run folder (config and ``metrics.csv``).

    Raises:
        momba.training.run_folder.RunFolderError: one line, for a folder of another
            format version.
    """
    folder = RunFolder(path)
    config = folder.read_config()
    rows = [r for r in folder.read_metrics() if np.isfinite(r.get("step", np.nan))]
    rows.sort(key=lambda r: r["step"])

    def column(name: str) -> np.ndarray:
        return np.array([r.get(name, np.nan) for r in rows], dtype=np.float64)

    record = json.loads(folder.config_path.read_text())
    d = _num_objectives(folder, record)
    return Run(
        path=folder.path,
        env_id=task_name(config),
        label=str(config.get("label", "momba")),
        algo=str(config.get("algo", "momba")),
        seed=int(config.get("seed", 0)),
        budget=int(config.get("steps", 0)),
        steps=column("step").astype(np.int64),
        metrics={name: column(name) for name in reported()},
        train_s=column("train_s"),
        eval_s=column("eval_s"),
        config=config,
        state=_results_state(folder, int(config.get("steps", 0)), rows),
        ref_point=() if d is None else tuple(float(x) for x in run_ref_point(record, d)),
        objectives=() if d is None else run_objective_names(record, d),
    )


def _results_state(folder: RunFolder, budget: int, rows: list[dict[str, float]]) -> RunStateName:
    """The folder's state, with a checkpoint-less results copy finished by its evaluations."""
    state = folder.state(budget).state
    copied = state == "started" and not folder.checkpoint_path.is_file()
    if copied and rows and rows[-1]["step"] >= budget:
        return "finished"
    return state


def _group(env_id: str, label: str, runs: list[Run], notes: list[str]) -> Group | None:
    runs = sorted(runs, key=lambda r: r.seed)
    common: set[int] | None = None
    for r in runs:
        finite = np.isfinite(sum(r.metrics[name] for name in reported()))
        ok = {int(s) for s, f in zip(r.steps, finite, strict=True) if f}
        common = ok if common is None else common & ok
    if not common:
        notes.append(
            f"{env_id} / {label}: seeds {[r.seed for r in runs]} share no evaluation step; "
            "group skipped"
        )
        return None
    steps = np.array(sorted(common), dtype=np.int64)

    def matrix(metric: str) -> np.ndarray:
        rows = []
        for r in runs:
            where = {int(s): i for i, s in enumerate(r.steps)}
            rows.append(r.metrics[metric][[where[int(s)] for s in steps]])
        return np.array(rows, dtype=np.float64)

    budgets = {r.budget for r in runs}
    if len(budgets) > 1 or steps[-1] < max(budgets):
        notes.append(
            f"{env_id} / {label}: final step {int(steps[-1])} (the largest step common to "
            f"seeds {[r.seed for r in runs]}; budgets {sorted(budgets)})"
        )
    return Group(env_id, label, tuple(runs), steps, {name: matrix(name) for name in reported()})


def collect(root: str | Path, include_incomplete: bool = False) -> Collection:
    """Read and group every run folder under ``root``.

    Args:
        root: the results root (searched recursively).
        include_incomplete: keep unfinished runs in their groups (the group's final
            step is then the largest step all its seeds reached); by default they
            are left out and listed.

    Raises:
        ValueError: one line, when ``root`` is not a folder, holds no run folder,
            holds a folder of another format version, or runs of one task with different HV
            reference points. Of two runs of the same ``(env_id, env_kwargs, label, seed,
            ref_point)``, the first found is kept and the other skipped
            with a one-line warning (also listed in the report's notes).
    """
    root = Path(root)
    if not root.exists():
        raise ValueError(f"RESULTS_ROOT {root} does not exist; allowed: a folder of run folders")
    if not root.is_dir():
        raise ValueError(f"RESULTS_ROOT {root} is not a folder; allowed: a folder of run folders")
    paths = find_run_folders(root)
    if not paths:
        raise ValueError(
            f"no run folders under {root}; allowed: a folder holding run folders "
            "(folders with a momba config.json, e.g. made by `momba train`)"
        )
    runs = []
    seen: dict[tuple[str, str, int, tuple[float, ...]], Run] = {}
    notes: list[str] = []
    for r in (read_run(p) for p in paths):
        key = (r.env_id, r.label, r.seed, r.ref_point)  # env_id holds the env_kwargs
        if key in seen:  # e.g. two demo runs: the same config and seed
            note = (
                f"skipped {r.path}: {r.env_id} / {r.label} / seed {r.seed} is already "
                f"{seen[key].path} (to report this one instead, move the other out of {root} "
                "or give the runs different labels: --set label=NAME)"
            )
            print(f"momba: warning: {note}", file=sys.stderr)
            notes.append(note)
            continue
        seen[key] = r
        runs.append(r)
    _check_one_ref_point(runs)
    left_out = []
    kept: dict[tuple[str, str], list[Run]] = {}
    for r in runs:
        if r.last_step is None or not (r.finished or include_incomplete):
            left_out.append(r)
        else:
            kept.setdefault((r.env_id, r.label), []).append(r)
    groups = {}
    for (env_id, label), members in sorted(kept.items()):
        group = _group(env_id, label, members, notes)
        if group is not None:
            groups[(env_id, label)] = group
    return Collection(root, runs, left_out, groups, notes, include_incomplete)


def _check_one_ref_point(runs: list[Run]) -> None:
    """Refuse, in one line, a task whose runs were evaluated with different reference points.

    Their hypervolumes are volumes of different boxes: neither their means nor their ratios
    to a reference variant mean anything together.
    """
    first: dict[str, Run] = {}
    for r in (r for r in runs if r.ref_point):  # () : d unknown, nothing evaluated
        other = first.setdefault(r.env_id, r)
        if other.ref_point != r.ref_point:
            shown = [",".join(f"{x:g}" for x in p.ref_point) for p in (other, r)]
            raise ValueError(
                f"runs of {r.env_id} have different HV reference points: {shown[0]} "
                f"({other.path}) and {shown[1]} ({r.path}); allowed: one reference point per "
                "task (report them from separate RESULTS_ROOTs, or train with the same "
                "--ref-point)"
            )
