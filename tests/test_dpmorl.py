"""DPMORL (``--algo dpmorl``): utility functions, determinism, a short run the report reads.

Runs only where the baselines extra (torch, stable-baselines3) is installed; each test takes
seconds (tiny PPO iterations, few utility-training steps where the defaults are not the point).
"""

from __future__ import annotations

import inspect
import json

import numpy as np
import pytest
from conftest import assert_training_seconds

from momba.config import Config, from_dict
from momba.training.run_folder import METRIC_COLUMNS, RunFolder

try:
    import stable_baselines3  # noqa: F401
    import torch  # noqa: F401

    HAVE_EXTRA = True
except ImportError:
    HAVE_EXTRA = False
pytestmark = pytest.mark.skipif(
    not HAVE_EXTRA, reason='needs the baselines extra: pip install -e ".[baselines]"'
)
ENV = "momba/Hopper-v4"
#: Tiny PPO iterations and utility training for the runs below.
TINY = {"n_steps": 64, "batch_size": 32, "n_epochs": 2, "utility_train_steps": 20}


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


@pytest.fixture(scope="module")
def default_utilities():
    """The default set (10 utilities, 3 linear) for 2 objectives, seed 0."""
    import torch

    from momba.baselines.dpmorl import TRAIN_DEFAULTS as T
    from momba.baselines.utilities import generate_utilities

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return generate_utilities(
            2,
            T["num_policies"],
            T["num_linear"],
            seed=0,
            hidden=T["utility_hidden"],
            slope=T["utility_slope"],
            train_steps=T["utility_train_steps"],
            learning_rate=T["utility_lr"],
            batch_size=T["utility_batch_size"],
            alpha=T["utility_alpha"],
            lipschitz_max=T["utility_lipschitz_max"],
        )
    finally:
        torch.set_num_threads(threads)


def test_ppo_defaults_are_the_librarys():
    from stable_baselines3 import PPO

    from momba.baselines.dpmorl import DEFAULTS, SOURCES, TRAIN_DEFAULTS

    signature = inspect.signature(PPO.__init__)
    for key, value in DEFAULTS.items():
        assert signature.parameters[key].default == value, key
    assert set(SOURCES) == {*DEFAULTS, *TRAIN_DEFAULTS}
    assert TRAIN_DEFAULTS["lam"] == 0.1 and TRAIN_DEFAULTS["num_policies"] == 10
    assert TRAIN_DEFAULTS["augment_state"] is False


def test_utilities_are_strictly_increasing_normalised_and_lipschitz(default_utilities):
    rng = np.random.default_rng(0)
    low = rng.uniform(-0.2, 1.0, size=(5000, 2))
    # dominating points: every objective >=, at least one > (some differ in one objective only)
    step = rng.uniform(0.0, 0.3, size=low.shape) * (rng.uniform(size=low.shape) < 0.7)
    step[step.sum(1) == 0, 0] = 0.05
    high = low + step
    assert len(default_utilities) == 10
    assert [u.kind for u in default_utilities] == ["linear"] * 3 + ["monotone"] * 7
    for i, u in enumerate(default_utilities):
        assert np.all(u(high) > u(low)), i
        assert u(np.zeros(2)) == pytest.approx(0.0, abs=1e-12)
        assert u(np.ones(2)) == pytest.approx(1.0, abs=1e-12)
        bound = u.lipschitz_bound()
        assert bound < 25.0
        slopes = np.abs(u(high) - u(low)) / np.linalg.norm(high - low, axis=1)
        assert slopes.max() <= bound + 1e-9, i


def test_utilities_are_pairwise_diverse(default_utilities):
    rng = np.random.default_rng(1)
    a, b = rng.uniform(size=(4000, 2)), rng.uniform(size=(4000, 2))
    signs = np.array([np.sign(u(a) - u(b)) for u in default_utilities])
    disagree = (signs[:, None] != signs[None]).mean(-1)  # fraction of pairs ordered differently
    off_diagonal = disagree[~np.eye(len(signs), dtype=bool)]
    assert off_diagonal.min() > 0.01  # every two functions rank some return pairs differently
    assert off_diagonal.mean() > 0.1


