"""The benchmark protocol's fixed numbers and inputs: curve variants, throughput, plan, CPUs, load.

docs/protocol.md §4–§6 fix the numbers below; :mod:`momba.report.benchmark` computes with them.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from momba.experiments.cpu_load import BESIDE_SHARE, LOG_NAME, read_log
from momba.experiments.spec import load_sweep
from momba.report.collect import Collection, Run

#: The pace-setter of the equal-time table: T is its training time for N steps.
DEFAULT_PACE = "momba-cpu"


#: docs/protocol.md §5: T = N * c_pace for these N (environment steps).
EQUAL_TIME_STEPS = (10_000, 20_000)


#: docs/protocol.md §6: the lower end of a probability of improvement's CI must be above this.
POI_THRESHOLD = 0.5


#: docs/protocol.md §6: a claim survives at most this many tasks against it ("5 of 7").
MAX_TASKS_AGAINST = 2


#: Format tag of a throughput file (``bench/throughput.py --out``): a list of runs.
THROUGHPUT_FORMAT = "momba-throughput/2"


#: The naming convention of a curve variant: ``LABEL-<N>k``, runs of ``LABEL`` to N·1000 steps.
_CURVE_NAME = re.compile(r"^(?P<of>.+)-(?P<k>\d+)k$")


def parse_curve_of(values: Sequence[str]) -> dict[str, str]:
    """``["capql-mb=capql-mb-60k", ...]`` (``--curve-of``) as ``{"capql-mb": "capql-mb-60k"}``.

    Raises:
        ValueError: one line, for a value without exactly one ``=`` or with an empty side.
    """
    out = {}
    for value in values:
        of, sep, curve = value.partition("=")
        if not sep or not of or not curve or "=" in curve:
            raise ValueError(
                f"--curve-of {value!r} is invalid; allowed: LABEL=CURVE_LABEL, e.g. "
                "capql-mb=capql-mb-60k"
            )
        out[of] = curve
    return out


def curve_map(collection: Collection, curve_of: Mapping[str, str] | None = None) -> dict[str, str]:
    """``{label: curve label}``: the variants whose runs are another variant's longer curve.

    ``curve_of`` (``--curve-of``) gives them by hand; without it the naming convention
    applies: a label ``X-<N>k`` whose runs all have the budget ``N * 1000`` steps, ``X`` being
    another label found, is ``X``'s curve (``capql-mb-60k`` is ``capql-mb``'s).

    Raises:
        ValueError: one line, when a given label or curve labels no run under the root.
    """
    labels = set(collection.labels)
    if curve_of:
        for of, curve in curve_of.items():
            for name in (of, curve):
                if name not in labels:
                    raise ValueError(
                        f"--curve-of {of}={curve}: {name!r} labels no run under "
                        f"{collection.root}; allowed: {', '.join(sorted(labels))}"
                    )
        return dict(curve_of)
    out = {}
    for label in sorted(labels):
        match = _CURVE_NAME.match(label)
        if match is None or match["of"] not in labels:
            continue
        budgets = {r.budget for r in collection.runs if r.label == label}
        if budgets == {int(match["k"]) * 1000}:
            out[match["of"]] = label
    return out


@dataclasses.dataclass(frozen=True)
class ThroughputRun:
    """One run of ``bench/throughput.py``: seconds per 1,000 training steps per cell.

    Attributes:
        machine: the line of :func:`momba.provenance.describe_machine` it was measured with.
        cpu: :func:`momba.provenance.cpu_info` of that machine.
        other_share: the share of the cores other processes used during the run (``None``:
            not recorded, a run made before the script measured it).
        seconds_per_1000: ``{env_id: {method: s}}``, training seconds per 1,000 steps after
            learning starts and compilation, evaluation excluded.
    """

    machine: str
    cpu: dict[str, Any]
    other_share: float | None
    seconds_per_1000: dict[str, dict[str, float]]

    @property
    def quiet(self) -> bool:
        """Whether no other work was recorded above :data:`BESIDE_SHARE` during the run."""
        return self.other_share is None or self.other_share <= BESIDE_SHARE


@dataclasses.dataclass(frozen=True)
class Throughput:
    """The runs of a throughput file; a cell's seconds per step are the median over them.

    Two quiet runs on the same kind of 2-core machine, sessions apart, measured the same
    cell up to 39% apart, the torch baseline more than JAX: one run is no measurement of a
    method's speed. docs/protocol.md §5 (v1.1) therefore takes the median over every quiet
    run (:attr:`ThroughputRun.quiet`); runs beside other work are kept in the file and left
    out here.

    Attributes:
        path: the JSON file.
        runs: the quiet runs, in the file's order.
        left_out: how many runs were left out as beside other work.
    """

    path: Path
    runs: tuple[ThroughputRun, ...]
    left_out: int = 0

    @property
    def cpus(self) -> tuple[str, ...]:
        """The runs' CPUs as :func:`cpu_text`, each once, in order (flags trials elsewhere)."""
        return tuple(dict.fromkeys(cpu_text(r.cpu) for r in self.runs))

    @property
    def tasks(self) -> set[str]:
        """The tasks some run measured."""
        return {env for r in self.runs for env in r.seconds_per_1000}

    @property
    def machine(self) -> str:
        """One line: the runs, their CPU, and other processes' share in each."""
        shares = ", ".join(
            "not recorded" if r.other_share is None else f"{r.other_share:.0%}" for r in self.runs
        )
        left = f"; {self.left_out} run(s) beside other work left out" if self.left_out else ""
        return (
            f"{len(self.runs)} run(s), c the median over them, on {' / '.join(self.cpus)}; "
            f"other processes' share of the CPU in each: {shares}{left}; the last: "
            f"{self.runs[-1].machine}"
        )

    def per_run(self, env_id: str, method: str) -> list[float | None]:
        """Seconds per step of ``method`` on ``env_id`` in each run (``None``: not measured)."""
        out: list[float | None] = []
        for run in self.runs:
            value = run.seconds_per_1000.get(env_id, {}).get(method)
            out.append(None if value is None else value / 1000.0)
        return out

    def per_step(self, env_id: str, method: str) -> float | None:
        """Median seconds per step over the runs, ``None`` where no run measured it."""
        values = [v for v in self.per_run(env_id, method) if v is not None]
        return float(np.median(values)) if values else None


