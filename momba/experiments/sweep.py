"""Running a sweep on Ray: one task per trial, resumable, with a status file.

:func:`run_sweep` expands a sweep file (:mod:`momba.experiments.spec`) and runs
every trial that is not finished yet as a Ray task, on a local Ray instance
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
file changed since) fails that trial with a one-line error and is left as it is.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import datetime
import json
import logging
import os
import shutil
import socket
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

from momba.config import Config, from_dict
from momba.experiments.spec import Sweep, Trial, load_sweep

# momba.training (and so JAX) is imported inside the functions that need it: the
# driver and ``momba sweep --dry-run`` stay light, only the trials load JAX.

#: Name of the status file in the results root.
STATUS_NAME = "sweep.json"
#: Name of the lock file that keeps two drivers off one results root.
LOCK_NAME = ".sweep.lock"
#: Folder of the JAX compilation cache in the results root (one subfolder per host).
CACHE_NAME = ".jax_cache"

DiskState = Literal["new", "started", "finished"]


@dataclasses.dataclass(frozen=True)
class TrialState:
    """What a trial's folder holds.

    Attributes:
        state: ``new`` (no run yet), ``started`` (a run that has not reached its
            steps) or ``finished``.
        step: the step of the latest checkpoint (0 for a new run or none yet).
    """

    state: DiskState
    step: int = 0


@dataclasses.dataclass
class TrialOutcome:
    """The result of one trial in this invocation.

    Attributes:
        trial: the trial.
        status: ``finished``, ``failed``, ``pending`` (not run: the sweep was
            interrupted) or ``queued`` (submitted, no result yet).
        action: how it got finished: ``skipped`` (already finished on disk),
            ``trained`` (a new folder, from step 0), ``resumed`` (a started folder,
            from its checkpoint, or from step 0 if it had none yet) or ``restarted``
            (a baseline, which keeps no checkpoint, run again); ``None`` before it
            finishes.
        error: the one-line error of a failed trial.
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


