"""``momba train --tensorboard``: the metrics.csv columns as TensorBoard scalars, per seed."""

import math

import numpy as np
import pytest
from test_training import InterruptAt

from momba.cli import main
from momba.training.loop import resume_seeds, seed_folders, train_seeds
from momba.training.run_folder import METRIC_COLUMNS, RunFolder
from momba.training.tensorboard_log import TensorBoard

pytest.importorskip("tensorboard")


def scalars(run_dir) -> dict[str, list[tuple[int, float]]]:
    """Every scalar of a run folder's event files, read with TensorBoard's own reader."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(TensorBoard.log_dir(run_dir)))
    events.Reload()
    return {
        tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]
    }


def csv_columns(run_dir) -> dict[str, list[tuple[int, float]]]:
    """metrics.csv as (step, value) per column, empty cells left out, as float32."""
    rows = RunFolder(run_dir).read_metrics()
    return {
        k: [(int(r["step"]), float(np.float32(r[k]))) for r in rows if not math.isnan(r[k])]
        for k in METRIC_COLUMNS
        if k != "step" and any(not math.isnan(r[k]) for r in rows)
    }


def test_tensorboard_scalars_are_the_metrics_csv_after_an_interrupt_and_resume(tiny, tmp_path):
    # no checkpoint before the interrupt: the resumed seeds start over and rewrite their rows
    config = tiny(steps=200, eval_every=100, checkpoint_every=200)
    outs = seed_folders(tmp_path / "run", [3, 4])
    with pytest.raises(KeyboardInterrupt):
        train_seeds(config, [3, 4], outs, progress=False, hooks=[InterruptAt(150), TensorBoard()])
    for out in outs:
        assert [s for s, _ in scalars(out)["hv"]] == [0, 100]
    resume_seeds(outs, progress=False, hooks=[TensorBoard()])
    for out in outs:
        want, got = csv_columns(out), scalars(out)
        assert [s for s, _ in want["hv"]] == [0, 100, 200]  # step 0 and 100 once each
        assert "critic_loss" in want and want["critic_loss"][0][0] == 100  # empty at step 0
        assert got == want
    assert scalars(outs[0])["hv"] != scalars(outs[1])["hv"]  # one event folder per seed


def test_tensorboard_flag_is_refused_for_a_baseline(tmp_path, capsys):
    code = main(["train", "--algo", "gpi-ls", "--tensorboard", "--out", str(tmp_path / "x")])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert "for algo 'gpi-ls' are invalid; allowed: algo 'momba'" in err
    assert not (tmp_path / "x").exists()
