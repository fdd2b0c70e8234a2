"""A practitioner's own problem (issue 38): costs as objectives and the reference point, envs
without a time limit, the env's contract, export outputs, the report's task key, numeric
config ranges and objective names."""

from __future__ import annotations

import json
import shutil

import gymnasium as gym
import numpy as np
import pytest
from conftest import tiny_train_flags
from gymnasium import spaces

from momba.cli import main
from momba.config import Config, from_dict, override
from momba.envs import make_batched_env, validate_env_id
from momba.evaluation import evaluate_front, hypervolume, resolve_ref_point
from momba.training.evaluations import Evaluator, evaluation_settings, run_ref_point
from momba.training.run_folder import config_difference

CAR = "mo-mountaincarcontinuous-v0"  # objectives: -1 per step, -action² per step: costs
COST_REF = "-1000,-1000"  # below every return of its 999-step episodes


def _one_line(text: str) -> str:
    """``text``, asserted to be one line; a tiny run's "no gradient update" warning aside."""
    lines = [x for x in text.strip().splitlines() if "< learning_starts=" not in x]
    assert len(lines) == 1, text
    return lines[0]


# --------------------------------------------------------------------------- the config
def test_ref_point_and_objectives_are_fields_old_configs_do_not_see():
    plain = Config()
    data = plain.to_dict()
    assert "ref_point" not in data and "objectives" not in data  # old config.json unchanged
    assert plain.digest() == "4ce81407d7d6de51"  # the digest of every run before the fields
    assert config_difference(data, plain) == {}
    c = override(override(plain, "ref_point", "-100,-50.5"), "objectives", "reach,energy")
    assert c.ref_point == (-100.0, -50.5) and c.objectives == ("reach", "energy")
    assert json.loads(c.to_json())["ref_point"] == [-100.0, -50.5]
    assert from_dict(c.to_dict()) == c and hash(from_dict(c.to_dict())) == hash(c)
    assert config_difference(data, c) == {
        "objectives": (None, ["reach", "energy"]),
        "ref_point": (None, [-100.0, -50.5]),
    }
    assert override(plain, "ref_point", -3).ref_point == (-3.0,)
    assert override(c, "ref_point", "none").ref_point is None


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("agent.critic_lr", "-1", "agent.critic_lr=-1.0 is invalid; allowed: a finite number > 0"),
        ("actor_lr", "0", "agent.actor_lr=0.0 is invalid; allowed: a finite number > 0"),
        ("alpha_lr", "nan", "agent.alpha_lr=nan is invalid; allowed: a finite number > 0"),
        ("alpha_init", "0", "agent.alpha_init=0.0 is invalid; allowed: a finite number > 0"),
        ("reward_scale", "-3", "agent.reward_scale=-3.0 is invalid; allowed: a finite number > 0"),
        ("c_shift", "0", "agent.c_shift=0.0 is invalid; allowed: a finite number > 0"),
        ("v_max", "inf", "agent.v_max=inf is invalid; allowed: a finite number"),
        ("target_entropy", "-inf", "agent.target_entropy=-inf is invalid; allowed: a finite"),
        ("ref_point", "1,nan", "ref_point=1,nan is invalid; allowed: finite numbers, one per"),
        ("ref_point", "1,x", "ref_point='1,x' is invalid; allowed: comma-separated numbers"),
        ("objectives", "a,a", "objectives=a,a repeats a name; allowed: distinct names"),
        ("objectives", "a, b", "objectives=a,b"),  # stripped: valid (checked below)
    ],
)
def test_numeric_ranges_are_one_line_errors_naming_the_field(key, value, message):
    try:
        override(Config(), key, value).validate()
    except ValueError as e:
        assert _one_line(str(e)).startswith(message)
    else:
        assert key == "objectives" and override(Config(), key, value).objectives == ("a", "b")


def test_cli_flags_name_the_flag(capsys):
    assert main(["train", "--set", "critic_lr=-1", "--no-progress"]) == 2
    assert _one_line(capsys.readouterr().err).endswith(
        "agent.critic_lr=-1.0 is invalid; allowed: a finite number > 0"
    )
    assert main(["train", "--ref-point", "1,inf", "--no-progress"]) == 2
    assert "--ref-point 1,inf is invalid" in _one_line(capsys.readouterr().err)


