"""The report's numbers: per-task IQMs, normalised aggregates, the two ablation studies.

Everything here is computed from a :class:`momba.report.collect.Collection` with
the helpers of :mod:`momba.report.stats`; :mod:`momba.report.page` writes it out.

* Per task and variant: IQM over seeds of HV and EUM at every common evaluation
  step, each with its 95% stratified-bootstrap interval; the last step is the
  final score.
* Normalised scores: a run's final score divided by the reference variant's mean
  final score on that task (tasks whose reference mean is not > 0 are left out
  for that metric, with a note).
* Aggregates: rliable's score matrix per variant, ``(num_seeds, num_tasks)`` of
  normalised scores over the tasks the variant shares with the reference (when
  the number of seeds differs between tasks, each task keeps its lowest
  ``num_seeds`` seeds), then IQM with a stratified-bootstrap interval.
* Normalisation ablation: the Shapley value of FN, ON and WN for the aggregate
  normalised HV, on the tasks where all eight subsets ran.
* Critic-size study: aggregate normalised HV of each
  :data:`momba.config.CRITIC_SIZE_GRID` cell present, on the tasks every
  present cell ran.
* Training time (``metrics.csv``'s ``train_s``, evaluations excluded): each seed's HV and EUM
  read at its last evaluation at or before a given training time, never between two
  evaluations (:func:`at_or_before`, docs/protocol.md §2); the curves against training time
  (:func:`time_curve`) and HV at equal training time per task (:func:`equal_time`).

The two studies live in :mod:`momba.report.studies`, the training-time tables in
:mod:`momba.report.timing`; their names are importable from here too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from momba.evaluation.metric_registry import METRICS, SCORE
from momba.report import X_AXES, benchmark, stats
from momba.report.ablations import Ablation, analyse_ablation, find_base
from momba.report.collect import Collection, Group, reported
from momba.report.scores import at_or_before, label_order, score_matrix
from momba.report.stats import Estimate
from momba.report.studies import (
    NORM_PLAYERS,
    CellScore,
    CriticSizeRow,
    NormAblation,
    critic_size,
    norm_ablation,
)
from momba.report.timing import (
    EqualTime,
    EqualTimeRow,
    SeedTimes,
    TimeCurve,
    equal_time,
    group_times,
    time_curve,
    training_time,
)

#: Names re-exported where they were before the studies and the training-time tables moved out.
__all__ = [
    "NORM_PLAYERS",
    "AggregateRow",
    "Analysis",
    "CellScore",
    "CriticSizeRow",
    "EqualTime",
    "EqualTimeRow",
    "GroupStats",
    "NormAblation",
    "SeedTimes",
    "TimeCurve",
    "analyse",
    "at_or_before",
    "critic_size",
    "default_reference",
    "equal_time",
    "group_stats",
    "group_times",
    "label_order",
    "norm_ablation",
    "score_matrix",
    "time_curve",
    "training_time",
]


@dataclasses.dataclass(frozen=True)
class GroupStats:
    """IQM over seeds, with 95% intervals, of one group at each common step.

    Attributes:
        group: the group.
        curves: ``{metric: one Estimate per step of group.steps}`` of each reported metric.
    """

    group: Group
    curves: dict[str, list[Estimate]]

    @property
    def hv(self) -> list[Estimate]:
        """HV's estimates (hypervolume units)."""
        return self.curves["hv"]

    @property
    def eum(self) -> list[Estimate]:
        """EUM's estimates (objective units)."""
        return self.curves["eum"]

    def final(self, metric: str) -> Estimate:
        """The estimate at the group's final step."""
        return self.curves[metric][-1]


def group_stats(group: Group, reps: int, seed: int) -> GroupStats:
    """IQM and intervals of every reported metric at every common step (one rliable call)."""
    return GroupStats(group, stats.columnwise_iqm_ci_by(group.metrics, reps, seed))


@dataclasses.dataclass(frozen=True)
class AggregateRow:
    """One variant's IQM of normalised final scores across tasks and seeds.

    Attributes:
        label: the variant.
        metric: ``hv`` or ``eum``.
        tasks: the tasks aggregated over.
        num_seeds: rows of the score matrix (seeds per task).
        estimate: IQM and 95% interval (dimensionless; the reference's mean is 1).
    """

    label: str
    metric: str
    tasks: tuple[str, ...]
    num_seeds: int
    estimate: Estimate


# ------------------------------------------------------------------------- training time


