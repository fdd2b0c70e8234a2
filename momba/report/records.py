"""The report's tables as flat records: the rows of ``tables/NAME.csv`` and ``report.json``."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from momba.report import ablations, fmt
from momba.report.benchmark import Benchmark, sweep_flag
from momba.report.collect import reported
from momba.report.findings import findings, progress
from momba.report.tables import Analysis

#: The tables of the benchmark section (docs/protocol.md §4–§6, :mod:`momba.report.benchmark`).
BENCH_TABLES = (
    "claims",
    "benchmark_aggregate",
    "benchmark_tasks",
    "performance_profiles",
    "equal_time_throughput",
)


#: The tables written to ``tables/`` (and into ``report.json``).
TABLES = (
    "runs",
    "per_task",
    "per_step",
    "equal_time",
    "curves",
    "curves_train_s",
    "reference_means",
    "aggregate",
    "norm_ablation",
    "shapley",
    "critic_size",
    "ablation_cells",
    "critic_type",
    "paper_findings",
    *BENCH_TABLES,
)


def build_tables(analysis: Analysis) -> dict[str, list[dict[str, Any]]]:
    """Every table of the report as lists of flat records (the CSV rows)."""
    per_task, curves = _per_task_records(analysis)
    norm, shapley = _norm_ablation_records(analysis)
    return (
        {
            "runs": _run_records(analysis),
            "per_task": per_task,
            "per_step": per_step_table(analysis),
            "equal_time": equal_time_table(analysis),
            "curves": curves,
            "curves_train_s": [
                {"env_id": env, "label": label, "metric": metric, "train_s": float(t)} | e.to_dict()
                for (env, label), tc in sorted(analysis.time_curves.items())
                for metric in reported()
                for t, e in zip(tc.seconds, tc.curves[metric], strict=True)
            ],
            "reference_means": [
                {"env_id": env, "metric": metric, "reference": analysis.reference, "mean": mean}
                for metric in reported()
                for env, mean in sorted(analysis.reference_means[metric].items())
            ],
            "aggregate": [
                {
                    "label": row.label,
                    "metric": row.metric,
                    "num_tasks": len(row.tasks),
                    "tasks": " ".join(row.tasks),
                    "num_seeds": row.num_seeds,
                }
                | row.estimate.to_dict()
                for metric in reported()
                for row in analysis.aggregate[metric]
            ],
            "norm_ablation": norm,
            "shapley": shapley,
            "critic_size": _critic_size_records(analysis),
        }
        | ablations.ablation_tables(analysis.ablation)
        | {"paper_findings": _findings_records(analysis)}
        | bench_tables(analysis)
    )


def _run_records(analysis: Analysis) -> list[dict[str, Any]]:
    """One record per run folder read, and whether a group used it."""
    col = analysis.collection
    grouped = {id(r) for g in col.groups.values() for r in g.runs}
    return [
        {
            "path": fmt.rel(r.path, col.root),
            "env_id": r.env_id,
            "label": r.label,
            "algo": r.algo,
            "seed": r.seed,
            "budget": r.budget,
            "last_step": r.last_step if r.last_step is not None else "",
            "finished": r.finished,
            "used": id(r) in grouped,
        }
        for r in col.runs
    ]


def _per_task_records(analysis: Analysis) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """``(per_task, curves)``: each group's final scores, and its IQM at every common step."""
    per_task, curves = [], []
    for env in analysis.collection.env_ids:
        for label in analysis.labels:
            gs = analysis.groups.get((env, label))
            if gs is None:
                continue
            g = gs.group
            row: dict[str, Any] = {
                "env_id": env,
                "label": label,
                "algo": g.algo,
                "num_seeds": len(g.runs),
                "seeds": " ".join(map(str, g.seeds)),
                "final_step": g.final_step,
            }
            for metric in reported():
                row |= gs.final(metric).to_dict(f"{metric}_")
                row[f"{metric}_mean"] = float(g.final(metric).mean())
                norm = analysis.normalised[metric].get((env, label))
                row[f"{metric}_normalised_mean"] = float(norm.mean()) if norm is not None else ""
            per_task.append(row)
            for metric in reported():
                for step, e in zip(g.steps, gs.curves[metric], strict=True):
                    curves.append(
                        {"env_id": env, "label": label, "metric": metric, "step": int(step)}
                        | e.to_dict()
                    )
    return per_task, curves


