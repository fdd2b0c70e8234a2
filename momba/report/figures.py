"""The report's figures (matplotlib, Agg backend), each written as PNG and PDF.

Every function takes numbers already computed by :mod:`momba.report.tables` and
a path *stem* (no suffix); it writes ``stem.png`` and ``stem.pdf`` and returns
both paths. Colours follow the variant, the same in every figure (the reference
is black).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from momba.envs import objective_names
from momba.evaluation import metric_registry
from momba.evaluation.metrics import pareto_front
from momba.report.tables import Analysis

#: Resolution of the PNG files.
DPI = 150
#: Font sizes (points) of panel titles, axis labels, tick labels and legends: readable when a
#: figure is shown at its own size.
TITLE_SIZE, LABEL_SIZE, TICK_SIZE, LEGEND_SIZE = 10, 9, 8, 7


def seeds_text(n: int) -> str:
    """``"1 seed"``, ``"5 seeds"``."""
    return f"{n} seed" if n == 1 else f"{n} seeds"


def ci_note(n: int) -> str:
    """What a legend adds to an estimate over ``n`` seeds: a 1-seed interval is no interval."""
    return "1 seed: no CI" if n == 1 else f"n={n}"


def no_data(ax, clear_ticks: bool = True) -> None:
    """Mark an empty panel: the words "no data" in its centre (and no ticks, unless shared)."""
    ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes, color="grey")
    if clear_ticks:
        ax.set_xticks([])
        ax.set_yticks([])


def suptitle(fig, text: str, width_in: float) -> None:
    """A figure title wrapped to the figure's width, so it never widens the canvas."""
    chars = max(30, int(width_in * 72 / (0.6 * TITLE_SIZE + 1)))  # ~0.6 em per character
    fig.suptitle(textwrap.fill(text, chars), fontsize=TITLE_SIZE + 1)


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend, imported on first use (a lazy boundary)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, stem: Path) -> list[Path]:
    """Write ``fig`` as ``stem.png`` and ``stem.pdf`` (:data:`DPI`), close it, return both.

    The PDF carries no creation date, so the same results give the same bytes (a report
    regenerated over committed results changes only the figures whose data changed).
    """
    plt = pyplot()
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for suffix in (".png", ".pdf"):
        path = stem.with_suffix(suffix)
        metadata = {"CreationDate": None} if suffix == ".pdf" else None
        fig.savefig(path, dpi=DPI, bbox_inches="tight", metadata=metadata)
        paths.append(path)
    plt.close(fig)
    return paths


def colours(labels: Sequence[str], reference: str) -> dict[str, tuple[float, ...]]:
    """A fixed colour per label: black for the reference, distinct hues for the others.

    Up to ten other labels take ``tab10`` (ten distinct hues); more take ``tab20``, whose
    neighbours are a dark and a light shade of one hue, so its even entries come first.
    """
    plt = pyplot()
    others = [label for label in labels if label != reference]
    if len(others) <= 10:
        cmap, order = plt.get_cmap("tab10"), list(range(10))
    else:
        cmap, order = plt.get_cmap("tab20"), list(range(0, 20, 2)) + list(range(1, 20, 2))
    out = {label: cmap(order[i % len(order)]) for i, label in enumerate(others)}
    out[reference] = (0.0, 0.0, 0.0, 1.0)
    return out


def seed_colours(n: int) -> list[tuple[float, ...]]:
    """``n`` RGBA colours, one per seed, from viridis's dark blue to its green.

    viridis's pale yellow end (above 0.75) is hard to see on a white page, so it is left out.
    """
    cmap = pyplot().get_cmap("viridis")
    return [cmap(0.75 * s / max(1, n - 1)) for s in range(n)]


def time_unit(seconds: float) -> tuple[str, float]:
    """The unit a time axis reaching ``seconds`` reads best in, and its length in seconds.

    ``("s", 1)`` up to 10 minutes, ``("min", 60)`` up to 10 hours, ``("h", 3600)`` beyond:
    tick labels then stay below a few hundred.
    """
    if seconds <= 600:
        return "s", 1.0
    if seconds <= 36_000:
        return "min", 60.0
    return "h", 3600.0


