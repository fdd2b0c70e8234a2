"""Running a sweep on Ray (the driver): one task per chunk of seeds, resumable, with a status file.

:func:`run_sweep` expands a sweep file (:mod:`momba.experiments.spec`) and runs
every trial that is not finished yet in a Ray task (:func:`run_task`, up to
``seeds_per_trial`` seeds of one cell together), on a local Ray instance
(the default) or on the cluster at ``address``. Each trial is one run folder
under the results root; the driver keeps ``ROOT/sweep.json`` up to date with
the status of every trial.

Resumability: a trial whose folder holds a finished run (its checkpoint says
``finished``) is skipped without starting a task; a started one is continued
from its checkpoint with :func:`momba.training.resume`, which replays the rest
of the run exactly as an uninterrupted run would (bit-identical on CPU); a new
one is trained with :func:`momba.training.train`. So running a sweep again
after a crash, a Ctrl-C or a lost node recomputes nothing that had finished.

Failures: a trial whose worker process dies (killed, out of memory, a lost
node) is re-run by Ray up to ``retries`` times, and the re-run resumes from the
trial's last checkpoint. A trial that raises is not retried: its one-line error
is reported (and its traceback kept in ``sweep.json``) and the other trials go
on. A folder that holds a run with another config than the sweep's (the sweep
file changed since), or a damaged file, fails that trial with a one-line error
and is left as it is. A seed that diverges (a NaN or ±inf) is reported
``diverged`` and is not run again by later sweep runs; its chunk-mates finish.
What happens to each folder is decided by the run folder itself
(:func:`momba.training.runs.ensure_runs`), as for ``momba train --resume``.
A trial whose folder another process holds is reported ``failed`` after
:data:`momba.experiments.locks.LOCK_WAIT_S` seconds, its slot going to the next.

Before any trial runs, every node is checked to see the driver's results root
(:func:`check_nodes`: a token file written by the driver, read back on each node);
a driver that started its own Ray leaves none of its processes behind when it
ends or is killed (:mod:`momba.experiments.reaper`).

This module is the driver; a trial's state and a task's body are
:mod:`momba.experiments.trials`, the locks :mod:`momba.experiments.locks`, the outcomes and
``sweep.json`` :mod:`momba.experiments.outcomes`, the Ray plumbing
:mod:`momba.experiments.cluster`.
"""

from __future__ import annotations

import collections
import contextlib
import os
import traceback
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from momba.deploy.extras import require
from momba.experiments import reaper
from momba.experiments.cluster import (
    check_nodes,
    connect,
    error_line,
    running_and_queued,
    trial_slots,
)
from momba.experiments.cpu_load import CpuLog
from momba.experiments.locks import lock_path, root_lock
from momba.experiments.outcomes import STATUS_NAME, StatusFile, SweepResult, TrialOutcome
from momba.experiments.spec import Sweep, load_sweep
from momba.experiments.trials import (
    final_metrics,
    run_task,
    task_id,
    trial_state,
    write_root_token,
)
from momba.provenance import compile_cache_dir

# momba.training (and so JAX) is imported only in the trials (run_task): the driver and
# ``momba sweep --dry-run`` stay light. The names below moved out and stay importable here.
__all__ = [
    "STATUS_NAME",
    "SweepResult",
    "TrialOutcome",
    "check_nodes",
    "execute",
    "run_sweep",
    "running_and_queued",
    "trial_slots",
]