def _flat(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out |= _flat(value, f"{prefix}{key}.")
        else:
            out[prefix + key] = value
    return out


def _unstarted_leftovers(path: Path) -> list[Path]:
    """Files of a folder without ``config.json`` other than temporaries and empty folders."""
    if not path.is_dir():
        return []
    return [
        p
        for p in path.rglob("*")
        if not (p.is_dir() or p.name.endswith(".tmp") or p.name == "config.json")
    ]


def trial_state(trial: Trial) -> TrialState:
    """Look at a trial's folder: is its run new, started or finished?

    A run is finished when its checkpoint's meta says ``finished`` at the
    config's step count (:class:`momba.training.loop.Trainer` writes that
    checkpoint last). Baselines keep no checkpoint: theirs is finished when
    ``metrics.csv`` reaches the step count.

    Raises:
        ValueError: one line, when the folder holds a run of another config (the
            sweep file changed), foreign files, or an unreadable checkpoint.
    """
    from momba.training.checkpoint import read_checkpoint_meta
    from momba.training.run_folder import RunFolder

    folder = RunFolder(trial.folder)
    if not folder.config_path.is_file():
        leftovers = _unstarted_leftovers(folder.path)
        if leftovers:
            raise ValueError(
                f"{folder.path} holds {leftovers[0].name} but no config.json; allowed: a momba "
                "run folder or an absent/empty folder (move it away to run this trial)"
            )
        return TrialState("new")
    stored = folder.read_config()
    try:
        same = from_dict(stored) == trial.config
    except ValueError:
        same = False
    if not same:
        mine, theirs = _flat(trial.config.to_dict()), _flat(stored)
        keys = sorted(k for k in mine.keys() | theirs.keys() if mine.get(k) != theirs.get(k))
        diff = ", ".join(f"{k}: {theirs.get(k)!r} there, {mine.get(k)!r} here" for k in keys[:3])
        more = f" and {len(keys) - 3} more" if len(keys) > 3 else ""
        raise ValueError(
            f"{folder.path} holds a run of another config ({diff}{more}); the sweep file "
            "changed since it ran: restore it, or use another --root"
        )
    if folder.checkpoint_path.is_file():
        meta = read_checkpoint_meta(folder.checkpoint_path)
        step = int(meta.get("step", 0))
        if meta.get("finished") and step >= trial.config.steps:
            return TrialState("finished", step)
        return TrialState("started", step)
    if trial.config.algo != "momba":
        rows = folder.read_metrics()
        if rows and rows[-1]["step"] >= trial.config.steps:
            return TrialState("finished", int(rows[-1]["step"]))
    return TrialState("started", 0)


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


def run_trial(config: Config, folder: str | Path, cache_dir: str | None = None) -> dict[str, Any]:
    """Bring one trial's folder to a finished run: skip, resume or train.

    This is the body of each Ray task; it can also be called directly. It is
    safe to call again after any interruption (a re-run of a task whose worker
    died enters here again and resumes from the checkpoint).

    Args:
        config: the trial's config.
        folder: its run folder.
        cache_dir: JAX compilation cache folder (see :func:`_use_compile_cache`), or ``None``.

    Returns:
        ``{"action": "skipped" | "trained" | "resumed" | "restarted", "seconds": ...,
        "final": {...}}``.

    Raises:
        ValueError: one line, when the folder cannot be used (see :func:`trial_state`)
            or the run fails on bad input.
    """
    t0 = time.perf_counter()
    folder = Path(folder)
    trial = Trial(config, folder, folder.name)
    state = trial_state(trial).state
    if state == "finished":
        action = "skipped"
    else:
        _use_compile_cache(cache_dir)
        if config.algo != "momba":
            action = _run_baseline(config, folder, state)
        elif state == "started":
            from momba.training.loop import resume

            resume(folder, progress=False)
            action = "resumed"
        else:
            from momba.training.loop import train

            if folder.exists():  # only temporaries or empty folders (trial_state checked)
                shutil.rmtree(folder)
            folder.parent.mkdir(parents=True, exist_ok=True)
            train(config, folder, progress=False)
            action = "trained"
    return {"action": action, "seconds": time.perf_counter() - t0, "final": _final(folder)}


def _run_baseline(config: Config, folder: Path, state: DiskState) -> str:
    """Train a morl-baselines method (``momba[baselines]``); it keeps no checkpoint.

    An interrupted baseline run cannot be resumed, so it starts again from step 0
    in an emptied folder (its config was checked to be this trial's).
    """
    try:
        from momba.baselines import train_baseline
    except ImportError:
        raise ValueError(
            f"algo={config.algo!r} needs momba.baselines, which this install lacks"
        ) from None
    if folder.exists():
        shutil.rmtree(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    train_baseline(config, folder, progress=False)
    return "trained" if state == "new" else "restarted"


# ---------------------------------------------------------------------------
# The driver
# ---------------------------------------------------------------------------


class _StatusFile:
    """``ROOT/sweep.json``: the expanded trial list with each trial's status."""

    def __init__(self, sweep: Sweep, outcomes: list[TrialOutcome]):
        self.sweep, self.outcomes = sweep, outcomes
        self.path = sweep.root / STATUS_NAME

    def write(self) -> None:
        from momba.training.files import atomic_write

        counts = collections.Counter(o.status for o in self.outcomes)
        record = {
            "sweep": self.sweep.name,
            "file": str(self.sweep.path.resolve()),
            "scale": self.sweep.scale,
            "root": str(self.sweep.root.resolve()),
            "updated": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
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
        todo: collections.deque[TrialOutcome] = collections.deque()
        for o in outcomes:
            try:
                state = trial_state(o.trial)
            except ValueError:  # the trial's task raises (and reports) the same error
                state = None
            if state is not None and state.state == "finished":
                o.status, o.action, o.final = "finished", "skipped", _final(o.trial.folder)
            else:
                todo.append(o)
        status.write()
        if not todo:
            return SweepResult(sweep, outcomes)

        import ray

        started = _connect(address)
        cache = str(root / CACHE_NAME) if compile_cache else None
        task = ray.remote(
            num_cpus=sweep.resources["num_cpus"],
            num_gpus=sweep.resources["num_gpus"],
            max_retries=sweep.retries,
            retry_exceptions=False,
        )(run_trial)
        inflight: dict[Any, TrialOutcome] = {}
        slots = trial_slots(ray.cluster_resources(), sweep.resources)
        bar = tqdm(
            total=len(outcomes),
            initial=len(outcomes) - len(todo),
            disable=not progress,
            unit="trial",
            desc=sweep.name,
            dynamic_ncols=True,
        )
        try:
            while todo or inflight:
                while todo and (max_concurrent is None or len(inflight) < max_concurrent):
                    o = todo.popleft()
                    name = f"momba-trial {o.trial.id}"
                    folder = str(o.trial.folder.resolve())
                    ref = task.options(name=name).remote(o.trial.config, folder, cache)
                    inflight[ref] = o
                    o.status = "queued"
                status.write()
                failed = sum(o.status == "failed" for o in outcomes)
                running, queued = running_and_queued(len(inflight), slots)
                bar.set_postfix(running=running, queued=queued, failed=failed)
                ready, _ = ray.wait(list(inflight), num_returns=1)
                for ref in ready:
                    o = inflight.pop(ref)
                    try:
                        info = ray.get(ref)
                    except ray.exceptions.RayError as e:
                        o.status = "failed"
                        o.error, o.traceback = _error_line(e, sweep.retries)
                    else:
                        o.status, o.action = "finished", info["action"]
                        o.seconds, o.final = round(info["seconds"], 3), info["final"]
                    bar.update(1)
                    running, queued = running_and_queued(len(inflight), slots)
                    failed = sum(o.status == "failed" for o in outcomes)
                    bar.set_postfix(running=running, queued=queued, failed=failed)
        except KeyboardInterrupt:
            for ref, o in inflight.items():
                with contextlib.suppress(Exception):
                    ray.cancel(ref)  # the trainer stops; its last checkpoint stays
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
