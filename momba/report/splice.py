"""Report sections kept inside a document (docs/results.md) and regenerated in place.

A document marks a generated section with two HTML comments naming the command that makes
it::

    <!-- begin: momba report results/learning --reference capql-mb -->
    ...the section, written by the command...
    <!-- end: momba report results/learning --reference capql-mb -->

(``--x train_s`` is part of the command where it is given.)

:func:`splice` replaces what lies between them; :func:`marked` reads it back (the test of
the committed results compares the two). The section is :func:`report_section`: the
per-step tables, or with ``--x train_s`` the HV at equal training time, without its
heading: means and ratios only, no bootstrap, so it is exactly reproducible from the run
folders.
"""

from __future__ import annotations

from pathlib import Path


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


def report_section(root: str | Path, reference: str, x: str = "step") -> list[str]:
    """The section of ``momba report ROOT --reference REFERENCE [--x X]`` a document keeps.

    ``x="step"``: :func:`momba.report.page.per_step_markdown` (the scores at each evaluation
    step); ``x="train_s"``: :func:`momba.report.page.equal_time_markdown` (HV at equal
    training time). Either without its ``##`` heading (the document has its own), trailing
    blank lines dropped, then :func:`provenance_lines`. Means and ratios only, no
    bootstrap: exactly reproducible from the run folders.

    Raises:
        ValueError: one line, for an ``x`` outside :data:`momba.report.X_AXES` or a
            ``reference`` that labels no finished run under ``root``.
    """
    from momba.report.collect import collect
    from momba.report.page import equal_time_markdown, per_step_markdown
    from momba.report.tables import analyse

    analysis = analyse(collect(root), reference=reference, reps=1, x=x)
    if x == "step":
        parts = per_step_markdown(analysis)
    else:
        parts = equal_time_markdown(analysis, table_link=False)
    lines = "\n".join(parts[1:]).strip("\n").splitlines()
    return [*lines, "", *provenance_lines(root)]


def provenance_lines(root: str | Path) -> list[str]:
    """A Markdown table of where each run folder under ``root`` was made.

    One row per folder holding a ``config.json`` (sorted by path): its path under ``root``,
    the commit it ran at, and the CPU (model, cores, the widest vector instruction set
    among AVX-512 and AVX2), from the ``provenance`` record (``momba.provenance``).
    """
    import json

    root = Path(root)
    rows = ["| trial | commit | CPU |", "|---|---|---|"]
    for config in sorted(root.rglob("config.json")):
        record = json.loads(config.read_text()).get("provenance") or {}
        git, cpu = record.get("git") or {}, record.get("cpu") or {}
        features = cpu.get("features") or []
        simd = "AVX-512" if "avx512f" in features else "AVX2" if "avx2" in features else "?"
        commit = (git.get("commit") or "?")[:7] + (" (dirty)" if git.get("dirty") else "")
        where = f"{cpu.get('model', '?')}, {cpu.get('cores', '?')} cores, {simd}"
        rows.append(f"| `{config.parent.relative_to(root)}` | {commit} | {where} |")
    return ["Where each trial was made (`config.json`'s provenance):", "", *rows]