def execute(
    sweep: Sweep,
    *,
    address: str | None = None,
    max_concurrent: int | None = None,
    progress: bool = True,
    compile_cache: bool = True,
) -> SweepResult:
    """Run the trials of an expanded sweep that are not finished yet (see :func:`run_sweep`).

    Raises:
        ValueError: one line naming ``pip install -e ".[sweep]"`` when Ray is not installed
            (the ``sweep`` extra), before any folder is made.
    """
    require("ray", "sweep", "momba sweep")
    if max_concurrent is not None and max_concurrent < 1:
        raise ValueError(f"max_concurrent={max_concurrent} is invalid; allowed: an integer >= 1")
    root = sweep.root.resolve()
    root.mkdir(parents=True, exist_ok=True)
    outcomes = [TrialOutcome(t) for t in sweep.trials]
    with root_lock(root):
        status = StatusFile(sweep, outcomes)
        pending = _read_states(outcomes)
        status.write()
        if not pending:
            return SweepResult(sweep, outcomes)
        # A task with anything left to do runs whole: its finished seeds are skipped there
        # but stay in the vmapped batch, so that its started ones resume bit-identically.
        by_id = {o.trial.id: o for o in outcomes}
        tasks = collections.deque(
            tuple(by_id[t.id] for t in task)
            for task in sweep.tasks
            if any(t.id in pending for t in task)
        )

        import ray

        started = connect(address)
        watcher = reaper.start() if started else None  # ends what a killed driver leaves
        token = write_root_token(root)
        try:
            check_nodes(str(root), token)
        except BaseException:
            if started:
                ray.shutdown()
                reaper.stop(watcher)
            raise
        driver = _Driver(sweep, outcomes, pending, status, root, token, started, compile_cache)
        try:
            with CpuLog(root, lambda: [os.getpid()]):  # docs/protocol.md §5: who else ran
                driver.run(tasks, max_concurrent, progress)
        finally:
            driver.close()
            if started:
                ray.shutdown()
                reaper.stop(watcher)
    return SweepResult(sweep, outcomes)


def _read_states(outcomes: list[TrialOutcome]) -> set[str]:
    """Mark the trials finished or diverged on disk; the ids of the others (to run)."""
    pending: set[str] = set()  # ids of the trials not finished on disk
    for o in outcomes:
        try:  # a damaged file fails that trial alone, named in its one-line error
            state = trial_state(o.trial)
            if state.state == "finished":
                o.status, o.action, o.final = (
                    "finished",
                    "skipped",
                    final_metrics(o.trial.folder),
                )
            elif state.state == "diverged":  # never run into the same divergence again
                o.status, o.error = "diverged", state.diverged
                o.final = final_metrics(o.trial.folder)
            else:
                pending.add(o.trial.id)
        except ValueError as e:
            o.status, o.error, o.traceback = "failed", str(e), traceback.format_exc()
    return pending


