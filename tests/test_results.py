"""The committed results (results/benchmark, results/ablations, results/learning, ...): complete,
traceable, and what docs/results.md says."""

from __future__ import annotations

import functools
import json
import re
from pathlib import Path

import numpy as np
import pytest

from momba.config import Config
from momba.experiments.spec import load_sweep
from momba.report.benchmark import read_plan
from momba.report.splice import marked, report_section
from momba.training.run_folder import RunFolder, config_difference

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "results.md"
#: Each committed results root: the sweep file that made it (at ``--scale cpu``) and the axes
#: (``momba report --x``) of the sections docs/results.md keeps of it.
COMMITTED = {
    "benchmark": ("sweeps/benchmark.yaml", ("step",)),
    "ablations": ("sweeps/ablations.yaml", ("step",)),
    "demo": ("sweeps/demo.yaml", ("step",)),
    "learning": ("sweeps/learning.yaml", ("step",)),
    "cpu_screen": ("sweeps/cpu_screen.yaml", ("train_s", "step")),
    "cpu_time": ("sweeps/cpu_time.yaml", ("train_s",)),
    "past_the_trap": ("sweeps/past_the_trap.yaml", ("step",)),
    "xqc": ("sweeps/xqc_screen.yaml", ("step",)),
}
REFERENCE = "capql-mb"
#: A root's own reference where it has no capql-mb run.
REFERENCES = {"demo": "momba", "ablations": "momba-cpu", "xqc": "momba-cpu"}
#: A root's compared variants (``momba report --compare``) where it names them: results/xqc
#: is a benchmark of momba-xqc-cpu, not an ablation of momba-cpu.
COMPARE = {"xqc": ("momba-xqc-cpu", "capql-mb")}


#: Roots whose sections are read against their sweep file's plan (``momba report --plan``),
#: with the scale they were made at where it changes the plan (``--scale``): a task counts for
#: the protocol's claims only with every planned seed (docs/protocol.md), and an ablation
#: finding is decided only when every planned trial is in.
PLANNED = {"benchmark": None, "ablations": "cpu", "xqc": None}
README = ROOT / "README.md"


def command(name: str, x: str, digest: bool = False) -> str:
    """The command whose section of docs/results.md (README: ``digest``) shows ``results/NAME``."""
    reference = REFERENCES.get(name, REFERENCE)
    text = f"momba report results/{name} --reference {reference}" + (" --digest" if digest else "")
    if x != "step":
        return text + f" --x {x}"
    if name in PLANNED:
        scale = PLANNED[name]
        text += f" --plan {COMMITTED[name][0]}" + (f" --scale {scale}" if scale else "")
    return text + (f" --compare {','.join(COMPARE[name])}" if name in COMPARE else "")


def section(name: str, x: str, digest: bool = False) -> list[str]:
    """What that command writes between its markers, from the committed files alone."""
    planned = name in PLANNED and x == "step"
    plan = {"plan": read_plan(ROOT / COMMITTED[name][0], PLANNED[name])} if planned else {}
    compare = {"compare": list(COMPARE[name])} if name in COMPARE and x == "step" else {}
    reference = REFERENCES.get(name, REFERENCE)
    return report_section(ROOT / "results" / name, reference, x, digest=digest, **plan, **compare)


@functools.cache
def sweep_trials(name: str) -> dict[Path, Config]:
    """The trials of ``name``'s sweep file at the cpu scale, by folder under results/.

    Cached: expanding a sweep file validates every trial's config, which took seconds per
    committed trial when each test expanded it anew.
    """
    sweep = load_sweep(ROOT / COMMITTED[name][0], "cpu", ROOT / "results" / name)
    return {Path(t.folder).resolve(): t.config for t in sweep.trials}


def trial_folders(name: str) -> list[Path]:
    return sorted(p.parent for p in (ROOT / "results" / name).rglob("config.json"))


def all_trials() -> list[tuple[str, Path]]:
    return [(name, folder) for name in COMMITTED for folder in trial_folders(name)]


def test_there_are_committed_trials():
    assert trial_folders("learning"), "no trial under results/learning"


def test_the_committed_demo_is_what_momba_train_runs():
    """results/demo is the run of a bare `momba train` (DEMO), not some other config."""
    from momba.cli import DEMO

    (folder,) = trial_folders("demo")
    stored = RunFolder(folder).read_config()
    assert {k: stored.get(k) for k in DEMO} == DEMO
    assert stored["label"] == "momba"
    assert config_difference(stored, Config(**{**DEMO, "label": "momba"})) == {}


