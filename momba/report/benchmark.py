"""The benchmark's statistics as docs/protocol.md §4–§6 fix them, and its claims digest.

Computed from a :class:`momba.report.collect.Collection` (every number from the run folders'
``metrics.csv``) and, for the equal-time table, a throughput file of ``bench/throughput.py``:

* **The reference step.** Per task, the last step every seed of the reference evaluated
  (20k in the benchmark). Every variant is read *at that step* (its evaluation there, never
  between two). A variant whose last step on a task is another one (``capql-mb-60k``) is not
  a method of these tables: it is another variant's *curve* (:func:`curve_map`), used only by
  the equal-time table.
* **Per task**, each variant's mean over its seeds of HV and EUM with a 95% percentile
  bootstrap CI over seeds (:func:`momba.report.stats.mean_ci`), and its mean HV over the
  reference's.
* **Counted tasks.** A compared variant is *finished* when it has ``required_seeds`` seeds
  (default: the most seeds the reference has on any task) in common with the reference on
  every task where the reference has them; an unfinished one (a preset run only where time
  allows, or a trial that failed) is shown per task but waits: it neither enters the
  aggregates nor stops the others' tasks from counting (docs/protocol.md v1.5). A task
  counts for the aggregates and the claims when the reference and every finished variant
  have the same ``required_seeds`` seeds there; the aggregates say over how many tasks.
* **Across counted tasks**, each variant's normalised scores (a seed's HV over the
  reference's mean HV on the task, same step, same seeds) give the IQM with a stratified
  bootstrap CI and the performance profiles (rliable); the probability of improvement of
  each compared variant over the reference, per task and as the mean over tasks, each with a
  95% stratified-bootstrap CI (:func:`momba.report.stats.probability_of_improvement`).
* **Equal training time** (§5), from a :class:`Throughput`: with ``c_m`` method m's seconds
  per step on a task and ``p`` the pace-setter (``momba-cpu``), for ``T = N * c_p`` and
  ``N`` in :data:`EQUAL_TIME_STEPS` each method reaches step ``T / c_m``; its HV there is its
  evaluation at the last evaluated step at or before that step (capped at its last
  evaluation, and marked so), read from its curve. Beside it the same reading with ``c_m``
  from the sweep's own ``train_s`` (a cross-check; flagged when the trials ran on another
  CPU than the throughput file's, or on several).
* **Claims** (§6): :func:`claims` reads the decision rules off these numbers.

The protocol's numbers and inputs are in :mod:`momba.report.protocol`, the equal-time table
and the claims in :mod:`momba.report.verdicts`; their names are importable from here too.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import numpy as np

from momba.report import stats
from momba.report.collect import Collection, Group
from momba.report.counting import counted_tasks, finished_variants
from momba.report.protocol import (
    DEFAULT_PACE,
    EQUAL_TIME_STEPS,
    MAX_TASKS_AGAINST,
    POI_THRESHOLD,
    THROUGHPUT_FORMAT,
    THROUGHPUT_NAME,
    Plan,
    TaskLoad,
    Throughput,
    cpu_text,
    curve_map,
    default_throughput,
    parse_curve_of,
    read_plan,
    read_throughput,
    run_cpu,
    task_cpus,
    task_loads,
)
from momba.report.stats import Estimate
from momba.report.verdicts import Claim, EqualStep, claims, equal_time, sweep_flag

#: Names re-exported where they were before the protocol's inputs and verdicts moved out.
__all__ = [
    "DEFAULT_PACE",
    "EQUAL_TIME_STEPS",
    "MAX_TASKS_AGAINST",
    "POI_THRESHOLD",
    "THROUGHPUT_FORMAT",
    "THROUGHPUT_NAME",
    "Benchmark",
    "Claim",
    "EqualStep",
    "Improvement",
    "Plan",
    "TaskScore",
    "Throughput",
    "benchmark",
    "claims",
    "cpu_text",
    "curve_map",
    "default_throughput",
    "equal_time",
    "parse_curve_of",
    "read_plan",
    "read_throughput",
    "run_cpu",
    "sweep_flag",
]


@dataclasses.dataclass(frozen=True)
class TaskScore:
    """One variant on one task at the reference step, over its own seeds.

    Attributes:
        env_id: the task.
        label: the variant.
        step: the reference step (environment steps).
        seeds: the variant's seeds evaluated there.
        hv: ``(num_seeds,)`` HV of each seed at ``step``.
        eum: ``(num_seeds,)`` EUM of each seed at ``step``.
        hv_mean: mean over seeds with its 95% bootstrap CI (HV units).
        eum_mean: the same for EUM (objective units).
        hv_ratio: ``hv_mean.point`` over the reference's (NaN where that is not > 0).
    """

    env_id: str
    label: str
    step: int
    seeds: tuple[int, ...]
    hv: np.ndarray
    eum: np.ndarray
    hv_mean: Estimate
    eum_mean: Estimate
    hv_ratio: float


@dataclasses.dataclass(frozen=True)
class Improvement:
    """Probability of improvement of one variant over the reference on the counted tasks.

    Attributes:
        label: the variant.
        tasks: the counted tasks (columns), in order.
        num_seeds: seeds per task of both (n).
        per_task: ``{env_id: Estimate}``, P(X > Y) over all seed pairs, ties ½, with its CI.
        aggregate: the mean over ``tasks`` with its stratified-bootstrap CI.
    """

    label: str
    tasks: tuple[str, ...]
    num_seeds: int
    per_task: dict[str, Estimate]
    aggregate: Estimate


@dataclasses.dataclass
class Benchmark:
    """Everything of docs/protocol.md §4–§6 for one results root.

    Attributes:
        reference: the reference variant.
        compare: the variants compared with it (no curve variant).
        curves: ``{label: curve label}`` (:func:`curve_map`).
        required_seeds: seeds a task needs from the reference and every finished variant.
        pace: the pace-setter of the equal-time table.
        all_tasks: every task with a run under the root (finished or not).
        steps: ``{env_id: the reference step}``.
        scores: ``{(env_id, label): TaskScore}``.
        counted: the counted tasks, sorted.
        seeds: ``{env_id: the seeds used there}`` for the counted tasks.
        cpus: ``{env_id: the CPUs (cpu_text) of the runs read there}``.
        iqm: ``{label: Estimate}``, IQM of normalised HV over counted tasks × seeds.
        improvement: ``{label: Improvement}`` for every finished compared variant.
        taus: ``(K,)`` thresholds of the performance profiles (normalised HV), log-spaced
            from below the smallest positive score to above the largest.
        profiles: ``{label: (fraction, low, high)}``, each ``(K,)``.
        throughput: the throughput file, or ``None``.
        equal_time: the equal-time rows (empty without a throughput file).
        equal_counted: tasks that count for claim 2.
        claims: the digest.
        notes: what was left out and why.
        planned: whether ``all_tasks`` and ``required_seeds`` come from a sweep file.
        members: the finished compared variants: those the counting and aggregates use.
    """

    reference: str
    compare: tuple[str, ...]
    curves: dict[str, str]
    required_seeds: int
    pace: str
    all_tasks: tuple[str, ...]
    steps: dict[str, int]
    scores: dict[tuple[str, str], TaskScore]
    counted: tuple[str, ...]
    seeds: dict[str, tuple[int, ...]]
    cpus: dict[str, tuple[str, ...]]
    iqm: dict[str, Estimate]
    improvement: dict[str, Improvement]
    taus: np.ndarray
    profiles: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]
    throughput: Throughput | None
    equal_time: list[EqualStep]
    equal_counted: tuple[str, ...]
    claims: list[Claim]
    notes: list[str]
    planned: bool = False
    #: Seeds a sweep file plans per label (``--plan``): a task counts for claim 2 only with
    #: every planned seed of the reference's curve (docs/protocol.md §5: seeds 0-2).
    planned_seeds: dict[str, int] = dataclasses.field(default_factory=dict)
    #: ``{env_id: TaskLoad}``: what ``ROOT/cpu_load.csv`` says of the task's runs read.
    loads: dict[str, TaskLoad] = dataclasses.field(default_factory=dict)
    members: tuple[str, ...] = ()

    def normalised(self, label: str) -> np.ndarray:
        """``(required_seeds, len(counted))`` normalised HV of ``label`` on the counted tasks."""
        columns = []
        for env in self.counted:
            ref = self._at_seeds(env, self.reference)
            columns.append(self._at_seeds(env, label) / ref.mean())
        return np.stack(columns, axis=1)

    def _at_seeds(self, env: str, label: str) -> np.ndarray:
        score = self.scores[(env, label)]
        where = {s: i for i, s in enumerate(score.seeds)}
        return score.hv[[where[s] for s in self.seeds[env]]]


def _at_step(group: Group, step: int) -> tuple[np.ndarray, np.ndarray] | None:
    """``(hv, eum)`` of every seed of ``group`` evaluated at exactly ``step``, else ``None``."""
    where = np.flatnonzero(group.steps == step)
    if not len(where):
        return None
    return group.hv[:, where[0]], group.eum[:, where[0]]


def _task_scores(
    collection: Collection,
    reference: str,
    steps: dict[str, int],
    curve_labels: set[str],
    notes: list[str],
    reps: int,
    seed: int,
) -> dict[tuple[str, str], TaskScore]:
    """Each variant's :class:`TaskScore` at its task's reference step, with its HV ratio.

    A variant whose last step is not the reference step gets a note instead.
    """
    scores: dict[tuple[str, str], TaskScore] = {}
    for (env, label), g in sorted(collection.groups.items()):
        if env not in steps or label in curve_labels:
            continue
        step = steps[env]
        at = _at_step(g, step) if g.final_step == step else None
        if at is None:
            notes.append(
                f"{env} / {label}: its last step {g.final_step} is not the reference's "
                f"{step}; left out of the tables at {step} steps"
            )
            continue
        hv, eum = at
        est = stats.mean_ci(np.stack([hv, eum], axis=1), reps=reps, seed=seed)
        scores[(env, label)] = TaskScore(
            env, label, step, tuple(g.seeds), hv, eum, est[0], est[1], math.nan
        )
    for (env, label), s in list(scores.items()):
        ref = scores.get((env, reference))
        base = ref.hv_mean.point if ref is not None else math.nan
        ratio = s.hv_mean.point / base if base > 0 else math.nan
        scores[(env, label)] = dataclasses.replace(s, hv_ratio=ratio)
    return scores


def _compared(
    collection: Collection,
    scores: dict[tuple[str, str], TaskScore],
    reference: str,
    compare: Sequence[str] | None,
    curve_labels: set[str],
) -> tuple[str, ...]:
    """The compared variants in display order: ``compare`` checked, or every one scored.

    Raises:
        ValueError: one line, for a label of ``compare`` that is no compared variant.
    """
    if compare is None:
        compare = tuple(sorted({label for _, label in scores} - {reference}))
    else:
        compare = tuple(compare)
        known = set(collection.labels) - curve_labels - {reference}
        for label in compare:
            if label not in known:
                raise ValueError(
                    f"--compare {label!r} is not a compared variant under {collection.root}; "
                    f"allowed: {', '.join(sorted(known)) or '(none)'}"
                )
    return tuple(lab for lab in stats.label_order(compare, reference) if lab != reference)


def _planned(
    plan: Plan | None,
    reference: str,
    required_seeds: int | None,
    scores: dict[tuple[str, str], TaskScore],
) -> tuple[tuple[str, ...], int]:
    """``(the tasks planned for the reference, the seeds a task needs)``.

    Raises:
        ValueError: one line, for a plan without the reference or ``required_seeds`` < 1.
    """
    planned_tasks, planned_seeds = (plan or {}).get(reference, ((), ()))
    if plan is not None and not planned_tasks:
        raise ValueError(
            f"--plan plans no trial labelled {reference!r} (the reference); allowed: a sweep "
            f"file with the reference among its variants ({', '.join(sorted(plan)) or 'none'})"
        )
    if required_seeds is None:
        ref_seeds = [len(s.seeds) for (_, lab), s in scores.items() if lab == reference]
        required_seeds = len(planned_seeds) if plan else max(ref_seeds, default=1)
    if not isinstance(required_seeds, int) or required_seeds < 1:
        raise ValueError(f"--require-seeds {required_seeds!r} is invalid; allowed: an integer >= 1")
    return tuple(planned_tasks), required_seeds


def _aggregates(bench: Benchmark, reps: int, seed: int) -> None:
    """Fill the IQMs, the probabilities of improvement and the profiles over counted tasks."""
    counted, reference, compare = bench.counted, bench.reference, bench.members
    matrices = {lab: bench.normalised(lab) for lab in (reference, *compare)}
    bench.iqm = {lab: stats.iqm_ci(m, reps, seed) for lab, m in matrices.items()}
    ref_hv = np.stack([bench._at_seeds(env, reference) for env in counted], axis=1)
    for lab in compare:
        x = np.stack([bench._at_seeds(env, lab) for env in counted], axis=1)
        per_task, agg = stats.probability_of_improvement(x, ref_hv, reps, seed)
        bench.improvement[lab] = Improvement(
            lab,
            tuple(counted),
            bench.required_seeds,
            dict(zip(counted, per_task, strict=True)),
            agg,
        )
    # log-spaced: normalised HVs span orders of magnitude (a 3-objective task's 77x)
    every = np.concatenate([m.ravel() for m in matrices.values()])
    positive = every[every > 0]
    low = float(positive.min()) / 1.5 if len(positive) else 0.1
    top = max(1.0, float(every.max())) * 1.05
    bench.taus = np.geomspace(min(low, 0.5), top, 101)
    bench.profiles = stats.performance_profiles(matrices, bench.taus, reps, seed)


def benchmark(
    collection: Collection,
    reference: str,
    *,
    compare: Sequence[str] | None = None,
    curve_of: Mapping[str, str] | None = None,
    required_seeds: int | None = None,
    throughput: Throughput | None = None,
    pace: str = DEFAULT_PACE,
    plan: Plan | None = None,
    reps: int = stats.DEFAULT_REPS,
    seed: int = stats.DEFAULT_SEED,
) -> Benchmark:
    """The statistics of docs/protocol.md §4–§6 (see the module's docstring).

    Args:
        collection: what was read.
        reference: the reference variant (``capql-mb``).
        compare: the variants compared with it; default: every label with a run at the
            reference step on some task, except the reference and the curve variants.
        curve_of: ``--curve-of`` (:func:`curve_map`).
        required_seeds: seeds a task needs (default: the most the reference has on a task).
        throughput: the throughput file for the equal-time table, or ``None``.
        pace: the pace-setter of the equal-time table.
        plan: what a sweep file plans (:func:`read_plan`, ``--plan``): its tasks and seeds
            for the reference are then every task and seed; without it, those found so far.
        reps: bootstrap replications.
        seed: bootstrap seed.

    Raises:
        ValueError: one line, for a bad ``compare``, ``plan`` or ``required_seeds``.
    """
    notes: list[str] = []
    curves = curve_map(collection, curve_of)
    curve_labels = set(curves.values())
    steps = {  # the reference step of each task
        env: g.final_step
        for (env, label), g in sorted(collection.groups.items())
        if label == reference and label not in curve_labels
    }
    scores = _task_scores(collection, reference, steps, curve_labels, notes, reps, seed)
    compare = _compared(collection, scores, reference, compare, curve_labels)
    planned_tasks, required_seeds = _planned(plan, reference, required_seeds, scores)
    all_tasks = tuple(sorted({r.env_id for r in collection.runs} | set(planned_tasks)))
    members = finished_variants(scores, all_tasks, reference, compare, required_seeds, notes)
    used_seeds = counted_tasks(scores, all_tasks, (reference, *members), required_seeds, notes)
    read = {reference, *compare, *(curves.get(lab, lab) for lab in (reference, *compare))}
    cpus = {env: task_cpus(collection, env, read) for env in all_tasks}
    bench = Benchmark(
        reference,
        compare,
        curves,
        required_seeds,
        pace,
        all_tasks,
        steps,
        scores,
        tuple(used_seeds),
        used_seeds,
        cpus,
        {},
        {},
        np.zeros(0),
        {},
        throughput,
        [],
        (),
        [],
        notes,
        plan is not None,
        {label: len(seeds) for label, (_, seeds) in (plan or {}).items()},
        task_loads(collection, all_tasks, read),
        members,
    )
    if used_seeds:
        _aggregates(bench, reps, seed)
    if throughput is not None:
        equal_time(bench, collection)
    bench.claims = claims(bench)
    return bench