def test_same_seed_same_utilities_and_reload(tmp_path):
    from momba.baselines.utilities import generate_utilities, load_utilities, save_utilities

    kw = {"train_steps": 30}
    a = generate_utilities(3, 5, 2, seed=7, **kw)
    b = generate_utilities(3, 5, 2, seed=7, **kw)
    c = generate_utilities(3, 5, 2, seed=8, **kw)
    z = np.random.default_rng(0).uniform(size=(100, 3))
    for ua, ub in zip(a, b, strict=True):
        np.testing.assert_array_equal(ua(z), ub(z))
        assert np.all(ua(z + np.array([0.0, 0.0, 1e-3])) > ua(z))  # 3 objectives: increasing too
    assert not np.allclose(a[-1](z), c[-1](z))
    save_utilities(tmp_path, a, {"seed": 7})
    back = load_utilities(tmp_path)
    assert [u.kind for u in back] == [u.kind for u in a]
    for ua, ub in zip(a, back, strict=True):
        np.testing.assert_array_equal(ua(z), ub(z))
    record = json.loads((tmp_path / "utilities.json").read_text())
    assert record["generation"] == {"seed": 7} and len(record["utilities"]) == 5
    with pytest.raises(ValueError, match="holds no DPMORL utility functions"):
        load_utilities(tmp_path / "nothing")


def _first_update(seed: int) -> dict[str, np.ndarray]:
    from momba.baselines.dpmorl import DEFAULTS, TRAIN_DEFAULTS, DPMORLRun

    ppo = {**DEFAULTS, **{k: v for k, v in TINY.items() if k in DEFAULTS}}
    loop = {**TRAIN_DEFAULTS, "num_policies": 2, "num_linear": 1, "utility_train_steps": 20}
    run = DPMORLRun(Config(env_id=ENV, algo="dpmorl", seed=seed), ppo, loop)
    before = {k: v.detach().clone().numpy() for k, v in run.models[0].policy.state_dict().items()}
    run.train_policy(0)
    after = {k: v.detach().clone().numpy() for k, v in run.models[0].policy.state_dict().items()}
    run.close()
    assert run.models[0].num_timesteps == 64
    assert any(not np.array_equal(before[k], after[k]) for k in after)  # it did update
    return after


def test_same_seed_same_first_policy_update():
    a, b, c = _first_update(0), _first_update(0), _first_update(1)
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert any(not np.array_equal(a[k], c[k]) for k in a)


def test_authors_ppo_setting_reaches_sb3s_ppo(tmp_path):
    from momba.baselines import train_baseline
    from momba.baselines.dpmorl import AUTHORS_PPO, DEFAULTS, TRAIN_DEFAULTS, DPMORLRun

    # the default stays SB3's n_epochs=10 on one env per policy; the authors' is an option
    assert DEFAULTS["n_epochs"] == 10 and TRAIN_DEFAULTS["num_envs"] == 1
    assert AUTHORS_PPO == {"n_epochs": 5, "num_envs": 20}
    ppo = {**DEFAULTS, "n_steps": 32, "batch_size": 32, "n_epochs": AUTHORS_PPO["n_epochs"]}
    loop = {
        **TRAIN_DEFAULTS,
        "num_policies": 2,
        "num_linear": 1,
        "utility_train_steps": 20,
        "num_envs": 3,
    }
    run = DPMORLRun(Config(env_id=ENV, algo="dpmorl", seed=4), ppo, loop)
    model = run.models[1]
    assert model.n_epochs == 5 and model.n_envs == 3 and model.n_steps == 32
    assert [len(envs) for envs in run.envs] == [3, 3]
    assert model.env.envs[2].unwrapped is run.envs[1][2].unwrapped  # policy 1's own envs
    assert run.round_steps == 2 * 3 * 32
    info = run.train_policy(1)
    assert model.num_timesteps == info["step"] == 96 and run.models[0].num_timesteps == 0
    assert model.rollout_buffer.buffer_size == 32 and model.rollout_buffer.n_envs == 3
    run.close()
    # through train_baseline: a round is n_steps x num_envs x num_policies = 64 steps
    config = Config(env_id=ENV, algo="dpmorl", steps=100, eval_prefs=2, eval_episodes=1)
    options = {**TINY, "n_steps": 32, "n_epochs": 1, "num_policies": 1, "num_linear": 0}
    options["num_envs"] = 2
    result = train_baseline(config, tmp_path / "r", progress=False, options=options)
    assert [r["step"] for r in result.rows] == [0, 128]
    record = json.loads(RunFolder(tmp_path / "r").config_path.read_text())["baseline"]
    assert record["train"]["num_envs"] == 2 and record["steps_per_round"] == 64
    assert record["rounds"] == 2


