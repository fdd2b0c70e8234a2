"""``momba report``: tables and figures from finished run folders.

:func:`write_report` reads every run folder under a results root and writes a
report folder; :func:`add_parser` and :func:`run` are the CLI subcommand.
Modules: :mod:`~momba.report.collect` (reading), :mod:`~momba.report.stats`
(IQM, rliable intervals, Shapley), :mod:`~momba.report.tables` (the numbers),
:mod:`~momba.report.figures` (matplotlib) and :mod:`~momba.report.page` (output).
Names are imported on first use, so ``momba --help`` does not load JAX or matplotlib.
"""

from __future__ import annotations

from momba._lazy import lazy_attributes

#: What ``momba report --x`` draws the training curves against: environment steps, or
#: ``metrics.csv``'s ``train_s`` (cumulative training seconds, evaluations excluded).
X_AXES = ("step", "train_s")

_LAZY = {
    "add_parser": "momba.report.cli",
    "run": "momba.report.cli",
    "write_report": "momba.report.page",
}

__all__ = sorted([*_LAZY, "X_AXES"])
__getattr__ = lazy_attributes(__name__, _LAZY)
