"""The report page's benchmark sections (docs/protocol.md §4–§6) and the README's digest."""

from __future__ import annotations

import math
import statistics
from pathlib import Path
from typing import Any

from momba.experiments.cpu_load import BESIDE_SHARE, LOG_NAME
from momba.report import fmt, stats
from momba.report.benchmark import EQUAL_TIME_STEPS, MAX_TASKS_AGAINST, POI_THRESHOLD
from momba.report.records import bench_tables, per_step_table, without_curves
from momba.report.sections import last_step_markdown
from momba.report.tables import Analysis, label_order


def benchmark_markdown(
    analysis: Analysis,
    tables: dict[str, list[dict[str, Any]]] | None = None,
    figs: dict[str, list[Path]] | None = None,
    out: Path | None = None,
) -> list[str]:
    """The report's section "Benchmark (docs/protocol.md §4–§6)", as Markdown lines.

    The claims digest, the aggregate over counted tasks, the per-task table at the
    reference step and, with a throughput file, the equal-time table. docs/results.md copies
    it (without figure and table links: ``figs`` ``None``).

    Args:
        analysis: the analysed results root.
        tables: :func:`build_tables` ``(analysis)`` (its benchmark tables computed when
            ``None``).
        figs: the figures written (for the performance-profile link), or ``None``.
        out: the report folder (links are relative to it), with ``figs``.
    """
    b = analysis.benchmark
    t = bench_tables(analysis) if tables is None else tables
    ref = analysis.reference
    md = ["## Benchmark (docs/protocol.md §4–§6)", ""]
    if b is None or not b.steps:
        return md + [f"*No finished run of `{ref}`.*", ""]
    compared = ", ".join(f"`{lab}`" for lab in b.members) or "none"
    waiting = [lab for lab in b.compare if lab not in b.members]
    if waiting:
        compared += "; unfinished, it waits: " + ", ".join(f"`{lab}`" for lab in waiting)
    curves = "; ".join(f"`{c}` is `{o}`'s curve" for o, c in sorted(b.curves.items()))
    steps = sorted(set(b.steps.values()))
    step_text = ", ".join(f"{s:,}" for s in steps)
    md += [
        f"Every variant is read at `{ref}`'s last evaluation on each task ({step_text} steps): "
        "its evaluation at that step, never a value between two. A task counts when "
        f"`{ref}` and every finished compared variant ({compared}) have the same "
        f"{b.required_seeds} "
        f"seed(s) there: {len(b.counted)} of {len(b.all_tasks)} "
        + ("planned " if b.planned else "")
        + "task(s) count"
        + (
            ""
            if b.planned
            else " (the tasks with runs so far, the most seeds the reference has so far: "
            "without `--plan SWEEP.yaml` a verdict can come before a sweep is done)"
        )
        + ". Intervals: 95%, "
        f"rliable's stratified bootstrap over seeds ({analysis.reps} replications, "
        f"{stats.METHOD}, seed {analysis.seed}). Normalised HV: a seed's HV over `{ref}`'s "
        "mean HV on the task at the same step and on the same seeds."
        + (f" Curve variants, used by the equal-time table only: {curves}." if curves else "")
        + (
            " Tables: [claims.csv](tables/claims.csv), "
            "[benchmark_aggregate.csv](tables/benchmark_aggregate.csv), "
            "[benchmark_tasks.csv](tables/benchmark_tasks.csv), "
            "[performance_profiles.csv](tables/performance_profiles.csv), "
            "[equal_time_throughput.csv](tables/equal_time_throughput.csv)."
            if figs
            else ""
        ),
        "",
    ]
    md += _claims_markdown(b, t["claims"])
    md += _bench_aggregate_markdown(b, t["benchmark_aggregate"], ref)
    if figs is not None and out is not None and "performance_profiles" in figs:
        md += [fmt.figure_links(figs["performance_profiles"], out, "performance profiles"), ""]
    md += _bench_tasks_markdown(b, t["benchmark_tasks"], ref)
    md += _equal_throughput_markdown(b, t["equal_time_throughput"], ref, analysis.collection.root)
    md += evaluation_cost_markdown(analysis)
    return md