def _throughput_error(path: Path, what: str) -> ValueError:
    return ValueError(
        f"--throughput {path} {what}; allowed: the JSON bench/throughput.py --out writes "
        f"({THROUGHPUT_FORMAT!r}, a list of runs)"
    )


def _throughput_run(path: Path, i: int, record: Any) -> ThroughputRun:
    if not isinstance(record, dict) or not isinstance(record.get("seconds_per_1000_steps"), dict):
        raise _throughput_error(path, f"run {i} has no 'seconds_per_1000_steps' object")
    clean: dict[str, dict[str, float]] = {}
    for env, by_method in record["seconds_per_1000_steps"].items():
        for method, value in (by_method or {}).items():
            ok = isinstance(value, int | float) and math.isfinite(value) and value > 0
            if not ok:
                raise ValueError(
                    f"--throughput {path}: run {i}, {env} / {method} is {value!r}; allowed: "
                    "seconds per 1000 steps, a finite number > 0"
                )
            clean.setdefault(env, {})[method] = float(value)
    share = record.get("other_cpu_share")
    if share is not None and not (isinstance(share, int | float) and 0 <= share <= 1):
        raise _throughput_error(path, f"run {i} has other_cpu_share {share!r}, not in [0, 1]")
    return ThroughputRun(
        str(record.get("machine", "?")), dict(record.get("cpu") or {}), share, clean
    )


def read_throughput_runs(path: str | Path) -> list[dict[str, Any]]:
    """The run records of a throughput file, unchecked (``[]`` where there is no file).

    Raises:
        ValueError: one line, when the file is not JSON or of another format.
    """
    path = Path(path)
    if not path.exists():
        return []
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise _throughput_error(path, f"cannot be read ({type(e).__name__})") from None
    if not isinstance(record, dict) or record.get("format") != THROUGHPUT_FORMAT:
        found = record.get("format") if isinstance(record, dict) else type(record).__name__
        raise _throughput_error(path, f"has format {found!r}")
    runs = record.get("runs")
    if not isinstance(runs, list) or not runs:
        raise _throughput_error(path, "has no runs")
    return runs


def read_throughput(path: str | Path) -> Throughput:
    """Read and check a throughput file; its quiet runs (:class:`Throughput`).

    Raises:
        ValueError: one line, when the file is missing, not JSON, of another format, without
            runs or without a quiet one, or holds a time that is not a finite number > 0.
    """
    path = Path(path)
    if not path.is_file():
        raise _throughput_error(path, "is not a file")
    runs = [_throughput_run(path, i, r) for i, r in enumerate(read_throughput_runs(path), 1)]
    quiet = tuple(r for r in runs if r.quiet)
    if not quiet:
        raise _throughput_error(
            path, f"has no quiet run (other processes above {BESIDE_SHARE:.0%} in every one)"
        )
    return Throughput(path, quiet, len(runs) - len(quiet))


