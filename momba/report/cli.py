"""The ``momba report`` subcommand: ``add_parser`` registers it, ``run`` executes it.

``momba/cli.py`` wires them in::

    from momba import report
    report.add_parser(sub)             # sub = parser.add_subparsers(...)
    commands["report"] = report.run
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from momba.cli_args import Flag, command, out_flag, path_flag
from momba.deploy.extras import require
from momba.report import X_AXES
from momba.report.collect import collect
from momba.report.page import write_report
from momba.report.protocol import DEFAULT_PACE, parse_curve_of, read_plan, read_throughput
from momba.report.splice import marked, report_section, splice
from momba.report.stats import DEFAULT_REPS, DEFAULT_SEED, import_rliable
from momba.report.tables import default_reference
from momba.training.files import check_writable


def _labels(text: str) -> tuple[str, ...]:
    """``"a,b"`` as ``("a", "b")``; empty names are refused."""
    labels = tuple(part.strip() for part in text.split(","))
    if not all(labels):
        raise argparse.ArgumentTypeError(f"{text!r} is invalid; allowed: LABEL[,LABEL...]")
    return labels


#: The arguments of ``momba report``.
REPORT_FLAGS: tuple[Flag, ...] = (
    path_flag("root", "folder searched for runs", metavar="RESULTS_ROOT"),
    out_flag(
        "report folder (default RESULTS_ROOT/report); an earlier report there is replaced",
        "REPORT_DIR",
    ),
    Flag(
        "--reference",
        "variant whose mean final score normalises each task (default momba; without momba "
        "runs, the base of the ablation cells found, else the first variant present)",
        metavar="LABEL",
    ),
    Flag(
        "--reps",
        "bootstrap replications per interval (default %(default)s)",
        default=DEFAULT_REPS,
        type=int,
    ),
    Flag("--seed", "bootstrap seed (default %(default)s)", default=DEFAULT_SEED, type=int),
    Flag(
        "--x",
        "what the training curves are drawn against: environment steps, or train_s, the "
        "cumulative training seconds, evaluations excluded (default %(default)s)",
        default="step",
        choices=X_AXES,
    ),
    Flag(
        "--include-incomplete",
        "use unfinished runs too, at the last step all seeds of a group reached",
        action="store_true",
    ),
    Flag(
        "--compare",
        "comma-separated variants the benchmark tables compare with the reference; a task "
        "counts only where all of them and the reference have the same seeds (default: "
        "every variant read at the reference's last step)",
        type=_labels,
        metavar="LABEL,...",
    ),
    Flag(
        "--curve-of",
        "REF=CURVE: the runs labelled CURVE are REF's longer curve, used by the equal-time "
        "table only, never as a method of the tables at the reference step (repeatable; "
        "default: a label LABEL-<N>k whose runs have N*1000 steps is LABEL's curve)",
        action="append",
        metavar="REF=CURVE",
    ),
    Flag(
        "--require-seeds",
        "seeds a task needs from the reference and every finished compared variant to count "
        "(default: the most seeds the reference has on a task)",
        type=int,
        metavar="N",
    ),
    Flag(
        "--throughput",
        "seconds per 1000 training steps per (task, method), the JSON of "
        "bench/throughput.py --out: adds the table at equal training time (docs/protocol.md §5)",
        type=Path,
        metavar="FILE.json",
    ),
    Flag(
        "--plan",
        "the sweep file that plans the results (e.g. sweeps/benchmark.yaml): a task counts "
        "only with every seed it plans for the reference, and a claim holds only when every "
        "task it plans counts (default: the tasks and the reference's seeds found so far)",
        type=Path,
        metavar="SWEEP.yaml",
    ),
    Flag(
        "--scale",
        "with --plan: the sweep file's scale the results were made at, as `momba sweep "
        "--scale` (default: its full scale; sweeps/ablations.yaml's cpu scale plans fewer "
        "tasks and seeds)",
        metavar="NAME",
    ),
    Flag(
        "--pace",
        "the equal-time table's pace-setter: T = its training time for 10k and 20k steps "
        "(default %(default)s)",
        default=DEFAULT_PACE,
        metavar="LABEL",
    ),
    Flag(
        "--digest",
        "with --splice: write only the short digest (the claims and each variant's HV over "
        "the reference's at its last step, with the seeds behind each mean), for the README",
        action="store_true",
    ),
    Flag(
        "--splice",
        "also rewrite the benchmark tables and the per-step tables (with --x train_s: the HV "
        "at equal training time) inside this Markdown file, between its lines '<!-- begin: "
        "momba report RESULTS_ROOT --reference LABEL [OPTIONS] -->' and '<!-- end: ... -->', "
        "OPTIONS being those given that change the section (finished runs only; "
        "docs/results.md)",
        type=Path,
        metavar="DOC",
    ),
)


def add_parser(subparsers) -> None:
    """Register ``report RESULTS_ROOT [--out DIR] [--reference LABEL] [--x AXIS] ...``.

    Args:
        subparsers: the object ``argparse.ArgumentParser.add_subparsers`` returned.
    """
    command(
        subparsers,
        "report",
        "tables and figures from finished run folders (nothing is re-run)",
        "Read every run folder under RESULTS_ROOT and write a Markdown report with the "
        "benchmark statistics of docs/protocol.md (means with CIs at the reference's last step, "
        "IQM of normalised HV, probability of improvement, performance profiles, the claims, "
        "with --throughput the HV at equal training time), per-task "
        "and aggregate IQMs (95% stratified-bootstrap CIs, rliable), training curves, Pareto "
        "fronts, the normalisation ablation (Shapley values) and the critic-size study.",
        REPORT_FLAGS,
    )


def run(args: argparse.Namespace) -> int:
    """Write the report described by ``args``; return the exit status (0).

    Raises:
        ValueError: one line, for a user-input error (no run folders, unknown
            reference label, bad ``--reps`` or ``--out``) or a missing ``report`` extra.
    """
    import_rliable()  # the report extra, refused in one line before any work
    require("plotly", "report", "momba report")
    if args.scale is not None and args.plan is None:
        raise ValueError(f"--scale {args.scale} is invalid without --plan; allowed: with --plan")
    out = args.out if args.out is not None else args.root / "report"
    check_writable(out, "--out", directory=True)  # before any run is read or figure drawn
    if args.reference is None:
        args.reference, note = default_reference(collect(args.root, args.include_incomplete))
        if note:
            print(f"momba: note: {note}", file=sys.stderr)
    if args.splice is not None:
        if args.include_incomplete:
            raise ValueError(
                "--splice with --include-incomplete is invalid; allowed: --splice alone "
                "(a document holds finished runs only)"
            )
        marked(args.splice, _splice_command(args))  # its markers, before the work
    elif args.digest:
        raise ValueError("--digest without --splice is invalid; allowed: --digest --splice DOC")
    bench = bench_options(args)
    page = write_report(
        args.root,
        out,
        reference=args.reference,
        reps=args.reps,
        seed=args.seed,
        include_incomplete=args.include_incomplete,
        x=args.x,
        **bench,
    )
    print(page)
    if args.splice is not None:
        section = report_section(
            args.root,
            args.reference,
            args.x,
            reps=args.reps,
            seed=args.seed,
            digest=args.digest,
            **bench,
        )
        changed = splice(args.splice, _splice_command(args), section)
        print(f"{args.splice}: {'updated' if changed else 'already up to date'}")
    return 0


def bench_options(args: argparse.Namespace) -> dict[str, Any]:
    """The benchmark tables' settings of ``args`` as :func:`momba.report.tables.analyse` takes them.

    Raises:
        ValueError: one line, for a bad ``--curve-of``, ``--plan`` or ``--throughput``.
    """
    return {
        "plan": read_plan(args.plan, args.scale) if args.plan else None,
        "compare": args.compare,
        "curve_of": parse_curve_of(args.curve_of) if args.curve_of else None,
        "required_seeds": args.require_seeds,
        "throughput": read_throughput(args.throughput) if args.throughput else None,
        "pace": args.pace,
    }


def _splice_command(args: argparse.Namespace) -> str:
    """The command a document's markers name: ``momba report ROOT --reference LABEL [...]``.

    Every option that changes the section is named, in a fixed order: ``--digest``, ``--x
    train_s`` (whose
    section, HV at equal training time from ``train_s``, no other option changes); else
    ``--plan``, ``--scale``, ``--throughput``, ``--compare``, ``--curve-of``, ``--require-seeds``,
    ``--pace`` (not the default), ``--reps`` and ``--seed`` (not the defaults).
    """
    parts = [f"momba report {args.root} --reference {args.reference}"]
    if args.digest:
        parts.append("--digest")
    if args.x != "step":
        return " ".join([*parts, f"--x {args.x}"])
    if args.plan is not None:
        parts.append(f"--plan {args.plan}")
    if args.scale is not None:
        parts.append(f"--scale {args.scale}")
    if args.throughput is not None:
        parts.append(f"--throughput {args.throughput}")
    if args.compare:
        parts.append(f"--compare {','.join(args.compare)}")
    parts += [f"--curve-of {value}" for value in args.curve_of or []]
    if args.require_seeds is not None:
        parts.append(f"--require-seeds {args.require_seeds}")
    if args.pace != DEFAULT_PACE:
        parts.append(f"--pace {args.pace}")
    if args.reps != DEFAULT_REPS:
        parts.append(f"--reps {args.reps}")
    if args.seed != DEFAULT_SEED:
        parts.append(f"--seed {args.seed}")
    return " ".join(parts)


def main(argv: list[str] | None = None) -> int:
    """Run ``report`` alone with ``argv`` (the arguments after ``momba report``)."""
    parser = argparse.ArgumentParser(prog="momba")
    add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["report", *(sys.argv[1:] if argv is None else argv)])
    try:
        return run(args)
    except ValueError as e:
        print(f"momba: error: {e}", file=sys.stderr)
        return 2
