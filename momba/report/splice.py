"""Report sections kept inside a document (docs/results.md) and regenerated in place.

A document marks a generated section with two HTML comments naming the command that makes
it::

    <!-- begin: momba report results/learning --reference capql-mb -->
    ...the section, written by the command...
    <!-- end: momba report results/learning --reference capql-mb -->

:func:`splice` replaces what lies between them; :func:`marked` reads it back (the test of
the committed results compares the two). The per-step section is
:func:`momba.report.page.per_step_markdown` without its heading: means and ratios only, no
bootstrap, so it is exactly reproducible from the run folders.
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


def per_step_section(root: str | Path, reference: str) -> list[str]:
    """The per-step tables of the finished runs under ``root``, as a document's section.

    :func:`momba.report.page.per_step_markdown` of ``momba report ROOT --reference
    REFERENCE`` without its ``##`` heading (the document has its own), trailing blank lines
    dropped.
    """
    from momba.report.collect import collect
    from momba.report.page import per_step_markdown
    from momba.report.tables import analyse

    collection = collect(root)
    analysis = analyse(collection, reference=reference, reps=1)
    lines = "\n".join(per_step_markdown(analysis)[1:]).strip("\n").splitlines()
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