def evaluation_cost_markdown(analysis: Analysis) -> list[str]:
    """What one evaluation costs per task and variant: mean ``eval_s`` over every evaluation.

    Seconds of wall time for the whole evaluation (``eval_prefs`` x ``eval_episodes`` episodes,
    stepped as one batch), from the runs' own ``metrics.csv``; the machine and its load are
    the runs', so read it as the order of magnitude a user pays, not a benchmark.
    """
    cells: dict[tuple[str, str], list[float]] = {}
    episodes: set[int] = set()
    for (task, label), group in analysis.collection.groups.items():
        for run in group.runs:
            values = [v for v in run.eval_s.tolist() if math.isfinite(v)]
            if values:
                cells.setdefault((task, label), []).extend(values)
                c = run.config
                episodes.add(int(c.get("eval_prefs", 0)) * int(c.get("eval_episodes", 0)))
    if not cells:
        return []
    tasks = sorted({task for task, _ in cells})
    labels = label_order(sorted({label for _, label in cells}), analysis.reference)
    rows = [
        [task]
        + [
            f"{statistics.fmean(cells[(task, label)]):.1f}" if (task, label) in cells else "–"
            for label in labels
        ]
        for task in tasks
    ]
    what = " or ".join(f"{n:,}" for n in sorted(episodes))
    return [
        f"**What an evaluation costs** (docs/protocol.md §2): seconds per evaluation of {what} "
        "episodes, the mean over every evaluation of every seed (`metrics.csv`'s `eval_s`, on "
        "the machines and under the load the trials ran with).",
        "",
        fmt.md_table(["task", *[f"`{label}`" for label in labels]], rows),
        "",
    ]


def _claims_markdown(b: Any, rows: list[dict[str, Any]]) -> list[str]:
    if not rows:
        return []
    steps = ", ".join(f"{s:,}" for s in sorted(set(b.steps.values())))
    second = (
        f" Claim 2: at equal training time (T = `{b.pace}`'s {EQUAL_TIME_STEPS[-1]:,} steps) "
        f"its mean HV is at least `{b.reference}`'s on all tasks but at most "
        f"{MAX_TASKS_AGAINST}."
        if any(r["claim"] == 2 for r in rows)
        else ""
    )
    return [
        "**Claims** (docs/protocol.md §6; a claim holds only when every task counts). "
        f"Claim 1: at {steps} steps the variant's HV is above `{b.reference}`'s: the lower end "
        f"of the 95% CI of the probability of improvement is above {POI_THRESHOLD} on the "
        f"aggregate and on all tasks but at most {MAX_TASKS_AGAINST}.{second}",
        "",
        fmt.md_table(
            ["claim", "variant", "verdict", "counts"],
            [[str(r["claim"]), f"`{r['label']}`", r["verdict"], r["reason"]] for r in rows],
        ),
        "",
    ]


def _bench_aggregate_markdown(b: Any, rows: list[dict[str, Any]], ref: str) -> list[str]:
    if not rows:
        return ["*No task counts yet: no aggregate.*", ""]
    return [
        f"**Across the {len(b.counted)} counted task(s)** ({', '.join(b.counted)}; "
        f"n = {b.required_seeds} seed(s) each):",
        "",
        fmt.md_table(
            [
                "variant",
                "tasks × seeds",
                "IQM normalised HV [95% CI]",
                f"P(HV > `{ref}`'s), mean over tasks [95% CI]",
            ],
            [
                [
                    f"`{r['label']}`",
                    f"{r['num_tasks']} × {r['num_seeds']}",
                    fmt.ci(
                        r["hv_normalised_iqm"],
                        r["hv_normalised_ci_low"],
                        r["hv_normalised_ci_high"],
                    ),
                    fmt.prob_ci(r["poi"], r["poi_ci_low"], r["poi_ci_high"]),
                ]
                for r in rows
            ],
        ),
        "",
    ]


def _bench_tasks_markdown(b: Any, rows: list[dict[str, Any]], ref: str) -> list[str]:
    if not rows:
        return []
    table = []
    several = False
    for r in rows:
        mark = ""
        if ";" in r["cpus"]:
            mark, several = " ‡", True
        counted = "" if r["counted"] else " (not counted)"
        table.append(
            [
                f"{r['env_id']}{counted}{mark}",
                f"{r['step']:,}",
                f"`{r['label']}`",
                str(r["num_seeds"]),
                fmt.ci(r["hv_mean"], r["hv_ci_low"], r["hv_ci_high"]),
                fmt.prob(r["hv_ratio"]),
                fmt.ci(r["eum_mean"], r["eum_ci_low"], r["eum_ci_high"]),
                fmt.prob_ci(r["poi"], r["poi_ci_low"], r["poi_ci_high"]),
            ]
        )
    md = [
        "**Per task** (mean over the variant's seeds [95% CI]; the probability of improvement "
        "P(X > Y) over all seed pairs of the counted seeds, ties ½):",
        "",
        fmt.md_table(
            [
                "task",
                "step",
                "variant",
                "n",
                "HV mean [95% CI]",
                f"HV / `{ref}`",
                "EUM mean [95% CI]",
                f"P(HV > `{ref}`'s) [95% CI]",
            ],
            table,
        ),
        "",
    ]
    if several:
        md += ["‡ the task's trials ran on several CPU models (see the provenance table).", ""]
    return md


