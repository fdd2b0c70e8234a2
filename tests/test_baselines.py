"""morl-baselines under momba's protocol (momba[baselines]).

The training tests run only where the extra is installed (CI installs ``.[dev]`` only); the
missing-extra and resume errors are checked everywhere. Each training test runs a few hundred
steps on momba/Hopper-v4 with a tiny evaluation (4 preferences or policies x 1 episode).
"""

from __future__ import annotations

import inspect
import json
import sys

import numpy as np
import pytest
from conftest import assert_training_seconds

from momba.baselines import BASELINE_ALGOS, require_extra, resume_baseline, train_baseline
from momba.config import Config, from_dict
from momba.training.run_folder import METRIC_COLUMNS, RunFolder

try:
    import morl_baselines  # noqa: F401
    import torch  # noqa: F401

    HAVE_EXTRA = True
except ImportError:
    HAVE_EXTRA = False
needs_extra = pytest.mark.skipif(
    not HAVE_EXTRA, reason='needs the baselines extra: pip install -e ".[baselines]"'
)
ENV = "momba/Hopper-v4"
TINY_EVAL = {"eval_prefs": 4, "eval_episodes": 1}


@pytest.fixture(autouse=True)
def _one_torch_thread():
    if not HAVE_EXTRA:
        yield
        return
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _hide(monkeypatch, package: str) -> None:
    """Make ``package`` and its submodules unimportable (``None`` in sys.modules)."""
    for name in [n for n in sys.modules if n == package or n.startswith(package + ".")]:
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.setitem(sys.modules, package, None)


@pytest.mark.parametrize("algo", BASELINE_ALGOS)
@pytest.mark.parametrize("package", ["library", "torch"])
def test_missing_extra_is_a_one_line_error(monkeypatch, tmp_path, algo, package):
    if package == "library":  # the library the algo is built on
        package = "stable_baselines3" if algo == "dpmorl" else "morl_baselines"
    _hide(monkeypatch, package)
    with pytest.raises(ValueError) as info:
        require_extra(algo)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"algo {algo!r} needs the baselines extra")
    assert 'pip install -e ".[baselines]"' in message
    out = tmp_path / "run"
    with pytest.raises(ValueError, match="needs the baselines extra"):
        train_baseline(Config(env_id=ENV, algo=algo), out, progress=False)
    assert not out.exists()  # nothing written before the check


def test_momba_is_not_a_baseline():
    with pytest.raises(ValueError, match="not a baseline"):
        train_baseline(Config(env_id=ENV), None, progress=False)


def test_resume_of_a_baseline_run_is_a_one_line_error(tmp_path):
    folder = RunFolder(tmp_path / "run")
    folder.create(Config(env_id=ENV, algo="gpi-ls").to_dict(), "0", extra={"baseline": {}})
    with pytest.raises(ValueError) as info:
        resume_baseline(folder.path)
    assert "\n" not in str(info.value)
    assert "cannot be resumed" in str(info.value) and "--algo gpi-ls" in str(info.value)


def test_run_folder_extra_keys(tmp_path):
    folder = RunFolder(tmp_path / "run")
    folder.create(Config().to_dict(), "0", extra={"baseline": {"x": 1}})
    record = json.loads(folder.config_path.read_text())
    assert record["baseline"] == {"x": 1}
    assert folder.read_config() == Config().to_dict()
    with pytest.raises(ValueError, match="reserved"):
        RunFolder(tmp_path / "other").create(Config().to_dict(), "0", extra={"config": {}})


def test_pooled_observation_statistics():
    from momba.baselines.pgmorl import normalise, pooled_stats

    class Rms:
        def __init__(self, x):
            self.mean, self.var, self.count = x.mean(0), x.var(0), len(x)

    class Wrapper:
        epsilon = 1e-8

        def __init__(self, x):
            self.obs_rms = Rms(x)

    rng = np.random.default_rng(0)
    parts = [rng.normal(i, 1 + i, size=(50 * (i + 1), 3)) for i in range(3)]
    mean, var, eps = pooled_stats([Wrapper(p) for p in parts])
    everything = np.concatenate(parts)
    np.testing.assert_allclose(mean, everything.mean(0))
    np.testing.assert_allclose(var, everything.var(0))
    x = normalise(everything, (mean, var, eps))
    assert x.dtype == np.float32 and np.abs(x).max() <= 10.0