def test_steps_below_learning_starts_warn_in_one_line(capsys):
    Config(steps=123, learning_starts=456).validate()
    assert capsys.readouterr().err == ""  # a config being built, or checked: no warning
    Config(steps=123, learning_starts=456).validate(warn=True)  # a trainer's
    Config(steps=123, learning_starts=456, seed=1).validate(warn=True)  # said once
    err = capsys.readouterr().err
    assert err.startswith("momba: warning: steps=123 < learning_starts=456: no gradient update")
    assert err.count("\n") == 1
    Config(steps=456, learning_starts=456).validate(warn=True)  # one update at the end: fine
    assert capsys.readouterr().err == ""


# ------------------------------------------------------------------ the reference point
def test_resolve_ref_point():
    np.testing.assert_array_equal(resolve_ref_point(None, 3), [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(resolve_ref_point(None, 2, (-5, -6)), [-5.0, -6.0])
    np.testing.assert_array_equal(resolve_ref_point((-1,), 2, (-5, -6)), [-1.0, -1.0])
    np.testing.assert_array_equal(resolve_ref_point((-1, 2), 2), [-1.0, 2.0])
    with pytest.raises(ValueError, match=r"^ref_point=1,2,3 is invalid for 'x'; allowed: 2 fi"):
        resolve_ref_point((1, 2, 3), 2, where=" for 'x'")


def _random_policy(seed: int = 0):
    rng = np.random.default_rng(seed)
    return lambda obs, w: rng.uniform(-1.0, 1.0, size=(len(obs), 1))


def test_costs_as_objectives_get_a_non_zero_hv_with_a_reference_point_below_them():
    front = evaluate_front(CAR, _random_policy(), num_preferences=2, episodes=1, seed=0)
    returns = front.returns
    assert (returns < 0).all() and (returns >= -1000).all()  # costs: every return <= 0
    assert front.metrics()["hv"] == 0.0  # the paper's reference point 0: HV 0 forever
    ref = np.array([-1000.0, -1000.0])
    hv = front.metrics(ref)["hv"]
    # two points (or one): the union of their boxes above the reference point, by hand
    (a, b), (c, e) = returns - ref
    by_hand = a * b + c * e - min(a, c) * min(b, e)
    assert hv > 0 and hv == pytest.approx(by_hand, rel=1e-12)
    assert hv == hypervolume(returns, ref)


def test_the_evaluator_uses_the_config_point_and_warns_once(capsys):
    config = Config(env_id=CAR, steps=10, eval_prefs=2, eval_episodes=1)
    evaluator = Evaluator(config, 2, None)
    np.testing.assert_array_equal(evaluator.ref_point, [0.0, 0.0])
    returns = np.array([[-999.0, -30.0], [-999.0, -20.0]])
    assert evaluator.warn_if_dominated(returns, 0)
    err = _one_line(capsys.readouterr().err)
    assert "every point of the evaluation at step 0 is at or below the reference point 0,0" in err
    assert "--ref-point" in err and "-999,-30" in err
    assert not evaluator.warn_if_dominated(np.array([[1.0, -1.0]]), 5)  # one point is above
    costs = Evaluator(override(config, "ref_point", "-1000"), 2, None)
    np.testing.assert_array_equal(costs.ref_point, [-1000.0, -1000.0])
    assert not costs.warn_if_dominated(returns, 0)


class _Declaring(gym.Env):
    """An env that declares its own reference point and objective names."""

    ref_point = (-50.0, -60.0)
    objective_names = ("reach", "energy")

    def __init__(self, broken: str = ""):
        self.observation_space = spaces.Box(-1, 1, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Box(-1, 1, shape=(1,), dtype=np.float32)
        self.reward_space = spaces.Box(-1, 0, shape=(2,), dtype=np.float32)
        self.broken = broken
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        obs = np.zeros(2, np.float32)
        return (np.full(2, np.nan, np.float32) if self.broken == "obs" else obs), {}

    def step(self, action):
        self.t += 1
        reward = np.array([-1.0, -float(np.square(action).sum())], np.float32)
        if self.broken == "nan" and self.t == 2:
            reward[1] = np.nan
        if self.broken == "length" or (self.broken == "late-length" and self.t == 10):
            reward = np.r_[reward, 0.0]
        return np.zeros(2, np.float32), reward, False, False, {}


def _register(name, limit=20, **kwargs):
    if name not in gym.registry:
        gym.register(
            name,
            entry_point=lambda **kw: _Declaring(**{**kwargs, **kw}),
            max_episode_steps=limit,
            disable_env_checker=True,
        )
    return name


DECLARING = _register("momba-test/Declaring-v0")


def test_an_env_declares_its_reference_point_and_names_and_the_config_wins():
    ref, names = evaluation_settings(Config(env_id=DECLARING), 2)
    np.testing.assert_array_equal(ref, [-50.0, -60.0])
    assert names == ("reach", "energy")
    config = override(override(Config(env_id=DECLARING), "ref_point", "-7,-8"), "objectives", "a,b")
    ref, names = evaluation_settings(config, 2)
    np.testing.assert_array_equal(ref, [-7.0, -8.0])
    assert names == ("a", "b")
    ref, names = evaluation_settings(Config(env_id="momba/Hopper-v4"), 2)  # the paper's task
    np.testing.assert_array_equal(ref, [0.0, 0.0])
    assert names == ("forward", "jump")
    with pytest.raises(ValueError, match=r"^objectives=a,b,c names 3 objective\(s\); allowed: 2"):
        evaluation_settings(override(Config(env_id=DECLARING), "objectives", "a,b,c"), 2)


def test_an_old_folder_without_the_key_used_zero():
    np.testing.assert_array_equal(run_ref_point({"config": {}}, 3), [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(run_ref_point({"config": {"ref_point": [-2]}}, 2), [-2, -2])
    np.testing.assert_array_equal(run_ref_point({"ref_point": [-1, -3], "config": {}}, 2), [-1, -3])


# ------------------------------------------------------------- time limit and contract
def test_an_env_without_a_time_limit_is_refused_before_any_work(tmp_path, capsys):
    name = _register("momba-test/Endless-v0", limit=None)
    with pytest.raises(ValueError) as info:
        validate_env_id(name)
    message = _one_line(str(info.value))
    assert message.startswith("Environment 'momba-test/Endless-v0' has no time limit")
    assert "--set env_kwargs.max_episode_steps=N" in message
    out = tmp_path / "run"
    assert main(["train", "--env", name, "--out", str(out), *tiny_train_flags(20)]) == 2
    assert "max_episode_steps" in _one_line(capsys.readouterr().err) and not out.exists()
    validate_env_id(name, {"max_episode_steps": 7})  # gymnasium.make applies a TimeLimit
    with make_batched_env(name, 2, env_kwargs={"max_episode_steps": 7}) as batch:
        assert batch.max_episode_steps == 7


@pytest.mark.parametrize(
    ("broken", "fragment"),
    [
        ("length", "returned a reward of length 3 at step 1 of an episode; allowed: length 2"),
        ("nan", "returned a non-finite reward [-1.0, nan] at step 2 of an episode; allowed: fin"),
        ("obs", "returned a non-finite observation at reset (NaN or inf at index 0)"),
    ],
)
def test_the_contract_is_checked_at_the_first_steps(broken, fragment, tmp_path, capsys):
    name = _register(f"momba-test/Broken-{broken}-v0", broken=broken)
    with pytest.raises(ValueError) as info:
        validate_env_id(name)
    message = _one_line(str(info.value))
    assert message.startswith(f"Environment {name!r} ") and fragment in message
    out = tmp_path / "run"
    assert main(["train", "--env", name, "--out", str(out), *tiny_train_flags(20)]) == 2
    assert fragment in _one_line(capsys.readouterr().err) and not out.exists()


def test_a_later_reward_of_the_wrong_length_is_named_and_leaves_no_folder(tmp_path, capsys):
    name = _register("momba-test/Broken-late-v0", broken="late-length")
    validate_env_id(name)  # its first steps are fine
    with make_batched_env(name, 2) as batch:
        batch.reset([0, 1])
        for _ in range(9):
            batch.step(np.zeros((2, 1)))
        with pytest.raises(ValueError, match=r"reward of length 3 at step 10 of an episode"):
            batch.step(np.zeros((2, 1)))
    out = tmp_path / "run"  # fails in the step-0 evaluation, after the folder was created
    assert main(["train", "--env", name, "--out", str(out), *tiny_train_flags(20)]) == 2
    assert "at step 10 of an episode" in _one_line(capsys.readouterr().err)
    assert not out.exists()


def test_an_env_kwarg_of_the_wrong_type_names_the_parameter(capsys):
    user = "userenv_demo:momba-test/Point-v0"
    with pytest.raises(ValueError) as info:
        validate_env_id(user, {"scale": "abc"})
    assert _one_line(str(info.value)) == (
        "env_kwargs.scale='abc' is invalid for environment 'userenv_demo:momba-test/Point-v0'; "
        "allowed: a number (the constructor's scale defaults to 1.0)"
    )
    args = ["train", "--env", user, "--set", "env_kwargs.scale=abc", *tiny_train_flags(20)]
    assert main(args) == 2
    assert "env_kwargs.scale='abc' is invalid" in _one_line(capsys.readouterr().err)
    validate_env_id(user, {"scale": 2})  # an int for a float parameter is fine
    from momba.envs.registration import _kwarg_of_wrong_type

    assert _kwarg_of_wrong_type(user, {"scale": True}).startswith(
        "env_kwargs.scale=True is invalid for environment"
    )  # what a constructor that fails is told: a bool is no number here
    assert _kwarg_of_wrong_type(user, {"scale": 0.5, "render_mode": None}) is None
    assert _kwarg_of_wrong_type(user, {"scale": True}, strings_only=True) is None


# ------------------------------------------------------------ a run with costs, end to end
@pytest.fixture(scope="module")
def cost_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("costs") / "run"
    flags = ["--ref-point", COST_REF, "--set", "objectives=time,fuel"]
    assert main(["train", "--env", CAR, "--out", str(out), *flags, *tiny_train_flags(40)]) == 0
    return out


def test_a_run_records_its_reference_point_and_names_and_its_hv_is_not_zero(cost_run):
    record = json.loads((cost_run / "config.json").read_text())
    assert record["ref_point"] == [-1000.0, -1000.0]
    assert record["config"]["ref_point"] == [-1000.0, -1000.0]
    assert record["env_interface"]["objectives"] == ["time", "fuel"]
    from momba.training.run_folder import RunFolder

    folder = RunFolder(cost_run)
    for row in folder.read_metrics():
        returns = folder.read_front(int(row["step"]))["returns"]
        assert (returns < 0).all()
        assert row["hv"] > 0 and row["hv"] == pytest.approx(hypervolume(returns, [-1000] * 2))


def test_pick_names_the_objectives_and_reports_the_hv(cost_run, capsys):
    assert main(["pick", str(cost_run), "--maximize", "fuel", "--at-least", "time=-1000"]) == 0
    out = capsys.readouterr().out
    assert "time" in out and "fuel" in out
    assert "over the reference point -1000,-1000)" in out
    assert main(["pick", str(cost_run), "--weights", "1,1", "--json"]) == 0
    choice = json.loads(capsys.readouterr().out)
    assert choice["objectives"] == ["time", "fuel"] and choice["ref_point"] == [-1000.0, -1000.0]
    assert choice["hv"] > 0


def test_momba_evaluate_uses_the_runs_reference_point(cost_run, capsys):
    assert main(["evaluate", str(cost_run), "--eval-prefs", "2", "--eval-episodes", "1"]) == 0
    record = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert record["hv"] > 0


def test_export_never_overwrites_and_refuses_a_json_out(cost_run, tmp_path, capsys):
    model = tmp_path / "model.json"
    assert main(["export", str(cost_run), "--out", str(model)]) == 2
    err = _one_line(capsys.readouterr().err)
    assert f"--out {model} is invalid: the policy card is written to FILE.json" in err
    assert not model.exists()
    onnx_file = tmp_path / "p.onnx"
    (tmp_path / "p.json").write_text("mine")  # a file of the user's where the card would go
    assert main(["export", str(cost_run), "--out", str(onnx_file), "--samples", "5"]) == 2
    assert "already exists; allowed: a new file, or --force" in _one_line(capsys.readouterr().err)
    assert (tmp_path / "p.json").read_text() == "mine" and not onnx_file.exists()
    args = ["export", str(cost_run), "--out", str(onnx_file), "--samples", "5", "--force"]
    assert main(args) == 0
    card = json.loads((tmp_path / "p.json").read_text())
    assert card["objectives"] == ["time", "fuel"] and onnx_file.stat().st_size > 0
    capsys.readouterr()
    assert main(args[:-1]) == 2  # the model now exists: again only with --force
    assert "p.onnx already exists" in capsys.readouterr().err


# ------------------------------------------------------------------------------ report
def _copy(run, root, name, **config):
    """A copy of ``run`` under ``root/name`` whose config.json's config fields are changed."""
    out = root / name
    shutil.copytree(run, out, ignore=shutil.ignore_patterns(".lock"))
    path = out / "config.json"
    record = json.loads(path.read_text())
    for key, value in config.items():
        if key == "ref_point":
            record["ref_point"] = value
        else:
            record["config"][key] = value
    path.write_text(json.dumps(record))
    return out


def test_the_report_keys_runs_by_env_kwargs_and_refuses_mixed_reference_points(cost_run, tmp_path):
    from momba.report.collect import collect
    from momba.report.tables import default_reference

    root = tmp_path / "results"
    _copy(cost_run, root, "a")
    _copy(cost_run, root, "b", env_kwargs={"goal_velocity": 0.01})
    collection = collect(root)
    assert sorted(collection.groups) == [
        (CAR, "momba"),
        (f"{CAR} goal_velocity=0.01", "momba"),
    ]  # two settings of one env: two tasks, not two seeds of one (nor a skipped duplicate)
    assert collection.notes == []
    group = collection.groups[(CAR, "momba")]
    assert group.runs[0].objectives == ("time", "fuel")
    assert group.runs[0].ref_point == (-1000.0, -1000.0)
    assert default_reference(collection) == ("momba", None)
    _copy(cost_run, root, "c", seed=1, ref_point=[-500.0, -500.0])
    with pytest.raises(ValueError) as info:
        collect(root)
    message = _one_line(str(info.value))
    assert message.startswith(f"runs of {CAR} have different HV reference points: -1000,-1000 (")
    assert "and -500,-500 (" in message and "allowed: one reference point per task" in message


def test_the_default_reference_is_the_first_variant_present(cost_run, tmp_path, capsys):
    root = tmp_path / "results"
    _copy(cost_run, root, "fast", label="momba-fast")
    _copy(cost_run, root, "custom", label="zzz-mine", seed=1)
    from momba.report.collect import collect
    from momba.report.tables import default_reference

    label, note = default_reference(collect(root))
    assert label == "momba-fast"
    assert note.startswith("no finished runs of variant 'momba' under ")
    assert main(["report", str(root), "--reps", "20"]) == 0
    assert f"momba: note: {note}" in capsys.readouterr().err


# ------------------------------------------------------------------------------ W&B
def _json_number(value: float) -> bytes:
    """``value`` as W&B's history writes it (JSON: ``2`` for ``2.0``)."""
    return str(int(value) if float(value).is_integer() else float(value)).encode()


def test_wandb_logs_every_metrics_row_offline(tmp_path, monkeypatch, capsys):
    pytest.importorskip("wandb")
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    out = tmp_path / "run"
    user = "userenv_demo:momba-test/Point-v0"
    flags = tiny_train_flags(50)
    flags[flags.index("--eval-every") + 1] = "25"
    assert main(["train", "--env", user, "--out", str(out), "--wandb", *flags]) == 0
    from momba.training.run_folder import RunFolder

    rows = RunFolder(out).read_metrics()
    assert [int(r["step"]) for r in rows] == [0, 25, 50]
    (history,) = (out / "wandb").glob("offline-run-*/run-*.wandb")
    data = history.read_bytes()
    for row in rows:
        for key in ("hv", "eum", "wall_s"):
            assert key.encode() in data and _json_number(row[key]) in data, (key, row[key])


def test_wandb_needs_a_run_folder(tiny):
    pytest.importorskip("wandb")
    from momba.training.loop import train
    from momba.training.wandb_log import WandB

    with pytest.raises(ValueError, match=r"^W&B logging of seed 3 without a run folder is inv"):
        train(tiny(steps=10, learning_starts=100), None, progress=False, hooks=[WandB()])