#: ``{label: (tasks, seeds)}`` a sweep file plans (:func:`read_plan`).
Plan = dict[str, tuple[tuple[str, ...], tuple[int, ...]]]


def read_plan(path: str | Path, scale: str | None = None) -> Plan:
    """The tasks and seeds a sweep file plans for each label (``--plan``, ``--scale``).

    Read with :func:`momba.experiments.spec.load_sweep` at ``scale`` (default: its full
    scale). Give the scale the results were made at where it changes which cells run:
    sweeps/ablations.yaml's ``cpu`` scale plans 2 tasks x 3 seeds of its 7 x 10;
    sweeps/benchmark.yaml's scales change steps only.

    Raises:
        ValueError: one line, for a file that is not a valid sweep file or a scale it lacks.
    """
    sweep = load_sweep(path, scale)
    cells: dict[str, tuple[set[str], set[int]]] = {}
    for trial in sweep.trials:
        tasks, seeds = cells.setdefault(trial.config.label, (set(), set()))
        tasks.add(trial.config.env_id)
        seeds.add(trial.config.seed)
    return {label: (tuple(sorted(t)), tuple(sorted(s))) for label, (t, s) in cells.items()}


#: The throughput file the report reads from a results root when ``--throughput`` is not given.
THROUGHPUT_NAME = "throughput.json"


def default_throughput(root: str | Path) -> Throughput | None:
    """``ROOT/throughput.json`` read (:func:`read_throughput`), or ``None`` where there is none.

    docs/protocol.md §5 commits the file as ``results/benchmark/throughput.json``, so the
    protocol's command reads it without ``--throughput``.
    """
    path = Path(root) / THROUGHPUT_NAME
    return read_throughput(path) if path.is_file() else None


def cpu_text(cpu: Mapping[str, Any]) -> str:
    """A CPU as tables show it: ``"AMD EPYC, 2 cores, AVX-512"`` (the widest of AVX-512, AVX2)."""
    features = cpu.get("features") or []
    simd = "AVX-512" if "avx512f" in features else "AVX2" if "avx2" in features else "?"
    return f"{cpu.get('model', '?')}, {cpu.get('cores', '?')} cores, {simd}"


def run_cpu(run: Run) -> str:
    """Where ``run`` was made (its ``config.json``'s provenance), as :func:`cpu_text`."""
    try:
        record = json.loads((run.path / "config.json").read_text())
    except (OSError, ValueError):
        return "?"
    return cpu_text((record.get("provenance") or {}).get("cpu") or {})


def task_cpus(collection: Collection, env: str, labels: set[str]) -> tuple[str, ...]:
    """The CPUs (:func:`run_cpu`) of the runs of ``labels`` on ``env``, sorted."""
    return tuple(
        sorted(
            {
                run_cpu(r)
                for (e, lab), g in collection.groups.items()
                if e == env and lab in labels
                for r in g.runs
            }
        )
    )


@dataclasses.dataclass(frozen=True)
class TaskLoad:
    """What the sweep's load log (:mod:`momba.experiments.cpu_load`) says of a task's runs.

    Attributes:
        runs: the runs of the labels read on the task.
        recorded: how many of them the log has samples of.
        beside: ``(run folder relative to the root, other processes' mean share of the
            cores)`` of each recorded run that ran beside other work
            (:attr:`momba.experiments.cpu_load.TrialLoad.beside_other_work`), sorted.
    """

    runs: int
    recorded: int
    beside: tuple[tuple[str, float], ...]


def task_loads(
    collection: Collection, tasks: Sequence[str], labels: set[str]
) -> dict[str, TaskLoad]:
    """The :class:`TaskLoad` of each task's runs of ``labels``, from ``ROOT/cpu_load.csv``.

    The log is :func:`momba.experiments.cpu_load.read_log`'s; without it no run is recorded.
    """
    path = collection.root / LOG_NAME
    logged = read_log(path) if path.is_file() else {}
    out = {}
    for env in tasks:
        keys = [
            r.path.relative_to(collection.root).as_posix()
            for (e, lab), g in collection.groups.items()
            if e == env and lab in labels
            for r in g.runs
        ]
        found = {k: logged[k] for k in keys if k in logged}
        beside = [(k, round(v.other_share, 3)) for k, v in found.items() if v.beside_other_work]
        out[env] = TaskLoad(len(keys), len(found), tuple(sorted(beside)))
    return out