@pytest.mark.parametrize(
    ("name", "folder"),
    all_trials(),
    ids=[str(f.relative_to(ROOT / "results")) for _, f in all_trials()],
)
def test_each_committed_trial_is_finished_small_and_traceable(name, folder):
    run = RunFolder(folder)
    stored = json.loads(run.config_path.read_text())
    # a trial of the sweep file, at its folder, with that trial's config (the cpu scale)
    config = sweep_trials(name).get(folder.resolve())
    assert config is not None, f"{folder} is not a trial of {COMMITTED[name][0]} --scale cpu"
    assert config_difference(run.read_config(), config) == {}
    git = stored["provenance"]["git"]
    assert re.fullmatch(r"[0-9a-f]{40}", git["commit"]) and git["dirty"] is False
    assert stored["provenance"]["cpu"]["model"]
    steps = [int(r["step"]) for r in run.read_metrics()]
    assert steps == list(range(0, config.steps + 1, config.eval_every))
    assert run.front_steps() == steps
    for step, row in zip(steps, run.read_metrics(), strict=True):
        front = run.read_front(step)
        assert front["returns"].shape[0] == config.eval_prefs
        assert np.isfinite(row["hv"]) and row["hv"] >= 0
        if "train_s" in COMMITTED[name][1]:  # compared at equal training time: timed
            assert np.isfinite(row["train_s"]) and row["train_s"] >= 0
    files = [p for p in folder.rglob("*") if p.is_file()]
    assert {p.name for p in files} <= {"config.json", "metrics.csv"} | {
        p.name for p in run.front_paths()
    }, "only the small files are committed (no checkpoint, buffer or lock)"
    # small: a front of 100 preferences x 5 episodes is about 19 kB, the config and CSV a few kB
    assert sum(p.stat().st_size for p in files) < 20_000 + 25_000 * len(steps)


@pytest.mark.parametrize(
    ("name", "x"), [(n, x) for n, (_, axes) in COMMITTED.items() if trial_folders(n) for x in axes]
)
def test_the_docs_tables_are_what_the_committed_results_give(name, x):
    cmd = command(name, x)
    assert marked(DOC, cmd) == section(name, x), f"{DOC} is stale: run `{cmd} --splice {DOC}`"


@pytest.mark.skipif(not trial_folders("benchmark"), reason="no benchmark trial committed yet")
def test_the_readme_results_are_what_the_committed_benchmark_gives():
    cmd = command("benchmark", "step", digest=True)
    want = section("benchmark", "step", digest=True)
    assert marked(README, cmd) == want, f"{README} is stale: run `{cmd} --splice {README}`"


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


@pytest.mark.skipif(not trial_folders("benchmark"), reason="no benchmark trial committed yet")
def test_the_evaluation_cost_is_each_cell_s_mean_eval_s():
    """The benchmark's cost table: each cell the mean eval_s over its runs' metrics.csv rows."""
    import csv
    import statistics

    from momba.report.collect import collect
    from momba.report.page import evaluation_cost_markdown
    from momba.report.tables import analyse

    analysis = analyse(collect(ROOT / "results" / "benchmark"), REFERENCE, reps=10)
    lines = "\n".join(evaluation_cost_markdown(analysis)).splitlines()
    header = next(line for line in lines if line.startswith("| task"))
    labels = [cell.strip(" `") for cell in header.strip("|").split("|")[1:]]
    rows = [line for line in lines if line.startswith("| momba/")]
    assert rows and "500 episodes" in lines[0]
    for row in rows:
        task, *cells = (cell.strip() for cell in row.strip("|").split("|"))
        for label, cell in zip(labels, cells, strict=True):
            folders = (ROOT / "results" / "benchmark" / label).glob(f"{task.replace('/', '-')}/*")
            values = [
                float(r["eval_s"]) for f in folders for r in csv.DictReader(open(f / "metrics.csv"))
            ]
            assert cell == (f"{statistics.fmean(values):.1f}" if values else "–")


@pytest.mark.skipif(not trial_folders("benchmark"), reason="no benchmark trial committed yet")
def test_claim_two_counts_a_task_only_with_every_planned_seed_of_the_curve():
    """docs/protocol.md §5: equal time compares seeds 0-2 of capql-mb-60k and momba-cpu."""
    from momba.report.benchmark import read_throughput
    from momba.report.collect import collect
    from momba.report.tables import analyse

    root = ROOT / "results" / "benchmark"
    bench = analyse(
        collect(root),
        REFERENCE,
        reps=10,
        plan=read_plan(ROOT / COMMITTED["benchmark"][0]),
        throughput=read_throughput(root / "throughput.json"),
    ).benchmark
    for task in bench.all_tasks:
        full = all(
            {0, 1, 2}
            <= {
                int(p.name.split("_")[1])
                for p in (root / lab / task.replace("/", "-")).glob("seed_*")
            }
            for lab in ("capql-mb-60k", "momba-cpu")
        )
        assert (task in bench.equal_counted) == full, task
    assert len(bench.all_tasks) == 7  # the plan's seven, whatever has run so far