def plot_curves(analysis: Analysis, env_id: str, stem: Path) -> list[Path]:
    """Each reported metric (HV, EUM) against steps (or training time) on one task, per variant.

    With ``analysis.x == "step"``, lines are the IQM over seeds at each evaluation step
    common to a variant's seeds; with ``"train_s"``, the IQM over seeds at each time of the
    variant's common time grid (:class:`momba.report.tables.TimeCurve`: each seed read at its
    last evaluation at or before each time, drawn as steps), against training seconds (evaluations
    excluded) in the unit of :func:`time_unit`. Bands are the 95% stratified-bootstrap
    interval.
    """
    plt = pyplot()
    from matplotlib.ticker import EngFormatter

    by_time = analysis.x == "train_s"
    source = analysis.time_curves if by_time else analysis.groups
    labels = [label for label in analysis.labels if (env_id, label) in source]
    if by_time:
        longest = max((source[(env_id, label)].seconds[-1] for label in labels), default=0.0)
        unit, scale = time_unit(float(longest))
    colour = colours(analysis.labels, analysis.reference)
    shown = metric_registry.reported()
    fig, axes = plt.subplots(1, len(shown), figsize=(5.5 * len(shown), 4), squeeze=False)
    for ax, m in zip(axes[0], shown, strict=True):
        metric, name = m.name, m.label
        for label in labels:
            gs = source[(env_id, label)]
            est = gs.curves[metric]
            x = gs.seconds / scale if by_time else gs.group.steps
            y = np.array([e.point for e in est])
            lo = np.array([e.low for e in est])
            hi = np.array([e.high for e in est])
            width = 2.0 if label == analysis.reference else 1.2
            n = len(gs.group.runs)
            marker = "o" if len(x) == 1 else None
            step = "post" if by_time else None  # held between evaluations, never interpolated
            ax.plot(
                x,
                y,
                color=colour[label],
                lw=width,
                marker=marker,
                label=f"{label} ({ci_note(n)})",
                drawstyle="steps-post" if by_time else "default",
            )
            if n > 1:  # one seed has no interval: no band
                ax.fill_between(x, lo, hi, color=colour[label], alpha=0.15, lw=0, step=step)
        if not labels:
            no_data(ax)
        if by_time:
            ax.set_xlabel(f"training time ({unit}), evaluations excluded")
        else:
            ax.set_xlabel("environment steps")
            # 0, 5k, 10k, ..., 1M: full digits run into each other at 20k or 1M steps
            ax.xaxis.set_major_formatter(EngFormatter(sep=""))
        ax.set_ylabel(f"{name} (IQM over seeds)")
        ax.tick_params(labelsize=TICK_SIZE)
        ax.grid(alpha=0.3)
    if labels:
        axes[0, -1].legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=8)
    against = "against training time" if by_time else "training curves"
    fig.suptitle(f"{env_id}: {against} (IQM, 95% CI)")
    return save(fig, stem)


def plot_fronts(analysis: Analysis, env_id: str, stem: Path) -> list[Path]:
    """Final fronts of every variant on one task, all seeds overlaid (one colour per seed).

    Points are the ``returns`` of each seed's evaluation at its group's final step
    (one point per evaluation preference, objectives' undiscounted returns).
    Two objectives give one panel per variant; ``d`` objectives give one row per
    variant with a panel per pair of objectives. Axes are shared.
    """
    plt = pyplot()
    fronts = _final_fronts(analysis, env_id)
    if not any(fronts.values()):
        return []
    d = next(runs for runs in fronts.values() if runs)[0][1].shape[1]
    named = [
        run.objectives
        for label in fronts
        for run in analysis.groups[(env_id, label)].group.runs
        if len(run.objectives) == d
    ]  # the names each run recorded (its env's or config's), else the env id's
    names = list(named[0]) if named else objective_names(env_id, d)
    for label in [lab for lab, runs in fronts.items() if any(r.shape[1] != d for _, r in runs)]:
        analysis.notes.append(f"{env_id} / {label}: fronts with other than {d} objectives")
        del fronts[label]
    pairs = [(i, j) for i in range(d) for j in range(i + 1, d)]
    if len(pairs) == 1:
        cols = min(4, len(fronts))
        rows = math.ceil(len(fronts) / cols)
        cells = [(label, pairs[0], k) for k, label in enumerate(fronts)]
    else:
        cols, rows = len(pairs), len(fronts)
        cells = [
            (label, pair, r * cols + c)
            for r, label in enumerate(fronts)
            for c, pair in enumerate(pairs)
        ]
    share = "all" if len(pairs) == 1 else "col"  # a column per pair of objectives
    width = max(4.2 * cols, 5.0)  # one panel still leaves room for a readable title
    fig, axes = plt.subplots(
        rows,
        cols,
        figsize=(width, 3.6 * rows + 0.6),
        squeeze=False,
        sharex=share,
        sharey=share,
        layout="constrained",
    )
    flat = axes.ravel()
    for label, (i, j), k in cells:
        ax = flat[k]
        runs = fronts[label]
        for c, (seed, returns) in zip(seed_colours(len(runs)), runs, strict=True):
            ax.scatter(
                returns[:, i], returns[:, j], s=6, color=c, alpha=0.5, lw=0, label=f"seed {seed}"
            )
            nd = pareto_front(returns)
            ax.scatter(nd[:, i], nd[:, j], s=16, facecolors="none", edgecolors=[c], lw=0.7)
        if not runs:
            no_data(ax, clear_ticks=False)  # the axes are shared with the other panels
        title = f"{label} ({seeds_text(len(runs))})"
        if len(pairs) > 1:  # a row per variant: each panel names its pair, the first the variant
            pair = f"{names[j]} vs {names[i]}"
            title = f"{title}: {pair}" if k % cols == 0 else pair
        ax.set_title(title, fontsize=TITLE_SIZE)
        ax.set_xlabel(f"{names[i]} return", fontsize=LABEL_SIZE)
        ax.set_ylabel(f"{names[j]} return", fontsize=LABEL_SIZE)
        ax.tick_params(labelsize=TICK_SIZE)
        ax.grid(alpha=0.3)
    first = next(flat[k] for label, _, k in cells if fronts[label])
    first.legend(fontsize=LEGEND_SIZE, loc="best", markerscale=1.5)
    for ax in flat[len(cells) :]:
        ax.set_visible(False)
    suptitle(
        fig,
        f"{env_id}: final fronts, all seeds overlaid (colour = seed, rings = non-dominated)",
        width,
    )
    return save(fig, stem)


