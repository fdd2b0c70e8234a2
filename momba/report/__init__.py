"""``momba report``: tables and figures from finished run folders.

:func:`write_report` reads every run folder under a results root and writes a
report folder; :func:`add_parser` and :func:`run` are the CLI subcommand.
Modules: :mod:`~momba.report.collect` (reading), :mod:`~momba.report.stats`
(IQM, rliable intervals, Shapley), :mod:`~momba.report.tables` (the numbers),
:mod:`~momba.report.figures` (matplotlib) and :mod:`~momba.report.page` (output).
"""

from momba.report.cli import add_parser, run
from momba.report.page import write_report

__all__ = ["add_parser", "run", "write_report"]
