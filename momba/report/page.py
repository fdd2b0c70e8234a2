"""Writing the report folder: ``report.md``, the tables as CSV and JSON, the figures.

Layout of ``REPORT_DIR``::

    report.md                the page: every table inline, every figure linked
    report.json              settings, notes and every table (lists of records)
    tables/NAME.csv          one CSV per table (see :data:`momba.report.records.TABLES`)
    figures/NAME.png, .pdf   the figures

The report is deterministic: the same run folders give byte-identical tables
(fixed bootstrap seed, no timestamps).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from momba.deploy.html import report_fronts_html
from momba.report import figures, figures_studies, fmt, stats
from momba.report.collect import collect, reported
from momba.report.records import (
    BENCH_TABLES,
    TABLES,
    build_tables,
    equal_time_table,
    per_step_table,
)
from momba.report.sections import (
    aggregate_markdown,
    curves_markdown,
    equal_time_markdown,
    fronts_markdown,
    header_markdown,
    last_step_markdown,
    notes_markdown,
    per_step_markdown,
    per_task_markdown,
    unfinished_markdown,
)
from momba.report.sections_ablation import (
    ablation_markdown,
    critic_size_markdown,
    findings_markdown,
    norm_ablation_markdown,
)
from momba.report.sections_bench import (
    benchmark_markdown,
    digest_markdown,
    evaluation_cost_markdown,
)
from momba.report.tables import Analysis, analyse

#: Names re-exported where they were before the page was split (tests, splice, docs).
__all__ = [
    "BENCH_TABLES",
    "TABLES",
    "benchmark_markdown",
    "build_tables",
    "digest_markdown",
    "equal_time_markdown",
    "equal_time_table",
    "evaluation_cost_markdown",
    "last_step_markdown",
    "page_markdown",
    "per_step_markdown",
    "per_step_table",
    "write_report",
]


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    if rows:
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    path.write_text(buf.getvalue())


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(
            f"--out {out} is a file; allowed: a new folder or an earlier report folder"
        )
    if out.is_dir() and any(out.iterdir()) and not (out / "report.md").is_file():
        raise ValueError(
            f"--out {out} already holds other files; allowed: a new or empty folder, or an "
            "earlier report folder (one with report.md), which is rewritten"
        )


def _clean_out(out: Path) -> None:
    for sub, suffixes in (("figures", (".png", ".pdf", ".html")), ("tables", (".csv",))):
        folder = out / sub
        if folder.is_dir():
            for f in folder.iterdir():
                if f.suffix in suffixes:
                    f.unlink()
        folder.mkdir(parents=True, exist_ok=True)


def write_report(
    root: str | Path,
    out: str | Path,
    reference: str | None = None,
    reps: int = stats.DEFAULT_REPS,
    seed: int = stats.DEFAULT_SEED,
    include_incomplete: bool = False,
    x: str = "step",
    **bench: Any,
) -> Path:
    """Read every run folder under ``root`` and write the report folder ``out``.

    Args:
        root: results root, searched recursively for run folders.
        out: report folder: new, empty, or an earlier report (its tables and
            figures are replaced).
        reference: label whose mean final score normalises each task.
        reps: bootstrap replications of every interval.
        seed: seed of the bootstrap.
        include_incomplete: keep unfinished runs (see :func:`momba.report.collect.collect`).
        x: what the training curves are drawn against: ``step`` (environment steps) or
            ``train_s`` (cumulative training time, evaluations excluded).
        **bench: the benchmark tables' settings, as :func:`momba.report.tables.analyse`
            takes them (``compare``, ``curve_of``, ``required_seeds``, ``throughput``,
            ``pace``).

    Returns:
        The path of ``report.md``.

    Raises:
        ValueError: one line, for a bad root, reference, ``reps``, ``out`` or ``x``.
    """
    root, out = Path(root), Path(out)
    _check_out(out)
    collection = collect(root, include_incomplete=include_incomplete)
    analysis = analyse(collection, reference=reference, reps=reps, seed=seed, x=x, **bench)
    _clean_out(out)
    figs = _draw_figures(analysis, out / "figures")
    tables = build_tables(analysis)
    for name, rows in tables.items():
        _write_csv(out / "tables" / f"{name}.csv", rows)
    record = {
        "root": str(root),
        "reference": analysis.reference,  # momba, or the ablation base when none ran
        "bootstrap": {
            "reps": reps,
            "seed": seed,
            "method": f"rliable stratified bootstrap, {stats.METHOD} intervals",
            "confidence": stats.CONFIDENCE,
        },
        "include_incomplete": include_incomplete,
        "x": x,
        "benchmark": _bench_settings(analysis),
        "notes": analysis.notes,
        "figures": {k: [fmt.rel(p, out) for p in v] for k, v in figs.items()},
        "tables": tables,
    }
    (out / "report.json").write_text(json.dumps(record, indent=1, default=float) + "\n")
    page = out / "report.md"
    page.write_text(page_markdown(analysis, tables, figs, out))
    return page


def _draw_figures(analysis: Analysis, fig_dir: Path) -> dict[str, list[Path]]:
    """Every figure of the report into ``fig_dir``: ``{figure key: the files written}``."""
    figs: dict[str, list[Path]] = {}
    for env in analysis.collection.env_ids:
        figs[f"curves/{env}"] = figures.plot_curves(
            analysis, env, fig_dir / f"curves_{fmt.slug(env)}"
        )
        figs[f"fronts/{env}"] = figures.plot_fronts(
            analysis, env, fig_dir / f"fronts_{fmt.slug(env)}"
        )
        page = report_fronts_html(analysis, env, fig_dir / f"fronts_{fmt.slug(env)}.html")
        figs[f"fronts/{env}"] += [page] if page is not None else []
    if any(analysis.aggregate[m] for m in reported()):
        figs["aggregate"] = figures.plot_aggregate(analysis, fig_dir / "aggregate")
    if analysis.benchmark is not None and analysis.benchmark.profiles:
        figs["performance_profiles"] = figures.plot_profiles(
            analysis, fig_dir / "performance_profiles"
        )
    if analysis.norm_ablation is not None:
        figs["shapley"] = figures_studies.plot_shapley(
            analysis.norm_ablation, fig_dir / "norm_shapley"
        )
    if analysis.critic_size[0]:
        figs["critic_size"] = figures_studies.plot_critic_size(
            analysis.critic_size[0], fig_dir / "critic_size"
        )
    if analysis.ablation is not None:
        figs["ablation_cells"] = figures_studies.plot_ablation_cells(
            analysis.ablation, fig_dir / "ablation_cells"
        )
        if len(analysis.ablation.critic) > 1:
            figs["critic_type"] = figures_studies.plot_critic_type(
                analysis.ablation, fig_dir / "critic_type"
            )
    return figs


def _bench_settings(analysis: Analysis) -> dict[str, Any]:
    """The benchmark tables' settings for ``report.json``."""
    b = analysis.benchmark
    if b is None:
        return {}
    tp = b.throughput
    return {
        "compare": list(b.compare),
        "finished": list(b.members),
        "curves": b.curves,
        "required_seeds": b.required_seeds,
        "pace": b.pace,
        "counted": list(b.counted),
        "throughput": None if tp is None else {"path": str(tp.path), "machine": tp.machine},
    }


# ------------------------------------------------------------------ benchmark (protocol)


def page_markdown(
    analysis: Analysis,
    tables: dict[str, list[dict[str, Any]]],
    figs: dict[str, list[Path]],
    out: Path,
) -> str:
    """The whole report page: its sections in order, one function each."""
    sections = [
        header_markdown(analysis, tables),
        unfinished_markdown(analysis),
        notes_markdown(analysis),
        benchmark_markdown(analysis, tables, figs, out),
        aggregate_markdown(analysis, tables, figs, out),
        per_task_markdown(analysis, tables),
        per_step_markdown(analysis, tables["per_step"]),
        equal_time_markdown(analysis, tables["equal_time"]),
        curves_markdown(analysis, figs, out),
        fronts_markdown(analysis, figs, out),
        norm_ablation_markdown(analysis, tables, figs, out),
        critic_size_markdown(analysis, tables, figs, out),
        ablation_markdown(analysis, tables, figs, out),
        findings_markdown(analysis, tables),
    ]
    return "\n".join(line for section in sections for line in section)
