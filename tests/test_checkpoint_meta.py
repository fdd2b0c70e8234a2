"""The checkpoint's meta record, typed (:class:`~momba.training.checkpoint.CheckpointMeta`), and
:func:`~momba.training.checkpoint.restore`, the one reader of its agent state."""

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from momba.training.checkpoint import (
    CHECKPOINT_NAME,
    CheckpointError,
    CheckpointMeta,
    flatten_state,
    mark_diverged,
    restore,
    save_checkpoint,
)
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


# ----------------------------------------------------------------------------- restore
@struct.dataclass
class _State:
    """A two-field agent-state stand-in (a dataclass pytree, like AgentState)."""

    actor: Any
    critic: Any


def _state() -> _State:
    return _State(
        actor={"w": np.arange(6, dtype=np.float32).reshape(2, 3), "b": np.float32(0.5)},
        critic=np.arange(4, dtype=np.int32),
    )


def test_restore_fills_the_template_bit_equal_and_returns_the_typed_meta(tmp_path):
    state = _state()
    meta = CheckpointMeta(config={"steps": 10}, step=7, rows=[{"step": 5, "hv": 1.0}])
    save_checkpoint(tmp_path / CHECKPOINT_NAME, flatten_state(state), meta.to_dict())
    shapes = jax.eval_shape(lambda: jax.tree_util.tree_map(jnp.asarray, state))
    restored, read = restore(tmp_path, shapes)  # shapes only: nothing is computed
    assert read == meta
    for got, want in zip(
        jax.tree_util.tree_leaves(restored), jax.tree_util.tree_leaves(state), strict=True
    ):
        assert np.asarray(got).dtype == np.asarray(want).dtype
        np.testing.assert_array_equal(got, want)


def test_restore_of_some_leaves_reads_only_those(tmp_path):
    state = _state()
    arrays = flatten_state(state)
    actor_only = {k: v for k, v in arrays.items() if k.startswith("agent/.actor")}
    assert actor_only and len(actor_only) < len(arrays)
    save_checkpoint(tmp_path / CHECKPOINT_NAME, actor_only, {"step": 3})  # no critic stored
    part, meta = restore(tmp_path, state, leaves=("actor",))
    assert part.critic is None and meta.step == 3
    np.testing.assert_array_equal(part.actor["w"], state.actor["w"])
    with pytest.raises(CheckpointError, match=r"lacks agent/\.critic"):
        restore(tmp_path, state)  # every leaf: the missing one is named
    with pytest.raises(ValueError, match="'value' is no field of _State; allowed: actor, critic"):
        restore(tmp_path, state, leaves=("value",))
    with pytest.raises(ValueError, match="needs a dataclass template"):
        restore(tmp_path, {"actor": 1}, leaves=("actor",))
    with pytest.raises(CheckpointError, match="no checkpoint at"):
        restore(tmp_path / "elsewhere", state)


def test_restore_refuses_another_shape_in_one_line(tmp_path):
    state = _state()
    save_checkpoint(tmp_path / CHECKPOINT_NAME, flatten_state(state), {"step": 1})
    other = state.replace(critic=np.zeros(5, np.int32))
    with pytest.raises(CheckpointError) as e:
        restore(tmp_path, other)
    assert "\n" not in str(e.value)
    assert "has agent/.critic of shape (4,) int32; this config needs (5,) int32" in str(e.value)
