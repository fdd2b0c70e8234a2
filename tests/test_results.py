"""The committed results (results/learning): readable, complete, and what docs/results.md says."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from momba.config import from_dict
from momba.report.splice import marked, report_section
from momba.training.run_folder import RunFolder

ROOT = Path(__file__).resolve().parents[1]
LEARNING = ROOT / "results" / "learning"
DOC = ROOT / "docs" / "results.md"
COMMAND = "momba report results/learning --reference capql-mb"
#: What sweeps/learning.yaml's cpu scale sets, and so what every committed trial must hold.
CPU_SCALE = {"steps": 20_000, "eval_every": 5_000, "eval_prefs": 20, "eval_episodes": 2}


def trial_folders() -> list[Path]:
    return sorted(p.parent for p in LEARNING.rglob("config.json"))


def test_there_are_committed_trials():
    assert trial_folders(), f"no trial under {LEARNING}"


@pytest.mark.parametrize("folder", trial_folders(), ids=lambda p: str(p.relative_to(LEARNING)))
def test_each_committed_trial_is_finished_small_and_traceable(folder):
    run = RunFolder(folder)
    stored = json.loads(run.config_path.read_text())
    config = from_dict(run.read_config())
    for key, value in CPU_SCALE.items():
        assert getattr(config, key) == value, key
    assert folder.relative_to(LEARNING).parts == (
        config.label,
        config.env_id.replace("/", "-"),
        f"seed_{config.seed}",
    )
    git = stored["provenance"]["git"]
    assert re.fullmatch(r"[0-9a-f]{40}", git["commit"]) and git["dirty"] is False
    assert stored["provenance"]["cpu"]["model"]
    steps = [int(r["step"]) for r in run.read_metrics()]
    assert steps == [0, 5_000, 10_000, 15_000, 20_000]
    assert run.front_steps() == steps
    for step, row in zip(steps, run.read_metrics(), strict=True):
        front = run.read_front(step)
        assert front["returns"].shape[0] == CPU_SCALE["eval_prefs"]
        assert np.isfinite(row["hv"]) and row["hv"] >= 0
    files = [p for p in folder.rglob("*") if p.is_file()]
    assert {p.name for p in files} <= {"config.json", "metrics.csv"} | {
        p.name for p in run.front_paths()
    }, "only the small files are committed (no checkpoint, buffer or lock)"
    assert sum(p.stat().st_size for p in files) < 200_000


def test_the_docs_tables_are_what_the_committed_results_give():
    got = marked(DOC, COMMAND)
    want = report_section(LEARNING, "capql-mb")
    assert got == want, f"docs/results.md is stale: run `{COMMAND} --splice docs/results.md`"


def test_splice_rewrites_only_its_section(tmp_path):
    from momba.report.splice import markers, splice

    doc = tmp_path / "doc.md"
    begin, end = markers("cmd")
    doc.write_text(f"# Title\n\nkeep\n{begin}\nold\n{end}\nafter\n")
    assert splice(doc, "cmd", ["new 1", "new 2\nnew 3"])
    assert doc.read_text() == f"# Title\n\nkeep\n{begin}\nnew 1\nnew 2\nnew 3\n{end}\nafter\n"
    assert not splice(doc, "cmd", ["new 1", "new 2", "new 3"])  # unchanged: not rewritten
    with pytest.raises(ValueError, match=r"must hold the line '<!-- begin: other -->' once"):
        splice(doc, "other", [])
