"""A user's own env end to end: ``module:Env-v0`` ids, ``env_kwargs``, validation, the
recorded env interface (tests/userenv_demo.py is the user's module)."""

import json
import sys

import gymnasium as gym
import numpy as np
import pytest
from conftest import tiny_train_flags
from gymnasium import spaces

from momba.cli import main
from momba.config import Config, EnvKwargs, from_dict, override
from momba.envs import make_env, validate_env_id
from momba.policy import load_policy

USER_ID = "userenv_demo:momba-test/Point-v0"
TINY = tiny_train_flags(50)


def _forget_user_module():
    """As in a fresh process: the module is not imported and its id not registered."""
    sys.modules.pop("userenv_demo", None)
    gym.registry.pop("momba-test/Point-v0", None)


@pytest.fixture(scope="module")
def user_run(tmp_path_factory):
    _forget_user_module()
    out = tmp_path_factory.mktemp("user") / "run"
    args = ["train", "--env", USER_ID, "--set", "env_kwargs.scale=10", "--out", str(out)]
    assert main([*args, *TINY]) == 0
    return out


# ------------------------------------------------------------------------------ config
def test_env_kwargs_is_a_config_field_that_old_configs_do_not_see():
    plain = Config()
    assert "env_kwargs" not in plain.to_dict()  # existing runs keep their config.json
    assert from_dict(json.loads(plain.to_json())) == plain
    c = override(plain, "env_kwargs.scale", "10")
    c = override(c, "env_kwargs.name", "abc")
    assert c.env_kwargs == {"scale": 10, "name": "abc"} and isinstance(c.env_kwargs, EnvKwargs)
    assert json.loads(c.to_json())["env_kwargs"] == {"name": "abc", "scale": 10}
    assert from_dict(c.to_dict()) == c and hash(from_dict(c.to_dict())) == hash(c)
    assert override(plain, "env_kwargs", {"a": [1, 2]}).env_kwargs == {"a": [1, 2]}
    assert plain.env_kwargs == {}  # override built a new one
    with pytest.raises(ValueError, match=r"^env_kwargs\.1x is invalid; allowed: env_kwargs"):
        override(plain, "env_kwargs.1x", "3")
    with pytest.raises(ValueError, match=r"^env_kwargs=3 is invalid; allowed: a JSON object"):
        override(plain, "env_kwargs", "3")
    with pytest.raises(TypeError):
        c.env_kwargs["scale"] = 1


# --------------------------------------------------------------------------- validation
class _Unbounded(gym.Env):
    def __init__(self, action=None, observation=None):
        self.action_space = action or spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self.observation_space = observation or spaces.Box(-1, 1, shape=(3,), dtype=np.float32)
        self.reward_space = spaces.Box(-1, 1, shape=(2,), dtype=np.float32)


def _register(name, **kwargs):
    if name not in gym.registry:
        gym.register(name, entry_point=lambda: _Unbounded(**kwargs), disable_env_checker=True)
    return name


