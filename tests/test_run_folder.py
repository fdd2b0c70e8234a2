"""The run folder owns its layout and its state: new, started or finished, for every reader."""

from __future__ import annotations

import dataclasses
import json
import shutil

import pytest

from momba.config import from_dict, preset
from momba.experiments.spec import Trial
from momba.experiments.trials import trial_state
from momba.report.collect import read_run
from momba.training.loop import resume
from momba.training.run_folder import (
    RunFolder,
    RunFolderError,
    RunState,
    seed_folder,
    seed_folders,
    seed_of,
    seed_run_folders,
)


def _copy(run, tmp_path, name="run"):
    out = tmp_path / name
    shutil.copytree(run, out)
    return out


def _readers(path) -> tuple[str, str, str]:
    """The state of ``path`` as the sweep, the report and the folder itself say it."""
    folder = RunFolder(path)
    config = from_dict(folder.read_config())
    return (
        trial_state(Trial(config, path, path.name)).state,
        read_run(path).state,
        folder.state().state,
    )


def test_a_new_folder(tmp_path):
    assert RunFolder(tmp_path / "absent").state() == RunState("new", 0)
    assert RunFolder(tmp_path).state() == RunState("new", 0)  # empty
    (tmp_path / "fronts").mkdir()
    (tmp_path / "config.json.tmp").write_text("{")  # a start cut short: only temporaries
    assert RunFolder(tmp_path).state() == RunState("new", 0)
    assert trial_state(Trial(preset("momba"), tmp_path, "t")).state == "new"
    (tmp_path / "fronts" / "notes.txt").write_text("mine")
    with pytest.raises(RunFolderError) as info:
        RunFolder(tmp_path).state()
    assert str(info.value) == (
        f"{tmp_path} holds notes.txt but no config.json; allowed: a momba run folder or an "
        "absent/empty folder (move it away to run this trial)"
    )


def test_a_finished_run_is_finished_for_every_reader(trained_run, tmp_path):
    run = _copy(trained_run, tmp_path)
    assert RunFolder(run).state() == RunState("finished", 120)  # its checkpoint says so
    assert _readers(run) == ("finished", "finished", "finished")
    result = resume(run, progress=False)  # nothing is trained or written
    assert result.finished and result.rows[-1]["step"] == 120
    # asked for a longer budget, its last checkpoint is a started run's
    assert RunFolder(run).state(steps=240) == RunState("started", 120)


def test_a_started_run_is_started_for_every_reader(trained_run, tmp_path):
    config = from_dict(RunFolder(trained_run).read_config())
    just_created = tmp_path / "created"
    RunFolder(just_created).create(config.to_dict(), "test")  # no evaluation, no checkpoint
    assert RunFolder(just_created).state() == RunState("started", 0)
    assert _readers(just_created) == ("started", "started", "started")
    # a checkpoint that is not finished: the run stopped at its step-120 checkpoint of 240
    longer = _copy(trained_run, tmp_path, "longer")
    folder = RunFolder(longer)
    record = json.loads(folder.config_path.read_text())
    record["config"]["steps"] = 240
    folder.config_path.write_text(json.dumps(record))
    assert folder.state() == RunState("started", 120)
    assert read_run(longer).state == "started" and not read_run(longer).finished


def _files(path) -> dict[str, bytes]:
    return {
        str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()
    }


def test_without_a_checkpoint_a_momba_run_is_not_finished_and_resume_keeps_it(
    trained_run, tmp_path
):
    # a results folder copied without its checkpoint: its agent is not there, so it is not
    # finished (a baseline, which keeps none, is: see the next test); resuming it would
    # retrain from step 0 over its results, so it is refused and nothing is touched
    run = _copy(trained_run, tmp_path)
    folder = RunFolder(run)
    folder.checkpoint_path.unlink()
    assert [r["step"] for r in folder.read_metrics()] == [0, 120]
    assert folder.state() == RunState("started", 0)
    # the sweep and the folder: not finished; the report: its results are complete (a
    # results copy, as results/ holds: momba.experiments.archive)
    assert _readers(run) == ("started", "finished", "started")
    before = _files(run)
    with pytest.raises(RunFolderError) as info:
        resume(run, progress=False)
    assert str(info.value) == (
        f"{run} holds evaluations up to step 120 but no checkpoint.npz, and resuming it would "
        "retrain from step 0 over them; allowed: put its checkpoint.npz and buffer/ back, or "
        "train afresh with --out NEW_DIR"
    )
    assert _files(run) == before


