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

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from momba.config import Config
from momba.evaluation import FrontEvaluation, Policy, evaluate_front, front_metrics
from momba.evaluation.preferences import equally_spaced_preferences
from momba.training.run_folder import RunFolder


class Recorder:
    """Evaluates a baseline at its evaluation points and keeps/writes the results.

    Time accounting follows the Momba loop: ``sps`` is environment steps per second of training
    since the previous evaluation (the baseline's own internal evaluations, e.g. GPI-LS' corner
    weights or PGMORL's population ranking, count as training time); ``wall_s`` is cumulative
    training plus evaluation seconds; ``eval_s`` is this evaluation's seconds.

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
        self.gamma = float(gamma)
        self.eval_prefs = equally_spaced_preferences(reward_dim, config.eval_prefs)
        self.rows: list[dict[str, Any]] = []
        self.front: FrontEvaluation | None = None
        self.wall_s = 0.0
        self._batches: dict[int, Any] = {}
        self._interval_start = time.perf_counter()
        self._interval_step = 0
        self.bar = tqdm(
            total=config.steps,
            disable=not progress,
            unit="step",
            desc=f"{config.algo} {config.env_id}",
            dynamic_ncols=True,
        )

    # ----------------------------------------------------------------- progress
    def tick(self, step: int) -> None:
        """Move the progress bar to environment step ``step``."""
        if step > self.bar.n:
            self.bar.update(step - self.bar.n)

    def last_step(self) -> int | None:
        """Step of the latest evaluation, or ``None`` before the first."""
        return int(self.rows[-1]["step"]) if self.rows else None

    # --------------------------------------------------------------- evaluation
    def _batch(self, size: int):
        from momba.envs import make_batched_env

        if size not in self._batches:
            self._batches[size] = make_batched_env(self.config.env_id, size)
        return self._batches[size]

    def evaluate_general(self, step: int, episodes: int | None, act: Policy) -> dict[str, Any]:
        """Evaluate a preference-conditioned policy with SPEC §4's protocol and record it.

        Args:
            step: environment steps trained so far.
            episodes: training episodes so far (``None`` if the baseline does not count them).
            act: the batched deterministic policy.

        Returns:
            The metrics row.
        """
        c = self.config
        return self._record(
            step,
            episodes,
            lambda: evaluate_front(
                self._batch(len(self.eval_prefs) * c.eval_episodes),
                act,
                self.eval_prefs,
                episodes=c.eval_episodes,
                seed=c.seed,
                gamma=self.gamma,
            ),
            eum_preferences=None,
        )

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
        c = self.config
        w = np.asarray(weights, dtype=np.float64)
        w = w / w.sum(axis=1, keepdims=True)
        return self._record(
            step,
            episodes,
            lambda: evaluate_front(
                self._batch(len(w) * c.eval_episodes),
                act,
                w,
                episodes=c.eval_episodes,
                seed=c.seed,
                gamma=self.gamma,
            ),
            eum_preferences=self.eval_prefs,
        )

    def _record(
        self,
        step: int,
        episodes: int | None,
        run: Callable[[], FrontEvaluation],
        eum_preferences: np.ndarray | None,
    ) -> dict[str, Any]:
        seconds = time.perf_counter() - self._interval_start
        sps = (step - self._interval_step) / seconds if step > self._interval_step else 0.0
        t0 = time.perf_counter()
        desc = f"{self.config.algo} {self.config.env_id}"  # as the bar was made
        self.bar.set_description_str(f"{desc} evaluating")  # the bar's status meanwhile
        try:
            front = run()
        finally:
            self.bar.set_description_str(desc, refresh=False)
        eval_s = time.perf_counter() - t0
        if eum_preferences is None:
            metrics = front.metrics()
        else:
            metrics = front_metrics(front.returns, eum_preferences)
        self.wall_s += seconds + eval_s
        row = {
            "step": int(step),
            **metrics,
            "episodes": episodes,
            "sps": round(sps, 3),
            "wall_s": round(self.wall_s, 3),
            "eval_s": round(eval_s, 3),
        }
        self.rows.append(row)
        self.front = front
        if self.folder is not None:
            from momba.envs import objective_names
            from momba.plotting import front_title, plot_front

            arrays = front.to_arrays()
            if eum_preferences is not None:
                arrays["eum_preferences"] = np.asarray(eum_preferences)
            self.folder.write_front(int(step), arrays)
            self.folder.write_metrics(self.rows)
            plot_front(
                front.returns,
                front.preferences,
                self.folder.path / "front.png",
                title=front_title(
                    f"{self.config.algo} {self.config.env_id}  step {step}",
                    row["hv"],
                    front.returns,
                    self.config.env_id,
                ),
                names=objective_names(self.config.env_id, front.returns.shape[1]),
            )
        self.tick(step)
        self.bar.set_postfix(hv=f"{row['hv']:.4g}", eum=f"{row['eum']:.4g}")
        self._interval_start, self._interval_step = time.perf_counter(), int(step)
        return row

    def close(self) -> None:
        """Close the progress bar and the evaluation environments."""
        self.bar.close()
        for batch in self._batches.values():
            batch.close()
        self._batches.clear()


def eval_points(config: Config) -> list[int]:
    """The steps at which a general-policy baseline is evaluated (after step 0).

    Every ``eval_every`` steps and at ``steps`` (SPEC's loop does the same).
    """
    points = list(range(config.eval_every, config.steps, config.eval_every))
    return [*points, config.steps]
