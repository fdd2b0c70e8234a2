"""The metric registry: one entry declares a metric for the CSV, the bars, TensorBoard, report."""

import csv
import dataclasses

import numpy as np
import pytest

from momba.config import preset
from momba.evaluation import FrontEvaluation, equally_spaced_preferences, metric_registry
from momba.evaluation.metric_registry import Metric, front_metrics, progress_fields
from momba.report.collect import collect
from momba.report.page import build_tables, per_step_markdown
from momba.report.tables import analyse
from momba.training.checkpoint import save_checkpoint
from momba.training.clock import Clock
from momba.training.evaluations import EvaluationRecorder, EvaluationResult
from momba.training.run_folder import RunFolder, metric_columns
from momba.training.tensorboard_log import scalar_columns

PREFS = equally_spaced_preferences(2, 3)
FRONT = np.array([[1.0, 3.0], [2.0, 2.0], [4.0, 1.0]])


def _spread(points: np.ndarray, preferences: np.ndarray, ref_point: np.ndarray) -> float:
    """The toy metric: the range of the first objective over the front (objective units)."""
    return float(np.ptp(points[:, 0]))


TOY = Metric("spread", "spread", "SPREAD", True, ".3f", _spread, progress=True, reported=True)


@pytest.fixture
def toy(monkeypatch):
    """The registry with the toy metric added: its one entry, removed after the test."""
    monkeypatch.setitem(metric_registry.METRICS, TOY.name, TOY)
    return TOY


def test_the_registry_declares_the_metrics_csv_writes():
    assert metric_registry.names() == ("hv", "eum", "sparsity", "cardinality")
    assert [m.name for m in metric_registry.reported()] == ["hv", "eum"]
    assert metric_registry.METRICS["sparsity"].higher_is_better is False
    assert metric_registry.SCORE == "hv"
    m = front_metrics(FRONT, PREFS)
    assert m["hv"] == 1 * 3 + 1 * 2 + 2 * 1  # the staircase above 0_2, by hand
    assert m["cardinality"] == 3
    assert dict(progress_fields(m)) == {"hv": "7", "eum": f"{m['eum']:.4g}"}
    with pytest.raises(ValueError, match="'hv' is already registered"):
        metric_registry.register(metric_registry.METRICS["hv"])


def _recorded_run(root, label: str, seed: int, scale: float) -> RunFolder:
    """A finished run folder written as a training writes it (its recorder), 3 evaluations."""
    config = dataclasses.replace(
        preset("momba"), env_id="momba/Hopper-v4", seed=seed, steps=1000, eval_every=500
    )
    config = dataclasses.replace(config, label=label)
    folder = RunFolder(root / f"{label}-s{seed}")
    folder.create(config.to_dict(), "test")
    recorder = EvaluationRecorder(folder, Clock(), env_id=config.env_id, label=label)
    for step in (0, 500, 1000):
        returns = FRONT * scale * (1 + step / 1000) + [seed, 0.0]
        front = FrontEvaluation(PREFS, returns, returns[:, None, :], np.ones((3, 1), int))
        recorder.record(EvaluationResult(step, front, front.metrics()), episodes=step // 100)
    meta = {"config": config.to_dict(), "step": 1000, "rows": recorder.rows, "finished": True}
    save_checkpoint(folder.checkpoint_path, {}, meta)
    return folder


def test_a_toy_metric_added_in_one_place_reaches_the_csv_and_the_report(toy, tmp_path):
    for label, scale in (("momba", 1.0), ("wide", 2.0)):
        for seed in (0, 1):
            folder = _recorded_run(tmp_path, label, seed, scale)
    # the CSV of a run: a column after the other front metrics, computed by its function
    assert metric_columns()[:6] == ("step", "hv", "eum", "sparsity", "cardinality", "spread")
    with folder.metrics_path.open() as f:
        rows = list(csv.DictReader(f))
    assert [float(r["spread"]) for r in rows] == [6.0, 9.0, 12.0]  # 2 * (4 - 1) * (1 + t)
    assert scalar_columns(folder.read_metrics()[-1])["spread"] == 12.0  # TensorBoard, W&B
    assert dict(progress_fields(folder.read_metrics()[-1]))["spread"] == "12.000"
    # the report: its per-step and per-task tables and the page's per-step section
    analysis = analyse(collect(tmp_path), reference="momba", reps=20)
    tables = build_tables(analysis)
    last = [r for r in tables["per_step"] if r["label"] == "wide" and r["step"] == 1000][0]
    assert last["spread_per_seed"] == "12.0 12.0" and last["spread_ratio"] == 2.0
    task = [r for r in tables["per_task"] if r["label"] == "momba"][0]
    assert task["spread_iqm"] == 6.0 and task["spread_normalised_mean"] == 1.0
    assert {r["metric"] for r in tables["curves"]} == {"hv", "eum", "spread"}
    page = "\n".join(per_step_markdown(analysis))
    assert "SPREAD mean (per seed)" in page and "| `wide` | 1000 |" in page
    assert "12 (12, 12) | 2.00 |" in page
