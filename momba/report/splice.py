"""Report sections kept inside a document (docs/results.md) and regenerated in place.

A document marks a generated section with two HTML comments naming the command that makes
it::

    <!-- begin: momba report results/learning --reference capql-mb -->
    ...the section, written by the command...
    <!-- end: momba report results/learning --reference capql-mb -->

(``--x train_s`` and the other options that change the section are part of the command where
they are given: ``momba.report.cli``'s ``_splice_command``.)

:func:`splice` replaces what lies between them; :func:`marked` reads it back (the test of
the committed results compares the two). The section is :func:`report_section`: the
benchmark tables and the per-step tables (for a root with an ablation of its reference and
no ``--compare``: the ablation tables and the paper's findings instead), or with ``--x
train_s`` the HV at equal training time, without its heading; its intervals come from the
seeded bootstrap, so it is exactly reproducible from the run folders.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from momba.experiments.cpu_load import BESIDE_SHARE, LOG_NAME, read_log
from momba.report import stats
from momba.report.collect import collect
from momba.report.protocol import cpu_text
from momba.report.records import build_tables
from momba.report.sections import equal_time_markdown, per_step_markdown
from momba.report.sections_ablation import (
    ablation_markdown,
    findings_markdown,
    norm_ablation_markdown,
)
from momba.report.sections_bench import benchmark_markdown, digest_markdown
from momba.report.tables import analyse


def markers(command: str) -> tuple[str, str]:
    """The begin and end comment lines of the section made by ``command``."""
    return f"<!-- begin: {command} -->", f"<!-- end: {command} -->"


def _bounds(lines: list[str], command: str, document: Path) -> tuple[int, int]:
    begin, end = markers(command)
    if lines.count(begin) != 1 or lines.count(end) != 1:
        raise ValueError(
            f"{document} must hold the line {begin!r} once and {end!r} once after it; "
            f"found {lines.count(begin)} and {lines.count(end)}"
        )
    a, b = lines.index(begin), lines.index(end)
    if b < a:
        raise ValueError(f"{document}: {end!r} comes before {begin!r}; allowed: begin first")
    return a, b


def marked(document: str | Path, command: str) -> list[str]:
    """The lines of ``document`` between the markers of ``command`` (markers excluded).

    Raises:
        ValueError: one line, when the markers are missing, repeated or out of order.
    """
    document = Path(document)
    lines = document.read_text().splitlines()
    a, b = _bounds(lines, command, document)
    return lines[a + 1 : b]


def splice(document: str | Path, command: str, section: list[str]) -> bool:
    """Replace the lines between the markers of ``command`` in ``document`` by ``section``.

    Args:
        document: the Markdown file.
        command: the command the markers name.
        section: the new lines (without newlines; a part may hold several lines).

    Returns:
        Whether the file changed.

    Raises:
        ValueError: one line, when the markers are missing, repeated or out of order.
    """
    document = Path(document)
    text = document.read_text()
    lines = text.splitlines()
    a, b = _bounds(lines, command, document)
    new = [*lines[: a + 1], *"\n".join(section).splitlines(), *lines[b:]]
    out = "\n".join(new) + ("\n" if text.endswith("\n") else "")
    if out == text:
        return False
    document.write_text(out)
    return True


def report_section(
    root: str | Path,
    reference: str,
    x: str = "step",
    *,
    reps: int | None = None,
    seed: int | None = None,
    digest: bool = False,
    **bench: Any,
) -> list[str]:
    """The section of ``momba report ROOT --reference REFERENCE [OPTIONS]`` a document keeps.

    ``x="step"``: :func:`momba.report.page.benchmark_markdown` (docs/protocol.md §4–§6) then
    :func:`momba.report.page.per_step_markdown` (the scores at each evaluation step), or for a
    root with an ablation of its reference and no ``compare`` its studies
    (:func:`_ablation_parts`);
    ``x="train_s"``: :func:`momba.report.page.equal_time_markdown` (HV at equal training
    time). Each without its ``##`` heading (the document has its own), trailing blank lines
    dropped, then :func:`provenance_lines`. The intervals come from the seeded bootstrap
    (``reps``, ``seed``: the report's defaults), so the section is exactly reproducible from
    the run folders (and the throughput file).

    Args:
        root: the results root.
        reference: ``--reference``.
        x: ``--x``.
        reps: ``--reps`` (default :data:`momba.report.stats.DEFAULT_REPS`).
        seed: ``--seed`` (default :data:`momba.report.stats.DEFAULT_SEED`).
        digest: ``--digest``: only :func:`momba.report.page.digest_markdown` (the claims and
            the HV ratios at the reference's last step), without the provenance table.
        **bench: the benchmark tables' settings (:func:`momba.report.tables.analyse`).

    Raises:
        ValueError: one line, for an ``x`` outside :data:`momba.report.X_AXES` or a
            ``reference`` that labels no finished run under ``root``.
    """
    reps = stats.DEFAULT_REPS if reps is None else reps
    seed = stats.DEFAULT_SEED if seed is None else seed
    # with --x train_s no interval is shown: skip the bootstrap
    analysis = analyse(
        collect(root),
        reference=reference,
        reps=reps if x == "step" else 1,
        seed=seed,
        x=x,
        **bench,
    )
    if digest:
        return "\n".join(digest_markdown(analysis)).strip("\n").splitlines()
    # an ablation's root keeps its studies; --compare names the methods of a benchmark
    # (results/xqc: momba-xqc-cpu differs from momba-cpu in agent fields only, as a cell would)
    if x == "step" and analysis.ablation is not None and not bench.get("compare"):
        parts = _ablation_parts(analysis)
    elif x == "step":
        parts = [
            *benchmark_markdown(analysis)[1:],
            "**Scores at each evaluation step.**",
            *per_step_markdown(analysis)[1:],
        ]
    else:
        parts = equal_time_markdown(analysis, table_link=False)[1:]
    lines = "\n".join(parts).strip("\n").splitlines()
    return [*lines, "", *provenance_lines(root)]


def _ablation_parts(analysis: Any) -> list[str]:
    """The ablation sections a document keeps of a root with an ablation of its reference.

    Cells, Shapley values, critic type and the paper's findings, one heading level down and
    without figures (they stay in the report folder).
    """
    tables, out = build_tables(analysis), Path(".")
    lines = [
        *norm_ablation_markdown(analysis, tables, None, out),
        *ablation_markdown(analysis, tables, None, out),
        *findings_markdown(analysis, tables),
    ]
    return ["#" + line if line.startswith("## ") else line for line in lines]


def provenance_lines(root: str | Path) -> list[str]:
    """A Markdown table of where each run folder under ``root`` was made.

    One row per folder holding a ``config.json`` (sorted by path): its path under ``root``,
    the commit it ran at, and the CPU (model, cores, the widest vector instruction set
    among AVX-512 and AVX2), from the ``provenance`` record (``momba.provenance``). With a
    load log (``ROOT/cpu_load.csv``, :mod:`momba.experiments.cpu_load`), a column says how
    much of the CPU other processes took while the trial trained, over how long the log saw it.
    """
    root = Path(root)
    log = root / LOG_NAME
    loads = read_log(log) if log.is_file() else None
    head = ["trial", "commit", "CPU"] + ([] if loads is None else ["other work (logged)"])
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for config in sorted(root.rglob("config.json")):
        record = json.loads(config.read_text()).get("provenance") or {}
        git, cpu = record.get("git") or {}, record.get("cpu") or {}
        commit = (git.get("commit") or "?")[:7] + (" (dirty)" if git.get("dirty") else "")
        trial = config.parent.relative_to(root).as_posix()
        cells = [f"`{trial}`", commit, cpu_text(cpu)]
        if loads is not None:
            load = loads.get(trial)
            cells.append(
                "not logged"
                if load is None
                else f"{load.other_share:.0%} ({load.seconds / 60:.0f} min)"
                + (" ⚠" if load.beside_other_work else "")
            )
        rows.append("| " + " | ".join(cells) + " |")
    intro = "Where each trial was made (`config.json`'s provenance)"
    if loads is not None:
        intro += (
            f", and other processes' mean share of the CPU while it trained (`{LOG_NAME}`; ⚠ "
            f"above {BESIDE_SHARE:.0%}, beside other work)"
        )
    return [intro + ":", "", *rows]
