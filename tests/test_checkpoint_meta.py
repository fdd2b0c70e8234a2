"""The checkpoint's meta record, typed (:class:`momba.training.checkpoint.CheckpointMeta`)."""

import numpy as np

from momba.training.checkpoint import CheckpointMeta, mark_diverged, save_checkpoint
from momba.training.run_folder import RunFolder, RunState


def test_meta_round_trips_through_the_state_file(tmp_path):
    meta = CheckpointMeta(
        config={"steps": 400},
        step=150,
        episodes=7,
        wall_s=12.5,
        train_s=10.25,
        rows=[{"step": 0, "hv": 1.5}],
        last_train={"alpha": 0.2},
        saturation_warned=True,
        host_rng={"bit_generator": "PCG64", "state": {"state": 5, "inc": 3}},
        finished=False,
        batch_seeds=[3, 4],
    )
    record = meta.to_dict()
    assert "diverged" not in record  # written only once set
    path = tmp_path / "checkpoint.npz"
    save_checkpoint(path, {"agent/x": np.zeros(2)}, {**record, "buffer": {"rows": 0}})
    assert CheckpointMeta.read(path) == meta  # the format's own keys are dropped
    mark_diverged(path, "seed 3 diverged at step 151: non-finite reward")
    diverged = CheckpointMeta.read(path)
    assert diverged.diverged == "seed 3 diverged at step 151: non-finite reward"
    assert diverged.step == 150 and diverged.rows == meta.rows


def test_an_old_record_reads_with_its_defaults():
    old = {"config": {}, "step": 40, "episodes": 2, "wall_s": 3.0, "rows": [], "last_train": {}}
    meta = CheckpointMeta.from_dict(old)  # before train_s, batch_seeds and the warning flag
    assert (meta.train_s, meta.batch_seeds, meta.saturation_warned) == (None, None, False)
    assert (meta.step, meta.wall_s, meta.finished, meta.diverged) == (40, 3.0, False, None)


def test_the_folder_state_reads_the_typed_record(tmp_path):
    folder = RunFolder(tmp_path / "run")
    folder.create({"steps": 100, "algo": "momba"}, "test")
    meta = CheckpointMeta(config={"steps": 100}, step=100, finished=True)
    save_checkpoint(folder.checkpoint_path, {"agent/x": np.zeros(1)}, meta.to_dict())
    assert folder.state() == RunState("finished", 100)
    assert folder.state(200) == RunState("started", 100)  # a larger budget: not finished