# ------------------------------------------------------------- with the extra installed
@needs_extra
@pytest.mark.parametrize(
    ("module", "cls"),
    [
        ("capql_mb", "morl_baselines.multi_policy.capql.capql:CAPQL"),
        (
            "gpi_ls",
            "morl_baselines.multi_policy.gpi_pd.gpi_pd_continuous_action:GPIPDContinuousAction",
        ),
        ("pgmorl", "morl_baselines.multi_policy.pgmorl.pgmorl:PGMORL"),
    ],
)
def test_defaults_are_the_libraries(module, cls):
    import importlib

    ours = importlib.import_module(f"momba.baselines.{module}").DEFAULTS
    mod, name = cls.split(":")
    signature = inspect.signature(getattr(importlib.import_module(mod), name).__init__)
    for key, value in ours.items():
        assert signature.parameters[key].default == value, key


@needs_extra
def test_unknown_option_is_a_one_line_error(tmp_path):
    with pytest.raises(ValueError, match="unknown capql-mb option 'widht'; allowed: .*net_arch"):
        train_baseline(
            Config(env_id=ENV, algo="capql-mb"), tmp_path / "r", False, options={"widht": 3}
        )
    assert not (tmp_path / "r").exists()


@needs_extra
def test_batched_gpi_matches_the_library_gpi_action():
    from morl_baselines.multi_policy.gpi_pd.gpi_pd_continuous_action import (
        GPILSContinuousAction,
    )

    from momba.baselines.policies import gpi_policy
    from momba.baselines.session import seed_everything, seeded_env

    seed_everything(0)
    env = seeded_env(ENV, 0)
    agent = GPILSContinuousAction(env, log=False, seed=0, device="cpu")
    agent.set_weight_support([np.array([1.0, 0.0]), np.array([0.3, 0.7]), np.array([0.0, 1.0])])
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(7, env.observation_space.shape[0]))
    prefs = rng.dirichlet(np.ones(2), size=7)
    batched = gpi_policy(agent, gpi=True)(obs, prefs)
    agent.use_gpi = True
    agent.q_nets[0].eval()  # the library evaluates with dropout on; compare without it
    single = np.stack([agent.eval(o, w) for o, w in zip(obs, prefs, strict=True)])
    np.testing.assert_allclose(batched, single, rtol=1e-5, atol=1e-6)
    plain = gpi_policy(agent, gpi=False)(obs, prefs)
    assert plain.shape == batched.shape
    env.close()


def _check_run(result, out, algo: str, steps: list[int]) -> None:
    folder = RunFolder(out)
    rows = folder.read_metrics()
    assert [int(r["step"]) for r in rows] == steps
    assert list(rows[0]) == list(METRIC_COLUMNS)
    assert_training_seconds(rows)  # the baseline's own evaluations are not training time
    for row in rows:
        assert np.isfinite(row["hv"]) and row["hv"] >= 0 and np.isfinite(row["eum"])
        assert all(np.isnan(row[k]) for k in ("critic_loss", "actor_loss", "alpha"))
    front = folder.read_front()
    assert front["returns"].ndim == 2 and np.all(np.isfinite(front["returns"]))
    config = from_dict(folder.read_config())
    assert config.algo == algo and config.label == algo
    record = json.loads(folder.config_path.read_text())
    assert record["baseline"]["library"] == "morl-baselines"
    assert (out / "front.png").is_file()
    assert not (out / "checkpoint.npz").exists()
    assert result.rows[-1]["hv"] == pytest.approx(rows[-1]["hv"])
    assert result.num_params["total"] > 0
    try:
        from momba.report.collect import read_run
    except ImportError:
        return
    run = read_run(out)
    assert run.algo == algo and run.finished


@needs_extra
def test_capql_mb_trains_and_writes_a_run_folder(tmp_path):
    # CAPQL's learning_starts is 1000: 1200 steps include 200 updates
    config = Config(env_id=ENV, algo="capql-mb", steps=1200, eval_every=600, **TINY_EVAL)
    out = tmp_path / "capql"
    result = train_baseline(config, out, progress=False)
    _check_run(result, out, "capql-mb", [0, 600, 1200])
    assert result.front.returns.shape == (4, 2)


