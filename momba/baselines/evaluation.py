"""Evaluation and bookkeeping of a baseline run: momba's protocol, momba's run-folder format.

:class:`Recorder` evaluates the baseline whenever its trainer reaches an evaluation point and
writes what a momba run writes: one ``metrics.csv`` row (agent-loss columns empty), the raw
``fronts/step_*.npz`` and ``front.png``.

Two kinds of evaluation (SPEC §4, and the paper's protocol for multi-policy methods):

* general policies (CAPQL, GPI-LS): :meth:`Recorder.evaluate_general` runs the
  ``eval_prefs`` equally spaced preferences x ``eval_episodes`` episodes, exactly like a Momba
  run (same preferences, same episode seeds);
* a population (PGMORL): :meth:`Recorder.evaluate_population` runs each of the ``n`` current
  policies for ``eval_episodes`` episodes. The stored front's ``preferences`` are the ``n``
  policies' own weight vectors (row ``i`` of ``returns`` is policy ``i``); HV, sparsity and
  cardinality use the ``n`` points, and EUM uses the standard ``eval_prefs`` preferences over
  those points (stored as ``eum_preferences`` in the ``.npz``), so EUM means the same for
  every algorithm.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from tqdm.auto import tqdm

from momba.config import Config
from momba.evaluation import FrontEvaluation, Policy, metric_registry
from momba.training.clock import Clock
from momba.training.evaluations import EvaluationRecorder, Evaluator
from momba.training.run_folder import RunFolder


class Recorder:
    """Evaluates a baseline at its evaluation points and keeps/writes the results.

    The environments, preferences, schedule (``recorder.evaluator.due``, ``.points``) and
    recording are momba's :class:`momba.training.evaluations.Evaluator` (:attr:`evaluator`), the
    one the trainer uses; this adds the progress bar. The rows and files come from
    :class:`momba.training.evaluations.EvaluationRecorder`,
    on a :class:`momba.training.clock.Clock` started when this recorder is made and stopped
    while the run folder is written: ``sps`` is environment steps per second of training since
    the previous evaluation (the baseline's own internal evaluations, e.g. GPI-LS' corner
    weights or PGMORL's population ranking, count as training time); ``wall_s`` is cumulative
    training plus evaluation seconds; ``eval_s`` is this evaluation's seconds (building its
    evaluation environments included).

    Args:
        config: the run's config (evaluation settings, env id, seed).
        folder: the run folder, or ``None`` for an in-memory run.
        reward_dim: number of objectives ``d``.
        gamma: the baseline's discount, for the stored ``discounted_returns``.
        progress: show a tqdm bar over environment steps.
    """

    def __init__(
        self,
        config: Config,
        folder: RunFolder | None,
        reward_dim: int,
        gamma: float,
        progress: bool,
    ):
        self.config = config
        self.folder = folder
        self.clock = Clock(count_writing=False)
        self.evaluator = Evaluator(config, reward_dim, gamma)
        self.recorder = EvaluationRecorder(
            folder,
            self.clock,
            env_id=config.env_id,
            label=f"{config.algo} {config.env_id}",
            ref_point=self.evaluator.ref_point,
            names=self.evaluator.names,
        )
        self.bar = tqdm(
            total=config.steps,
            disable=not progress,
            unit="step",
            desc=f"{config.algo} {config.env_id}",
            dynamic_ncols=True,
        )

    @property
    def rows(self) -> list[dict[str, Any]]:
        """One metrics row per evaluation so far."""
        return self.recorder.rows

    @property
    def front(self) -> FrontEvaluation | None:
        """The latest evaluated front."""
        return self.recorder.front

    @property
    def wall_s(self) -> float:
        """Training plus evaluation seconds so far (the clock of the ``wall_s`` column)."""
        return self.clock.wall_s()

    # ----------------------------------------------------------------- progress
    def tick(self, step: int) -> None:
        """Move the progress bar to environment step ``step``."""
        if step > self.bar.n:
            self.bar.update(step - self.bar.n)

    def last_step(self) -> int | None:
        """Step of the latest evaluation, or ``None`` before the first."""
        return self.recorder.last_step()

    # --------------------------------------------------------------- evaluation
    def evaluate_general(self, step: int, episodes: int | None, act: Policy) -> dict[str, Any]:
        """Evaluate a preference-conditioned policy with SPEC §4's protocol and record it.

        Args:
            step: environment steps trained so far.
            episodes: training episodes so far (``None`` if the baseline does not count them).
            act: the batched deterministic policy.

        Returns:
            The metrics row.
        """
        return self._shown(step, episodes, act, None)

    def evaluate_population(
        self, step: int, episodes: int | None, act: Policy, weights: np.ndarray
    ) -> dict[str, Any]:
        """Evaluate ``n`` policies, ``eval_episodes`` episodes each, and record the front.

        Args:
            step: environment steps trained so far.
            episodes: training episodes so far (``None`` if not counted).
            act: the batched policy of :func:`momba.baselines.policies.population_policy`.
            weights: ``(n, d)`` the policies' weight vectors (renormalised to sum to 1).

        Returns:
            The metrics row.
        """
        w = np.asarray(weights, dtype=np.float64)
        w = w / w.sum(axis=1, keepdims=True)
        return self._shown(step, episodes, act, w)

    def _shown(
        self, step: int, episodes: int | None, act: Policy, population: np.ndarray | None
    ) -> dict[str, Any]:
        """Evaluate and record with the bar saying ``evaluating``; then show its HV and EUM."""
        desc = f"{self.config.algo} {self.config.env_id}"  # as the bar was made
        self.bar.set_description_str(f"{desc} evaluating")  # the bar's status meanwhile
        try:
            result = self.evaluator.evaluate(
                step,
                act,
                seed=self.config.seed,
                clock=self.clock,
                folder=None if self.folder is None else self.folder.path,
                population=population,
            )
            row = self.recorder.record(result, episodes=episodes)
        finally:
            self.bar.set_description_str(desc, refresh=False)
        self.tick(step)
        self.bar.set_postfix(**dict(metric_registry.progress_fields(row)))
        return row

    def close(self) -> None:
        """Close the progress bar and the evaluation environments."""
        self.bar.close()
        self.evaluator.close()