def test_utility_reward_telescopes_and_augments(default_utilities):
    from momba.baselines.dpmorl import ReturnNormaliser, UtilityReward
    from momba.baselines.session import seeded_env

    u = default_utilities[-1]  # a monotone one
    rng = np.random.default_rng(0)
    # 1) fresh statistics: the range grows online and always holds G_0 = 0 and every G_t
    norm = ReturnNormaliser(2)
    env = UtilityReward(seeded_env(ENV, 0), u, norm, lam=0.1, augment_state=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (13,) and np.all(obs[-2:] == 0)
    g = np.zeros(2)
    for _ in range(30):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, size=3))
        g += info["vector_reward"]
        np.testing.assert_allclose(obs[-2:], norm(g))
        assert np.all(norm.lo <= np.minimum(g, 0)) and np.all(norm.hi >= np.maximum(g, 0))
        if term or trunc:
            break
    env.close()
    # 2) statistics that no return widens: the utility part telescopes to u(z(G_T)) - u(z(0))
    norm = ReturnNormaliser(2)
    norm.observe(np.array([[-500.0, -500.0], [1500.0, 1500.0]]))
    lam = 0.1
    env = UtilityReward(seeded_env(ENV, 1), u, norm, lam=lam, augment_state=False)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (11,)
    total, g = 0.0, np.zeros(2)
    for _ in range(40):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, size=3))
        total += r
        g += info["vector_reward"]
        if term or trunc:
            break
    expected = u(norm(g)) - u(norm(np.zeros(2))) + lam * np.mean(g / norm.span)
    assert total == pytest.approx(float(expected), rel=1e-9, abs=1e-12)
    assert env.episodes == int(term or trunc)
    env.close()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"n_stpes": 64}, "unknown dpmorl option 'n_stpes'; allowed: .*n_steps"),
        ({"n_steps": 0}, "dpmorl n_steps=0 is invalid; allowed: an integer >= 1"),
        ({"num_policies": -1}, "dpmorl num_policies=-1 is invalid"),
        ({"num_linear": 11}, "dpmorl num_linear=11 is invalid; allowed: an integer in 0 .. "),
        ({"lam": -0.1}, "dpmorl lam=-0.1 is invalid"),
        ({"num_envs": 0}, "dpmorl num_envs=0 is invalid; allowed: an integer >= 1"),
        ({"learning_rate": lambda p: 3e-4 * p}, "dpmorl learning_rate=.* allowed: a constant"),
    ],
)
def test_bad_settings_are_one_line_errors(tmp_path, options, message):
    from momba.baselines import train_baseline

    out = tmp_path / "r"
    with pytest.raises(ValueError, match=message) as info:
        train_baseline(Config(env_id=ENV, algo="dpmorl", steps=100), out, False, options=options)
    assert "\n" not in str(info.value)
    assert not out.exists() or not any(out.glob("fronts/*.npz"))


