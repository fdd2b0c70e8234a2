"""The report page's ablation sections: normalisation Shapley, critic size, the ablation cells."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from momba.report import fmt
from momba.report.findings import scale_sentence
from momba.report.tables import Analysis


def norm_ablation_markdown(
    analysis: Analysis,
    tables: dict[str, list[dict[str, Any]]],
    figs: dict[str, list[Path]] | None,
    out: Path,
) -> list[str]:
    """The FN/ON/WN ablation: its eight cells and their Shapley values.

    ``figs`` ``None``: without the figure (a document elsewhere keeps the text).
    """
    md = ["## Normalisation ablation (FN, ON, WN)", ""]
    ab = analysis.norm_ablation
    if ab is None:
        md += [
            "*Skipped: it needs runs of all eight FN/ON/WN subsets of the reference, labels "
            "whose configs differ from it only in `feature_norm`, `observation_norm` and "
            "`weight_norm` (e.g. the presets `momba`, `no-fn`, ..., `no-norm`; see Notes).*",
            "",
        ]
    else:
        md += [
            f"Aggregate normalised HV over the {len(ab.tasks)} task(s) where all eight cells ran "
            f"({', '.join(ab.tasks)}). Shapley value of component i: the average over orderings "
            "of the gain from switching i on, with v(S) the IQM normalised HV of the cell with "
            f"exactly S on; they add up to v(all) − v(none) = {fmt.num(ab.total)}. Their 95% "
            "intervals resample the seeds within each (cell, task) and recompute the Shapley "
            "values (percentile intervals).",
            "",
            fmt.md_table(
                ["cell", "FN", "ON", "WN", "normalised HV [95% CI]", "seeds"],
                [
                    [f"`{r['label']}`"]
                    + ["on" if r[p] else "off" for p in ("FN", "ON", "WN")]
                    + [
                        fmt.ci(
                            r["hv_normalised_iqm"],
                            r["hv_normalised_ci_low"],
                            r["hv_normalised_ci_high"],
                        ),
                        str(r["num_seeds"]),
                    ]
                    for r in tables["norm_ablation"]
                ],
            ),
            "",
            fmt.md_table(
                ["component", "Shapley value [95% CI]", "share of the total"],
                [
                    [
                        r["component"],
                        fmt.ci(r["shapley"], r["ci_low"], r["ci_high"]),
                        f"{100 * r['share']:.0f}%" if math.isfinite(r["share"]) else "–",
                    ]
                    for r in tables["shapley"]
                ],
            ),
            "",
            *_figure(figs, "shapley", out, "normalisation ablation"),
        ]
    return md


def critic_size_markdown(
    analysis: Analysis,
    tables: dict[str, list[dict[str, Any]]],
    figs: dict[str, list[Path]],
    out: Path,
) -> list[str]:
    """The critic-size study: final normalised HV against critic width."""
    md = ["## Critic-size study", ""]
    size_rows, size_tasks = analysis.critic_size
    if not size_rows:
        md += ["*Skipped: it needs runs of at least two critic-size presets (see Notes).*", ""]
    else:
        md += [
            f"Final normalised HV against critic width over the {len(size_tasks)} task(s) every "
            f"present cell ran ({', '.join(size_tasks)}); `momba params` gives the parameter "
            "counts (Simba widths 64–512 pair with MLP widths 256–2048).",
            "",
            fmt.md_table(
                ["architecture", "loss", "width", "preset", "normalised HV [95% CI]", "seeds"],
                [
                    [
                        r["architecture"],
                        r["critic_loss"],
                        str(r["width"]),
                        f"`{r['label']}`",
                        fmt.ci(
                            r["hv_normalised_iqm"],
                            r["hv_normalised_ci_low"],
                            r["hv_normalised_ci_high"],
                        ),
                        str(r["num_seeds"]),
                    ]
                    for r in tables["critic_size"]
                ],
            ),
            "",
            fmt.figure_links(figs["critic_size"], out, "critic-size study"),
            "",
        ]
    return md


def _figure(figs: dict[str, list[Path]] | None, name: str, out: Path, alt: str) -> list[str]:
    return [] if figs is None else [fmt.figure_links(figs.get(name, []), out, alt), ""]


def _table(figs: dict[str, list[Path]] | None, name: str) -> str:
    return "" if figs is None else f" Table: [{name}.csv](tables/{name}.csv)."


def ablation_markdown(
    analysis: Analysis,
    tables: dict[str, list[dict[str, Any]]],
    figs: dict[str, list[Path]] | None,
    out: Path,
) -> list[str]:
    """The report's sections "Ablation cells" and "Critic type", as Markdown lines.

    ``figs`` ``None``: without figures and links to the report folder's tables (a document
    elsewhere keeps the text).
    """
    ab = analysis.ablation
    md = ["## Ablation cells", ""]
    if ab is None:
        return md + ["*No ablation of the reference under this root (see Notes).*", ""]

    def hv(r: dict[str, Any]) -> str:
        return fmt.ci(r["hv_normalised_iqm"], r["hv_normalised_ci_low"], r["hv_normalised_ci_high"])

    md += [
        f"Every label whose config differs from the base `{ab.base}` (the reference) only in "
        "agent fields, by family (normalisation: FN/ON/WN; critic: networks, critic loss and "
        "output; other). Score: each run's final HV divided by the base's mean final HV on its "
        "task, IQM over the family's tasks × seeds with a 95% stratified-bootstrap interval."
        + _table(figs, "ablation_cells"),
        "",
        fmt.md_table(
            ["family", "cell", "changes", "normalised HV [95% CI]", "tasks × seeds"],
            [
                [
                    r["family"],
                    f"`{r['label']}`",
                    r["changes"],
                    hv(r),
                    f"{r['num_tasks']} × {r['num_seeds']}",
                ]
                for r in tables["ablation_cells"]
            ],
        ),
        "",
        *_figure(figs, "ablation_cells", out, "ablation cells"),
        "## Critic type",
        "",
    ]
    if len(ab.critic) < 2:
        return md + ["*No critic cell of the base ran (see the cells above).*", ""]
    md += [
        "The critic family: Simba/MLP × CE/MSE, and each vector critic beside its scalar twin "
        "(the same config with a scalar output). `momba params` gives each critic's "
        "parameters." + _table(figs, "critic_type"),
        "",
        fmt.md_table(
            ["cell", "architecture", "loss", "output", "critic width", "normalised HV [95% CI]"]
            + ["tasks × seeds"],
            [
                [
                    f"`{r['label']}`",
                    r["architecture"],
                    r["critic_loss"],
                    r["critic_output"]
                    + (f" (scalar: `{r['scalar_twin']}`)" if r["scalar_twin"] else ""),
                    str(r["critic_width"]),
                    hv(r),
                    f"{r['num_tasks']} × {r['num_seeds']}",
                ]
                for r in tables["critic_type"]
            ],
        ),
        "",
        *_figure(figs, "critic_type", out, "critic type"),
    ]
    return md


def findings_markdown(analysis: Analysis, tables: dict[str, list[dict[str, Any]]]) -> list[str]:
    """The section "Beside the paper": each ablation finding of the paper and its verdict here.

    Empty when the root has no ablation (:mod:`momba.report.findings`).
    """
    rows = tables.get("paper_findings") or []
    ab = analysis.ablation
    if not rows or ab is None:
        return []
    cells = ab.cells
    steps = max(
        (int(gs.group.final_step) for (_, lab), gs in analysis.groups.items() if lab == ab.base),
        default=0,
    )
    tasks = sorted({t for c in cells for t in c.tasks})
    return [
        "## Beside the paper",
        "",
        "Each ablation finding of the paper, and what this root shows of it (normalised HV "
        f"IQM [95% CI], 1 = `{ab.base}`; Shapley values in the same units). Two cells differ "
        "only when their intervals do not overlap: an ordering *agrees* or *differs* then, "
        "and *cannot be told apart* otherwise; a likeness is *consistent* while the intervals "
        "overlap. " + scale_sentence(tasks, [c.num_seeds for c in cells], steps),
        "",
        fmt.md_table(
            ["the paper", "this root", "verdict"],
            [[r["paper"], r["shows"], f"**{r['verdict']}**"] for r in rows],
        ),
        "",
    ]