@needs_extra
def test_gpi_ls_trains_and_writes_a_run_folder(tmp_path):
    # two GPI-LS iterations of 100 steps; 2 instead of 20 updates per step keeps it short
    config = Config(env_id=ENV, algo="gpi-ls", steps=200, eval_every=100, **TINY_EVAL)
    out = tmp_path / "gpi"
    options = {"timesteps_per_iter": 100, "gradient_updates": 2, "gpi_evaluation": True}
    result = train_baseline(config, out, progress=False, options=options)
    _check_run(result, out, "gpi-ls", [0, 100, 200])
    record = json.loads((out / "config.json").read_text())
    assert record["baseline"]["hyperparameters"]["gradient_updates"] == 2
    assert record["baseline"]["overrides"] == options


@pytest.mark.slow  # an end-to-end training or an export: the slow tier
@needs_extra
def test_pgmorl_trains_and_writes_a_run_folder(tmp_path):
    # iterations of 4 policies x 32 steps: one warmup iteration, then one generation
    config = Config(env_id=ENV, algo="pgmorl", steps=256, eval_every=128, **TINY_EVAL)
    out = tmp_path / "pgmorl"
    options = {
        "pop_size": 4,
        "num_envs": 1,
        "steps_per_iteration": 32,
        "warmup_iterations": 1,
        "evolutionary_iterations": 1,
        "num_minibatches": 4,
    }
    result = train_baseline(config, out, progress=False, options=options)
    _check_run(result, out, "pgmorl", [0, 128, 256])
    front = RunFolder(out).read_front()
    assert front["preferences"].shape == (4, 2)  # the population's own weights
    assert front["eum_preferences"].shape == (4, 2)  # EUM over the standard preferences
    np.testing.assert_allclose(front["preferences"].sum(1), 1.0)


@needs_extra
def test_papers_baseline_sizes_are_means_over_the_seven_tasks():
    """The Momba paper's per-policy sizes of the baselines are each network's mean size over
    the seven tasks: DPMORL 17,477 (SB3's default MlpPolicy), PGMORL 17,551, CAPQL 258,723,
    GPI-LS 259,119 (docs/baselines.md). Built from the classes the runs build; nothing trained.
    """
    import gymnasium as gym
    from morl_baselines.multi_policy.capql import capql
    from morl_baselines.multi_policy.gpi_pd import gpi_pd_continuous_action as gpi
    from morl_baselines.single_policy.ser.mo_ppo import MOPPONet
    from stable_baselines3 import PPO

    from momba.baselines.session import count_params
    from momba.envs import MOMBA_ENV_IDS

    sizes = {"dpmorl": [], "pgmorl": [], "capql-mb": [], "gpi-ls": []}
    for env_id in MOMBA_ENV_IDS:
        env = gym.make(env_id)
        o, a = env.observation_space.shape[0], env.action_space.shape[0]
        d, space = int(env.unwrapped.reward_space.shape[0]), env.action_space
        sizes["dpmorl"].append(count_params(PPO("MlpPolicy", env, device="cpu").policy))
        sizes["pgmorl"].append(count_params(MOPPONet((o,), (a,), d, [64, 64])))
        for algo, lib in (("capql-mb", capql), ("gpi-ls", gpi)):
            q_nets = [lib.QNetwork(o, a, d, [256, 256]) for _ in range(2)]
            sizes[algo].append(count_params(lib.Policy(o, d, a, space, [256, 256]), *q_nets))
        env.close()
    assert MOMBA_ENV_IDS[2] == "momba/Hopper-v4"
    # Hopper-v4: the counts the runs themselves report (docs/baselines.md)
    assert [sizes[k][2] for k in sizes] == [10_119, 10_184, 212_234, 213_511]
    assert sizes["dpmorl"] == [12_497, 11_085, 10_119, 10_119, 9_669, 11_085, 57_763]
    means = {k: round(float(np.mean(v))) for k, v in sizes.items()}
    assert means == {"dpmorl": 17_477, "pgmorl": 17_551, "capql-mb": 258_723, "gpi-ls": 259_119}


class _BuiltError(Exception):
    """Raised by the stand-in PGMORL class once it has recorded its kwargs."""