def test_a_baseline_folder_finishes_by_its_metrics(tmp_path):
    config = dataclasses.replace(preset("momba"), algo="pgmorl", label="pgmorl", steps=1000)
    folder = RunFolder(tmp_path / "pgmorl")
    folder.create(config.to_dict(), "test")
    folder.write_metrics([{"step": 0, "hv": 1.0, "eum": 0.1}, {"step": 500, "hv": 2.0}])
    assert folder.state() == RunState("started", 0)
    folder.write_metrics([{"step": 0, "hv": 1.0}, {"step": 500}, {"step": 1000, "hv": 3.0}])
    assert folder.state() == RunState("finished", 1000)
    assert folder.baseline_log_path == folder.path / "baseline.log"


def test_the_seed_folders_layout(tmp_path):
    assert seed_folder(tmp_path, 3) == tmp_path / "seed_3"
    assert seed_of(tmp_path / "seed_12") == 12
    assert seed_of(tmp_path / "seed_x") is None and seed_of(tmp_path / "run") is None
    assert seed_folders(tmp_path / "root", [2, 10]) == [
        tmp_path / "root" / "seed_2",
        tmp_path / "root" / "seed_10",
    ]
    config = preset("momba")
    for k in (10, 2):
        RunFolder(seed_folder(tmp_path, k)).create(config.to_dict(), "test")
    (tmp_path / "seed_5").mkdir()  # no run in it
    assert seed_run_folders(tmp_path) == [tmp_path / "seed_2", tmp_path / "seed_10"]
    (tmp_path / "notes.txt").write_text("")
    with pytest.raises(RunFolderError, match="already holds other files"):
        seed_folders(tmp_path, [0])


def test_re_evaluations_are_stored_under_evaluations(tmp_path):
    import numpy as np

    folder = RunFolder(tmp_path)
    arrays = {"returns": np.ones((2, 2))}
    path = folder.write_evaluation(150, 3, 1, 0, arrays, {"step": 150, "hv": 2.5})
    assert path == tmp_path / "evaluations" / "step_000000150-p3-e1-s0.npz"
    assert json.loads(path.with_suffix(".json").read_text()) == {"step": 150, "hv": 2.5}
    np.testing.assert_array_equal(np.load(path)["returns"], arrays["returns"])
    # its readers: the listing, the step in the name, the arrays, a damaged file by name
    assert folder.evaluation_paths() == [path]
    assert RunFolder.step_of(path) == 150 and RunFolder.step_of(tmp_path / "x.npz") is None
    np.testing.assert_array_equal(folder.read_evaluation(path)["returns"], arrays["returns"])
    path.write_bytes(path.read_bytes()[:40])
    with pytest.raises(RunFolderError, match=rf"^{path} is damaged \(not a complete .npz"):
        folder.read_evaluation(path)


def test_every_file_of_a_run_folder_is_named_by_the_run_folder(tmp_path):
    from momba.experiments.spec import trial_id
    from momba.training.tensorboard_log import TensorBoard

    folder = RunFolder(tmp_path)
    names = {
        folder.config_path: "config.json",
        folder.metrics_path: "metrics.csv",
        folder.front_path(5000): "fronts/step_000005000.npz",
        folder.front_plot_path: "front.png",
        folder.checkpoint_path: "checkpoint.npz",
        folder.tensorboard_dir: "tensorboard",
        folder.baseline_log_path: "baseline.log",
        folder.utilities_paths[0]: "utilities.npz",
        folder.utilities_paths[1]: "utilities.json",
        folder.normaliser_path: "normaliser.json",
    }
    assert [p.relative_to(tmp_path).as_posix() for p in names] == list(names.values())
    assert TensorBoard.log_dir(tmp_path) == folder.tensorboard_dir
    # a sweep's trial folder is a seed folder of its (label, env) cell, without JAX
    assert trial_id("momba", "momba/Hopper-v4", 3) == "momba/momba-Hopper-v4/seed_3"
    assert seed_folder("momba/momba-Hopper-v4", 3).as_posix() == trial_id(
        "momba", "momba/Hopper-v4", 3
    )
