"""The benchmark at equal training time (docs/protocol.md §5) and its claims digest (§6)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from momba.report import stats
from momba.report.collect import Collection, Group
from momba.report.protocol import EQUAL_TIME_STEPS, MAX_TASKS_AGAINST, POI_THRESHOLD

if TYPE_CHECKING:
    from momba.report.benchmark import Benchmark


@dataclasses.dataclass(frozen=True)
class EqualStep:
    """One method's HV at an equal training time ``T = n_steps * c_pace`` on one task.

    Attributes:
        env_id: the task.
        label: the method (a throughput file's name, a label of the results).
        source: the label its curve is read from (``capql-mb-60k`` for ``capql-mb``).
        n_steps: N, the pace-setter's steps that define T.
        seeds: the seeds compared (those every method of the task has).
        s_per_1000: the method's training seconds per 1,000 steps (throughput file).
        t_s: T (s).
        step: the step it reaches in T, ``T / c``.
        read_step: the evaluated step read (the last one at or before ``step``).
        capped: whether ``step`` is past its last evaluation (``read_step`` is that).
        hv: ``(num_seeds,)`` HV of each seed at ``read_step``.
        ratio: mean HV over the reference's at the same T, same seeds (NaN without it).
        sweep: the same reading with seconds per step from the sweep's ``train_s``:
            ``{"s_per_1000", "step", "read_step", "capped", "hv_mean", "ratio"}`` (NaN where
            the runs lack ``train_s``).
        run_reads: the step read with each throughput run's own c (pace-setter's and this
            method's), one per run that measured both: where they differ, the reading
            depends on which run timed the methods.
    """

    env_id: str
    label: str
    source: str
    n_steps: int
    seeds: tuple[int, ...]
    s_per_1000: float
    t_s: float
    step: float
    read_step: int
    capped: bool
    hv: np.ndarray
    ratio: float
    sweep: dict[str, float]
    run_reads: tuple[int, ...] = ()

    @property
    def robust(self) -> bool:
        """Whether every throughput run gives the same evaluated step to read."""
        return len(set(self.run_reads)) <= 1

    @property
    def hv_mean(self) -> float:
        """Mean HV over :attr:`seeds`."""
        return float(self.hv.mean())


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim of docs/protocol.md §6 read off the numbers.

    Attributes:
        number: 1 (at the reference step) or 2 (at equal training time).
        label: the variant the claim is about.
        verdict: ``holds``, ``fails``, ``not yet decidable`` (tasks missing) or ``not
            decidable`` (one seed per task: no interval).
        reason: the counts behind the verdict, one sentence.
    """

    number: int
    label: str
    verdict: str
    reason: str


def _sweep_s_per_step(group: Group, seeds: Sequence[int]) -> float:
    """Mean over ``seeds`` of ``train_s`` at the group's last step over that step (s per step)."""
    values = []
    for run in group.runs:
        if run.seed not in seeds:
            continue
        where = np.flatnonzero(run.steps == group.final_step)
        values.append(run.train_s[where[0]] / group.final_step if len(where) else math.nan)
    return float(np.mean(values)) if values else math.nan


def _read(group: Group, seeds: Sequence[int], step: float) -> tuple[int, bool, np.ndarray]:
    """``(step read, capped, hv per seed)``: each seed's last evaluation at or before ``step``."""
    rows = [i for i, r in enumerate(group.runs) if r.seed in seeds]
    hv = np.array([float(stats.at_or_before(group.steps, group.hv[i], step)) for i in rows])
    k = int(np.searchsorted(group.steps, step, side="right")) - 1
    read = int(group.steps[max(k, 0)])
    return read, bool(step > group.final_step), hv


def _sweep_reading(group: Group, seeds: Sequence[int], t_s: float, c: float) -> dict[str, float]:
    """:attr:`EqualStep.sweep`: the reading at ``t_s`` with the sweep's own ``c`` (s per step)."""
    sweep = {"s_per_1000": 1000 * c}
    if math.isfinite(c) and math.isfinite(t_s):
        step = t_s / c
        read, capped, hv = _read(group, seeds, step)
        sweep |= {"step": step, "read_step": read, "capped": capped, "hv_mean": float(hv.mean())}
    return sweep


def _pair_seeds(bench: Benchmark, env: str, sources: dict[str, Group]) -> tuple[int, ...]:
    """The seeds of the claim's pair (the reference and the pace-setter) on ``env``.

    A third method that lacks one of them is dropped from ``sources`` (with a note) and waits,
    rather than holding the pair's rows back. ``()`` (with a note) when the pair shares none.
    """
    pair = [bench.reference, bench.pace] if bench.pace in sources else list(sources)
    seeds = tuple(sorted(set.intersection(*(set(sources[lab].seeds) for lab in pair))))
    if not seeds:
        bench.notes.append(f"{env}: the equal-time curves share no seed; no equal-time row")
        return ()
    for label in [lab for lab in sources if lab not in pair]:
        lacking = sorted(set(seeds) - set(sources[label].seeds))
        if lacking:
            del sources[label]
            bench.notes.append(
                f"{env}: {label!r} lacks seed(s) {', '.join(map(str, lacking))} of the "
                f"seeds {bench.reference!r} and {bench.pace!r} share; no equal-time row "
                "of it until they are in"
            )
    return seeds


def _equal_step(
    bench: Benchmark,
    env: str,
    label: str,
    group: Group,
    seeds: tuple[int, ...],
    n_steps: int,
    c_pace: float,
    pace_sweep: float,
    c_sweep: float,
) -> EqualStep:
    """``label``'s reading at T = ``n_steps`` · ``c_pace`` seconds (ratio filled in later).

    ``pace_sweep`` and ``c_sweep``: the pace-setter's and ``label``'s s per step by the sweep's
    own ``train_s``, for the cross-check reading.
    """
    tp = bench.throughput
    assert tp is not None
    c = tp.per_step(env, label)
    assert c is not None
    t_s = n_steps * c_pace
    step = t_s / c
    read, capped, hv = _read(group, seeds, step)
    per_run = zip(tp.per_run(env, bench.pace), tp.per_run(env, label), strict=True)
    run_reads = tuple(
        _read(group, seeds, n_steps * cp / cm)[0]
        for cp, cm in per_run
        if cp is not None and cm is not None
    )
    sweep = _sweep_reading(group, seeds, n_steps * pace_sweep, c_sweep)
    return EqualStep(
        env,
        label,
        group.label,
        n_steps,
        seeds,
        1000 * c,
        t_s,
        step,
        read,
        capped,
        hv,
        math.nan,
        sweep,
        run_reads,
    )


def equal_time(bench: Benchmark, collection: Collection) -> None:
    """Fill :attr:`Benchmark.equal_time` and ``equal_counted`` from its throughput file."""
    tp = bench.throughput
    assert tp is not None
    methods = [bench.reference, *bench.compare]
    need = 0
    counted = []
    rows: list[EqualStep] = []
    for env in bench.all_tasks:
        c_pace = tp.per_step(env, bench.pace)
        if c_pace is None:
            if env in tp.tasks:
                bench.notes.append(
                    f"{env}: the throughput file has no {bench.pace!r} (the pace-setter); "
                    "no equal-time row"
                )
            continue
        sources = {}
        for label in methods:
            source = bench.curves.get(label, label)
            group = collection.groups.get((env, source))
            if tp.per_step(env, label) is None or group is None:
                continue
            sources[label] = group
        if bench.reference not in sources or len(sources) < 2:
            continue
        need = max(need, len(sources[bench.reference].runs))
        seeds = _pair_seeds(bench, env, sources)
        if not seeds:
            continue
        sweep_c = {label: _sweep_s_per_step(g, seeds) for label, g in sources.items()}
        pace_sweep = sweep_c.get(bench.pace, math.nan)
        for n_steps in EQUAL_TIME_STEPS:
            here = [
                _equal_step(
                    bench, env, label, group, seeds, n_steps, c_pace, pace_sweep, sweep_c[label]
                )
                for label, group in sources.items()
            ]
            ref = next(r for r in here if r.label == bench.reference)
            for r in here:
                ratio = r.hv_mean / ref.hv_mean if ref.hv_mean > 0 else math.nan
                s_ref, s_me = ref.sweep.get("hv_mean"), r.sweep.get("hv_mean")
                s_ratio = s_me / s_ref if s_ref and s_me is not None else math.nan
                rows.append(dataclasses.replace(r, ratio=ratio, sweep=r.sweep | {"ratio": s_ratio}))
        if bench.pace in sources:
            counted.append((env, len(seeds)))
    bench.equal_time = rows
    curve = bench.curves.get(bench.reference, bench.reference)
    need = bench.planned_seeds.get(curve, need)  # with --plan: every planned seed of the curve
    bench.equal_counted = tuple(env for env, n in counted if n >= need)


def sweep_flag(bench: Benchmark, env: str) -> str:
    """Why the sweep's ``train_s`` on ``env`` may not compare with the throughput file, or ``""``.

    Flagged when the task's trials ran on several CPUs, on another CPU than the one the
    throughput file was measured on, or beside other work by the sweep's load log
    (:attr:`Benchmark.loads`; trials the log has no samples of are not flagged, and the
    table's heading says how many it has).
    """
    flags = []
    cpus = bench.cpus.get(env, ())
    tp = bench.throughput
    if len(cpus) > 1:
        flags.append("trials on several CPUs: " + "; ".join(cpus))
    elif tp is not None and cpus and cpus[0] not in tp.cpus:
        flags.append(f"trials on {cpus[0]}, throughput on {' / '.join(tp.cpus)}")
    load = bench.loads.get(env)
    if load is not None and load.beside:
        top = max(share for _, share in load.beside)
        flags.append(
            f"{len(load.beside)} of {load.recorded} logged trials beside other work (other "
            f"processes' mean share of the CPU up to {top:.0%})"
        )
    return "; ".join(flags)


def claims(bench: Benchmark) -> list[Claim]:
    """docs/protocol.md §6 read off the numbers: one claim 1 per compared variant, claim 2.

    Claim 1 (variant X at the reference step): holds when every task is counted, the
    aggregate probability of improvement's lower bound is above :data:`POI_THRESHOLD`, and at
    most :data:`MAX_TASKS_AGAINST` tasks have a lower bound at or below it; fails as soon as
    more than :data:`MAX_TASKS_AGAINST` counted tasks are against it, or when every task is
    counted and the aggregate's lower bound is at or below the threshold; else it is not yet
    decidable. Claim 2 (the pace-setter at ``T = 20,000 * c_pace``): its mean HV at least the
    reference's; fails with more than :data:`MAX_TASKS_AGAINST` tasks below, holds when every
    task counts and at most that many are below.

    An unfinished variant (not in :attr:`Benchmark.members`) waits: its claim 1 is not yet
    decidable. With one seed per task (``required_seeds`` 1) claim 1 is ``not decidable``: a
    resampled seed is the seed itself, so its interval is a point.
    """
    total = len(bench.all_tasks)
    of = f"of {total} planned tasks" if bench.planned else f"of {total} tasks"
    out = []
    for label in bench.compare:
        imp = bench.improvement.get(label)
        k = len(bench.counted)
        missing = total - k
        if label not in bench.members:
            have = sum(
                len(s.seeds) >= bench.required_seeds
                for (_, lab), s in bench.scores.items()
                if lab == label
            )
            reason = f"unfinished: {bench.required_seeds} seeds on {have} {of}; it waits"
            out.append(Claim(1, label, "not yet decidable", reason))
            continue
        if imp is None:
            out.append(Claim(1, label, "not yet decidable", f"0 {of} counted"))
            continue
        against = [env for env, e in imp.per_task.items() if e.low <= POI_THRESHOLD]
        low = imp.aggregate.low
        counts = (
            f"{k} {of} counted (n = {imp.num_seeds}); lower bound > "
            f"{POI_THRESHOLD} on {k - len(against)}, at or below on {len(against)}; "
            f"aggregate {imp.aggregate.point:.2f} [{low:.2f}, {imp.aggregate.high:.2f}]"
        )
        if imp.num_seeds < 2:  # one seed resampled is itself: no interval to read
            verdict = "not decidable"
            counts += " (1 seed: the interval is no interval)"
        elif len(against) > MAX_TASKS_AGAINST:
            verdict = "fails"
        elif missing == 0:
            verdict = "fails" if low <= POI_THRESHOLD else "holds"
        else:
            verdict = "not yet decidable"
        out.append(Claim(1, label, verdict, counts))
    pace = bench.pace
    if pace == bench.reference or pace not in bench.compare:
        return out
    if bench.throughput is None:
        out.append(Claim(2, pace, "not yet decidable", "no throughput file (ROOT/throughput.json)"))
        return out
    n_steps = EQUAL_TIME_STEPS[-1]
    rows = {
        r.env_id: r
        for r in bench.equal_time
        if r.label == pace and r.n_steps == n_steps and r.env_id in bench.equal_counted
    }
    below = sorted(env for env, r in rows.items() if not r.ratio >= 1.0)
    k = len(rows)
    reason = (
        f"{k} {of} counted; at T = {n_steps:,} steps of {pace} its mean HV is at "
        f"least {bench.reference}'s on {k - len(below)}, below on {len(below)}"
    )
    if len(below) > MAX_TASKS_AGAINST:
        verdict = "fails"
    elif k == total:
        verdict = "holds"
    else:
        verdict = "not yet decidable"
    out.append(Claim(2, pace, verdict, reason))
    return out
