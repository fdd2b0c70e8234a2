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
