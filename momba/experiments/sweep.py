"""Running a sweep on Ray: one task per chunk of seeds, resumable, with a status file.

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
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import datetime
import json
import logging
import os
import socket
import threading
import time
import traceback
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

from momba.config import Config
from momba.experiments.spec import Sweep, Trial, load_sweep

# momba.training (and so JAX) is imported inside the functions that need it: the
# driver and ``momba sweep --dry-run`` stay light, only the trials load JAX.

#: Name of the status file in the results root.
STATUS_NAME = "sweep.json"
#: Name of the lock file that keeps two drivers off one results root.
LOCK_NAME = ".sweep.lock"
#: Folder of the JAX compilation cache in the results root (one subfolder per host).
CACHE_NAME = ".jax_cache"

DiskState = Literal["new", "started", "finished", "diverged"]


@dataclasses.dataclass(frozen=True)
class TrialState:
    """What a trial's folder holds.

    Attributes:
        state: ``new`` (no run yet), ``started`` (a run that has not reached its
            steps), ``finished`` or ``diverged`` (stopped on a NaN or ±inf; not run again).
        step: the step of the latest checkpoint (0 for a new run or none yet).
        diverged: the divergence's one-line report (``diverged`` only).
    """

    state: DiskState
    step: int = 0
    diverged: str | None = None


@dataclasses.dataclass
class TrialOutcome:
    """The result of one trial in this invocation.

    Attributes:
        trial: the trial.
        status: ``finished``, ``failed``, ``diverged`` (the run stopped on a NaN or ±inf;
            its folder keeps the last finite checkpoint and later sweep runs leave it as it
            is), ``pending`` (not run: the sweep was interrupted) or ``queued`` (submitted,
            no result yet).
        action: how it got finished: ``skipped`` (already finished on disk),
            ``trained`` (a new folder, from step 0), ``resumed`` (a started folder,
            from its checkpoint, or from step 0 if it had none yet) or ``restarted``
            (a baseline, which keeps no checkpoint, run again); ``None`` before it
            finishes.
        error: the one-line error of a failed trial (a diverged trial's report).
        traceback: the full traceback of a failed trial, where there is one.
        seconds: wall time of the trial's task.
        final: ``step``, ``hv``, ``eum`` and ``wall_s`` (the run's training and
            evaluation time, over all its sessions) of its last evaluation.
    """

    trial: Trial
    status: str = "pending"
    action: str | None = None
    error: str | None = None
    traceback: str | None = None
    seconds: float | None = None
    final: dict[str, float] = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The entry of this trial in ``sweep.json``."""
        t = self.trial
        return {
            "id": t.id,
            "label": t.config.label,
            "env_id": t.config.env_id,
            "seed": t.config.seed,
            "algo": t.config.algo,
            "steps": t.config.steps,
            "status": self.status,
            "action": self.action,
            "seconds": self.seconds,
            **self.final,
            "error": self.error,
            "traceback": self.traceback,
        }


@dataclasses.dataclass
class SweepResult:
    """What :func:`run_sweep` returns.

    Attributes:
        sweep: the expanded sweep.
        outcomes: one per trial, in the sweep's order.
    """

    sweep: Sweep
    outcomes: list[TrialOutcome]

    @property
    def failed(self) -> list[TrialOutcome]:
        """The trials that failed."""
        return [o for o in self.outcomes if o.status == "failed"]

    @property
    def ok(self) -> bool:
        """Whether every trial finished."""
        return all(o.status == "finished" for o in self.outcomes)

    def counts(self) -> dict[str, int]:
        """Number of trials per status and per action (``skipped``, ``trained``, ...)."""
        counter = collections.Counter(o.status for o in self.outcomes)
        counter.update(o.action for o in self.outcomes if o.action)
        return dict(counter)


# ---------------------------------------------------------------------------
# The state of a trial's folder
# ---------------------------------------------------------------------------


def trial_state(trial: Trial) -> TrialState:
    """Look at a trial's folder: is its run new, started or finished?

    The answer is the run folder's (:meth:`momba.training.run_folder.RunFolder.state`: a
    momba run is finished when its checkpoint says so at the config's step count, a
    baseline's, which keeps no checkpoint, when ``metrics.csv`` reaches it), once the folder
    is known to hold this trial's run (:func:`momba.training.run_folder.config_difference`).

    Raises:
        ValueError: one line, when the folder holds a run of another config (the
            sweep file changed), foreign or damaged files, or an unreadable checkpoint.
    """
    from momba.training.run_folder import RunFolder, config_difference

    folder = RunFolder(trial.folder)
    if folder.config_path.is_file():
        diff = config_difference(folder.read_config(), trial.config)
        if diff:
            shown = list(diff.items())[:3]
            text = ", ".join(f"{k}: {a!r} there, {b!r} here" for k, (a, b) in shown)
            more = f" and {len(diff) - 3} more" if len(diff) > 3 else ""
            raise ValueError(
                f"{folder.path} holds a run of another config ({text}{more}); the sweep file "
                "changed since it ran: restore it, or use another --root"
            )
    state = folder.state(trial.config.steps)
    return TrialState(state.state, state.step, state.diverged)


def _final(folder: Path) -> dict[str, float]:
    from momba.training.run_folder import RunFolder

    rows = RunFolder(folder).read_metrics()
    if not rows:
        return {}
    last = rows[-1]
    return {"step": int(last["step"]), **{k: last[k] for k in ("hv", "eum", "wall_s") if k in last}}


# ---------------------------------------------------------------------------
# The trial: what one Ray task does
# ---------------------------------------------------------------------------


def _use_compile_cache(cache_dir: str | None) -> None:
    """Point JAX's persistent compilation cache at ``cache_dir/<host>`` in this process.

    Trials of one variant compile the same programs; the cache turns the ~10-20 s of
    XLA compilation of each later trial into a read. A cache chosen by the user
    (``JAX_COMPILATION_CACHE_DIR``) is left alone.
    """
    if cache_dir is None or os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return
    import jax

    if jax.config.jax_compilation_cache_dir:
        return
    path = Path(cache_dir) / socket.gethostname()
    path.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def run_task(
    configs: list[Config],
    folders: list[str | Path],
    cache_dir: str | None = None,
    locks: list[str | Path] | None = None,
    *,
    exit_with_parent: bool = False,
) -> list[dict[str, Any]]:
    """Bring the folders of one task (seeds of one sweep cell) to finished runs, together.

    This is the body of each Ray task; it can also be called directly. It is safe to call
    again after any interruption (a re-run of a task whose worker died enters here again
    and resumes from the checkpoints). What it does per folder is the run folder's decision
    (:func:`momba.training.runs.ensure_runs`, :meth:`~momba.training.run_folder.RunFolder.plan`),
    once :func:`trial_state` found the folder usable:

    - all finished: ``skipped``;
    - any started, for an algorithm that resumes (momba): every folder that holds a run,
      finished ones included (they neither step nor save, but stay in the vmapped batch,
      so the others continue bit-identically), goes on from its own checkpoint:
      ``resumed`` (``skipped`` for the finished ones);
    - new folders: trained from step 0, together (``trained``);
    - a started run of an algorithm that keeps no checkpoint (a baseline, always a task of
      one): run again from step 0 in an emptied folder (``restarted``);
    - a run that diverged (its checkpoint records it): left as it is, out of the batch
      (``diverged``); a seed that diverges now is reported so too, and its chunk-mates,
      which the trainer runs to the end, as finished.

    A seed trained beside others differs from the same seed trained alone by float32
    rounding only (XLA sums a batched matmul in another order; tests/test_seeds.py
    measures 1 ulp per update). So a folder whose chunk-mates had finished before it was
    deleted (the only way a task mixes new and existing runs) is retrained without them,
    and matches the uninterrupted run to ~1e-6, not bit for bit.

    Only one process at a time works on a trial: with ``locks``, the task holds the writer
    lock of each of its trials' run folders (:func:`trial_lock`, taken in sorted order)
    from before it looks at the folders until it returns. The kernel drops a lock
    when its holder dies, so a task that runs while a worker of an earlier, killed session
    still writes the same folders waits until that worker is gone.

    Args:
        configs: the trials' configs (one config but for the seed).
        folders: their run folders, in the same order.
        cache_dir: JAX compilation cache folder (see :func:`_use_compile_cache`), or ``None``.
        locks: the trials' lock files (:func:`lock_path`), held from before the folders
            are read; with ``None`` the folders are still locked (waiting for a holder),
            from when the runs start.
        exit_with_parent: end this process at once when its parent process (a Ray
            worker's raylet) dies, so that a worker of a killed sweep does not go on
            writing (see :func:`_exit_with_parent`). Set by the sweep for its Ray tasks.

    Returns:
        One dict per folder: ``{"action": "skipped" | "trained" | "resumed" | "restarted",
        "seconds": ..., "final": {...}}``, ``{"diverged": line, "final": {...}, "seconds":
        ...}`` for a run that diverged, or ``{"error": line, "seconds": ...}`` for a folder
        that cannot be used (:func:`trial_state`'s one-line error, e.g. a damaged file named;
        the other folders of the task still run).

    Raises:
        ValueError: one line, when a run fails on bad input (every trial of the task fails).
    """
    from momba.training.hooks import DivergenceError
    from momba.training.runs import ensure_runs

    t0 = time.perf_counter()
    if exit_with_parent:
        _exit_with_parent()
    paths = [Path(f) for f in folders]
    trials = [Trial(c, f, f.name) for c, f in zip(configs, paths, strict=True)]
    out: list[dict[str, Any]] = [{} for _ in trials]
    with contextlib.ExitStack() as held:
        for lock in sorted(str(p) for p in locks or ()):
            held.enter_context(trial_lock(lock))
        states: dict[int, DiskState] = {}
        for i, trial in enumerate(trials):
            try:
                states[i] = trial_state(trial).state
            except ValueError as e:
                out[i] = {"error": str(e), "traceback": traceback.format_exc()}
        if any(state not in ("finished", "diverged") for state in states.values()):
            _use_compile_cache(cache_dir)
        usable = list(states)
        try:
            ensured = [
                run.action
                for run in ensure_runs(
                    [configs[i] for i in usable],
                    [paths[i] for i in usable],
                    rerun_diverged=False,
                    results=False,
                    wait=True,
                    progress=False,
                )
            ]
        except DivergenceError:  # a seed of the chunk diverged; its chunk-mates finished
            done = {"new": "trained", "started": "resumed", "finished": "skipped"}
            ensured = [done.get(states[i], "diverged") for i in usable]
        for i, action in zip(usable, ensured, strict=True):
            out[i] = _task_entry(trials[i], action)
    seconds = time.perf_counter() - t0
    return [{**entry, "seconds": seconds} for entry in out]


def _task_entry(trial: Trial, action: str) -> dict[str, Any]:
    """:func:`run_task`'s entry of a trial it ran (``action``), read back from its folder.

    A folder that is not finished after its run is reported ``diverged`` (its checkpoint
    records it) or as an error; a damaged file is an error naming it.
    """
    try:
        state = trial_state(trial)
        if state.state == "diverged":
            return {"diverged": state.diverged, "final": _final(trial.folder)}
        if state.state != "finished":
            return {"error": f"{trial.folder} is {state.state} after its run ({action})"}
        return {"action": action, "final": _final(trial.folder)}
    except ValueError as e:
        return {"error": str(e), "traceback": traceback.format_exc()}


def task_id(trials: list[Trial]) -> str:
    """A task's name: its trial's id, or ``<label>/<env slug>/seed_<a>,<b>,...`` for a chunk."""
    if len(trials) == 1:
        return trials[0].id
    head = trials[0].id.rsplit("/", 1)[0]
    return f"{head}/seed_" + ",".join(str(t.config.seed) for t in trials)


def lock_path(root: str | Path, trial_id: str) -> Path:
    """The lock file of trial ``trial_id`` under a results root: its run folder's ``.lock``.

    It is the run folder's writer lock (:meth:`momba.training.run_folder.RunFolder.lock`),
    the one every other writer (``momba train --resume``, ``momba evaluate``) takes too.
    """
    from momba.training.files import LOCK_NAME

    return Path(root) / trial_id / LOCK_NAME


@contextlib.contextmanager
def trial_lock(path: str | Path) -> Iterator[None]:
    """Hold the writer lock :func:`lock_path` names, waiting for it if held.

    The run folder's lock (:func:`momba.training.files.folder_lock` on ``path``'s folder),
    taken with ``wait=True``: a retried task waits for a dying worker of an earlier session.
    """
    from momba.training.files import folder_lock

    with folder_lock(Path(path).parent, wait=True):
        yield


def trial_locked(path: str | Path) -> bool:
    """Whether some process holds the lock :func:`lock_path` names now."""
    from momba.training.files import locked_by

    return locked_by(Path(path).parent) is not None


def _exit_with_parent(period: float = 0.1) -> None:
    """End this process (``os._exit``) within ``period`` seconds of its parent's death.

    A Ray worker's parent is its node's raylet. When a sweep's driver is killed, its local
    Ray goes with it, but workers may run on for seconds, writing their trial folders. A
    daemon thread polls the parent pid and ends the worker as soon as it changes. The
    run's files stay consistent (every write is atomic, checkpoints are committed last),
    and the next session resumes from the last checkpoint. Started once per process.
    """
    global _WATCHING_PARENT
    if _WATCHING_PARENT:
        return
    _WATCHING_PARENT = True
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(period)
        os._exit(1)

    threading.Thread(target=watch, name="momba-exit-with-parent", daemon=True).start()


_WATCHING_PARENT = False


# ---------------------------------------------------------------------------
# The driver
# ---------------------------------------------------------------------------


class _StatusFile:
    """``ROOT/sweep.json``: the expanded trial list with each trial's status."""

    def __init__(self, sweep: Sweep, outcomes: list[TrialOutcome]):
        self.sweep, self.outcomes = sweep, outcomes
        self.path = sweep.root / STATUS_NAME

    def write(self) -> None:
        from momba.provenance import provenance
        from momba.training.files import atomic_write

        counts = collections.Counter(o.status for o in self.outcomes)
        record = {
            "sweep": self.sweep.name,
            "file": str(self.sweep.path.resolve()),
            "scale": self.sweep.scale,
            "root": str(self.sweep.root.resolve()),
            "updated": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
            "provenance": provenance(),
            "counts": dict(sorted(counts.items())),
            "trials": [o.to_dict() for o in self.outcomes],
        }
        atomic_write(self.path, (json.dumps(record, indent=2) + "\n").encode())


@contextlib.contextmanager
def _root_lock(root: Path) -> Iterator[None]:
    """Hold an exclusive lock on the results root (released when the process ends)."""
    import fcntl

    with open(root / LOCK_NAME, "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise ValueError(
                f"another momba sweep is running on {root}; allowed: one driver per results root"
            ) from None
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _connect(address: str | None) -> bool:
    """Start a local Ray instance (``address=None``) or join a cluster; ``True`` if we did."""
    import ray

    if ray.is_initialized():
        return False
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no network calls
    kwargs: dict[str, Any] = {
        "include_dashboard": False,
        "log_to_driver": False,
        "logging_level": logging.WARNING,
    }
    try:
        with warnings.catch_warnings():
            # Ray starts its processes with fork+exec, which is safe with JAX's threads.
            warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called")
            if address is None:
                ray.init(object_store_memory=256 * 1024**2, **kwargs)
            else:
                ray.init(address=address, **kwargs)
    except ConnectionError as e:
        raise ValueError(f"cannot join the Ray cluster at {address!r} ({e})") from None
    return True


def trial_slots(cluster: dict[str, float], resources: dict[str, float]) -> int | None:
    """How many trials Ray can run at once: the cluster's CPUs (GPUs) over one trial's.

    Args:
        cluster: ``ray.cluster_resources()`` (``"CPU"``, ``"GPU"``, ...).
        resources: one trial's ``num_cpus`` and ``num_gpus``.

    Returns:
        The number of trials running at the same time, at least 1 (Ray queues the rest), or
        ``None`` when a trial asks for no CPU and no GPU (no limit).
    """
    limits = [
        int(cluster.get(name, 0.0) // need + 1e-9)
        for key, name in (("num_cpus", "CPU"), ("num_gpus", "GPU"))
        if (need := float(resources.get(key, 0.0))) > 0
    ]
    return max(1, min(limits)) if limits else None


def running_and_queued(submitted: int, slots: int | None) -> tuple[int, int]:
    """Of ``submitted`` unfinished trials, how many run and how many wait for a slot."""
    running = submitted if slots is None else min(submitted, slots)
    return running, submitted - running


def _error_line(error: BaseException, retries: int) -> tuple[str, str | None]:
    """The one-line message and the traceback (if any) of a failed trial's error."""
    import ray

    tb = None
    if isinstance(error, ray.exceptions.RayTaskError):
        tb = str(error)  # the remote traceback, as Ray formats it
        if isinstance(error.cause, BaseException):
            error = error.cause
    text = str(error).strip().splitlines()
    line = text[0] if text else ""
    if not isinstance(error, ValueError):  # user errors are ValueErrors: the message says it
        line = f"{type(error).__name__}: {line}" if line else type(error).__name__
    if isinstance(error, ray.exceptions.WorkerCrashedError | ray.exceptions.NodeDiedError):
        line += f" (given up after {retries} retries)"
    return line, tb


def execute(
    sweep: Sweep,
    *,
    address: str | None = None,
    max_concurrent: int | None = None,
    progress: bool = True,
    compile_cache: bool = True,
) -> SweepResult:
    """Run the trials of an expanded sweep that are not finished yet (see :func:`run_sweep`)."""
    from tqdm.auto import tqdm

    if max_concurrent is not None and max_concurrent < 1:
        raise ValueError(f"max_concurrent={max_concurrent} is invalid; allowed: an integer >= 1")
    root = sweep.root.resolve()
    root.mkdir(parents=True, exist_ok=True)
    outcomes = [TrialOutcome(t) for t in sweep.trials]
    with _root_lock(root):
        status = _StatusFile(sweep, outcomes)
        pending: set[str] = set()  # ids of the trials not finished on disk
        for o in outcomes:
            try:  # a damaged file fails that trial alone, named in its one-line error
                state = trial_state(o.trial)
                if state.state == "finished":
                    o.status, o.action, o.final = "finished", "skipped", _final(o.trial.folder)
                elif state.state == "diverged":  # never run into the same divergence again
                    o.status, o.error = "diverged", state.diverged
                    o.final = _final(o.trial.folder)
                else:
                    pending.add(o.trial.id)
            except ValueError as e:
                o.status, o.error, o.traceback = "failed", str(e), traceback.format_exc()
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

        started = _connect(address)
        cache = str(root / CACHE_NAME) if compile_cache else None
        remote = ray.remote(max_retries=sweep.retries, retry_exceptions=False)(run_task)
        inflight: dict[Any, tuple[TrialOutcome, ...]] = {}
        node_cpus = max(
            (n["Resources"].get("CPU", 0.0) for n in ray.nodes() if n.get("Alive")), default=None
        )
        widest = sweep.task_resources(max(len(t) for t in tasks), node_cpus)
        slots = trial_slots(ray.cluster_resources(), widest)
        bar = tqdm(
            total=len(outcomes),
            initial=len(outcomes) - len(pending),
            disable=not progress,
            unit="trial",
            desc=sweep.name,
            dynamic_ncols=True,
        )
        try:
            while tasks or inflight:
                while tasks and (max_concurrent is None or len(inflight) < max_concurrent):
                    members = tasks.popleft()
                    trials = [o.trial for o in members]
                    options = sweep.task_resources(len(trials), node_cpus)
                    ref = remote.options(name=f"momba-trial {task_id(trials)}", **options).remote(
                        [t.config for t in trials],
                        [str(t.folder.resolve()) for t in trials],
                        cache,
                        [str(lock_path(root, t.id)) for t in trials],
                        exit_with_parent=started,
                    )
                    inflight[ref] = members
                    for o in members:
                        o.status = "queued"
                status.write()
                failed = sum(o.status == "failed" for o in outcomes)
                running, queued = running_and_queued(len(inflight), slots)
                bar.set_postfix(running=running, queued=queued, failed=failed)
                ready, _ = ray.wait(list(inflight), num_returns=1)
                for ref in ready:
                    members = inflight.pop(ref)
                    try:
                        infos = ray.get(ref)
                    except ray.exceptions.RayError as e:
                        error, tb = _error_line(e, sweep.retries)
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
                    bar.update(sum(o.trial.id in pending for o in members))
                    running, queued = running_and_queued(len(inflight), slots)
                    failed = sum(o.status == "failed" for o in outcomes)
                    bar.set_postfix(running=running, queued=queued, failed=failed)
        except KeyboardInterrupt:
            for ref, members in inflight.items():
                with contextlib.suppress(Exception):
                    ray.cancel(ref)  # the trainer stops; its last checkpoint stays
                for o in members:
                    o.status = "pending"
            raise
        finally:
            bar.close()
            status.write()
            if started:
                ray.shutdown()
    return SweepResult(sweep, outcomes)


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
        compile_cache: share one JAX compilation cache per host under ``ROOT/.jax_cache``.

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