def _norm_ablation_records(
    analysis: Analysis,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """``(norm_ablation, shapley)``: the normalisation cells' scores and each player's value."""
    norm, shapley = [], []
    ab = analysis.norm_ablation
    if ab is not None:
        for name, (on, score) in ab.cells.items():
            norm.append(
                {"label": name}
                | {p: p in on for p in ab.shapley}
                | {"num_tasks": len(ab.tasks), "num_seeds": score.num_seeds}
                | score.estimate.to_dict("hv_normalised_")
            )
        for p, e in ab.shapley.items():
            shapley.append(
                {"component": p, "shapley": e.point, "ci_low": e.low, "ci_high": e.high}
                | {"share": ab.share(p), "tasks": " ".join(ab.tasks)}
            )
    return norm, shapley


def _findings_records(analysis: Analysis) -> list[dict[str, Any]]:
    """The paper's ablation findings and their verdicts here; none without an ablation."""
    if analysis.ablation is None:
        return []
    trials = (
        None
        if analysis.plan is None
        else progress(analysis.collection, analysis.ablation, analysis.plan)
    )
    return [
        dataclasses.asdict(f) for f in findings(analysis.ablation, analysis.norm_ablation, trials)
    ]


def _critic_size_records(analysis: Analysis) -> list[dict[str, Any]]:
    """One record per critic-size cell: its aggregate normalised HV."""
    size_rows, size_tasks = analysis.critic_size
    return [
        {
            "architecture": r.architecture,
            "critic_loss": r.loss,
            "width": r.width,
            "label": r.label,
            "num_tasks": len(size_tasks),
            "num_seeds": r.num_seeds,
        }
        | r.estimate.to_dict("hv_normalised_")
        for r in size_rows
    ]


def per_step_table(analysis: Analysis) -> list[dict[str, Any]]:
    """HV and EUM of every (task, variant) at each evaluation step its seeds share.

    One record per (task, variant, step): ``{metric}_mean`` (mean over seeds),
    ``{metric}_per_seed`` (the seeds' values in the order of ``seeds``, space-separated) and
    ``{metric}_ratio``: the mean over the reference variant's mean at the same step on the same
    task (empty where the reference did not evaluate that step, or its mean is 0).
    """
    col = analysis.collection
    rows: list[dict[str, Any]] = []
    for env in col.env_ids:
        ref = analysis.groups.get((env, analysis.reference))
        ref_mean: dict[str, dict[int, float]] = {metric: {} for metric in reported()}
        if ref is not None:
            for metric in reported():
                means = ref.group.metrics[metric].mean(0).tolist()
                ref_mean[metric] = dict(zip(ref.group.steps.tolist(), means, strict=True))
        for label in analysis.labels:
            gs = analysis.groups.get((env, label))
            if gs is None:
                continue
            g = gs.group
            for t, step in enumerate(g.steps.tolist()):
                row: dict[str, Any] = {
                    "env_id": env,
                    "label": label,
                    "step": int(step),
                    "num_seeds": len(g.runs),
                    "seeds": " ".join(map(str, g.seeds)),
                }
                for metric in reported():
                    values = g.metrics[metric][:, t]
                    mean = float(values.mean())
                    base = ref_mean[metric].get(step)
                    row[f"{metric}_mean"] = mean
                    row[f"{metric}_per_seed"] = " ".join(repr(float(v)) for v in values)
                    row[f"{metric}_ratio"] = mean / base if base else ""
                rows.append(row)
    return rows


def equal_time_table(analysis: Analysis) -> list[dict[str, Any]]:
    """HV of every (task, variant) at equal training time (:func:`momba.report.tables.equal_time`).

    One record per (task, variant): ``t_s`` (T, the training seconds the slowest variant
    needed for its last evaluation, mean over its seeds) and ``slowest``; the variant's
    ``end_s`` (mean over seeds) and ``end_s_per_seed``; ``hv_at_t_mean`` and
    ``hv_at_t_per_seed`` (each seed's last evaluation at or before T, never interpolated; a
    seed that ends before T gives its last evaluation: ``before_t`` is then true);
    ``hv_at_t_ratio``, that mean over the reference's; and the
    same at ``common_s``, the training time every seed of the task reached
    (``hv_at_common_*``). Ratios are empty where the reference has no ``train_s`` on the task
    or its mean is 0.
    """
    rows: list[dict[str, Any]] = []
    for env in analysis.collection.env_ids:
        et = analysis.equal_time.get(env)
        if et is None:
            continue
        ref = et.rows.get(analysis.reference)
        for label in analysis.labels:
            r = et.rows.get(label)
            if r is None:
                continue
            row: dict[str, Any] = {
                "env_id": env,
                "label": label,
                "num_seeds": len(r.seeds),
                "seeds": " ".join(map(str, r.seeds)),
                "t_s": et.t_s,
                "slowest": et.slowest,
                "end_s": r.mean_end_s,
                "end_s_per_seed": " ".join(repr(float(v)) for v in r.end_s),
                "before_t": bool(r.before_t.any()),
            }
            for at in ("t", "common"):
                values = getattr(r, f"hv_at_{at}")
                mean = float(values.mean())
                base = float(getattr(ref, f"hv_at_{at}").mean()) if ref is not None else 0.0
                if at == "common":
                    row["common_s"] = et.common_s
                row[f"hv_at_{at}_mean"] = mean
                row[f"hv_at_{at}_per_seed"] = " ".join(repr(float(v)) for v in values)
                row[f"hv_at_{at}_ratio"] = mean / base if base and math.isfinite(base) else ""
            rows.append(row)
    return rows


def bench_tables(analysis: Analysis) -> dict[str, list[dict[str, Any]]]:
    """The tables of docs/protocol.md §4–§6 (:mod:`momba.report.benchmark`) as records."""
    b = analysis.benchmark
    out: dict[str, list[dict[str, Any]]] = {name: [] for name in BENCH_TABLES}
    if b is None:
        return out
    out["benchmark_tasks"] = _bench_task_records(b)
    for label, est in b.iqm.items():
        imp = b.improvement.get(label)
        out["benchmark_aggregate"].append(
            {
                "label": label,
                "num_tasks": len(b.counted),
                "tasks": " ".join(b.counted),
                "num_seeds": b.required_seeds,
                "hv_normalised_iqm": est.point,
                "hv_normalised_ci_low": est.low,
                "hv_normalised_ci_high": est.high,
                "poi": imp.aggregate.point if imp else "",
                "poi_ci_low": imp.aggregate.low if imp else "",
                "poi_ci_high": imp.aggregate.high if imp else "",
            }
        )
    for label, (frac, low, high) in b.profiles.items():
        for tau, f, lo, hi in zip(b.taus, frac, low, high, strict=True):
            out["performance_profiles"].append(
                {"label": label, "tau": float(tau), "fraction": f, "ci_low": lo, "ci_high": hi}
            )
    out["equal_time_throughput"] = _throughput_records(b)
    for c in b.claims:
        out["claims"].append(
            {"claim": c.number, "label": c.label, "verdict": c.verdict, "reason": c.reason}
        )
    return out


def _bench_task_records(b: Benchmark) -> list[dict[str, Any]]:
    """One record per (task, variant) of the benchmark: its scores and POI at its step."""
    rows: list[dict[str, Any]] = []
    for env in b.all_tasks:
        for label in [b.reference, *b.compare]:
            s = b.scores.get((env, label))
            if s is None:
                continue
            imp = b.improvement.get(label)
            poi = imp.per_task.get(env) if imp is not None else None
            rows.append(
                {
                    "env_id": env,
                    "label": label,
                    "step": s.step,
                    "num_seeds": len(s.seeds),
                    "seeds": " ".join(map(str, s.seeds)),
                    "counted": env in b.counted and label in (b.reference, *b.members),
                    "hv_mean": s.hv_mean.point,
                    "hv_ci_low": s.hv_mean.low,
                    "hv_ci_high": s.hv_mean.high,
                    "hv_ratio": s.hv_ratio,
                    "eum_mean": s.eum_mean.point,
                    "eum_ci_low": s.eum_mean.low,
                    "eum_ci_high": s.eum_mean.high,
                    "poi": poi.point if poi else "",
                    "poi_ci_low": poi.low if poi else "",
                    "poi_ci_high": poi.high if poi else "",
                    "poi_num_seeds": b.required_seeds if poi else "",
                    "cpus": "; ".join(b.cpus.get(env, ())),
                }
            )
    return rows


def _throughput_records(b: Benchmark) -> list[dict[str, Any]]:
    """One record per (task, N, variant) of the equal-throughput comparison (§5)."""
    rows: list[dict[str, Any]] = []
    for r in b.equal_time:
        sweep = r.sweep
        rows.append(
            {
                "env_id": r.env_id,
                "n_steps": r.n_steps,
                "label": r.label,
                "source": r.source,
                "num_seeds": len(r.seeds),
                "seeds": " ".join(map(str, r.seeds)),
                "s_per_1000": r.s_per_1000,
                "t_s": r.t_s,
                "step": r.step,
                "read_step": r.read_step,
                "capped": r.capped,
                "run_read_steps": " ".join(map(str, r.run_reads)),
                "robust": r.robust,
                "hv_mean": r.hv_mean,
                "hv_per_seed": " ".join(repr(float(v)) for v in r.hv),
                "ratio": r.ratio,
                "counted": r.env_id in b.equal_counted,
                "sweep_s_per_1000": sweep.get("s_per_1000", math.nan),
                "sweep_step": sweep.get("step", math.nan),
                "sweep_read_step": sweep.get("read_step", ""),
                "sweep_capped": sweep.get("capped", ""),
                "sweep_hv_mean": sweep.get("hv_mean", math.nan),
                "sweep_ratio": sweep.get("ratio", math.nan),
                "sweep_flag": sweep_flag(b, r.env_id),
            }
        )
    return rows


def without_curves(analysis: Analysis, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``rows`` less those of curve variants (``capql-mb-60k``): not methods of a step's table."""
    b = analysis.benchmark
    curves = set(b.curves.values()) if b is not None else set()
    return [r for r in rows if r["label"] not in curves]