class _Driver:
    """Submits the tasks to Ray, at most ``max_concurrent`` at once, and records each result."""

    def __init__(
        self,
        sweep: Sweep,
        outcomes: list[TrialOutcome],
        pending: set[str],
        status: StatusFile,
        root: Path,
        token: str,
        started: bool,
        compile_cache: bool,
    ):
        import ray

        self.sweep, self.outcomes, self.pending, self.status = sweep, outcomes, pending, status
        self.root, self.token, self.started = root, token, started
        self.cache = str(compile_cache_dir()) if compile_cache else None  # never under ROOT
        self.remote = ray.remote(max_retries=sweep.retries, retry_exceptions=False)(run_task)
        self.inflight: dict[Any, tuple[TrialOutcome, ...]] = {}
        self.node_cpus = max(
            (n["Resources"].get("CPU", 0.0) for n in ray.nodes() if n.get("Alive")), default=None
        )
        self.bar: Any = None

    def run(
        self,
        tasks: collections.deque[tuple[TrialOutcome, ...]],
        max_concurrent: int | None,
        progress: bool,
    ) -> None:
        """Run every task to its result; on Ctrl-C cancel the running ones (then re-raise)."""
        import ray

        widest = self.sweep.task_resources(max(len(t) for t in tasks), self.node_cpus)
        slots = trial_slots(ray.cluster_resources(), widest)
        outcomes, inflight = self.outcomes, self.inflight
        self.bar = tqdm(
            total=len(outcomes),
            initial=len(outcomes) - len(self.pending),
            disable=not progress,
            unit="trial",
            desc=self.sweep.name,
            dynamic_ncols=True,
        )
        try:
            while tasks or inflight:
                while tasks and (max_concurrent is None or len(inflight) < max_concurrent):
                    self._submit(tasks.popleft())
                self.status.write()
                self._show(slots)
                ready, _ = ray.wait(list(inflight), num_returns=1)
                for ref in ready:
                    members = inflight.pop(ref)
                    self._record(ref, members)
                    self.bar.update(sum(o.trial.id in self.pending for o in members))
                    self._show(slots)
        except KeyboardInterrupt:
            for ref, members in inflight.items():
                with contextlib.suppress(Exception):
                    ray.cancel(ref)  # the trainer stops; its last checkpoint stays
                for o in members:
                    o.status = "pending"
            raise

    def _submit(self, members: tuple[TrialOutcome, ...]) -> None:
        trials = [o.trial for o in members]
        options = self.sweep.task_resources(len(trials), self.node_cpus)
        root = self.root
        ref = self.remote.options(name=f"momba-trial {task_id(trials)}", **options).remote(
            [t.config for t in trials],
            [str(t.folder.resolve()) for t in trials],
            self.cache,
            [str(lock_path(root, t.id)) for t in trials],
            exit_with_parent=self.started,
            root_token=(str(root), self.token),
        )
        self.inflight[ref] = members
        for o in members:
            o.status = "queued"

    def _show(self, slots: int | None) -> None:
        failed = sum(o.status == "failed" for o in self.outcomes)
        running, queued = running_and_queued(len(self.inflight), slots)
        self.bar.set_postfix(running=running, queued=queued, failed=failed)

    def _record(self, ref: Any, members: tuple[TrialOutcome, ...]) -> None:
        """Each member's outcome from its task's result (or the task's error)."""
        import ray

        try:
            infos = ray.get(ref)
        except ray.exceptions.RayError as e:
            error, tb = error_line(e, self.sweep.retries)
            infos = [{"error": error, "traceback": tb} for _ in members]
        for o, info in zip(members, infos, strict=True):
            o.seconds = round(info["seconds"], 3) if "seconds" in info else None
            if "error" in info:
                o.status, o.error = "failed", info["error"]
                o.traceback = info.get("traceback")
            elif "diverged" in info:
                o.status, o.error = "diverged", info["diverged"]
                o.final = info.get("final", {})
            else:
                o.status, o.action, o.final = "finished", info["action"], info["final"]

    def close(self) -> None:
        """Close the progress bar and write the status file a last time."""
        if self.bar is not None:
            self.bar.close()
        self.status.write()


def run_sweep(
    path: str | Path,
    root: str | Path | None = None,
    scale: str | None = None,
    address: str | None = None,
    max_concurrent: int | None = None,
    progress: bool = True,
    *,
    compile_cache: bool = True,
) -> SweepResult:
    """Run a sweep file's trials on Ray; finished trials are skipped, started ones resumed.

    Args:
        path: the sweep YAML file (schema: :mod:`momba.experiments.spec`, docs/sweeps.md).
        root: the results root (default ``runs/<name>``, ``runs/<name>-<scale>`` at a scale).
        scale: a scale of the file (e.g. ``"cpu"``), or ``None`` for the full sweep.
        address: a Ray cluster to join (``"auto"``, ``"HOST:6379"``); ``None`` starts a
            local Ray instance for the sweep and stops it at the end. When Ray is
            already initialised in this process, that session is used as it is.
        max_concurrent: at most this many trials in flight (default: as many as the
            cluster's resources allow, ``resources`` per trial).
        progress: a progress bar over trials (the trials themselves show none).
        compile_cache: share one JAX compilation cache in the user's cache folder
            (:func:`momba.provenance.compile_cache_dir`, never under ``ROOT``).

    Returns:
        A :class:`SweepResult`; ``ROOT/sweep.json`` holds the same per trial.

    Raises:
        ValueError: one line, for a bad sweep file or an unusable results root.
        KeyboardInterrupt: on Ctrl-C, after cancelling the running trials (their
            checkpoints stay, so the next run resumes them).
    """
    sweep = load_sweep(path, scale=scale, root=root)
    return execute(
        sweep,
        address=address,
        max_concurrent=max_concurrent,
        progress=progress,
        compile_cache=compile_cache,
    )
