"""Recording an evaluation: one metrics row, the raw front, ``metrics.csv`` and ``front.png``.

Momba's training loop and every baseline record their evaluations with
:class:`EvaluationRecorder`, so a run folder holds the same files whoever trained it. The
timing columns come from a :class:`Clock`, which says what the seconds mean:

* ``wall_s``: seconds since the run started, evaluations included, summed over the sessions
  of a resumed run;
* ``train_s``: the seconds of ``wall_s`` spent training, i.e. ``wall_s`` less the seconds of
  every evaluation, summed over the sessions of a resumed run (what comparisons at equal
  training time use);
* ``sps``: environment steps per second of *training* since the previous evaluation: the steps
  over the growth of ``train_s`` (``0.0`` when no step or no time passed);
* ``eval_s``: the seconds this evaluation's episodes took.

Momba's trainer keeps one clock for all its seeds (a joint clock: one seed's evaluation is not
training time for any seed) and writes its run folder and its checkpoints on the training
clock: both are part of what its training costs (a checkpoint every 10,000 steps took about
1.6 s on the 2-core CPU of docs/results.md, against some 900 s for those steps), and so is the
compile of its jitted functions. The baselines, which keep no checkpoint, leave writing the
folder off the clock altogether (``count_writing=False``), as they always have; their clock
starts once their networks are built.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from momba.evaluation import FrontEvaluation, front_metrics
from momba.training.run_folder import RunFolder


@dataclasses.dataclass
class Timed:
    """Seconds a :meth:`Clock.evaluation` block took (set when the block ends)."""

    seconds: float = 0.0


class Clock:
    """The seconds of one run, split into training and evaluation.

    Args:
        wall_s: ``wall_s`` of the sessions before this one (a resumed run's checkpoint).
        train_s: ``train_s`` of the sessions before this one (a resumed run's checkpoint).
        count_writing: whether the seconds inside :meth:`writing` count (as training and
            wall time). ``False`` stops the clock while the run folder is written.
    """

    def __init__(self, wall_s: float = 0.0, train_s: float = 0.0, *, count_writing: bool = True):
        self.before_s = float(wall_s)
        self.before_train_s = float(train_s)
        self.count_writing = count_writing
        self._start = time.perf_counter()
        self._eval_s = 0.0  # this session's evaluations
        self._off_s = 0.0  # this session's seconds off the clock

    def _elapsed(self) -> float:
        return time.perf_counter() - self._start - self._off_s

    def wall_s(self) -> float:
        """Seconds of the run so far, all sessions, evaluations included."""
        return self.before_s + self._elapsed()

    def train_s(self) -> float:
        """Seconds of the run so far spent training (outside evaluations), all sessions."""
        return self.before_train_s + self._elapsed() - self._eval_s

    @contextlib.contextmanager
    def evaluation(self) -> Iterator[Timed]:
        """Time the block as evaluation: it counts for ``wall_s`` but not as training."""
        timed = Timed()
        t0 = time.perf_counter()
        try:
            yield timed
        finally:
            timed.seconds = time.perf_counter() - t0
            self._eval_s += timed.seconds

    @contextlib.contextmanager
    def writing(self) -> Iterator[None]:
        """Time the block as writing the run folder (off the clock unless ``count_writing``)."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            if not self.count_writing:
                self._off_s += time.perf_counter() - t0


class EvaluationRecorder:
    """Records one run's evaluations: its rows, its latest front and its run folder.

    Args:
        folder: the run folder, or ``None`` to keep the rows in memory only.
        clock: the run's :class:`Clock` (may be shared by several recorders).
        env_id: the environment (objective names and the plot's title).
        label: the plot title's head, e.g. ``"momba/Hopper-v4  seed 3"``; the step follows.
        rows: the rows recorded before (a resumed run's); appended to in place.
        step: the step the current interval starts at (that of the last recorded row).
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
    ):
        self.folder = folder
        self.clock = clock
        self.env_id = env_id
        self.label = label
        self.rows: list[dict[str, Any]] = [] if rows is None else rows
        self.front: FrontEvaluation | None = None
        self._interval = (int(step), clock.train_s())  # (step, train_s) at its start

    def last_step(self) -> int | None:
        """Step of the latest row, or ``None`` before the first."""
        return int(self.rows[-1]["step"]) if self.rows else None

    def record(
        self,
        step: int,
        evaluate: Callable[[], FrontEvaluation],
        *,
        episodes: int | None,
        train: dict[str, float] | None = None,
        eum_preferences: np.ndarray | None = None,
    ) -> dict[str, Any]:
        """Run ``evaluate`` on the evaluation clock, then append and write its row.

        Args:
            step: environment steps trained so far.
            evaluate: runs the evaluation episodes and returns the front.
            episodes: training episodes so far (``None`` if not counted).
            train: the last update's metrics (the row's training columns), if any.
            eum_preferences: preferences for EUM when the front's own are not the standard
                ones (a population's weights); also stored in the front's ``.npz``.

        Returns:
            The metrics row (``step``, the front metrics, ``episodes``, ``sps``, ``wall_s``,
            ``train_s``, ``eval_s``, then ``train``).
        """
        step = int(step)
        with self.clock.evaluation() as timed:
            front = evaluate()
        train_s = self.clock.train_s()
        interval_step, interval_s = self._interval
        seconds = train_s - interval_s
        sps = (step - interval_step) / seconds if step > interval_step and seconds > 0 else 0.0
        if eum_preferences is None:
            metrics = front.metrics()
        else:
            metrics = front_metrics(front.returns, eum_preferences)
        row = {
            "step": step,
            **metrics,
            "episodes": episodes,
            "sps": round(sps, 3),
            "wall_s": round(self.clock.wall_s(), 3),
            "train_s": round(train_s, 3),
            "eval_s": round(timed.seconds, 3),
            **(train or {}),
        }
        self._interval = (step, train_s)
        self.rows.append(row)
        self.front = front
        with self.clock.writing():
            self._write(row, front, eum_preferences)
        return row

    def _write(
        self, row: dict[str, Any], front: FrontEvaluation, eum_preferences: np.ndarray | None
    ) -> None:
        if self.folder is None:
            return
        from momba.envs import objective_names
        from momba.plotting import front_title, plot_front

        arrays = front.to_arrays()
        if eum_preferences is not None:
            arrays["eum_preferences"] = np.asarray(eum_preferences)
        self.folder.write_front(row["step"], arrays)
        self.folder.write_metrics(self.rows)
        plot_front(
            front.returns,
            front.preferences,
            self.folder.path / "front.png",
            title=front_title(
                f"{self.label}  step {row['step']}", row["hv"], front.returns, self.env_id
            ),
            names=objective_names(self.env_id, front.returns.shape[1]),
        )
