"""Training seconds per 1,000 steps of each method on each task, the methods interleaved.

docs/protocol.md §5: the per-second comparison of the benchmark comes from this script, not
from the sweep's ``train_s`` (made beside whatever else the machine ran). For each task the
methods are built once (``momba-cpu`` and ``momba-fast`` as momba's ``Trainer``, ``capql-mb``
as morl-baselines' CAPQL with the constructor defaults ``momba.baselines.capql_mb`` trains it
with), trained past their ``learning_starts`` and their compilation (untimed), and then timed
in segments of ``--steps`` training steps, round-robin: round 1 of every method, round 2 of
every method, ... (``--rounds``), so a change of the machine's load falls on all of them alike.
No segment evaluates anything. A method's figure is the median over rounds of its segment's
seconds, per 1,000 steps. Torch (capql-mb) and JAX (momba) run in the same process, one
segment at a time.

    python bench/throughput.py [--tasks ENV,...] [--methods capql-mb,momba-cpu,momba-fast]
                               [--steps 120] [--rounds 3] [--out FILE.json] [--quick]

The CPU model, flags and load average are printed at the start and the end and written into
the JSON, with the share of the machine's CPU that *other* processes used while it ran
(``other_cpu_share``, from ``/proc/stat`` less this process's own CPU time): the load
average lags by minutes, so it reads high just after other work stopped, while the share
says whether anything else ran during the measurement. ``--out FILE.json`` adds the run to
the file's list of runs (``momba-throughput/2``; a new file has one): a run is one sample of
a machine whose speed drifts between sessions, and ``momba report ROOT --throughput
FILE.json`` (:func:`momba.report.protocol.read_throughput`) takes each cell's median over
the quiet runs. At the defaults (7 tasks x 3 methods) a run took 201-225 s on the 2-core AMD
EPYC of results/benchmark; ``--quick`` times one short segment of one task.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from momba.experiments.cpu_load import machine_busy_seconds
from momba.provenance import cpu_info, describe_machine, library_versions
from momba.report.protocol import THROUGHPUT_FORMAT, read_throughput_runs
from momba.training.files import atomic_write

#: The benchmark's seven tasks (sweeps/benchmark.yaml).
TASKS = (
    "momba/Walker2d-v4",
    "momba/Hopper-v4",
    "momba/HalfCheetah-v4",
    "momba/Ant-v4",
    "momba/Swimmer-v4",
    "momba/Humanoid-v4",
    "momba/Hopper-v3",
)
#: The methods timed: momba presets, or ``capql-mb`` (morl-baselines' CAPQL).
METHODS = ("capql-mb", "momba-cpu", "momba-fast")
#: Steps of a run of the benchmark at --scale cpu: its replay buffer's size (``min(buffer,
#: steps)``), so the timed agent samples from a buffer of the benchmark's size.
RUN_STEPS = 20_000
#: Untimed training steps after ``learning_starts``: the first updates compile.
WARMUP = 32


class MombaCell:
    """A momba preset on one task: a single-seed ``Trainer`` driven in segments."""

    def __init__(self, name: str, env_id: str, seed: int):
        from momba.config import preset
        from momba.training.loop import Trainer

        config = dataclasses.replace(
            preset(name),
            env_id=env_id,
            seed=seed,
            steps=RUN_STEPS,
            eval_every=RUN_STEPS,  # no evaluation before RUN_STEPS, which is never reached
            eval_at_start=False,
            checkpoint_every=RUN_STEPS,
        )
        self.trainer = Trainer(config, progress=False)  # in memory: no folder, no checkpoint
        self.step = 0
        self.learning_starts = config.learning_starts

    def train(self, steps: int) -> float:
        """Train ``steps`` more steps; the seconds it took (no evaluation runs)."""
        target = self.step + steps
        if target >= RUN_STEPS:
            raise ValueError(f"{target} steps is invalid; allowed: fewer than {RUN_STEPS}")
        # Trainer.run trains to config.steps: raise it one segment at a time; the evaluator
        # keeps the first config (evaluation due only at RUN_STEPS)
        self.trainer.config = dataclasses.replace(self.trainer.config, steps=target)
        start = time.perf_counter()
        self.trainer.run()
        seconds = time.perf_counter() - start
        self.step = target
        if self.trainer.seeds[0].rows:
            raise RuntimeError("an evaluation ran inside a timed segment")
        return seconds


class CapqlCell:
    """morl-baselines' CAPQL on one task, trained in segments without evaluation."""

    def __init__(self, env_id: str, seed: int):
        from morl_baselines.multi_policy.capql.capql import CAPQL

        from momba.baselines.capql_mb import DEFAULTS
        from momba.baselines.session import offline_session, seeded_env

        self._session = offline_session(None, seed)
        self._session.__enter__()
        self.env = seeded_env(env_id, seed)
        self.agent = CAPQL(self.env, **DEFAULTS, log=False, seed=seed, device="cpu")
        self.learning_starts = int(DEFAULTS["learning_starts"])
        self.step = 0

    def train(self, steps: int) -> float:
        """Train ``steps`` more steps as ``momba.baselines.capql_mb`` does (no eval env)."""
        start = time.perf_counter()
        self.agent.train(
            total_timesteps=steps,
            eval_env=None,
            ref_point=np.zeros(self.agent.reward_dim),
            reset_num_timesteps=False,
        )
        self.step += steps
        return time.perf_counter() - start

    def close(self) -> None:
        """Close the env and leave the offline session."""
        self.env.close()
        self._session.__exit__(None, None, None)