def _load_sentence(b: Any) -> str:
    """How much of the sweep the load log (``cpu_load.csv``) covers, in one sentence."""
    runs = sum(load.runs for load in b.loads.values())
    logged = sum(load.recorded for load in b.loads.values())
    if not logged:
        return "Whether a trial ran beside other work is not recorded for any of them."
    return (
        f"Whether a trial ran beside other work (other processes' mean share of the CPU above "
        f"{BESIDE_SHARE:.0%} while it trained) is logged for {logged} of these {runs} trials "
        f"(`{LOG_NAME}`); the others have no samples there (run before it was kept, or on "
        "another node)."
    )


def _equal_throughput_markdown(
    b: Any, rows: list[dict[str, Any]], ref: str, root: str | Path
) -> list[str]:
    tp = b.throughput
    if tp is None:
        return [
            "*Equal training time (§5): no throughput file (`RESULTS_ROOT/throughput.json` or "
            "`--throughput FILE.json`, written by bench/throughput.py).*",
            "",
        ]
    md = [
        f"**At equal training time** (§5), from `{fmt.shown(tp.path, root)}` ({tp.machine}): "
        f"with c the seconds per step of each method on the task, T = N · c of `{b.pace}`; "
        "each method reaches step T / c, and its HV is its evaluation at the last evaluated "
        "step at or before that step (◦: capped at its last evaluation; ‡: the throughput "
        "runs, each with its own c, read different steps, listed below). Each method is read "
        "from its curve (in brackets where that is another variant's runs) on the seeds "
        f"`{b.reference}` and `{b.pace}` share there; a method that lacks one of them has no "
        "row on that task until it is in (the report's notes say which). Beside it the same "
        "reading with c from the sweep's own "
        "`train_s` (train_s at the last evaluation over its step, mean over those seeds): a "
        f"cross-check only. {_load_sentence(b)} ⚠ marks tasks whose trials ran on several CPUs, "
        "on another than the throughput file's, or beside other work by that log. "
        f"{len(b.equal_counted)} task(s) count for claim 2.",
        "",
    ]
    if not rows:
        return md + ["*No task has throughput for the pace-setter and the reference.*", ""]
    flags: dict[str, str] = {}
    unsure: list[str] = []
    table = [_equal_throughput_row(r, flags, unsure) for r in rows]
    md += [
        fmt.md_table(
            [
                "task",
                "N",
                "method (curve)",
                "seeds",
                "s / 1k steps",
                "step reached → read",
                "HV mean",
                f"/ `{ref}`",
                "sweep: s / 1k steps",
                "step reached → read",
                f"/ `{ref}`",
            ],
            table,
        ),
        "",
    ]
    if unsure:
        md += ["‡ Steps read with each throughput run's c: " + "; ".join(unsure) + ".", ""]
    if flags:
        md += ["⚠ " + "; ".join(f"{env}: {why}" for env, why in flags.items()) + ".", ""]
    return md


def _equal_throughput_row(r: dict[str, Any], flags: dict[str, str], unsure: list[str]) -> list[str]:
    """One equal-time table row; its ⚠ reason goes to ``flags`` and its ‡ steps to ``unsure``."""
    source = "" if r["source"] == r["label"] else f" ({r['source']})"
    capped = " ◦" if r["capped"] else ""
    if not r["robust"]:
        capped += " ‡"
        reads = ", ".join(f"{int(x):,}" for x in r["run_read_steps"].split())
        unsure.append(f"{r['env_id']} N = {r['n_steps']:,} `{r['label']}`: {reads}")
    s_capped = " ◦" if r["sweep_capped"] is True else ""
    flag = " ⚠" if r["sweep_flag"] else ""
    if r["sweep_flag"]:
        flags[r["env_id"]] = r["sweep_flag"]
    s_step = r["sweep_step"]
    return [
        r["env_id"],
        f"{r['n_steps']:,}",
        f"`{r['label']}`{source}",
        str(r["num_seeds"]),
        fmt.num(r["s_per_1000"]),
        f"{r['step']:,.0f} → {r['read_step']:,}{capped}",
        fmt.num(r["hv_mean"]),
        fmt.prob(r["ratio"]),
        fmt.num(r["sweep_s_per_1000"]),
        "–" if not math.isfinite(s_step) else f"{s_step:,.0f} → {r['sweep_read_step']:,}{s_capped}",
        fmt.prob(r["sweep_ratio"]) + flag,
    ]


def digest_markdown(analysis: Analysis) -> list[str]:
    """The short digest a README keeps (``--digest``): the claims and the HV ratios.

    The claims table of :func:`benchmark_markdown` (docs/protocol.md §6, with its sentence),
    then :func:`last_step_markdown`: each variant's mean HV over the reference's at the
    reference's last step on each task, the number of seeds behind each mean in brackets.
    Curve variants (``capql-mb-60k``) are not columns.
    """
    b = analysis.benchmark
    rows = without_curves(analysis, per_step_table(analysis))
    claims = bench_tables(analysis)["claims"]
    return [
        *(_claims_markdown(b, claims) if b is not None else []),
        *last_step_markdown(analysis, rows),
    ]