def _final_fronts(analysis: Analysis, env_id: str) -> dict[str, list[tuple[int, np.ndarray]]]:
    """``{label: [(seed, (m, d) finite returns)]}`` at each group's final step on ``env_id``.

    A run without that front file adds a note; a variant without any front keeps an empty
    list (it still gets a "no data" panel).
    """
    fronts: dict[str, list[tuple[int, np.ndarray]]] = {}
    for label in analysis.labels:
        gs = analysis.groups.get((env_id, label))
        if gs is None:
            continue
        fronts[label] = []  # a variant without any front still gets a ("no data") panel
        for run in gs.group.runs:
            arrays = run.front(gs.group.final_step)
            if arrays is None:
                analysis.notes.append(
                    f"{run.path}: no front file for step {gs.group.final_step}; not plotted"
                )
                continue
            returns = np.asarray(arrays["returns"], dtype=np.float64)
            returns = returns[np.isfinite(returns).all(axis=1)]
            if len(returns):
                fronts.setdefault(label, []).append((run.seed, returns))
    return fronts


def plot_aggregate(analysis: Analysis, stem: Path) -> list[Path]:
    """Aggregate normalised HV and EUM per variant: IQM dots with 95% interval bars."""
    plt = pyplot()
    colour = colours(analysis.labels, analysis.reference)
    shown = [m.name for m in metric_registry.reported()]
    rows = max(len(analysis.aggregate[m]) for m in shown)
    fig, axes = plt.subplots(
        1, len(shown), figsize=(5 * len(shown), 0.35 * rows + 1.2), squeeze=False
    )
    for ax, metric in zip(axes[0], shown, strict=True):
        entries = analysis.aggregate[metric]
        for y, row in enumerate(entries):
            e = row.estimate
            ax.errorbar(
                e.point,
                y,
                xerr=[[e.point - e.low], [e.high - e.point]],
                fmt="o",
                color=colour[row.label],
                capsize=3,
            )
        if not entries:
            no_data(ax)
        ticks = [r.label + (" (1 seed: no CI)" if r.num_seeds == 1 else "") for r in entries]
        ax.set_yticks(range(len(entries)), ticks, fontsize=8)
        ax.invert_yaxis()
        ax.axvline(1.0, color="grey", lw=0.8, ls="--")
        ax.set_xlabel(f"normalised {metric_registry.METRICS[metric].short} (IQM, 95% CI)")
        ax.grid(alpha=0.3, axis="x")
    fig.suptitle(f"Aggregate over tasks, normalised by {analysis.reference!r}")
    fig.tight_layout()
    return save(fig, stem)


def plot_profiles(analysis: Analysis, stem: Path) -> list[Path]:
    """Performance profiles of normalised HV on the counted tasks (rliable), with 95% bands.

    For each threshold tau, the fraction of all (seed, task) normalised HVs above tau
    (:attr:`momba.report.benchmark.Benchmark.profiles`); a dotted line at tau = 1, the
    reference's mean.
    """
    plt = pyplot()
    b = analysis.benchmark
    colour = colours(list(b.profiles), analysis.reference)
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, (frac, low, high) in b.profiles.items():
        width = 2.0 if label == analysis.reference else 1.2
        ax.plot(b.taus, frac, color=colour[label], lw=width, label=label)
        ax.fill_between(b.taus, low, high, color=colour[label], alpha=0.15, lw=0)
    ax.axvline(1.0, color="grey", ls=":", lw=1)
    ax.set_xscale("log")  # the thresholds are log-spaced: ratios span orders of magnitude
    ax.set_xlabel(f"normalised HV τ (HV over {analysis.reference}'s mean)", fontsize=LABEL_SIZE)
    ax.set_ylabel("fraction of runs with score > τ", fontsize=LABEL_SIZE)
    ax.tick_params(labelsize=TICK_SIZE)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=LEGEND_SIZE)
    n = f"{len(b.counted)} tasks × {b.required_seeds} seeds"
    ax.set_title(f"performance profiles ({n}; 95% CI)", fontsize=TITLE_SIZE)
    return save(fig, stem)
