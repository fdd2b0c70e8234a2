"""Which variants and tasks the benchmark's aggregates and claims use (docs/protocol.md §4).

A compared variant is *finished* when it has the required seeds in common with the reference
on every task where the reference has them; an unfinished one (a preset run only where time
allows, or one with a failed trial) waits, so that it never stops a task from counting for
the finished ones (protocol v1.5). A task counts when the reference and every finished
variant share the required seeds there and the reference's mean HV is positive.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from momba.report.benchmark import TaskScore


def finished_variants(
    scores: dict[tuple[str, str], TaskScore],
    all_tasks: Sequence[str],
    reference: str,
    compare: Sequence[str],
    required_seeds: int,
    notes: list[str],
) -> tuple[str, ...]:
    """The finished compared variants, in ``compare``'s order; a note for each other one.

    Finished: ``required_seeds`` seeds in common with the reference on every task where the
    reference has them.
    """
    ref_tasks = {
        env: set(scores[(env, reference)].seeds)
        for env in all_tasks
        if (env, reference) in scores and len(scores[(env, reference)].seeds) >= required_seeds
    }
    finished = []
    for label in compare:
        short = [
            env
            for env, ref_seeds in ref_tasks.items()
            if (env, label) not in scores
            or len(ref_seeds & set(scores[(env, label)].seeds)) < required_seeds
        ]
        if not short:
            finished.append(label)
            continue
        notes.append(
            f"{label}: unfinished (the {required_seeds} seeds on {len(ref_tasks) - len(short)} "
            f"of the {len(ref_tasks)} task(s) where {reference} has them); it waits, and the "
            "other variants' tasks count without it"
        )
    return tuple(finished)


def counted_tasks(
    scores: dict[tuple[str, str], TaskScore],
    all_tasks: Sequence[str],
    members: Sequence[str],
    required_seeds: int,
    notes: list[str],
) -> dict[str, tuple[int, ...]]:
    """``{counted task: its seeds}``, in ``all_tasks``' order.

    A task counts where every member has ``required_seeds`` common seeds and the reference
    (``members[0]``) a mean HV > 0 on them.
    """
    used_seeds = {}
    for env in all_tasks:
        found = [scores.get((env, lab)) for lab in members]
        if any(m is None for m in found):
            continue
        common = sorted(set.intersection(*(set(m.seeds) for m in found)))
        if len(common) < required_seeds:
            continue
        seeds = tuple(common[:required_seeds])
        ref = found[0]
        ref_mean = float(np.mean([h for s, h in zip(ref.seeds, ref.hv, strict=True) if s in seeds]))
        if not ref_mean > 0:
            notes.append(
                f"{env}: {members[0]}'s mean HV at {ref.step} steps is {ref_mean:.4g}, not > 0; "
                "the task cannot be normalised and does not count"
            )
            continue
        used_seeds[env] = seeds
    return used_seeds
