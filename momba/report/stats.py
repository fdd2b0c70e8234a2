"""Statistics of the report: IQM, means, probability of improvement, profiles, Shapley.

Every interval comes from rliable's :func:`rliable.library.get_interval_estimates`
(stratified bootstrap over runs, percentile intervals). rliable draws its
resampling indices from NumPy's *global* legacy generator (its ``random_state``
argument does not reach them), so each call here seeds that generator with a
fixed ``seed`` and restores its previous state afterwards: the same scores
always give the same intervals, whatever else the process did before.

The statistic handed to rliable is :func:`trimmed_iqm`, the same number as
rliable's ``metrics.aggregate_iqm`` (``scipy.stats.trim_mean(x, 0.25)``) but
vectorised: scipy's per-call overhead (about 1 ms) times 2000 replications times
every variant made reports of a full study take minutes.

Score matrices follow rliable's layout: shape ``(num_runs, num_tasks)``, one row
per seed and one column per task (or, for a training curve, per evaluation step).
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import sys
import types
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from momba.deploy.extras import missing
from momba.report.scores import (
    at_or_before,
    label_order,
    normalise,
    shapley_values,
    trimmed_iqm,
)

#: The score arithmetic lives in :mod:`momba.report.scores`; these names stay importable here.
__all__ = [
    "CONFIDENCE",
    "DEFAULT_REPS",
    "DEFAULT_SEED",
    "METHOD",
    "Estimate",
    "at_or_before",
    "bootstrap",
    "columnwise_iqm_ci",
    "columnwise_iqm_ci_by",
    "import_rliable",
    "iqm",
    "iqm_ci",
    "label_order",
    "mean_ci",
    "normalise",
    "pairwise_improvement",
    "performance_profiles",
    "probability_of_improvement",
    "shapley_values",
    "trimmed_iqm",
]

#: Bootstrap replications of the report (rliable's notebooks use 2000 or more).
DEFAULT_REPS = 2000
#: Seed of NumPy's global generator for every bootstrap, so reports are deterministic.
DEFAULT_SEED = 0
#: Coverage of every confidence interval.
CONFIDENCE = 0.95
#: rliable's interval method: percentiles of the bootstrap distribution.
METHOD = "percentile"

_RLIABLE: tuple[Any, Any] | None = None


def import_rliable() -> tuple[Any, Any]:
    """``(rliable.library, rliable.metrics)``, working around two packaging breakages.

    rliable 1.2 imports ``arch.bootstrap``. ``import arch`` runs ``arch/__init__``,
    which imports ``arch.univariate``; with arch 7.x and pandas >= 3 that module
    fails at import time (a changed pandas decorator), although the bootstrap
    code that rliable uses works. In that case ``arch`` is registered as a bare
    namespace of its own folder so that ``arch.bootstrap`` imports alone. arch 8
    no longer accepts the ``random_state`` keyword that rliable 1.2 always
    passes, so it is refused with a one-line message (install ``arch<8``).

    Raises:
        ValueError: one line naming ``pip install -e ".[report]"`` when rliable or arch is
            not installed (they are the ``report`` extra, not the core install).
    """
    global _RLIABLE
    if _RLIABLE is not None:
        return _RLIABLE
    try:
        import arch  # noqa: F401
    except ImportError as e:  # the report extra is not installed
        raise missing("arch", "report", "momba report", e.name) from None
    except TypeError:
        spec = importlib.util.find_spec("arch")
        if spec is None or not spec.submodule_search_locations:
            raise
        bare = types.ModuleType("arch")
        bare.__path__ = list(spec.submodule_search_locations)
        sys.modules["arch"] = bare
    from arch._version import version as arch_version

    if int(str(arch_version).split(".")[0]) >= 8:
        raise ImportError(
            f"arch {arch_version} is installed; rliable 1.2 needs arch < 8 "
            "(pip install 'arch>=7,<8')"
        )
    try:
        from rliable import library, metrics
    except ImportError as e:
        raise missing("rliable", "report", "momba report", e.name) from None

    _RLIABLE = (library, metrics)
    return _RLIABLE


@contextlib.contextmanager
def _seeded_global_rng(seed: int) -> Iterator[None]:
    """Seed NumPy's global legacy generator for the block, then restore its state."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A point estimate with its confidence interval (same units as the scores).

    Attributes:
        point: the statistic on the observed scores.
        low: lower end of the 95% interval.
        high: upper end of the 95% interval.
    """

    point: float
    low: float
    high: float

    def to_dict(self, prefix: str = "") -> dict[str, float]:
        """``{prefix + "iqm", prefix + "ci_low", prefix + "ci_high"}``."""
        return {
            f"{prefix}iqm": self.point,
            f"{prefix}ci_low": self.low,
            f"{prefix}ci_high": self.high,
        }


def iqm(scores: np.ndarray | Sequence[float]) -> float:
    """Interquartile mean of all entries (rliable's ``aggregate_iqm``).

    The mean of the middle 50%: ``scipy.stats.trim_mean(x, 0.25)`` over the
    flattened scores.
    """
    _, metrics = import_rliable()
    return float(metrics.aggregate_iqm(np.asarray(scores, dtype=np.float64)))


def _check_reps(reps: int) -> None:
    if not isinstance(reps, int | np.integer) or reps < 1:
        raise ValueError(f"reps={reps!r} is invalid; allowed: an integer >= 1")


def bootstrap(
    scores: np.ndarray | list[np.ndarray],
    func: Callable[..., np.ndarray],
    reps: int = DEFAULT_REPS,
    seed: int = DEFAULT_SEED,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point estimates and 95% stratified-bootstrap intervals of ``func`` (rliable).

    Args:
        scores: a ``(num_runs, num_tasks)`` matrix (runs are resampled within each
            task column), or a list of such matrices resampled independently
            (then ``func`` takes them as separate arguments).
        func: maps the scores to a 1-D array of statistics.
        reps: bootstrap replications.
        seed: seed of the global generator rliable draws from.

    Returns:
        ``(point, low, high)``, 1-D arrays of the length of ``func``'s output.
    """
    _check_reps(reps)
    library, _ = import_rliable()
    with _seeded_global_rng(seed):
        points, intervals = library.get_interval_estimates(
            {"scores": scores},
            func,
            method=METHOD,
            reps=int(reps),
            confidence_interval_size=CONFIDENCE,
        )
    point = np.asarray(points["scores"], dtype=np.float64).reshape(-1)
    interval = np.asarray(intervals["scores"], dtype=np.float64).reshape(2, -1)
    return point, interval[0], interval[1]


def iqm_ci(scores: np.ndarray, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED) -> Estimate:
    """IQM over all runs and tasks with its stratified-bootstrap 95% interval.

    Args:
        scores: ``(num_runs, num_tasks)`` scores (e.g. normalised HV); a 1-D array
            is one task.
        reps: bootstrap replications.
        seed: bootstrap seed.

    Returns:
        The :class:`Estimate`.
    """
    matrix = _as_matrix(scores)
    point, low, high = bootstrap(matrix, lambda x: np.array([trimmed_iqm(x)]), reps=reps, seed=seed)
    return Estimate(float(point[0]), float(low[0]), float(high[0]))


def columnwise_iqm_ci(
    scores: np.ndarray, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED
) -> list[Estimate]:
    """IQM over runs of each column separately, each with its bootstrap 95% interval.

    One rliable call resamples the runs of every column independently, so each
    column's interval is that column's own bootstrap over seeds (the per-task
    table and the training-curve bands).

    Args:
        scores: ``(num_runs, num_columns)``.
        reps: bootstrap replications.
        seed: bootstrap seed.

    Returns:
        One :class:`Estimate` per column.
    """
    matrix = _as_matrix(scores)
    point, low, high = bootstrap(
        matrix,
        lambda x: np.atleast_1d(trimmed_iqm(x, axis=0)),
        reps=reps,
        seed=seed,
    )
    return [
        Estimate(float(p), float(lo), float(hi)) for p, lo, hi in zip(point, low, high, strict=True)
    ]


def _as_matrix(scores: np.ndarray) -> np.ndarray:
    matrix = np.asarray(scores, dtype=np.float64)
    if matrix.ndim == 1:
        matrix = matrix[:, None]
    if matrix.ndim != 2 or matrix.size == 0:
        raise ValueError(
            f"scores of shape {matrix.shape} are invalid; allowed: a non-empty "
            "(num_runs, num_tasks) matrix"
        )
    return matrix


def mean_ci(
    scores: np.ndarray, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED
) -> list[Estimate]:
    """Mean over runs of each column, each with its 95% percentile-bootstrap interval over runs.

    docs/protocol.md §4's per-task statistic: the mean over seeds of HV (or EUM) at one
    step, the interval from resampling the seeds (rliable's stratified bootstrap, so each
    column is resampled on its own).

    Args:
        scores: ``(num_runs, num_columns)``; a 1-D array is one column.
        reps: bootstrap replications.
        seed: bootstrap seed.

    Returns:
        One :class:`Estimate` per column (its ``point`` is the mean).
    """
    matrix = _as_matrix(scores)
    point, low, high = bootstrap(matrix, lambda x: x.mean(axis=0), reps=reps, seed=seed)
    return [
        Estimate(float(p), float(lo), float(hi)) for p, lo, hi in zip(point, low, high, strict=True)
    ]


def pairwise_improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) of each task column: the fraction of (x, y) run pairs with x > y, ties 1/2.

    Equal to rliable's ``metrics.probability_of_improvement`` on each column alone (the
    Mann-Whitney U over ``num_runs_x * num_runs_y``; 1/2 where the columns are equal), and
    exact: the counts are multiples of 1/2, so both divide the same number.

    Args:
        x: ``(num_runs_x, num_tasks)`` scores.
        y: ``(num_runs_y, num_tasks)`` scores, the same tasks in the same columns.

    Returns:
        ``(num_tasks,)`` probabilities in [0, 1].
    """
    a, b = x[:, None, :], y[None, :, :]
    return ((a > b) + 0.5 * (a == b)).mean(axis=(0, 1))


def probability_of_improvement(
    x: np.ndarray, y: np.ndarray, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED
) -> tuple[list[Estimate], Estimate]:
    """P(X > Y) per task and its mean over tasks, each with a 95% stratified-bootstrap interval.

    Per task it is rliable's ``metrics.probability_of_improvement`` on that task's column:
    the Mann-Whitney U of X over Y divided by ``num_runs_x * num_runs_y``, i.e. the fraction
    of (x, y) seed pairs with x > y, ties counting 1/2 (:func:`pairwise_improvement`, the
    same numbers, counted for every task at once instead of one scipy call per task and
    replication, which took most of a report's time). The aggregate is the mean over tasks
    (rliable's definition on the whole matrices). The runs of X and of Y are resampled
    independently within each task (rliable's ``get_interval_estimates`` on the pair), as
    in rliable's own notebooks.

    Args:
        x: ``(num_runs_x, num_tasks)`` scores of the variant.
        y: ``(num_runs_y, num_tasks)`` scores of the reference, the same tasks in the same
            columns.
        reps: bootstrap replications.
        seed: bootstrap seed.

    Returns:
        ``(per_task, aggregate)``: one :class:`Estimate` per column, and the mean over them.
    """
    x, y = _as_matrix(x), _as_matrix(y)
    if x.shape[1] != y.shape[1]:
        raise ValueError(
            f"scores of shapes {x.shape} and {y.shape} are invalid; allowed: the same "
            "number of task columns"
        )

    def per_task(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        values = pairwise_improvement(a, b)
        return np.array([*values, np.mean(values)], dtype=np.float64)

    point, low, high = bootstrap([x, y], per_task, reps=reps, seed=seed)
    out = [
        Estimate(float(p), float(lo), float(hi)) for p, lo, hi in zip(point, low, high, strict=True)
    ]
    return out[:-1], out[-1]


def performance_profiles(
    scores: Mapping[str, np.ndarray],
    taus: np.ndarray,
    reps: int = DEFAULT_REPS,
    seed: int = DEFAULT_SEED,
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Score distributions (performance profiles) with 95% bootstrap bands (rliable).

    rliable's ``library.create_performance_profile``: for each threshold tau, the fraction
    of all (run, task) scores above tau, the band from the stratified bootstrap of runs.
    The fraction is rliable's own score distribution counted for every tau at once
    (:func:`_score_distribution`), not one ``np.vectorize`` call per tau and replication.

    Args:
        scores: ``{label: (num_runs, num_tasks) normalised scores}``.
        taus: ``(K,)`` thresholds (the scores' units).
        reps: bootstrap replications.
        seed: bootstrap seed.

    Returns:
        ``{label: (fraction, low, high)}``, each ``(K,)``.
    """
    _check_reps(reps)
    library, _ = import_rliable()
    matrices = {label: _as_matrix(m) for label, m in scores.items()}
    with _seeded_global_rng(seed):
        profiles, bands = library.create_performance_profile(
            matrices,
            np.asarray(taus, dtype=np.float64),
            custom_profile_func=_score_distribution,
            method=METHOD,
            reps=int(reps),
            confidence_interval_size=CONFIDENCE,
        )
    return {
        label: (
            np.asarray(profiles[label], dtype=np.float64),
            np.asarray(bands[label][0], dtype=np.float64),
            np.asarray(bands[label][1], dtype=np.float64),
        )
        for label in matrices
    }


def _score_distribution(scores: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """``(K,)``: for each tau, the fraction of all ``scores`` above it.

    rliable's ``library.run_score_deviation`` at each of the ``(K,)`` ``taus``.
    """
    return (np.asarray(scores).reshape(-1, 1) > taus).mean(axis=0)


def columnwise_iqm_ci_by(
    matrices: Mapping[str, np.ndarray], reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED
) -> dict[str, list[Estimate]]:
    """:func:`columnwise_iqm_ci` of several ``(num_runs, T)`` matrices side by side (one call).

    Returns:
        ``{name: one Estimate per column of that matrix}``, in ``matrices``' order.
    """
    names = list(matrices)
    stacked = np.hstack([matrices[name] for name in names])
    estimates = columnwise_iqm_ci(stacked, reps=reps, seed=seed)
    T = stacked.shape[1] // len(names)
    return {name: estimates[i * T : (i + 1) * T] for i, name in enumerate(names)}
