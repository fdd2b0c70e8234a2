"""The report's bootstrap statistics: counted at once against rliable's per-call functions.

Times :func:`momba.report.stats.probability_of_improvement` (all tasks' seed pairs counted
at once) against the same rliable bootstrap of rliable's own ``metrics.probability_of_
improvement`` called once per task, and :func:`momba.report.stats.performance_profiles`
against rliable's default ``np.vectorize`` profile; both pairs in this process, one after
the other, on the same random ``(seeds, tasks)`` scores. Prints seconds, the ratio old/new
and whether the numbers are identical (they must be), with the machine and its load.

    python bench/report_stats.py [--seeds 5] [--tasks 7] [--reps 2000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from momba.provenance import describe_machine
from momba.report import stats


def _timed(fn):
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--tasks", type=int, default=7)
    parser.add_argument("--reps", type=int, default=2000)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    x, y = rng.normal(1.0, 1.0, (2, args.seeds, args.tasks))
    library, metrics = stats.import_rliable()

    def rliable_per_task(a, b):
        values = [
            metrics.probability_of_improvement(a[:, [t]], b[:, [t]]) for t in range(a.shape[1])
        ]
        return np.array([*values, np.mean(values)])

    t_old, old = _timed(lambda: stats.bootstrap([x, y], rliable_per_task, args.reps))
    t_new, (per_task, agg) = _timed(lambda: stats.probability_of_improvement(x, y, args.reps))
    same = [(e.point, e.low, e.high) for e in [*per_task, agg]] == list(zip(*old, strict=True))
    print(
        f"probability of improvement: rliable per call {t_old:.2f} s, counted {t_new:.2f} s, "
        f"ratio {t_old / t_new:.1f}x, identical {same}"
    )
    taus = np.linspace(0.0, 3.0, 101)
    with stats._seeded_global_rng(stats.DEFAULT_SEED):
        t_old, (_, bands) = _timed(
            lambda: library.create_performance_profile(
                {"x": x}, taus, method=stats.METHOD, reps=args.reps
            )
        )
    t_new, profiles = _timed(lambda: stats.performance_profiles({"x": x}, taus, args.reps))
    same = all(np.array_equal(profiles["x"][i + 1], bands["x"][i]) for i in (0, 1))
    print(
        f"performance profile: rliable vectorize {t_old:.2f} s, counted {t_new:.2f} s, "
        f"ratio {t_old / t_new:.1f}x, identical {same}"
    )
    print(describe_machine())


if __name__ == "__main__":
    main()
