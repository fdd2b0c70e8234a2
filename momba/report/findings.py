"""The paper's ablation findings set beside what a results root shows (issue 37's side-by-side).

The paper (SPEC §5 and its ablation figures) finds: Simba + CE is the best critic of the
Simba/MLP × CE/MSE grid; the categorical critic is the largest single gain; an MLP with CE
matches or beats Simba with MSE; observation normalisation carries about 55% of the
normalisation gain by Shapley value; the normalisations together beat none; the vector
categorical critic is nearly identical to the scalar one.

Each finding is read off the report's ablation cells (:class:`momba.report.ablations.Ablation`:
normalised HV IQMs with 95% stratified-bootstrap intervals) and Shapley values
(:class:`momba.report.studies.NormAblation`) with one rule: two cells differ only when their
intervals do not overlap. A finding of an ordering ("A above B") *agrees* when A's interval
lies above B's, *differs* when it lies below, and *cannot be told apart* when they overlap; a
finding of a likeness ("A matches B") is *consistent* when they overlap and *differs* when
they do not. A finding whose cells did not run is *not measured*; with one seed per task none
is decidable, and while the sweep file's plan (``--plan``) is not all in, none is decided yet:
the verdict says how many planned trials stand behind it and what it reads so far.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

from momba.report.ablations import NORM_FIELDS, Ablation, AblationCell
from momba.report.collect import Collection
from momba.report.protocol import Plan
from momba.report.stats import Estimate
from momba.report.studies import NormAblation

AGREES, DIFFERS, APART, CONSISTENT, UNMEASURED = (
    "agrees",
    "differs",
    "cannot be told apart",
    "consistent",
    "not measured",
)
#: The verdict of every measured finding while a cell has one seed (no interval).
UNDECIDABLE = "not decidable (one seed: no interval)"


def pending(done: int, planned: int, so_far: str) -> str:
    """The verdict of a measured finding while ``done`` of ``planned`` trials are in."""
    return f"not yet decidable ({done} of {planned} planned trials; so far: {so_far})"


#: The paper's share of the normalisation gain that observation normalisation carries.
PAPER_ON_SHARE = 0.55


@dataclasses.dataclass(frozen=True)
class Finding:
    """One of the paper's findings and what the root shows of it.

    Attributes:
        paper: the finding, as the paper states it.
        shows: what the root shows, with its intervals (normalised HV: 1 is the base).
        verdict: :data:`AGREES`, :data:`DIFFERS`, :data:`APART`, :data:`CONSISTENT`,
            :data:`UNMEASURED` or :data:`UNDECIDABLE` (see the module's docstring).
    """

    paper: str
    shows: str
    verdict: str


def above(a: Estimate, b: Estimate) -> bool:
    """Whether ``a``'s interval lies entirely above ``b``'s (the only way two cells differ)."""
    return a.low > b.high


def order(a: Estimate, b: Estimate) -> str:
    """The verdict on the finding "a above b"."""
    return AGREES if above(a, b) else DIFFERS if above(b, a) else APART


def every(verdicts: Sequence[str]) -> str:
    """The verdict on "above each of these": differs if one differs, agrees if all agree."""
    return DIFFERS if DIFFERS in verdicts else AGREES if set(verdicts) == {AGREES} else APART


def _ci(e: Estimate) -> str:
    return f"{e.point:.2f} [{e.low:.2f}, {e.high:.2f}]"


def _cell(c: AblationCell, name: str | None = None) -> str:
    return f"{name or '`' + c.label + '`'} {_ci(c.estimate)}"


def _critic(ab: Ablation | None, architecture: str, loss: str, output: str = "scalar"):
    """The one critic cell of that kind, or ``None`` (none ran, or several widths did)."""
    rows = [] if ab is None else ab.critic
    found = [
        r.cell
        for r in rows
        if (r.architecture, r.loss, r.output) == (architecture, loss, output)
        and (output == "scalar" or r.twin == ab.base)
    ]
    return found[0] if len(found) == 1 else None


def _single_norm_offs(ab: Ablation | None) -> list[AblationCell]:
    """The normalisation cells with exactly one of FN, ON, WN off."""
    cells = [] if ab is None else ab.family("normalisation")
    return [c for c in cells if len(c.changes) == 1 and set(c.changes) <= set(NORM_FIELDS.values())]


def _simba_ce_best(ab: Ablation | None) -> Finding:
    paper = "Simba + CE is the best of the Simba/MLP × CE/MSE critics"
    base = _critic(ab, "simba", "ce")
    others = [_critic(ab, "simba", "mse"), _critic(ab, "mlp", "ce"), _critic(ab, "mlp", "mse")]
    if base is None or any(o is None for o in others):
        return Finding(paper, "the 2 × 2 did not run whole", UNMEASURED)
    verdicts = [order(base.estimate, o.estimate) for o in others]
    verdict = every(verdicts)
    shows = "; ".join([_cell(base, "Simba + CE"), *(_cell(o) for o in others)])
    return Finding(paper, shows, verdict)


def _ce_largest(ab: Ablation | None) -> Finding:
    paper = (
        "the categorical critic is the largest single gain: switching CE to MSE costs more "
        "than switching off any one normalisation or the Simba networks"
    )
    mse, mlp = _critic(ab, "simba", "mse"), _critic(ab, "mlp", "ce")
    singles = _single_norm_offs(ab) + ([mlp] if mlp is not None else [])
    if mse is None or len(singles) < 4:
        return Finding(
            paper, "Simba + MSE, the three single normalisations or MLP + CE missing", UNMEASURED
        )
    # "costs more" = the MSE cell's score is below each other single ablation's
    verdicts = [order(s.estimate, mse.estimate) for s in singles]
    verdict = every(verdicts)
    shows = "; ".join([_cell(mse, "Simba + MSE"), *(_cell(s) for s in singles)])
    return Finding(paper, shows, verdict)


def _mlp_ce_vs_simba_mse(ab: Ablation | None) -> Finding:
    paper = "an MLP with CE matches or beats Simba with MSE"
    mlp, mse = _critic(ab, "mlp", "ce"), _critic(ab, "simba", "mse")
    if mlp is None or mse is None:
        return Finding(paper, "MLP + CE or Simba + MSE missing", UNMEASURED)
    shows = f"{_cell(mlp, 'MLP + CE')}; {_cell(mse, 'Simba + MSE')}"
    verdict = (
        AGREES
        if above(mlp.estimate, mse.estimate)
        else (DIFFERS if above(mse.estimate, mlp.estimate) else CONSISTENT)
    )
    return Finding(paper, shows, verdict)


def _on_share(norm: NormAblation | None) -> Finding:
    paper = (
        f"observation normalisation carries ≈{PAPER_ON_SHARE:.0%} of the normalisation gain "
        "(the largest Shapley value)"
    )
    if norm is None:
        return Finding(paper, "not all eight FN/ON/WN subsets ran", UNMEASURED)
    on = norm.shapley["ON"]
    rest = [e for p, e in norm.shapley.items() if p != "ON"]
    verdicts = [order(on, e) for e in rest]
    verdict = every(verdicts)
    share = norm.share("ON")
    shows = "; ".join(f"{p} {_ci(e)}" for p, e in norm.shapley.items()) + (
        f"; ON's share {share:.0%} of v(all) − v(none) = {norm.total:.2f}"
    )
    return Finding(paper, shows, verdict)


def _norms_beat_none(ab: Ablation | None) -> Finding:
    paper = "FN + ON + WN together beat no normalisation"
    cells = [] if ab is None else ab.family("normalisation")
    base = next((c for c in cells if not c.changes), None)
    none = next((c for c in cells if c.changes == {f: False for f in NORM_FIELDS.values()}), None)
    if base is None or none is None:
        return Finding(paper, "the base or its no-normalisation cell missing", UNMEASURED)
    shows = f"{_cell(base, 'all on')}; {_cell(none, 'none')}"
    return Finding(paper, shows, order(base.estimate, none.estimate))


def _vector_like_scalar(ab: Ablation | None) -> Finding:
    paper = "the vector categorical critic is nearly identical to the scalar one"
    vector, scalar = _critic(ab, "simba", "ce", "vector"), _critic(ab, "simba", "ce")
    if vector is None or scalar is None:
        return Finding(paper, "the base's vector twin missing", UNMEASURED)
    shows = f"{_cell(vector, 'vector')}; {_cell(scalar, 'scalar')}"
    apart = above(vector.estimate, scalar.estimate) or above(scalar.estimate, vector.estimate)
    return Finding(paper, shows, DIFFERS if apart else CONSISTENT)


def progress(collection: Collection, ab: Ablation | None, plan: Plan) -> tuple[int, int]:
    """``(trials in, trials planned)`` of the ablation's cells by a sweep file's plan.

    ``plan`` is :func:`momba.report.protocol.read_plan`'s ``{label: (tasks, seeds)}``; a
    cell it does not plan is not counted, a run outside its tasks and seeds neither.
    """
    labels = {c.label for c in (ab.cells if ab is not None else [])} & set(plan)
    planned = sum(len(plan[label][0]) * len(plan[label][1]) for label in labels)
    done = {
        (r.label, r.env_id, r.seed)
        for r in collection.runs
        if r.label in labels and r.env_id in plan[r.label][0] and r.seed in plan[r.label][1]
    }
    return len(done), planned


def findings(
    ab: Ablation | None, norm: NormAblation | None, trials: tuple[int, int] | None = None
) -> list[Finding]:
    """Every finding of the paper's ablations, in the paper's order, read off one root.

    With one seed per task a resampled seed is the seed itself, so an "interval" is a point
    and any gap would pass for a difference: every measured finding is then
    :data:`UNDECIDABLE`, with what the seed shows. ``trials`` (:func:`progress`): while
    fewer than the planned trials are in, every measured finding is :func:`pending`. Over two
    seeds a percentile bootstrap interval spans little more than the two values, so a gap
    between two cells then may be chance; the plan's seeds are what the rule was set for.
    """
    out = [
        _on_share(norm),
        _norms_beat_none(ab),
        _simba_ce_best(ab),
        _ce_largest(ab),
        _mlp_ce_vs_simba_mse(ab),
        _vector_like_scalar(ab),
    ]
    seeds = [c.num_seeds for c in (ab.cells if ab is not None else [])]
    seeds += [score.num_seeds for _, score in (norm.cells.values() if norm is not None else [])]
    if seeds and min(seeds) < 2:
        out = _measured(out, lambda _: UNDECIDABLE)
    if trials is not None and trials[0] < trials[1]:
        out = _measured(out, lambda verdict: pending(*trials, verdict))
    return out


def _measured(out: list[Finding], verdict: Callable[[str], str]) -> list[Finding]:
    """``out`` with each measured finding's verdict replaced by ``verdict(its verdict)``."""
    return [
        f if f.verdict == UNMEASURED else dataclasses.replace(f, verdict=verdict(f.verdict))
        for f in out
    ]


def scale_sentence(tasks: Sequence[str], seeds: Sequence[int], steps: int) -> str:
    """What a root's scale can and cannot support, against the paper's 7 tasks × 10 seeds × 1M.

    ``seeds``: each cell's number of seeds; a spread is said as one (a partly run sweep).
    """
    lo, hi = min(seeds, default=0), max(seeds, default=0)
    said = f"{hi} seed(s)" if lo == hi else f"{lo}–{hi} seeds per cell"
    return (
        f"This root: {len(tasks)} task(s) ({', '.join(tasks)}), {said}, {steps:,} "
        "steps; the paper: 7 tasks, 10 seeds, 1,000,000 steps. Over so few seeds a bootstrap "
        "interval spans little more than the seeds' own values: it can be narrow by chance, "
        "so a gap between two cells is weak evidence that they differ and an overlap no "
        "evidence that they are alike; and an early ranking (before the critics learn the "
        "whole return range) may not be the ranking at the paper's budget."
    )
