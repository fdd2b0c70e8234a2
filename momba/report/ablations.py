"""The ablation studies of a results root, recognised by config, not by label.

An ablation compares *cells* with a *base*: the report's reference when its agent is a full
Momba (FN, ON and WN on, Simba networks, a categorical scalarised critic). A cell is any other
label whose runs' ``config.json`` equals the base's in everything but ``agent.*`` fields (the
task, seed and label aside), so the paper's sweeps (labels ``momba``, ``no-fn``, ...) and the
miniature on momba-cpu (``sweeps/ablations.yaml``: ``momba-cpu``, ``momba-cpu-no-fn``, ...)
are read alike. Each cell belongs to one *family*, which its differing fields decide:

* ``normalisation``: only ``feature_norm``, ``observation_norm``, ``weight_norm`` differ (the
  Shapley analysis, :func:`momba.report.tables.norm_ablation`, needs all eight subsets);
* ``critic``: only the networks and the critic's loss and output differ
  (:data:`CRITIC_FIELDS`): Simba/MLP × CE/MSE and scalar/vector;
* ``other``: any other agent field (UTD, preference sampling, ...).

Every score is the report's normalised final HV (each run's HV at its group's final step over
the reference's mean there, :attr:`momba.report.tables.Analysis.normalised`), aggregated per
cell over the tasks every cell of its family ran: IQM over the ``(num_seeds, num_tasks)``
matrix with rliable's stratified-bootstrap interval (:func:`momba.report.stats.iqm_ci`).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from momba.config import Config
from momba.evaluation.metric_registry import SCORE
from momba.overrides import flat_fields
from momba.report import stats
from momba.report.stats import Estimate

if TYPE_CHECKING:
    from momba.report.collect import Collection
    from momba.report.tables import Analysis

#: Config fields that do not make two labels different designs: the sweep sets them per trial.
PER_TRIAL_FIELDS = ("env_id", "seed", "label")
#: The normalisation switches, by player name (the players of the Shapley values).
NORM_FIELDS: dict[str, str] = {
    "FN": "agent.feature_norm",
    "ON": "agent.observation_norm",
    "WN": "agent.weight_norm",
}
#: Fields a cell of the critic family may change: the networks, the critic's loss and output.
CRITIC_FIELDS = (
    "agent.architecture",
    "agent.actor.width",
    "agent.actor.blocks",
    "agent.critic.width",
    "agent.critic.blocks",
    "agent.critic_loss",
    "agent.critic_output",
    "agent.double_q",
)
#: What a base's agent has: a full Momba, from which every ablation switches something off.
BASE_AGENT: dict[str, Any] = {
    **{field: True for field in NORM_FIELDS.values()},
    "agent.architecture": "simba",
    "agent.critic_loss": "ce",
    "agent.critic_output": "scalar",
}
#: The families, in display order.
FAMILIES = ("normalisation", "critic", "other")


def design(config: Mapping[str, Any]) -> dict[str, Any]:
    """What a run's config says about its variant: every field but :data:`PER_TRIAL_FIELDS`.

    A field the stored config lacks (a folder written before the field existed) takes
    :class:`momba.config.Config`'s default, which is what such a run ran with.
    """
    flat = flat_fields(Config().to_dict()) | flat_fields(config)
    return {k: v for k, v in flat.items() if k not in PER_TRIAL_FIELDS}


def label_designs(collection: Collection) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """The design of each label's grouped runs, and notes on labels whose runs disagree.

    A label whose runs have two designs (a sweep file changed between tasks) has none: it is
    left out of every ablation, with a note naming two of its folders.
    """
    designs: dict[str, dict[str, Any]] = {}
    first: dict[str, Path] = {}
    bad: dict[str, str] = {}
    for (_, label), group in sorted(collection.groups.items()):
        for run in group.runs:
            mine = design(run.config)
            if label not in designs:
                designs[label], first[label] = mine, run.path
            elif mine != designs[label] and label not in bad:
                theirs = designs[label]
                keys = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
                bad[label] = (
                    f"ablations: label {label!r} left out, its runs differ in "
                    f"{', '.join(keys[:3])} ({first[label]} and {run.path})"
                )
    for label in bad:
        designs.pop(label)
    return designs, list(bad.values())


def is_base(design_: Mapping[str, Any]) -> bool:
    """Whether a design is a full Momba (:data:`BASE_AGENT`) trained by momba itself."""
    return design_.get("algo") == "momba" and all(
        design_.get(k) == v for k, v in BASE_AGENT.items()
    )


def changes(base: Mapping[str, Any], cell: Mapping[str, Any]) -> dict[str, Any] | None:
    """The fields in which ``cell`` differs from ``base`` (with the cell's values).

    ``None`` when a differing field is not an agent field: then the two are not an ablation
    of one another (another budget, evaluation protocol, algorithm or task setting).
    """
    keys = set(base) | set(cell)
    diff = {k: cell.get(k) for k in sorted(keys) if base.get(k) != cell.get(k)}
    if any(not k.startswith("agent.") for k in diff):
        return None
    return diff


def family(diff: Mapping[str, Any]) -> str:
    """The family of a cell that changes ``diff`` (see the module docstring)."""
    if not diff or set(diff) <= set(NORM_FIELDS.values()):
        return "normalisation"
    if set(diff) <= set(CRITIC_FIELDS):
        return "critic"
    return "other"


def cells_of(base: str, designs: Mapping[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """``{label: changes}`` of every label that is an ablation of ``base`` (``base``: ``{}``)."""
    out = {}
    for label, mine in designs.items():
        diff = changes(designs[base], mine)
        if diff is not None and (diff or label == base):
            out[label] = diff
    return out


def find_base(collection: Collection) -> str | None:
    """The label that is the base of the most cells under a results root, or ``None``.

    Among the labels whose design :func:`is_base`, the one with the most ablation cells
    (ties: the first by name); ``None`` when no label is a base of any cell. ``momba report``
    normalises by it when no run is labelled ``momba``
    (:func:`momba.report.tables.default_reference`).
    """
    designs, _ = label_designs(collection)
    counts = {
        label: len(cells_of(label, designs)) - 1 for label, d in designs.items() if is_base(d)
    }
    counts = {label: n for label, n in counts.items() if n > 0}
    if not counts:
        return None
    return min(counts, key=lambda label: (-counts[label], label))


@dataclasses.dataclass(frozen=True)
class AblationCell:
    """One cell of an ablation: its normalised HV over its family's tasks.

    Attributes:
        label: the cell's label.
        family: ``normalisation``, ``critic`` or ``other`` (the base is in every family).
        changes: ``{dotted field: value}`` that the cell changes in the base (``{}``: the base).
        tasks: the tasks aggregated over (every cell of the family ran them).
        num_seeds: rows of the score matrix (seeds per task).
        estimate: IQM normalised HV with its 95% stratified-bootstrap interval (the base's
            mean is 1 on each task).
    """

    label: str
    family: str
    changes: dict[str, Any]
    tasks: tuple[str, ...]
    num_seeds: int
    estimate: Estimate

    @property
    def description(self) -> str:
        """The changes as ``field=value, ...`` without ``agent.`` (``base`` for the base)."""
        if not self.changes:
            return "base"
        return ", ".join(f"{k.removeprefix('agent.')}={_value(v)}" for k, v in self.changes.items())


def _value(value: Any) -> str:
    return str(value).lower() if isinstance(value, bool) else str(value)


@dataclasses.dataclass(frozen=True)
class CriticTypeRow:
    """One cell of the critic family: what its critic is, and its normalised HV.

    Attributes:
        label: the cell.
        architecture: ``simba`` or ``mlp``.
        loss: ``ce`` or ``mse``.
        output: ``scalar`` or ``vector``.
        width: the critic's hidden width.
        twin: for a vector critic, the label of the cell identical but scalar (``None``
            when no such cell ran, and for scalar critics).
        cell: its :class:`AblationCell`.
    """

    label: str
    architecture: str
    loss: str
    output: str
    width: int
    twin: str | None
    cell: AblationCell


@dataclasses.dataclass(frozen=True)
class Ablation:
    """Every ablation cell of one base.

    Attributes:
        base: the base's label (the report's reference).
        cells: the cells, family by family (the base first in each), by label within.
        critic: the critic family's cells with their critic's description.
    """

    base: str
    cells: list[AblationCell]
    critic: list[CriticTypeRow]

    def family(self, name: str) -> list[AblationCell]:
        """The cells of one family (the base included)."""
        return [c for c in self.cells if c.family == name]


def _common_tasks(normalised: Mapping[tuple[str, str], np.ndarray], labels: Sequence[str]):
    sets = [{e for e, lab in normalised if lab == label} for label in labels]
    return tuple(sorted(set.intersection(*sets))) if sets else ()


def analyse_ablation(
    analysis: Analysis, score_matrix: Callable[[str, tuple[str, ...]], np.ndarray]
) -> Ablation | None:
    """The ablation of the report's reference, or ``None`` when it has none.

    Cells are the labels :func:`cells_of` the reference finds; each family is aggregated over
    the tasks where all its cells (the base included) have normalised HV.

    Args:
        analysis: the report's analysis, its normalised HV computed.
        score_matrix: ``(label, tasks)`` -> the ``(num_seeds, num_tasks)`` matrix of the
            label's normalised HV (:func:`momba.report.tables.score_matrix`).
    """
    designs, notes = label_designs(analysis.collection)
    analysis.notes.extend(notes)
    base = analysis.reference
    if base not in designs or not is_base(designs[base]):
        return None  # no ablation to report (norm_cells says so in a note)
    found = cells_of(base, designs)
    if len(found) < 2:
        return None
    normalised = analysis.normalised[SCORE]
    cells: list[AblationCell] = []
    for name in FAMILIES:
        mine = [lab for lab, d in found.items() if d and family(d) == name]
        members = [base] + sorted(mine, key=lambda lab: (len(found[lab]), lab))  # fewest first
        members = [lab for lab in members if any(lab == label for _, label in normalised)]
        if len(members) < 2:
            continue
        tasks = _common_tasks(normalised, members)
        if not tasks:
            analysis.notes.append(
                f"ablations: no task where every cell of the {name} family ran "
                f"({', '.join(members)}); left out"
            )
            continue
        for label in members:
            matrix = score_matrix(label, tasks)
            estimate = stats.iqm_ci(matrix, analysis.reps, analysis.seed)
            cells.append(AblationCell(label, name, found[label], tasks, matrix.shape[0], estimate))
    if not cells:
        return None
    critic = []
    scalar_of = {}
    critic_cells = [c for c in cells if c.family == "critic"]
    for c in critic_cells:
        d = designs[c.label]
        if d.get("agent.critic_output") == "scalar":
            key = {k: v for k, v in d.items() if k not in ("agent.critic_output", "agent.double_q")}
            scalar_of[repr(sorted(key.items()))] = c.label

    def critic_order(c: AblationCell) -> tuple:  # scalar first, Simba first, CE first, width
        d = designs[c.label]
        return (
            d.get("agent.critic_output") != "scalar",
            d.get("agent.architecture") != "simba",
            d.get("agent.critic_loss") != "ce",
            d.get("agent.critic.width", 0),
            c.label,
        )

    for c in sorted(critic_cells, key=critic_order):
        d = designs[c.label]
        twin = None
        if d.get("agent.critic_output") == "vector":
            key = {k: v for k, v in d.items() if k not in ("agent.critic_output", "agent.double_q")}
            twin = scalar_of.get(repr(sorted(key.items())))
        critic.append(
            CriticTypeRow(
                c.label,
                str(d.get("agent.architecture")),
                str(d.get("agent.critic_loss")),
                str(d.get("agent.critic_output")),
                int(d.get("agent.critic.width", 0)),
                twin,
                c,
            )
        )
    return Ablation(base, cells, critic)


def norm_cells(analysis: Analysis) -> dict[str, frozenset[str]] | None:
    """``{label: components on}`` of the eight FN/ON/WN subsets of the reference, or ``None``.

    The labels are the reference and its cells of the normalisation family (by config, as
    :func:`cells_of` finds them); ``None`` (with a note) when a subset has no normalised HV,
    or two labels are one subset.
    """
    designs, _ = label_designs(analysis.collection)
    base = analysis.reference
    if base not in designs or not is_base(designs[base]):
        analysis.notes.append(
            f"normalisation ablation skipped: the reference {base!r} is not a full Momba "
            "(FN, ON and WN on, Simba, categorical scalar critic)"
        )
        return None
    present = {label for _, label in analysis.normalised[SCORE]}
    by_subset: dict[frozenset[str], list[str]] = {}
    for label, diff in cells_of(base, designs).items():
        if label in present and family(diff) == "normalisation":
            on = frozenset(p for p, f in NORM_FIELDS.items() if diff.get(f, True))
            by_subset.setdefault(on, []).append(label)
    players = list(NORM_FIELDS)
    subsets = [frozenset(s) for k in range(4) for s in itertools.combinations(players, k)]
    missing = ["+".join(sorted(s)) or "none" for s in subsets if s not in by_subset]
    if missing:
        analysis.notes.append(
            f"normalisation ablation skipped: no run of {base!r} with exactly "
            + ", ".join(missing)
            + " on (it needs all eight FN/ON/WN subsets)"
        )
        return None
    twice = {s: labels for s, labels in by_subset.items() if len(labels) > 1}
    if twice:
        s, labels = next(iter(twice.items()))
        analysis.notes.append(
            f"normalisation ablation skipped: labels {', '.join(sorted(labels))} are all the "
            f"subset {'+'.join(sorted(s)) or 'none'}"
        )
        return None

    def order(subset: frozenset[str]) -> tuple[int, list[int]]:  # all on, one off, two off, none
        off = [i for i, p in enumerate(players) if p not in subset]
        return len(off), off

    return {by_subset[s][0]: s for s in sorted(by_subset, key=order)}


# ---------------------------------------------------------------------------------- tables


def ablation_tables(ab: Ablation | None) -> dict[str, list[dict[str, Any]]]:
    """The report's tables ``ablation_cells`` (every cell) and ``critic_type`` (critic family)."""
    if ab is None:
        return {"ablation_cells": [], "critic_type": []}
    cells = [
        {
            "family": c.family,
            "label": c.label,
            "base": ab.base,
            "changes": c.description,
            "num_tasks": len(c.tasks),
            "tasks": " ".join(c.tasks),
            "num_seeds": c.num_seeds,
        }
        | c.estimate.to_dict("hv_normalised_")
        for c in ab.cells
    ]
    critic = [
        {
            "label": r.label,
            "architecture": r.architecture,
            "critic_loss": r.loss,
            "critic_output": r.output,
            "critic_width": r.width,
            "scalar_twin": r.twin or "",
            "num_tasks": len(r.cell.tasks),
            "num_seeds": r.cell.num_seeds,
        }
        | r.cell.estimate.to_dict("hv_normalised_")
        for r in ab.critic
    ]
    return {"ablation_cells": cells, "critic_type": critic}