@pytest.mark.parametrize(
    ("env_id", "fragment"),
    [
        (_register("momba-test/Inf-v0"), "action bounds low=[-inf, -inf] high=[inf, inf]; "),
        (
            _register("momba-test/Discrete-v0", action=spaces.Discrete(3)),
            "action space Discrete(3); momba needs a continuous (floating-point Box)",
        ),
        (
            _register("momba-test/IntBox-v0", action=spaces.Box(-1, 1, (2,), np.int64)),
            "momba needs a continuous (floating-point Box) action space",
        ),
        (
            _register(
                "momba-test/DictObs-v0",
                action=spaces.Box(-1, 1, (2,), np.float32),
                observation=spaces.Dict({"a": spaces.Discrete(2)}),
            ),
            "FlattenObservation",
        ),
        ("nosuchmodule_xyz:Env-v0", "module 'nosuchmodule_xyz' cannot be imported"),
        ("json:Env-v0", "importing 'json' registered no 'Env-v0'"),
    ],
)
def test_unusable_envs_are_refused_in_one_line(env_id, fragment, capsys, tmp_path):
    with pytest.raises(ValueError) as info:
        validate_env_id(env_id)
    assert fragment in str(info.value) and "\n" not in str(info.value)
    assert main(["train", "--env", env_id, "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and "\n" not in err and not (tmp_path / "run").exists()


def test_a_keyword_the_env_does_not_take_is_one_line(capsys):
    with pytest.raises(ValueError, match=r"cannot be built with keyword arguments \{'speed': 3\}"):
        validate_env_id(USER_ID, {"speed": 3})
    assert main(["train", "--env", USER_ID, "--set", "env_kwargs.speed=3", *TINY]) == 2
    assert "env_kwargs.NAME=VALUE" in capsys.readouterr().err


# ------------------------------------------------------------------------- end to end
def test_a_module_colon_id_trains_with_its_kwargs_and_records_the_interface(user_run):
    record = json.loads((user_run / "config.json").read_text())
    assert record["config"]["env_id"] == USER_ID
    assert record["config"]["env_kwargs"] == {"scale": 10}
    assert record["env_interface"] == {
        "env_id": USER_ID,
        "observation_shape": [2, 3],
        "obs_dim": 6,
        "action_shape": [2],
        "action_dim": 2,
        "action_low": [-2.0, -2.0],
        "action_high": [2.0, 2.0],
        "objectives": ["obj0", "obj1", "obj2"],
        "reward_dim": 3,
    }


def test_load_policy_needs_no_env_and_flattens_observations(user_run, monkeypatch):
    import gymnasium

    def no_env(*args, **kwargs):
        raise AssertionError("load_policy built the env")

    monkeypatch.setattr(gymnasium, "make", no_env)  # what every env of momba.envs goes through
    policy = load_policy(user_run)
    assert (policy.obs_dim, policy.observation_shape, policy.action_dim) == (6, (2, 3), 2)
    assert policy.objectives == ("obj0", "obj1", "obj2")
    np.testing.assert_array_equal(policy.action_space.high, [2.0, 2.0])
    obs = np.random.default_rng(0).normal(size=(4, 2, 3))
    w = [0.2, 0.3, 0.5]
    batch = policy.act(obs, w)
    assert batch.shape == (4, 2)
    np.testing.assert_array_equal(batch, policy.act(obs.reshape(4, 6), w))
    np.testing.assert_array_equal(policy.act(obs[1], w), batch[1])
    with pytest.raises(ValueError, match=r"allowed: \(6,\) or \(B, 6\) or \(2, 3\)"):
        policy.act(np.zeros(5), w)


def test_an_old_folder_without_the_interface_still_loads(user_run, tmp_path):
    import shutil

    old = tmp_path / "old"
    shutil.copytree(user_run, old)
    record = json.loads((old / "config.json").read_text())
    del record["env_interface"]
    (old / "config.json").write_text(json.dumps(record))
    a, b = load_policy(user_run), load_policy(old)  # b builds the env (with its env_kwargs)
    assert a.interface == b.interface
    obs = np.random.default_rng(1).normal(size=(3, 6))
    np.testing.assert_array_equal(a.act(obs, [1, 0, 0]), b.act(obs, [1, 0, 0]))


def test_the_env_kwargs_reach_every_rebuilt_env(user_run):
    from momba.deploy.play import play

    policy = load_policy(user_run)
    front = policy.front()
    i = 1
    seed = policy.config.seed + i  # one episode per preference: the evaluator's reset seed
    (episode,) = play(policy, front.preferences[i], episodes=1, seed=seed)
    np.testing.assert_allclose(episode.returns, front.episode_returns[i, 0], rtol=1e-5)
    plain = make_env(USER_ID)  # scale 1: the recorded returns are 10x these
    obs, _ = plain.reset(seed=seed)
    total = np.zeros(3)
    for _ in range(episode.length):
        obs, r, *_ = plain.step(policy.act(obs, front.preferences[i]))
        total += r
    np.testing.assert_allclose(10 * total, episode.returns, rtol=1e-4)


@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")
def test_play_records_an_env_that_takes_no_frame_size(user_run, tmp_path, capsys):
    import imageio.v3 as iio

    args = ["play", str(user_run), "--pref", "1,1,2", "--episodes", "1", "--max-steps", "4"]
    assert main([*args, "--video", str(tmp_path / "own.gif")]) == 0
    captured = capsys.readouterr()
    assert "--pref 1,1,2 scaled to sum to 1: 0.25,0.25,0.5" in captured.err
    assert "preference (0.25, 0.25, 0.5)" in captured.out
    assert "(4 frames, 32x32)" in captured.out
    # the env's own frames (a GIF may merge identical frames, so only their size is checked)
    assert iio.imread(tmp_path / "own.gif").shape[1:] == (32, 32, 3)
    assert main([*args, "--video", str(tmp_path / "big.mp4"), "--size", "64x48"]) == 0
    assert "(4 frames, 64x48)" in capsys.readouterr().out
    assert iio.imread(tmp_path / "big.mp4").shape == (4, 48, 64, 3)  # scaled to --size


def test_momba_evaluate_rebuilds_the_env_with_its_kwargs_and_pick_reads_it(user_run, capsys):
    from momba.policy import read_front

    args = ["evaluate", str(user_run), "--eval-prefs", "3", "--eval-episodes", "1"]
    assert main([*args, "--no-progress"]) == 0
    capsys.readouterr()
    name = "evaluations/step_000000050-p3-e1-s0.npz"
    again, trained = read_front(user_run, file=name), read_front(user_run)
    # the training's last evaluation, re-run: equal only if env_kwargs.scale=10 reached it
    np.testing.assert_allclose(again.returns, trained.returns, rtol=1e-5)
    assert main(["pick", str(user_run), "--maximize", "obj0", "--from", name, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["index"] == int(np.argmax(again.returns[:, 0]))


def test_sweep_files_take_env_kwargs_and_check_them_first(tmp_path):
    from momba.experiments import expand

    data = {
        "name": "mine",
        "envs": [USER_ID],
        "seeds": 1,
        "steps": 50,
        "set": {"env_kwargs": {"scale": 2}, "eval_prefs": 3},
        "variants": ["momba", {"preset": "momba", "label": "x3", "set": {"env_kwargs.scale": 3}}],
    }
    sweep = expand(data, path=tmp_path / "s.yaml", root=tmp_path / "r")
    assert [t.config.env_kwargs for t in sweep.trials] == [{"scale": 2}, {"scale": 3}]
    assert sweep.trials[0].id == "momba/userenv_demo-momba-test-Point-v0/seed_0"
    bad = {**data, "variants": [{"preset": "momba", "set": {"env_kwargs.speed": 1}}]}
    with pytest.raises(ValueError, match=r"^variant momba: environment .* cannot be built with"):
        expand(bad, path=tmp_path / "s.yaml", root=tmp_path / "r")