@needs_extra
@pytest.mark.parametrize(
    ("env_id", "expected"),
    [
        (
            "momba/Hopper-v3",  # scripts/hopper-v3.py
            {
                "warmup_iterations": 200,
                "evolutionary_iterations": 40,
                "pop_size": 15,
                "delta_weight": 0.25,
                "num_performance_buffer": 20,
                "sparsity_coef": -1e6,
                "anneal_lr": True,
                "num_envs": 4,
                "gamma": 0.995,
            },
        ),
        ("momba/Ant-v4", {"warmup_iterations": 200, "evolutionary_iterations": 40, "pop_size": 6}),
        ("momba/Swimmer-v4", {"warmup_iterations": 40, "evolutionary_iterations": 10}),
        ("momba/Humanoid-v4", {"warmup_iterations": 200, "num_envs": 8, "gamma": 0.99}),
    ],
)
def test_pgmorl_original_settings_reach_the_constructor(monkeypatch, env_id, expected):
    import morl_baselines.multi_policy.pgmorl.pgmorl as library

    from momba.baselines.pgmorl import DEFAULTS, ORIGINAL_STEPS, settings

    built = {}

    class Recording:
        def __init__(self, **kwargs):
            built.update(kwargs)
            raise _BuiltError

    monkeypatch.setattr(library, "PGMORL", Recording)
    config = Config(env_id=env_id, algo="pgmorl", steps=ORIGINAL_STEPS[env_id])
    with pytest.raises(_BuiltError):
        train_baseline(config, None, False, options={"original_settings": True})
    assert built["env_id"] == env_id and built["seed"] == 0
    for key, value in expected.items():
        assert built[key] == value, key
    # the default run is untouched: morl-baselines' own defaults reach the constructor
    built.clear()
    with pytest.raises(_BuiltError):
        train_baseline(config, None, False)
    assert {k: built[k] for k in DEFAULTS} == DEFAULTS
    # an explicit option beside original_settings wins; the evaluation episodes go to the loop
    ctor, loop = settings(config, {"original_settings": True, "warmup_iterations": 3})
    assert ctor["warmup_iterations"] == 3 and ctor["anneal_lr"] is True
    assert loop["policy_eval_episodes"] == (6 if env_id == "momba/Humanoid-v4" else 1)


@needs_extra
def test_pgmorl_original_step_budgets_and_bad_settings():
    from momba.baselines.pgmorl import ORIGINAL_SETTINGS, ORIGINAL_STEPS, settings

    # --num-env-steps per task x --num-tasks (the Momba paper's 12M to 120M)
    assert ORIGINAL_STEPS == {
        "momba/HalfCheetah-v4": 30_000_000,
        "momba/Walker2d-v4": 30_000_000,
        "momba/Hopper-v4": 48_000_000,
        "momba/Ant-v4": 48_000_000,
        "momba/Hopper-v3": 120_000_000,
        "momba/Swimmer-v4": 12_000_000,
        "momba/Humanoid-v4": 120_000_000,
    }
    assert set(ORIGINAL_SETTINGS) == set(ORIGINAL_STEPS)
    config = Config(env_id="mo-hopper-v5", algo="pgmorl")
    with pytest.raises(ValueError, match="no settings for 'mo-hopper-v5'; allowed: momba/"):
        settings(config, {"original_settings": True})
    with pytest.raises(ValueError, match="policy_eval_episodes=0 is invalid; allowed: an int"):
        settings(config, {"policy_eval_episodes": 0})
    with pytest.raises(ValueError, match="original_settings='yes' is invalid; allowed: true"):
        settings(config, {"original_settings": "yes"})


@needs_extra
def test_pgmorl_policy_eval_episodes_sets_the_librarys_evaluation():
    import gymnasium as gym
    from morl_baselines.multi_policy.pgmorl.pgmorl import PGMORL

    from momba.baselines.pgmorl import _set_policy_eval_episodes

    class CountResets(gym.Wrapper):
        resets = 0

        def reset(self, **kwargs):
            CountResets.resets += 1
            return self.env.reset(**kwargs)

    agent = PGMORL(env_id=ENV, origin=np.zeros(2), pop_size=2, num_envs=1, log=False, seed=0)
    eval_env = CountResets(gym.make(ENV))
    evaluations = [np.zeros(2), np.zeros(2)]
    ref = np.zeros(2)
    agent._PGMORL__eval_all_agents(eval_env, evaluations, ref, add_to_prediction=False)
    assert CountResets.resets == 2 * 5  # the library's 5 episodes per policy
    _set_policy_eval_episodes(agent, 3)
    CountResets.resets = 0
    agent._PGMORL__eval_all_agents(eval_env, evaluations, ref, add_to_prediction=False)
    assert CountResets.resets == 2 * 3
    agent.env.close()
    eval_env.close()
