"""Preference vectors on the probability simplex.

A preference ω ∈ R^d weights the d objectives of a multi-objective MDP; it
lies on the simplex Ω = {ω ≥ 0, Σ ω = 1} (SPEC §1). This module builds the
evaluation preferences of SPEC §4 and validates user-given preferences.
"""

from __future__ import annotations

import functools

import numpy as np

#: Tolerance used when checking that a preference sums to one.
SIMPLEX_ATOL = 1e-6


@functools.lru_cache(maxsize=32)
def _energy_directions(d: int, n: int) -> np.ndarray:
    # Riesz s-energy directions (the construction morl-baselines and pymoo use),
    # with pymoo's fixed seed so the set is deterministic.
    from pymoo.util.ref_dirs import get_reference_directions

    dirs = get_reference_directions("energy", d, n, seed=1)
    dirs = np.clip(np.asarray(dirs, dtype=np.float64), 0.0, None)
    return dirs / dirs.sum(axis=1, keepdims=True)


def min_preferences(d: int) -> int:
    """The fewest evaluation preferences a ``d``-objective task allows: ``max(2, d)``.

    Two points are the least a front needs; for ``d >= 3`` the energy set must also hold
    the ``d`` simplex corners. ``eval_prefs`` / ``--eval-prefs`` follow this rule everywhere.
    """
    return max(2, int(d))


def check_num_preferences(
    n: int, d: int | None, name: str = "eval_prefs", env_id: str | None = None
) -> int:
    """Check a number of evaluation preferences before anything is built.

    Args:
        n: the number asked for.
        d: the task's number of objectives, or ``None`` when it is not known yet (then only
            ``n >= 2`` is checked).
        name: how the user wrote it, e.g. ``"--eval-prefs"`` or ``"eval_prefs"``.
        env_id: the env, named in the message.

    Returns:
        ``n``.

    Raises:
        ValueError: one line with the real minimum, :func:`min_preferences` ``(d)``.
    """
    sep = " " if name.startswith("-") else "="
    low = min_preferences(d if d is not None else 2)
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < low:
        if d is None:
            allowed = "an integer >= 2 (and >= the env's number of objectives)"
        else:
            task = f"{env_id} has {d} objectives" if env_id else f"{d} objectives"
            allowed = f"an integer >= {low} ({task}; the minimum is max(2, objectives))"
        raise ValueError(f"{name}{sep}{n!r} is invalid; allowed: {allowed}")
    return int(n)


def equally_spaced_preferences(d: int, n: int = 100) -> np.ndarray:
    """Return ``n`` well-spread preferences on the ``d``-simplex (SPEC §4).

    For ``d == 2`` the set is exactly ``ω_k = (k/(n-1), 1 - k/(n-1))`` for
    ``k = 0 .. n-1``. For ``d >= 3`` it is the Riesz s-energy set of pymoo
    (seed 1), which contains the ``d`` simplex corners, renormalised so each
    row sums to one. The result is deterministic.

    Args:
        d: number of objectives, ``d >= 2``.
        n: number of preferences, ``n >= d`` (and ``n >= 2``).

    Returns:
        Array of shape ``(n, d)``, float64, rows on the simplex.
    """
    if not isinstance(d, int | np.integer) or d < 2:
        raise ValueError(f"number of objectives d={d!r} is invalid; allowed: an integer >= 2")
    if not isinstance(n, int | np.integer) or n < min_preferences(d):
        raise ValueError(
            f"number of preferences n={n!r} is invalid; allowed: an integer >= "
            f"{min_preferences(d)} (max(2, d) for d={d} objectives)"
        )
    if d == 2:
        k = np.arange(n, dtype=np.float64) / (n - 1)
        return np.stack([k, 1.0 - k], axis=1)
    return _energy_directions(int(d), int(n)).copy()


def validate_preferences(preferences: np.ndarray | list, reward_dim: int) -> np.ndarray:
    """Check preferences and return them as a float64 array of shape ``(n, d)``.

    Args:
        preferences: one preference of shape ``(d,)`` or many of shape ``(n, d)``.
        reward_dim: the number of objectives ``d`` the environment has.

    Returns:
        The preferences as float64, shape ``(n, d)`` (a single one becomes ``(1, d)``).

    Raises:
        ValueError: one line naming the bad value, when a preference has the wrong
            length, a negative or non-finite entry, or does not sum to 1.
    """
    w = np.asarray(preferences, dtype=np.float64)
    if w.ndim == 1:
        w = w[None, :]
    if w.ndim != 2 or w.shape[1] != reward_dim:
        raise ValueError(
            f"preference of shape {np.shape(preferences)} is invalid; allowed: length "
            f"{reward_dim} (one per objective), or an (n, {reward_dim}) array"
        )
    if w.shape[0] == 0:
        raise ValueError("no preferences given; allowed: at least one preference")
    for row in w:
        if not np.all(np.isfinite(row)) or np.any(row < 0):
            raise ValueError(
                f"preference {row.tolist()} is invalid; allowed: non-negative finite weights"
            )
        if abs(row.sum() - 1.0) > SIMPLEX_ATOL:
            raise ValueError(
                f"preference {row.tolist()} sums to {row.sum():.6g}; allowed: weights summing to 1"
            )
    return w
