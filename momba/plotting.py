"""Figures: the Pareto front of one evaluation (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_front(
    returns: np.ndarray,
    preferences: np.ndarray,
    path: str | Path,
    title: str = "",
) -> Path:
    """Scatter the vector returns of an evaluation, coloured by ``ω₁``.

    Non-dominated points are outlined. Two objectives give one panel; ``d ≥ 3``
    gives one panel per pair of objectives.

    Args:
        returns: ``(n, d)`` mean undiscounted returns, one per preference.
        preferences: ``(n, d)`` the preferences that produced them.
        path: output file (``.png`` or ``.pdf``); written atomically.
        title: figure title.

    Returns:
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from momba.evaluation.metrics import pareto_front

    returns = np.asarray(returns)
    d = returns.shape[1]
    pairs = [(i, j) for i in range(d) for j in range(i + 1, d)]
    fig, axes = plt.subplots(1, len(pairs), figsize=(4.2 * len(pairs), 3.8), squeeze=False)
    front = pareto_front(returns)
    for ax, (i, j) in zip(axes[0], pairs, strict=True):
        sc = ax.scatter(returns[:, i], returns[:, j], c=preferences[:, 0], cmap="viridis", s=16)
        ax.scatter(
            front[:, i],
            front[:, j],
            facecolors="none",
            edgecolors="red",
            s=40,
            lw=0.8,
            label="non-dominated",
        )
        ax.set_xlabel(f"objective {i + 1} return")
        ax.set_ylabel(f"objective {j + 1} return")
        ax.grid(alpha=0.3)
    axes[0][0].legend(loc="best", fontsize=8)
    fig.colorbar(sc, ax=axes[0].tolist(), label="ω₁")
    if title:
        fig.suptitle(title)
    from momba.training.files import atomic_open

    path = Path(path)
    with atomic_open(path) as f:
        fig.savefig(f, format=path.suffix.lstrip(".") or "png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path