def make_cell(method: str, env_id: str, seed: int) -> MombaCell | CapqlCell:
    """The cell of ``method`` on ``env_id``, trained past learning starts and compilation."""
    cell = CapqlCell(env_id, seed) if method == "capql-mb" else MombaCell(method, env_id, seed)
    cell.train(cell.learning_starts + WARMUP)
    return cell


def cpu_sample() -> tuple[float, float, float] | None:
    """``(wall s, machine's busy CPU s, this process's CPU s)`` now; ``None`` without /proc.

    Busy is :func:`momba.experiments.cpu_load.machine_busy_seconds` (the sweep's load log reads
    the same counter); own is :func:`os.times`' user + system, children too.
    """
    busy = machine_busy_seconds()
    if busy is None:
        return None
    own = os.times()
    mine = own.user + own.system + own.children_user + own.children_system
    return time.monotonic(), busy, mine


def other_cpu_share(
    start: tuple[float, float, float] | None, end: tuple[float, float, float] | None, cores: int
) -> float | None:
    """The share of ``cores`` that other processes kept busy between two :func:`cpu_sample`.

    ``(Δbusy − Δown) / (Δwall · cores)``, clipped to [0, 1]: 0.0 is a quiet machine, 0.5 on 2
    cores is one core taken by something else the whole time.
    """
    if start is None or end is None or end[0] <= start[0]:
        return None
    other = (end[1] - start[1]) - (end[2] - start[2])
    return round(min(max(other / ((end[0] - start[0]) * cores), 0.0), 1.0), 3)


def _load() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def measure(
    tasks: list[str], methods: list[str], steps: int, rounds: int, seed: int = 0
) -> dict[str, Any]:
    """Time every (task, method); the record ``--out`` writes.

    Per task the cells are built (untimed), then ``rounds`` rounds each time one segment of
    ``steps`` steps of every method in turn.

    Returns:
        ``{"machine", "cpu", "libraries", "load_average": {"start", "end"},
        "other_cpu_share", "steps", "rounds", "seed",
        "seconds_per_1000_steps": {env: {method: median}},
        "segments_s": {env: {method: [s, ...]}}, "wall_s"}``.
    """
    start, load_start, sample = time.perf_counter(), _load(), cpu_sample()
    machine = describe_machine()
    print(machine, flush=True)
    per_1000: dict[str, dict[str, float]] = {}
    segments: dict[str, dict[str, list[float]]] = {}
    for env_id in tasks:
        cells = {m: make_cell(m, env_id, seed) for m in methods}
        times: dict[str, list[float]] = {m: [] for m in methods}
        for _ in range(rounds):
            for m, cell in cells.items():
                times[m].append(cell.train(steps))
        for cell in cells.values():
            if isinstance(cell, CapqlCell):
                cell.close()
        segments[env_id] = {m: [round(t, 4) for t in ts] for m, ts in times.items()}
        per_1000[env_id] = {m: 1000 * statistics.median(ts) / steps for m, ts in times.items()}
        line = ", ".join(f"{m} {per_1000[env_id][m]:.2f}" for m in methods)
        print(f"{env_id}: s per 1000 steps: {line}  (load {_load()})", flush=True)
    share = other_cpu_share(sample, cpu_sample(), os.cpu_count() or 1)
    if share is not None:
        machine += f"; other processes used {share:.0%} of the CPU during the run"
    record = {
        "machine": machine,
        "cpu": cpu_info(),
        "libraries": library_versions(),
        "load_average": {"start": load_start, "end": _load()},
        "other_cpu_share": share,
        "steps": steps,
        "rounds": rounds,
        "seed": seed,
        "seconds_per_1000_steps": per_1000,
        "segments_s": segments,
        "wall_s": round(time.perf_counter() - start, 1),
    }
    print(
        f"end: {describe_machine()}; {record['wall_s']} s in all; other processes' CPU share "
        f"{share}",
        flush=True,
    )
    return record


def _names(text: str, allowed: tuple[str, ...] | None, what: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if allowed is not None and n not in allowed]
    if not names or bad:
        raise SystemExit(f"--{what} {text!r} is invalid; allowed: {','.join(allowed or ())}")
    return names


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default=",".join(TASKS), help="comma-separated env ids")
    parser.add_argument("--methods", default=",".join(METHODS), help="comma-separated")
    parser.add_argument("--steps", type=int, default=120, help="timed steps per segment")
    parser.add_argument("--rounds", type=int, default=3, help="segments per (task, method)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="add the run to this JSON file's runs")
    parser.add_argument(
        "--quick", action="store_true", help="one round of 20 steps on the first task (tests)"
    )
    args = parser.parse_args(argv)
    from momba.config import presets

    tasks = _names(args.tasks, None, "tasks")
    methods = _names(args.methods, ("capql-mb", *presets()), "methods")
    steps, rounds = (20, 1) if args.quick else (args.steps, args.rounds)
    if args.quick:
        tasks = tasks[:1]
    if steps < 1 or rounds < 1 or steps * rounds + WARMUP + 1000 >= RUN_STEPS:
        raise SystemExit(
            f"--steps {steps} --rounds {rounds} is invalid; allowed: both >= 1 and "
            f"steps x rounds below {RUN_STEPS - WARMUP - 1000}"
        )
    try:  # before measuring: a file of another format fails at once
        earlier = read_throughput_runs(args.out) if args.out is not None else []
    except ValueError as e:
        raise SystemExit(str(e)) from None
    record = measure(tasks, methods, steps, rounds, args.seed)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        runs = [*earlier, record]
        text = json.dumps({"format": THROUGHPUT_FORMAT, "runs": runs}, indent=1) + "\n"
        atomic_write(args.out, text.encode())  # a crash mid-write leaves the earlier runs whole
        print(f"wrote {args.out} (run {len(runs)} of the file)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
