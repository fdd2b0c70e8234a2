"""Tests of the single environments against SPEC §3, with formulas re-derived independently.

The expected observations, rewards and termination flags below are written out again from the
SPEC §3 table and computed from ``env.unwrapped.data`` read before and after each step; they do
not call the formula functions of ``momba.envs.tasks`` (except where a test checks one of those
functions on crafted states against SPEC's numbers).
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
import xml.etree.ElementTree as ET

import gymnasium as gym
import mo_gymnasium
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import momba.envs as menvs
from momba.envs import MOMBA_ENV_IDS, make_env, register_envs, validate_env_id

ASSETS = os.path.join(os.path.dirname(gym.envs.mujoco.__file__), "assets")

# id -> (obs dim, act dim, reward dim) from the SPEC table.
DIMS = {
    "momba/Ant-v4": (27, 8, 2),
    "momba/HalfCheetah-v4": (17, 6, 2),
    "momba/Hopper-v4": (11, 3, 2),
    "momba/Hopper-v3": (11, 3, 3),
    "momba/Swimmer-v4": (8, 2, 2),
    "momba/Walker2d-v4": (17, 6, 2),
    "momba/Humanoid-v4": (376, 17, 2),
}
FRAME_SKIP = {
    "momba/Ant-v4": 5,
    "momba/HalfCheetah-v4": 5,
    "momba/Hopper-v4": 5,
    "momba/Hopper-v3": 5,
    "momba/Swimmer-v4": 4,
    "momba/Walker2d-v4": 4,
    "momba/Humanoid-v4": 5,
}
# Timesteps of Gymnasium's bundled model files (ant 0.01, half_cheetah 0.01, hopper 0.002,
# swimmer 0.01, walker2d_v5 0.002, humanoid 0.003).
TIMESTEP = {
    "momba/Ant-v4": 0.01,
    "momba/HalfCheetah-v4": 0.01,
    "momba/Hopper-v4": 0.002,
    "momba/Hopper-v3": 0.002,
    "momba/Swimmer-v4": 0.01,
    "momba/Walker2d-v4": 0.002,
    "momba/Humanoid-v4": 0.003,
}
BOUNDS = {
    "momba/Ant-v4": [1.0] * 8,
    "momba/HalfCheetah-v4": [1.0] * 6,
    "momba/Hopper-v4": [2.0, 2.0, 4.0],
    "momba/Hopper-v3": [2.0, 2.0, 4.0],
    "momba/Swimmer-v4": [1.0] * 2,
    "momba/Walker2d-v4": [1.0] * 6,
    "momba/Humanoid-v4": [0.4] * 17,  # humanoid.xml's default motor ctrlrange
}


def _make(env_id: str) -> gym.Env:
    return make_env(env_id)


# ---------------------------------------------------------------------------------------------
# Independent SPEC formulas.
# ---------------------------------------------------------------------------------------------


def spec_obs(env_id: str, d: mujoco.MjData) -> np.ndarray:
    qpos, qvel = d.qpos.copy(), d.qvel.copy()
    if env_id in ("momba/Ant-v4", "momba/Swimmer-v4"):
        return np.concatenate([qpos[2:], qvel])
    if env_id == "momba/HalfCheetah-v4":
        return np.concatenate([qpos[1:], qvel])
    if env_id in ("momba/Hopper-v4", "momba/Hopper-v3", "momba/Walker2d-v4"):
        return np.concatenate([qpos[1:], np.clip(qvel, -10, 10)])
    parts = [qpos[2:], qvel, d.cinert.flat, d.cvel.flat, d.qfrc_actuator, d.cfrc_ext.flat]
    return np.concatenate([np.asarray(p, dtype=np.float64).ravel() for p in parts])


def read_state(env_id: str, env: gym.Env) -> dict[str, np.ndarray]:
    u = env.unwrapped
    state = {"qpos": u.data.qpos.copy(), "qvel": u.data.qvel.copy()}
    if env_id == "momba/Humanoid-v4":
        mass = u.model.body_mass
        state["com"] = (mass[:, None] * u.data.xipos).sum(axis=0) / mass.sum()
    if env_id == "momba/Ant-v4":  # Gymnasium's get_body_com("torso"), as mj_step leaves it
        state["torso"] = u.data.body("torso").xpos.copy()
    return state


def spec_reward(env_id: str, before: dict, after: dict, a: np.ndarray, dt: float) -> np.ndarray:
    sq = float(np.sum(a**2))
    if env_id == "momba/Humanoid-v4":
        vx = (after["com"][0] - before["com"][0]) / dt
        return np.array([1.25 * vx + 3, 3 - 4 * sq + 3])
    if env_id == "momba/Ant-v4":
        vx = (after["torso"][0] - before["torso"][0]) / dt
        vy = (after["torso"][1] - before["torso"][1]) / dt
        c = 1 - 0.5 * sq
        return np.array([vx + c, vy + c])
    vx = (after["qpos"][0] - before["qpos"][0]) / dt
    if env_id == "momba/HalfCheetah-v4":
        return np.array([min(vx, 4) + 1, 4 - sq + 1])
    if env_id == "momba/Hopper-v4":
        c = 1 - 2e-4 * sq
        return np.array([1.5 * vx + c, 12 * (after["qpos"][1] - 1.25) + c])
    if env_id == "momba/Hopper-v3":
        return np.array([1.5 * vx + 1, 12 * (after["qpos"][1] - 1.25) + 1, 4 - sq + 1])
    if env_id == "momba/Swimmer-v4":
        return np.array([vx, 0.3 - 0.15 * sq])
    if env_id == "momba/Walker2d-v4":
        return np.array([vx + 1, 4 - sq + 1])
    raise AssertionError(env_id)


def spec_terminated(env_id: str, qpos: np.ndarray, qvel: np.ndarray) -> bool:
    if env_id == "momba/Ant-v4":
        finite = bool(np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel)))
        return not finite or not (0.2 <= qpos[2] <= 1.0)
    if env_id in ("momba/Hopper-v4", "momba/Hopper-v3"):
        s = np.concatenate([qpos, qvel])[2:]
        bad_state = bool(np.any(~((s > -100) & (s < 100))))
        return bad_state or qpos[1] <= 0.7 or not (-0.2 < qpos[2] < 0.2)
    if env_id == "momba/Walker2d-v4":
        return not (0.8 < qpos[1] < 2 and -1 < qpos[2] < 1)
    if env_id == "momba/Humanoid-v4":
        return not (1 <= qpos[2] <= 2)
    return False  # HalfCheetah, Swimmer never terminate


# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", MOMBA_ENV_IDS)
def test_dimensions_and_spaces(env_id: str) -> None:
    obs_dim, act_dim, reward_dim = DIMS[env_id]
    env = _make(env_id)
    obs, info = env.reset(seed=0)
    assert obs.shape == (obs_dim,) and obs.dtype == np.float64
    assert env.observation_space.shape == (obs_dim,)
    assert env.observation_space.dtype == np.float64
    assert env.action_space.shape == (act_dim,) and env.action_space.dtype == np.float32
    np.testing.assert_array_equal(env.action_space.high, np.array(BOUNDS[env_id], np.float32))
    np.testing.assert_array_equal(env.action_space.low, -np.array(BOUNDS[env_id], np.float32))
    rs = env.unwrapped.reward_space
    assert rs.shape == (reward_dim,) and rs.dtype == np.float32
    _, reward, _, _, _ = env.step(env.action_space.sample())
    assert reward.shape == (reward_dim,) and reward.dtype == np.float32
    assert env.unwrapped.frame_skip == FRAME_SKIP[env_id]
    assert env.unwrapped.dt == pytest.approx(FRAME_SKIP[env_id] * TIMESTEP[env_id], rel=1e-12)
    env.close()


@pytest.mark.parametrize("env_id", MOMBA_ENV_IDS)
def test_reward_observation_termination_match_spec(env_id: str) -> None:
    env = _make(env_id)
    u = env.unwrapped
    bound = np.array(BOUNDS[env_id])
    rng = np.random.default_rng(123)
    env.reset(seed=7)
    n_terminated = 0
    for _ in range(50):
        # Up to 1.5x the bounds, so that clipping is exercised.
        action = (rng.uniform(-1.5, 1.5, size=bound.shape) * bound).astype(np.float32)
        clipped = np.clip(action.astype(np.float64), -bound, bound)
        before = read_state(env_id, env)
        obs, reward, terminated, truncated, info = env.step(action)
        after = read_state(env_id, env)
        np.testing.assert_array_equal(u.data.ctrl, clipped)
        expected = spec_reward(env_id, before, after, clipped, u.dt)
        np.testing.assert_allclose(reward, expected, rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(obs, spec_obs(env_id, u.data), rtol=0, atol=0)
        assert terminated == spec_terminated(env_id, after["qpos"], after["qvel"])
        assert not truncated
        n_terminated += terminated
        if terminated:
            env.reset()
    if env_id in ("momba/HalfCheetah-v4", "momba/Swimmer-v4"):
        assert n_terminated == 0
    env.close()


def test_ant_velocity_reads_torso_xpos_one_substep_behind_qpos() -> None:
    """Ant's vx, vy come from data.body("torso").xpos after mj_step, not from qpos.

    xpos after ``mj_step`` belongs to the start of the last substep, so it lags ``qpos``; the
    two conventions differ by up to ~0.06 per step on random actions, which this test resolves.
    """
    from momba.envs.tasks import ANT_TORSO

    env = _make("momba/Ant-v4")
    u = env.unwrapped
    assert mujoco.mj_name2id(u.model, mujoco.mjtObj.mjOBJ_BODY, "torso") == ANT_TORSO
    dt = u.dt
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    gap = 0.0
    for _ in range(30):
        before_xpos, before_qpos = u.data.body("torso").xpos.copy(), u.data.qpos.copy()
        a = rng.uniform(-1, 1, 8)
        _, r, terminated, _, _ = env.step(a)
        c = 1 - 0.5 * np.sum(a**2)
        expected = (u.data.body("torso").xpos[:2] - before_xpos[:2]) / dt + c
        np.testing.assert_allclose(r, expected, rtol=0, atol=1e-6)  # float32 rewards
        gap = max(gap, float(np.max(np.abs((u.data.qpos[:2] - before_qpos[:2]) / dt + c - r))))
        if terminated:
            env.reset()
    assert gap > 1e-3  # the qpos convention really differs, so the check above can fail
    env.close()


TERMINATING_STATES = {
    # qpos index -> value; the state still violates the rule after one step.
    "momba/Ant-v4": {2: 3.0},  # torso z > 1.0
    "momba/Hopper-v4": {2: 0.6},  # torso angle > 0.2
    "momba/Hopper-v3": {2: -0.6},
    "momba/Walker2d-v4": {2: 1.5},  # angle > 1
    "momba/Humanoid-v4": {2: 3.0},  # z > 2
}


@pytest.mark.parametrize("env_id", MOMBA_ENV_IDS)
def test_termination_from_forced_state(env_id: str) -> None:
    env = _make(env_id)
    u = env.unwrapped
    env.reset(seed=0)
    if env_id in TERMINATING_STATES:
        for index, value in TERMINATING_STATES[env_id].items():
            u.data.qpos[index] = value
        _, _, terminated, _, _ = env.step(np.zeros(env.action_space.shape))
        assert terminated
    else:  # HalfCheetah / Swimmer: even an upside-down, displaced body never terminates
        u.data.qpos[1] = 2.0
        u.data.qpos[2] = np.pi
        for _ in range(5):
            _, _, terminated, _, _ = env.step(env.action_space.sample())
            assert not terminated
    env.close()


def _term(env_id: str, qpos: np.ndarray, qvel: np.ndarray) -> bool:
    task = _make(env_id).unwrapped.task
    return bool(task.terminated({"qpos": qpos[None], "qvel": qvel[None]})[0])


def test_termination_boundaries_match_spec() -> None:
    # Ant: state not finite or torso z outside the closed interval [0.2, 1.0].
    q, v = np.zeros(15), np.zeros(14)
    for z, expected in [(0.2, False), (1.0, False), (0.19, True), (1.01, True), (0.5, False)]:
        q[2] = z
        assert _term("momba/Ant-v4", q, v) is expected
    q[2] = 0.5
    v[3] = np.nan
    assert _term("momba/Ant-v4", q, v)
    v[3] = np.inf
    assert _term("momba/Ant-v4", q, v)
    # Hopper: state_vector()[2:] in the open (-100, 100), z > 0.7, angle in open (-0.2, 0.2).
    for env_id in ("momba/Hopper-v4", "momba/Hopper-v3"):
        q, v = np.array([0.0, 1.25, 0, 0, 0, 0]), np.zeros(6)
        assert not _term(env_id, q, v)
        for index, value in [(1, 0.7), (2, 0.2), (2, -0.2), (3, 100.0), (4, -100.0)]:
            bad = q.copy()
            bad[index] = value
            assert _term(env_id, bad, v)
        bad_v = v.copy()
        bad_v[5] = 100.0
        assert _term(env_id, q, bad_v)
        q_ok = q.copy()
        q_ok[0] = 1e6  # qpos[0] (x) and qpos[1] are not part of state_vector()[2:]
        q_ok[1] = 0.7001
        q_ok[2] = 0.1999
        assert not _term(env_id, q_ok, np.full(6, 99.9))
    # Walker2d: not (0.8 < z < 2 and -1 < angle < 1).
    q, v = np.zeros(9), np.zeros(9)
    for z, angle, expected in [
        (1.25, 0.0, False),
        (0.8, 0.0, True),
        (2.0, 0.0, True),
        (1.25, 1.0, True),
        (1.25, -1.0, True),
        (0.81, 0.99, False),
    ]:
        q[1], q[2] = z, angle
        assert _term("momba/Walker2d-v4", q, v) is expected
    # Humanoid: z outside [1, 2].
    q, v = np.zeros(24), np.zeros(23)
    for z, expected in [(1.0, False), (2.0, False), (0.99, True), (2.01, True), (np.nan, True)]:
        q[2] = z
        assert _term("momba/Humanoid-v4", q, v) is expected


def test_truncation_at_500_steps_and_humanoid_limit() -> None:
    for env_id in MOMBA_ENV_IDS:
        expected = 1000 if env_id == "momba/Humanoid-v4" else 500
        assert gym.spec(env_id).max_episode_steps == expected
    env = gym.make("momba/Swimmer-v4")
    env.reset(seed=0)
    action = np.zeros(2, dtype=np.float32)
    for t in range(1, 501):
        _, _, terminated, truncated, _ = env.step(action)
        assert not terminated
        assert truncated == (t == 500)
    env.close()


@pytest.mark.parametrize("env_id", MOMBA_ENV_IDS)
def test_seeding(env_id: str) -> None:
    env_a, env_b = _make(env_id), _make(env_id)
    obs_a, _ = env_a.reset(seed=42)
    obs_b, _ = env_b.reset(seed=42)
    np.testing.assert_array_equal(obs_a, obs_b)
    rng = np.random.default_rng(1)
    for _ in range(10):
        action = rng.uniform(-1, 1, env_a.action_space.shape).astype(np.float32)
        out_a, out_b = env_a.step(action), env_b.step(action)
        np.testing.assert_array_equal(out_a[0], out_b[0])
        np.testing.assert_array_equal(out_a[1], out_b[1])
        assert out_a[2:4] == out_b[2:4]
    obs_c, _ = env_b.reset(seed=43)
    assert not np.array_equal(obs_a, obs_c)
    env_a.close()
    env_b.close()


NOISE = {
    # id -> (qpos half-width, qvel bound, qvel is uniform)
    "momba/Ant-v4": (1e-3, 6e-3, False),
    "momba/HalfCheetah-v4": (1e-3, 6e-3, False),
    "momba/Hopper-v4": (1e-3, 1e-3, True),
    "momba/Hopper-v3": (1e-3, 1e-3, True),
    "momba/Swimmer-v4": (1e-3, 1e-3, True),
    "momba/Walker2d-v4": (1e-3, 1e-3, True),
    "momba/Humanoid-v4": (1e-2, 1e-2, True),
}


@pytest.mark.parametrize("env_id", MOMBA_ENV_IDS)
def test_reset_noise(env_id: str) -> None:
    qpos_scale, qvel_bound, uniform = NOISE[env_id]
    env = _make(env_id)
    u = env.unwrapped
    qpos0 = np.array(u.model.qpos0)
    dq_all, dv_all = [], []
    for seed in range(20):
        env.reset(seed=seed)
        dq, dv = u.data.qpos - qpos0, u.data.qvel.copy()
        assert np.all(np.abs(dq) <= qpos_scale)
        assert np.all(np.abs(dv) <= qvel_bound)
        if env_id in ("momba/Hopper-v4", "momba/Hopper-v3"):
            assert u.data.qpos[1] == qpos0[1] == 1.25  # z kept exactly z0
        dq_all.append(dq)
        dv_all.append(dv)
    dq_all, dv_all = np.array(dq_all), np.array(dv_all)
    # The noise fills its range (not a smaller or zero scale).
    assert np.abs(dq_all).max() > 0.8 * qpos_scale
    if uniform:
        assert np.abs(dv_all).max() > 0.8 * qvel_bound
    else:  # 1e-3 * N(0, 1)
        assert 0.7e-3 < dv_all.std() < 1.3e-3
    env.close()


def _compile_xml_with_default_edit(
    xml_file: str, joint_damping: float | None, geom_density: float | None
) -> mujoco.MjModel:
    """Reference: the same default-class edit made on the XML text itself."""
    root = ET.parse(os.path.join(ASSETS, xml_file)).getroot()
    default = root.find("default")
    if joint_damping is not None:
        default.find("joint").set("damping", str(joint_damping))
    if geom_density is not None:
        default.find("geom").set("density", str(geom_density))
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))


def test_model_edits() -> None:
    def model(env_id: str) -> mujoco.MjModel:
        return _make(env_id).unwrapped.model

    def raw(xml_file: str) -> mujoco.MjModel:
        return mujoco.MjModel.from_xml_path(os.path.join(ASSETS, xml_file))

    # Ant: every motor gear 100 (file: 150).
    ant = model("momba/Ant-v4")
    np.testing.assert_array_equal(ant.actuator_gear[:, 0], np.full(8, 100.0))
    np.testing.assert_array_equal(raw("ant.xml").actuator_gear[:, 0], np.full(8, 150.0))

    # Humanoid: as is (compare compiled arrays with the file).
    ours, ref = model("momba/Humanoid-v4"), raw("humanoid.xml")
    for name in ("body_mass", "body_inertia", "dof_damping", "actuator_gear", "jnt_range"):
        np.testing.assert_array_equal(getattr(ours, name), getattr(ref, name), err_msg=name)
    # HalfCheetah: as is, including the file's settotalmass="14" (applied by momba after compiling;
    # the reference strips the deprecated attribute, which MuJoCo warns about, and rescales).
    root = ET.parse(os.path.join(ASSETS, "half_cheetah.xml")).getroot()
    compiler = root.find("compiler")
    assert compiler.attrib.pop("settotalmass") == "14"
    ref = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    ours = model("momba/HalfCheetah-v4")
    scale = 14.0 / ref.body_mass.sum()
    np.testing.assert_allclose(ours.body_mass, ref.body_mass * scale, rtol=1e-12)
    np.testing.assert_allclose(ours.body_inertia, ref.body_inertia * scale, rtol=1e-12)
    for name in ("dof_damping", "actuator_gear", "jnt_range", "actuator_ctrlrange"):
        np.testing.assert_array_equal(getattr(ours, name), getattr(ref, name), err_msg=name)

    # Hopper: default joint damping 40, no joint limits, ctrlrange ±2,±2,±4, gear 200,200,300.
    hop = model("momba/Hopper-v4")
    np.testing.assert_array_equal(hop.dof_damping, [0, 0, 0, 40, 40, 40])
    assert not hop.jnt_limited.any()
    np.testing.assert_array_equal(hop.actuator_ctrlrange, [[-2, 2], [-2, 2], [-4, 4]])
    np.testing.assert_array_equal(hop.actuator_gear[:, 0], [200, 200, 300])
    ref = _compile_xml_with_default_edit("hopper.xml", 40.0, None)
    np.testing.assert_array_equal(hop.dof_damping, ref.dof_damping)
    np.testing.assert_array_equal(hop.body_mass, ref.body_mass)
    np.testing.assert_array_equal(model("momba/Hopper-v3").dof_damping, hop.dof_damping)

    # Swimmer: motor gear 300 (file: 150).
    np.testing.assert_array_equal(model("momba/Swimmer-v4").actuator_gear[:, 0], [300, 300])

    # Walker2d: walker2d_v5.xml, default joint damping 3.0, default geom density 1500 (file 1000).
    walker = model("momba/Walker2d-v4")
    np.testing.assert_array_equal(walker.dof_damping, [0, 0, 0] + [3.0] * 6)
    np.testing.assert_allclose(walker.body_mass, 1.5 * raw("walker2d_v5.xml").body_mass)
    ref = _compile_xml_with_default_edit("walker2d_v5.xml", 3.0, 1500.0)
    np.testing.assert_array_equal(walker.dof_damping, ref.dof_damping)
    np.testing.assert_allclose(walker.body_mass, ref.body_mass, rtol=1e-12)
    np.testing.assert_allclose(walker.body_inertia, ref.body_inertia, rtol=1e-12)
    np.testing.assert_array_equal(walker.jnt_limited, raw("walker2d_v5.xml").jnt_limited)

    # Humanoid: model ctrlrange ±0.4.
    np.testing.assert_array_equal(model("momba/Humanoid-v4").actuator_ctrlrange[:, 1], 0.4)


@pytest.mark.parametrize("env_id", MOMBA_ENV_IDS)
def test_check_env(env_id: str) -> None:
    env = _make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # vector reward / infinite obs bounds warnings
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_registration_and_makers() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        register_envs()  # idempotent, no "overriding" warning
    for env_id in MOMBA_ENV_IDS:
        assert env_id in gym.registry
    env = gym.make("momba/Hopper-v4")
    assert env.unwrapped.reward_space.shape == (2,)
    env.close()
    with warnings.catch_warnings():
        # Gymnasium calls momba/Hopper-v3 "out of date" because momba/Hopper-v4 exists.
        warnings.simplefilter("ignore", DeprecationWarning)
        env = mo_gymnasium.make("momba/Hopper-v3")
    assert env.unwrapped.reward_space.shape == (3,)
    env.close()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_env("momba/Hopper-v3").close()  # no "out of date" warning from make_env
    assert menvs.ENV_ID_TO_TASK["momba/Hopper-v3"] == "Hopper3"


@pytest.mark.filterwarnings("ignore:.*precision lowered:UserWarning")
def test_validate_env_id() -> None:
    for env_id in (*MOMBA_ENV_IDS, "mo-hopper-v5", "mo-swimmer-v5"):
        validate_env_id(env_id)
    with pytest.raises(ValueError) as excinfo:
        validate_env_id("momba/NoSuchEnv-v0")
    message = str(excinfo.value)
    assert "\n" not in message and "momba/NoSuchEnv-v0" in message
    assert all(env_id in message for env_id in MOMBA_ENV_IDS)
    assert "mo-hopper-v5" in message
    with pytest.raises(ValueError) as excinfo:
        validate_env_id("deep-sea-treasure-v0")
    message = str(excinfo.value)
    assert "\n" not in message and "action space" in message
    with pytest.raises(ValueError):
        make_env("momba/NoSuchEnv-v0")


def test_rgb_render_when_egl_is_available() -> None:
    code = (
        "import gymnasium as gym, momba.envs\n"
        "env = gym.make('momba/Hopper-v4', render_mode='rgb_array', width=64, height=48)\n"
        "env.reset(seed=0)\n"
        "img = env.render()\n"
        "assert img.shape == (48, 64, 3) and img.dtype.name == 'uint8' and img.std() > 0\n"
        "env.close()\n"
    )
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": root}
    result = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    if result.returncode != 0 and ("OpenGL" in result.stderr or "EGL" in result.stderr):
        pytest.skip("no EGL OpenGL on this machine")
    assert result.returncode == 0, result.stderr


def test_the_3_objective_hopper_has_an_id_gymnasium_does_not_call_out_of_date():
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        new = gym.make("momba/Hopper3-v4", disable_env_checker=True)
    assert not [w for w in caught if "out of date" in str(w.message)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        old = gym.make("momba/Hopper-v3", disable_env_checker=True)  # still works
    assert [w for w in caught if "out of date" in str(w.message)]  # why the new id exists
    np.testing.assert_array_equal(new.reset(seed=4)[0], old.reset(seed=4)[0])
    action = np.linspace(-1, 1, 3)
    np.testing.assert_array_equal(new.step(action)[1], old.step(action)[1])
    assert new.unwrapped.reward_dim == 3 and "momba/Hopper3-v4" not in MOMBA_ENV_IDS