def test_resume_is_refused(tmp_path):
    from momba.baselines import resume_baseline

    folder = RunFolder(tmp_path / "run")
    folder.create(Config(env_id=ENV, algo="dpmorl").to_dict(), "0", extra={"baseline": {}})
    with pytest.raises(ValueError) as info:
        resume_baseline(folder.path)
    assert "\n" not in str(info.value) and "--algo dpmorl" in str(info.value)


def test_dpmorl_trains_and_writes_a_front_the_report_reads(tmp_path, monkeypatch):
    import tempfile

    from momba.baselines import train_baseline
    from momba.baselines.utilities import load_utilities
    from momba.report.collect import read_run

    # SB3's default logger would leave an empty SB3-<time> folder per policy in the tempdir
    scratch = tmp_path / "tempdir"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)

    # 2 policies x 512 steps a round; 1500 steps are 2 rounds (2048 steps, rounded up)
    config = Config(
        env_id=ENV, algo="dpmorl", steps=1500, eval_every=1000, eval_prefs=4, eval_episodes=1
    )
    out = tmp_path / "dpmorl"
    options = {**TINY, "n_steps": 512, "batch_size": 128, "num_policies": 2, "num_linear": 1}
    result = train_baseline(config, out, progress=False, options=options)
    folder = RunFolder(out)
    rows = folder.read_metrics()
    assert [int(r["step"]) for r in rows] == [0, 1024, 2048]
    assert list(rows[0]) == list(METRIC_COLUMNS)
    assert_training_seconds(rows)
    for row in rows:
        assert np.isfinite(row["hv"]) and row["hv"] >= 0 and np.isfinite(row["eum"])
    front = folder.read_front()
    assert front["returns"].shape == (2, 2) and np.all(np.isfinite(front["returns"]))
    assert front["eum_preferences"].shape == (4, 2)
    np.testing.assert_allclose(front["preferences"].sum(1), 1.0)
    assert result.rows[-1]["hv"] == pytest.approx(rows[-1]["hv"])
    assert result.num_params == {"per_policy": 10_119, "policies": 2, "total": 20_238}
    config_back = from_dict(folder.read_config())
    assert config_back.algo == "dpmorl" and config_back.label == "dpmorl"
    record = json.loads(folder.config_path.read_text())["baseline"]
    assert record["library"] == "stable-baselines3" and record["train"]["lam"] == 0.1
    assert record["hyperparameters"]["n_steps"] == 512 and record["rounds"] == 2
    assert len(load_utilities(out)) == 2
    stats = json.loads((out / "normaliser.json").read_text())
    assert stats["step"] == 2048 and stats["hi"][0] > stats["lo"][0]
    assert (out / "front.png").is_file() and (out / "baseline.log").is_file()
    run = read_run(out)
    assert run.algo == "dpmorl" and run.finished
    # nothing written outside the run folder (torch's own empty compile-cache folder,
    # torchinductor_<user>, appears when torch._inductor is first imported in-process)
    assert [p for p in scratch.iterdir() if not p.name.startswith("torchinductor_")] == []
    np.testing.assert_allclose(run.hv, [r["hv"] for r in rows])


def test_dpmorl_with_state_augmentation(tmp_path):
    from momba.baselines import train_baseline

    config = Config(
        env_id=ENV, algo="dpmorl", steps=64, eval_every=64, eval_prefs=2, eval_episodes=2
    )
    options = {**TINY, "num_policies": 1, "num_linear": 0, "augment_state": True}
    result = train_baseline(config, tmp_path / "aug", progress=False, options=options)
    assert [r["step"] for r in result.rows] == [0, 64]
    assert result.front.returns.shape == (1, 2) and result.front.episode_returns.shape == (1, 2, 2)
    # the policy sees 11 observations + 2 normalised returns
    assert result.num_params["per_policy"] == 10_119 + 2 * 64 * 2
