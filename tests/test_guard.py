"""The divergence guard: non-finite losses, temperature, parameters or actions stop a run."""

import jax
import jax.numpy as jnp
import numpy as np
from test_diagnostics import agent_of, hand_batch

from momba.agent.agent import NONFINITE_QUANTITIES, nonfinite_code, nonfinite_names


def test_nonfinite_code_flags_each_quantity():
    agent = agent_of()
    state = agent.init(0)
    one = jnp.float32(1.0)
    assert int(nonfinite_code(one, one, one, state.critic, state.actor)) == 0
    nan_critic = jax.tree_util.tree_map(lambda x: x.at[(0,) * x.ndim].set(jnp.nan), state.critic)
    inf_actor = jax.tree_util.tree_map(lambda x: x.at[(0,) * x.ndim].set(jnp.inf), state.actor)
    code = nonfinite_code(jnp.float32(jnp.nan), one, jnp.float32(jnp.inf), nan_critic, inf_actor)
    assert nonfinite_names(int(code)) == [
        "critic loss",
        "alpha",
        "critic parameters",
        "actor parameters",
    ]
    assert len(NONFINITE_QUANTITIES) == 5


def test_an_update_on_a_nan_reward_reports_a_nonfinite_critic():
    agent = agent_of()
    state = agent.init(0)
    good = hand_batch([[1.0, 0.0]] * 4, [0, 0, 1, 0])
    _, metrics = jax.jit(agent.update)(state, good)
    assert int(metrics["nonfinite"]) == 0
    bad = good._replace(reward=np.array([[np.nan, 0.0]] + [[1.0, 0.0]] * 3, np.float32))
    _, metrics = jax.jit(agent.update)(state, bad)
    names = nonfinite_names(int(metrics["nonfinite"]))
    assert "critic loss" in names and "critic parameters" in names


# ---------------------------------------------------------------- the loop's guard
import re  # noqa: E402

import gymnasium as gym  # noqa: E402
import pytest  # noqa: E402

from momba.envs import make_env  # noqa: E402
from momba.training.checkpoint import load_checkpoint  # noqa: E402
from momba.training.loop import DivergenceError, resume, train, train_seeds  # noqa: E402
from momba.training.run_folder import RunFolder  # noqa: E402

NAN_ID = "momba-test/NanRewardHopper-v0"
#: Global step count at which the env returns a NaN reward (None: never); shared by all
#: instances, so with N lockstep training envs count N·t + i is instance i's step t + 1.
NAN_AT: dict[str, int | None] = {"step": None, "count": 0}


class NanRewardAt(gym.Wrapper):
    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        NAN_AT["count"] += 1
        if NAN_AT["count"] == NAN_AT["step"]:
            reward = np.full_like(reward, np.nan)
        return obs, reward, terminated, truncated, info


def _make_nan_hopper(**kwargs):
    return NanRewardAt(make_env("momba/Hopper-v4", **kwargs))


if NAN_ID not in gym.registry:
    gym.register(NAN_ID, entry_point=_make_nan_hopper)


@pytest.fixture
def nan_at():
    def arm(count):
        NAN_AT.update(step=count, count=0)

    yield arm
    NAN_AT.update(step=None, count=0)


def assert_finite_checkpoint(folder: RunFolder, at_most: int) -> None:
    arrays, meta = load_checkpoint(folder.checkpoint_path)
    assert int(meta["step"]) <= at_most
    assert all(np.isfinite(v).all() for k, v in arrays.items() if v.dtype.kind == "f"), meta["step"]
    for row in folder.read_metrics():
        assert row["step"] <= at_most and np.isfinite(row["hv"])


def test_a_nan_reward_stops_the_run_at_its_step_and_resume_finishes(tiny, tmp_path, nan_at):
    config = tiny(env_id=NAN_ID, eval_at_start=False)
    nan_at(150)
    with pytest.raises(DivergenceError, match=r"seed 3 diverged at step 150: non-finite reward"):
        train(config, tmp_path / "run", progress=False)
    folder = RunFolder(tmp_path / "run")
    assert_finite_checkpoint(folder, 150)
    nan_at(None)  # the env is fixed: the same run resumes from its last finite checkpoint
    result = resume(tmp_path / "run", progress=False)
    assert [r["step"] for r in result.rows] == [200, 400]
    assert np.isfinite(result.rows[-1]["critic_loss"])


def test_an_exploding_learning_rate_stops_the_run_with_the_quantity(tiny, tmp_path):
    # learning starts at 300, after checkpoints of the random phase; the first updates explode
    config = tiny(
        steps=600,
        learning_starts=300,
        eval_every=500,
        agent={"critic_lr": 1e30, "actor_lr": 1e30, "weight_norm": False},
    )
    with pytest.raises(DivergenceError) as caught:
        train(config, tmp_path / "run", progress=False)
    message = str(caught.value)
    assert "\n" not in message
    assert re.match(r"seed 3 diverged at step \d+: non-finite .*(loss|parameters)", message)
    assert "keeps its last finite checkpoint (step" in message
    folder = RunFolder(tmp_path / "run")
    assert_finite_checkpoint(folder, 300)
    assert [r["step"] for r in folder.read_metrics()] == [0]


def test_under_seeds_the_diverged_seed_stops_and_the_others_finish(tiny, tmp_path, nan_at):
    config = tiny(env_id=NAN_ID, eval_at_start=False)
    nan_at(2 * 150)  # instance 1 (seed 8) at its step 150
    outs = [tmp_path / "seed_7", tmp_path / "seed_8"]
    with pytest.raises(DivergenceError) as caught:
        train_seeds(config, [7, 8], outs, progress=False)
    assert str(caught.value).startswith("seed 8 diverged at step 150: non-finite reward")
    assert "seed 7" not in str(caught.value)
    done = RunFolder(outs[0]).read_metrics()
    assert [r["step"] for r in done] == [200, 400]
    assert_finite_checkpoint(RunFolder(outs[1]), 150)