@dataclasses.dataclass
class Analysis:
    """All numbers of one report.

    Attributes:
        collection: what was read.
        reference: the label whose mean final score normalises each task.
        reps: bootstrap replications of every interval.
        seed: bootstrap seed.
        groups: ``{(env_id, label): GroupStats}``.
        reference_means: ``{metric: {env_id: mean final score of the reference}}``.
        normalised: ``{metric: {(env_id, label): (num_seeds,) normalised final scores}}``.
        aggregate: ``{metric: [AggregateRow]}`` in display order.
        norm_ablation: the ablation, or ``None`` when a cell is missing.
        critic_size: rows of the critic-size study (empty when no cell ran) and
            the tasks they are aggregated over.
        notes: remarks for the report (what was skipped and why).
        x: what the training curves are drawn against (one of :data:`momba.report.X_AXES`).
        time_curves: ``{(env_id, label): TimeCurve}``, the curves against training time
            (filled only when ``x`` is ``train_s``; groups without ``train_s`` are absent).
        equal_time: ``{env_id: EqualTime}``, HV at equal training time per task (tasks where
            no group has ``train_s`` are absent).
        ablation: every ablation cell of the reference, by family
            (:func:`momba.report.ablations.analyse_ablation`), or ``None``.
        benchmark: docs/protocol.md §4–§6 (:mod:`momba.report.benchmark`): the tables at the
            reference step, the probability of improvement, the profiles, the equal-time
            table of a throughput file and the claims digest.
        plan: ``{label: (tasks, seeds)}`` a sweep file plans (``--plan``), or ``None``.
    """

    collection: Collection
    reference: str
    reps: int
    seed: int
    groups: dict[tuple[str, str], GroupStats]
    reference_means: dict[str, dict[str, float]]
    normalised: dict[str, dict[tuple[str, str], np.ndarray]]
    aggregate: dict[str, list[AggregateRow]]
    norm_ablation: NormAblation | None
    critic_size: tuple[list[CriticSizeRow], tuple[str, ...]]
    notes: list[str]
    x: str = "step"
    time_curves: dict[tuple[str, str], TimeCurve] = dataclasses.field(default_factory=dict)
    equal_time: dict[str, EqualTime] = dataclasses.field(default_factory=dict)
    ablation: Ablation | None = None
    benchmark: Any = None
    plan: dict[str, Any] | None = None

    @property
    def labels(self) -> list[str]:
        """Labels with at least one group, in display order."""
        return label_order([label for _, label in self.groups], self.reference)


def analyse(
    collection: Collection,
    reference: str | None = None,
    reps: int = stats.DEFAULT_REPS,
    seed: int = stats.DEFAULT_SEED,
    x: str = "step",
    *,
    compare: Sequence[str] | None = None,
    curve_of: dict[str, str] | None = None,
    required_seeds: int | None = None,
    throughput: Any = None,
    pace: str | None = None,
    plan: dict[str, Any] | None = None,
) -> Analysis:
    """Compute every table of the report.

    Args:
        collection: what was read.
        reference: the label whose mean final score normalises each task.
        reps: bootstrap replications of every interval.
        seed: bootstrap seed.
        x: what the training curves are drawn against (one of
            :data:`momba.report.X_AXES`); ``train_s`` also computes
            :attr:`Analysis.time_curves`.
        compare: the variants the benchmark tables compare with the reference (default: all).
        curve_of: ``{label: curve label}`` (:func:`momba.report.benchmark.curve_map`; default:
            its naming convention). A curve variant is left out of the aggregate too.
        required_seeds: seeds a task needs to count (default: the reference's most).
        throughput: a :class:`momba.report.benchmark.Throughput` for the equal-time table
            (default: the results root's ``throughput.json``, if there is one).
        pace: its pace-setter (default :data:`momba.report.benchmark.DEFAULT_PACE`).
        plan: the tasks and seeds a sweep file plans (:func:`momba.report.benchmark.read_plan`).

    Raises:
        ValueError: one line, when ``reference`` is not the label of any group, or ``x`` is
            not one of :data:`momba.report.X_AXES`.
    """
    stats._check_reps(reps)
    if x not in X_AXES:
        raise ValueError(f"--x {x!r} is invalid; allowed: {', '.join(X_AXES)}")
    reference, labels, notes = _reference(collection, reference)
    groups = {key: group_stats(g, reps, seed) for key, g in collection.groups.items()}
    reference_means, normalised = _normalise(collection, reference, notes)
    curves = _curve_labels(collection, curve_of, notes)
    methods = label_order([lab for lab in labels if lab not in curves], reference)
    aggregate = {m: _aggregate(normalised[m], m, methods, reps, seed) for m in reported()}
    analysis = Analysis(
        collection,
        reference,
        reps,
        seed,
        groups,
        reference_means,
        normalised,
        aggregate,
        None,
        ([], ()),
        notes,
    )
    analysis.x, analysis.plan = x, plan
    _studies(analysis)
    if throughput is None:  # docs/protocol.md §5: the file is committed beside the trials
        throughput = benchmark.default_throughput(collection.root)
    analysis.benchmark = benchmark.benchmark(
        collection,
        reference,
        compare=compare,
        curve_of=curve_of,
        required_seeds=required_seeds,
        throughput=throughput,
        pace=pace or benchmark.DEFAULT_PACE,
        plan=plan,
        reps=reps,
        seed=seed,
    )
    analysis.notes += analysis.benchmark.notes
    return analysis


