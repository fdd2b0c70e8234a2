"""A run's evaluations (SPEC §4): the :class:`Evaluator` computes them, the recorder writes them.

:class:`Evaluator` is the one owner of a run's evaluations: the evaluation environments, the
``eval_prefs`` equally spaced preferences, the schedule (:meth:`Evaluator.due`: every
``eval_every`` steps and at ``steps``), the HV reference point and objective names. Each
:meth:`Evaluator.evaluate` returns an :class:`EvaluationResult` (step, front, metrics,
seconds), finite or refused (:mod:`momba.evaluation.guards`). The caller hands it to its
:class:`EvaluationRecorder`, which appends the metrics row and writes the run folder: the
row, the raw front, ``metrics.csv`` and the plot, so a run folder holds the same files whoever
trained it. Momba's trainer, ``momba evaluate`` (:mod:`momba.training.reevaluate`) and every
baseline (:class:`momba.baselines.evaluation.Recorder`) evaluate through them.

A row's timing columns come from the run's :class:`~momba.training.clock.Clock`: ``wall_s``
and ``train_s`` are the clock's; ``sps`` is environment steps per second of *training* since
the previous evaluation (the steps over the growth of ``train_s``; ``0.0`` when no step or no
time passed); ``eval_s`` is the seconds this evaluation's episodes took.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from momba.config import Config
from momba.envs import make_batched_env, objective_names
from momba.envs.interface import INTERFACE_KEY
from momba.envs.registration import env_declarations
from momba.evaluation import FrontEvaluation, Policy, evaluate_front, front_metrics
from momba.evaluation.guards import check_evaluation
from momba.evaluation.metrics import all_dominated_by, resolve_ref_point
from momba.evaluation.preferences import equally_spaced_preferences
from momba.plotting import front_title, plot_front
from momba.training.clock import Clock
from momba.training.run_folder import RunFolder

#: Top-level key of ``config.json`` that holds the ``(d,)`` hypervolume reference point a run
#: was evaluated with (:func:`evaluation_settings`); a folder without it used ``0_d``.
REF_POINT_KEY = "ref_point"


def evaluation_settings(config: Config, d: int) -> tuple[np.ndarray, tuple[str, ...]]:
    """A run's ``(d,)`` HV reference point and its ``d`` objective names.

    The config's ``ref_point`` and ``objectives`` win; else the env's own (its
    ``env.unwrapped.ref_point`` and ``objective_names``, :func:`momba.envs.registration.
    env_declarations`); else ``0_d`` and the task's names (``obj0 ..`` for other envs).

    Raises:
        ValueError: one line, for a reference point or names of another length than ``d``.
    """
    declared_ref, declared_names = (None, None)
    if config.ref_point is None or config.objectives is None:
        declared_ref, declared_names = env_declarations(config.env_id, config.env_kwargs)
    ref = resolve_ref_point(config.ref_point, d, declared_ref, f" for {config.env_id!r}")
    names = config.objectives or declared_names or tuple(objective_names(config.env_id, d))
    if len(names) != d:
        raise ValueError(
            f"objectives={','.join(names)} names {len(names)} objective(s); allowed: {d} names, "
            f"one per objective of {config.env_id!r}"
        )
    return ref, tuple(names)


def run_ref_point(record: dict[str, Any], d: int) -> np.ndarray:
    """The ``(d,)`` reference point of a run folder's whole ``config.json`` record.

    Its :data:`REF_POINT_KEY` when written (every run since the key exists), else the
    config's ``ref_point``, else ``0_d`` (what every older run used).
    """
    stored = record.get(REF_POINT_KEY)
    if stored is None:
        stored = (record.get("config") or {}).get("ref_point")
    return resolve_ref_point(stored, d)


def run_objective_names(record: dict[str, Any], d: int) -> tuple[str, ...]:
    """The ``d`` objective names of a run folder's whole ``config.json`` record.

    Those of its recorded env interface (what training used), else the config's
    ``objectives``, else :func:`momba.envs.objective_names` of its env id.
    """
    config = record.get("config") or {}
    for names in ((record.get(INTERFACE_KEY) or {}).get("objectives"), config.get("objectives")):
        if names is not None and len(names) == d:
            return tuple(str(n) for n in names)
    return tuple(objective_names(config.get("env_id"), d))


@dataclasses.dataclass(frozen=True)
class EvaluationResult:
    """One finite evaluation, as :meth:`Evaluator.evaluate` returns it (nothing written yet).

    Attributes:
        step: environment steps trained when it ran.
        front: the raw front.
        metrics: its front metrics (HV, EUM, sparsity, cardinality), all finite.
        seconds: the seconds its episodes took (the row's ``eval_s``).
        eum_preferences: ``(m, d)`` the preferences EUM used when not the front's own (a
            population's), else ``None``.
    """

    step: int
    front: FrontEvaluation
    metrics: dict[str, float]
    seconds: float = 0.0
    eum_preferences: np.ndarray | None = None


class Evaluator:
    """One run's evaluations: the environments, the preferences, the schedule, the checks.

    Each evaluation runs the deterministic policy for every preference x ``eval_episodes``
    episodes, episode ``j`` of preference ``i`` seeded ``seed + i*k + j``
    (:func:`momba.evaluation.evaluate_front`), on a batched env built on first use and kept
    (one per batch size) until :meth:`close`.

    Args:
        config: the run: ``env_id``, ``eval_prefs``, ``eval_episodes``, ``eval_every``,
            ``steps``, ``ref_point`` and ``objectives`` are read.
        reward_dim: ``d``, the number of objectives.
        gamma: discount of the stored ``discounted_returns`` (``None``: not stored).

    Attributes:
        preferences: ``(eval_prefs, d)`` the equally spaced evaluation preferences.
        ref_point: ``(d,)`` the HV reference point of every evaluation
            (:func:`evaluation_settings`).
        names: the ``d`` objective names (the plots').
        wrap_env: applied to each batched env before it is used, or ``None`` (e.g. DPMORL's
            state augmentation appends the normalised return to the observation).
    """

    def __init__(self, config: Config, reward_dim: int, gamma: float | None):
        self.config = config
        self.gamma = None if gamma is None else float(gamma)
        self.preferences = equally_spaced_preferences(reward_dim, config.eval_prefs)
        self.ref_point, self.names = evaluation_settings(config, reward_dim)
        self._warned = False  # the every-point-dominated warning is given once
        self.wrap_env: Callable[[Any], Any] | None = None
        self._envs: dict[int, Any] = {}

    # ----------------------------------------------------------------- schedule
    def due(self, step: Any, last: Any = None) -> Any:
        """Whether an evaluation is due at ``step``: every ``eval_every`` steps, and at the end.

        Element-wise for an array of steps (SPEC §4's schedule).

        Args:
            step: environment steps trained (an int, or an ``(N,)`` array of them).
            last: the step of the last check (for a trainer that moves in pieces, e.g. a
                PGMORL iteration: the last evaluated step, 0 before the first); default
                ``step - 1``, a trainer that steps one at a time. Due when a multiple of
                ``eval_every`` lies in ``(last, step]`` or ``step >= steps``.
        """
        every = self.config.eval_every
        last = step - 1 if last is None else last
        return (step // every > last // every) | (step >= self.config.steps)

    def points(self) -> list[int]:
        """The steps after 0 at which :meth:`due` holds for a trainer stepping one at a time."""
        c = self.config
        return [*range(c.eval_every, c.steps, c.eval_every), c.steps]

    # --------------------------------------------------------------- evaluation
    def env(self, size: int) -> Any:
        """The batched evaluation env of ``size`` environments (built once, kept)."""
        if size not in self._envs:
            self._envs[size] = make_batched_env(
                self.config.env_id, size, env_kwargs=self.config.env_kwargs
            )
        env = self._envs[size]
        return env if self.wrap_env is None else self.wrap_env(env)

    def front(
        self,
        act: Policy,
        *,
        seed: int,
        preferences: np.ndarray | None = None,
        progress: bool = False,
    ) -> FrontEvaluation:
        """Run ``act`` for every preference x ``eval_episodes`` episodes (unchecked).

        Args:
            act: the batched deterministic policy.
            seed: base seed of the evaluation episodes.
            preferences: ``(n, d)`` preferences (default :attr:`preferences`).
            progress: show a tqdm bar over environment steps.
        """
        prefs = self.preferences if preferences is None else preferences
        k = self.config.eval_episodes
        return evaluate_front(
            self.env(len(prefs) * k),
            act,
            prefs,
            episodes=k,
            seed=seed,
            gamma=self.gamma,
            progress=progress,
        )

    def evaluate(
        self,
        step: int,
        act: Policy,
        *,
        seed: int,
        clock: Clock | None = None,
        folder: str | Path | None = None,
        population: np.ndarray | None = None,
        progress: bool = False,
    ) -> EvaluationResult:
        """Evaluate ``act`` at ``step``: its front (timed on ``clock``), checked, and metrics.

        Args:
            step: environment steps trained so far.
            act: the batched deterministic policy.
            seed: base seed of the evaluation episodes.
            clock: the run's clock, whose evaluation time the episodes count as (``None``:
                timed, on no run's clock).
            folder: the run folder, named in the error (``None``: in memory).
            population: ``(n, d)`` weights of ``n`` policies evaluated instead of the
                preferences (row ``i`` of the front is policy ``i``); EUM then uses
                :attr:`preferences` over those points.
            progress: show a tqdm bar over environment steps.

        Raises:
            momba.evaluation.guards.NonFiniteEvaluationError: one line, for a front or
                metric holding NaN or ±inf (nothing to record).
        """
        with (clock or Clock()).evaluation() as timed:
            front = self.front(act, seed=seed, preferences=population, progress=progress)
        eum = None if population is None else self.preferences
        result = self.result(step, front, timed.seconds, folder=folder, eum_preferences=eum)
        if not self._warned:
            self._warned = self.warn_if_dominated(front.returns, step)
        return result

    def result(
        self,
        step: int,
        front: FrontEvaluation,
        seconds: float = 0.0,
        *,
        folder: str | Path | None = None,
        eum_preferences: np.ndarray | None = None,
    ) -> EvaluationResult:
        """``front``'s checked :class:`EvaluationResult` at ``step``, metrics on :attr:`ref_point`.

        Raises:
            momba.evaluation.guards.NonFiniteEvaluationError: as :meth:`evaluate`; the front
                is checked before any metric is computed from it, the metrics after.
        """
        step, where = int(step), {"env_id": self.config.env_id, "folder": folder}
        check_evaluation(front, None, step=step, **where)
        prefs = front.preferences if eum_preferences is None else eum_preferences
        metrics = front_metrics(front.returns, prefs, self.ref_point)
        check_evaluation(front, metrics, step=step, **where)
        return EvaluationResult(step, front, metrics, seconds, eum_preferences)

    def warn_if_dominated(self, returns: np.ndarray, step: int) -> bool:
        """Say, on one line, that every point is at or below the reference point (HV 0).

        Returns:
            Whether it was said (the caller says it once per run).
        """
        returns = np.asarray(returns, np.float64)
        if not np.isfinite(returns).all() or not all_dominated_by(returns, self.ref_point):
            return False
        ref = ",".join(f"{x:g}" for x in self.ref_point)
        low = ",".join(f"{x:.4g}" for x in returns.min(axis=0))
        tqdm.write(
            f"momba: warning: every point of the evaluation at step {step} is at or below the "
            f"reference point {ref} in every objective, so its HV is 0 (objectives that are "
            f"costs?); give a reference point below every return with --ref-point (the lowest "
            f"returns here: {low})",
            file=sys.stderr,
        )
        return True

    def close(self) -> None:
        """Close the evaluation envs (a later evaluation builds them again)."""
        for env in self._envs.values():
            env.close()
        self._envs.clear()


class EvaluationRecorder:
    """Records one run's evaluations: its rows, its latest front and its run folder.

    Args:
        folder: the run folder, or ``None`` to keep the rows in memory only.
        clock: the run's :class:`Clock` (may be shared by several recorders).
        env_id: the environment (objective names and the plot's title).
        label: the plot title's head, e.g. ``"momba/Hopper-v4  seed 3"``; the step follows.
        rows: the rows recorded before (a resumed run's); appended to in place.
        step: the step the current interval starts at (that of the last recorded row).
        ref_point: ``(d,)`` the HV reference point, for the plot (default ``0_d``).
        names: the objectives' names for the plot (default the env id's).
    """

    def __init__(
        self,
        folder: RunFolder | None,
        clock: Clock,
        *,
        env_id: str,
        label: str,
        rows: list[dict[str, Any]] | None = None,
        step: int = 0,
        ref_point: np.ndarray | None = None,
        names: tuple[str, ...] | None = None,
    ):
        self.folder = folder
        self.clock = clock
        self.env_id = env_id
        self.label = label
        self.ref_point, self.names = ref_point, names
        self.rows: list[dict[str, Any]] = [] if rows is None else rows
        self.front: FrontEvaluation | None = None
        self._interval = (int(step), clock.train_s())  # (step, train_s) at its start

    def last_step(self) -> int | None:
        """Step of the latest row, or ``None`` before the first."""
        return int(self.rows[-1]["step"]) if self.rows else None

    def record(
        self,
        result: EvaluationResult,
        *,
        episodes: int | None,
        train: dict[str, float] | None = None,
    ) -> dict[str, Any]:
        """Append ``result``'s metrics row and write it, its front and the plot.

        Args:
            result: the evaluation (:meth:`~momba.training.evaluations.Evaluator.evaluate`).
            episodes: training episodes so far (``None`` if not counted).
            train: the last update's metrics (the row's training columns), if any.

        Returns:
            The metrics row (``step``, the front metrics, ``episodes``, ``sps``, ``wall_s``,
            ``train_s``, ``eval_s``, then ``train``).
        """
        step = int(result.step)
        wall_s, train_s = self.clock.read()
        interval_step, interval_s = self._interval
        seconds = train_s - interval_s
        sps = (step - interval_step) / seconds if step > interval_step and seconds > 0 else 0.0
        row = {
            "step": step,
            **result.metrics,
            "episodes": episodes,
            "sps": round(sps, 3),
            "wall_s": round(wall_s, 3),
            "train_s": round(train_s, 3),
            "eval_s": round(result.seconds, 3),
            **(train or {}),
        }
        self._interval = (step, train_s)
        self.rows.append(row)
        self.front = result.front
        with self.clock.writing():
            self._write(row, result.front, result.eum_preferences)
        return row

    def _write(
        self, row: dict[str, Any], front: FrontEvaluation, eum_preferences: np.ndarray | None
    ) -> None:
        if self.folder is None:
            return
        arrays = front.to_arrays()
        if eum_preferences is not None:
            arrays["eum_preferences"] = np.asarray(eum_preferences)
        self.folder.write_front(row["step"], arrays)
        self.folder.write_metrics(self.rows)
        names = list(self.names or objective_names(self.env_id, front.returns.shape[1]))
        plot_front(
            front.returns,
            front.preferences,
            self.folder.front_plot_path,
            title=front_title(
                f"{self.label}  step {row['step']}",
                row["hv"],
                front.returns,
                self.env_id,
                names=names,
                ref_point=self.ref_point,
            ),
            names=names,
        )