def _studies(analysis: Analysis) -> None:
    """Fill the ablations, the critic-size study and the training-time tables in."""
    analysis.norm_ablation = norm_ablation(analysis)
    analysis.ablation = analyse_ablation(
        analysis, lambda label, tasks: score_matrix(analysis.normalised[SCORE], label, tasks)
    )
    analysis.critic_size = critic_size(analysis)
    training_time(analysis)


def _reference(collection: Collection, reference: str | None) -> tuple[str, list[str], list[str]]:
    """``(reference, every label, notes)``: the reference checked, or its default chosen.

    Raises:
        ValueError: one line, when ``reference`` is not the label of any group.
    """
    fallback = None
    if reference is None:  # the CLI's and write_report's default
        reference, fallback = default_reference(collection)
    labels = sorted({label for _, label in collection.groups})
    if reference not in labels:
        raise ValueError(
            f"--reference {reference!r} is not the label of any finished run under "
            f"{collection.root}; allowed: {', '.join(labels) or '(none: no finished runs)'}"
        )
    return reference, labels, list(collection.notes) + ([fallback] if fallback else [])


def _curve_labels(
    collection: Collection, curve_of: dict[str, str] | None, notes: list[str]
) -> set[str]:
    """The curve variants (``--curve-of``), each with a note: no methods of the aggregate."""
    curves = set(benchmark.curve_map(collection, curve_of).values())
    for label in sorted(curves):
        notes.append(
            f"{label}: a longer curve of another variant (--curve-of); not a method of the "
            "aggregate or the benchmark tables, used by the equal-time table only"
        )
    return curves


def _normalise(
    collection: Collection, reference: str, notes: list[str]
) -> tuple[dict[str, dict[str, float]], dict[str, dict[tuple[str, str], np.ndarray]]]:
    """``(reference_means, normalised)`` of :class:`Analysis`; a task left out gets a note."""
    reference_means: dict[str, dict[str, float]] = {m: {} for m in reported()}
    normalised: dict[str, dict[tuple[str, str], np.ndarray]] = {m: {} for m in reported()}
    for env in collection.env_ids:
        ref = collection.groups.get((env, reference))
        if ref is None:
            notes.append(f"{env}: no runs of the reference {reference!r}; not normalised")
            continue
        for metric in reported():
            mean = float(np.mean(ref.final(metric)))
            if not np.isfinite(mean) or mean <= 0:
                short = METRICS[metric].short
                notes.append(
                    f"{env}: the reference's mean final {short} is {mean:.4g}, not > 0; "
                    f"left out of the normalised {short}"
                )
                continue
            reference_means[metric][env] = mean
            for (e, label), g in collection.groups.items():
                if e == env:
                    normalised[metric][(e, label)] = stats.normalise(g.final(metric), mean)
    return reference_means, normalised


def _aggregate(
    normalised: dict[tuple[str, str], np.ndarray],
    metric: str,
    labels: Sequence[str],
    reps: int,
    seed: int,
) -> list[AggregateRow]:
    """One :class:`AggregateRow` per label of ``labels`` (in order) with a normalised task."""
    rows = []
    for label in labels:
        tasks = tuple(sorted(e for e, lab in normalised if lab == label))
        if not tasks:
            continue
        matrix = score_matrix(normalised, label, tasks)
        estimate = stats.iqm_ci(matrix, reps, seed)
        rows.append(AggregateRow(label, metric, tasks, matrix.shape[0], estimate))
    return rows


def default_reference(collection: Collection) -> tuple[str, str | None]:
    """The variant ``momba report`` normalises by when ``--reference`` is not given.

    ``momba`` when it has finished runs; else the base of the ablation cells found
    (``results/ablations``: ``momba-cpu``; :func:`momba.report.ablations.find_base`); else
    the first variant present (in :func:`label_order`'s order); with a one-line note.

    Returns:
        ``(label, note)``; ``note`` is ``None`` for ``momba``.

    Raises:
        ValueError: one line, when no group has finished runs.
    """
    labels = sorted({label for _, label in collection.groups})
    if "momba" in labels:
        return "momba", None
    if not labels:
        raise ValueError(
            f"no finished runs under {collection.root}, so no variant to normalise by; allowed: "
            "a folder with finished runs (or --include-incomplete)"
        )
    base = find_base(collection)
    if base is not None:
        return base, (
            f"no finished run is labelled 'momba': normalised by {base!r}, the base of the "
            "ablation cells found (pass --reference to choose another)"
        )
    label = label_order(labels, "")[0]
    return label, (
        f"no finished runs of variant 'momba' under {collection.root}; normalising by {label!r}, "
        "the first variant present (choose another with --reference LABEL)"
    )
