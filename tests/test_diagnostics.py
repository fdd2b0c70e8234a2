"""Critic-target diagnostics (issue: learning you can see) and the update's order of steps."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from momba.agent import Agent, Batch
from momba.agent.normalisers import RewardScaleState
from momba.config import AgentConfig, NetworkConfig
from momba.networks import project_weights
from momba.training.divergence import saturation_warning
from momba.training.loop import train
from momba.training.run_folder import RunFolder


def agent_of(**kw) -> Agent:
    kw = {"batch_size": 4, **kw}
    cfg = AgentConfig(actor=NetworkConfig(16, 1), critic=NetworkConfig(32, 1), **kw)
    return Agent(cfg, obs_dim=3, action_low=(-1.0,), action_high=(1.0,), reward_dim=2)


def hand_state(agent: Agent):
    # M = (3, 3): r̃ = 3 r / 3 = r, so ρ = ωᵀ r exactly
    state = agent.init(0)
    stats = RewardScaleState(ret=jnp.zeros(2), max_abs=jnp.full(2, 3.0))
    return state.replace(reward_stats=stats)


def hand_batch(rewards, terminated) -> Batch:
    rewards = np.asarray(rewards, np.float32)
    b = len(rewards)
    rng = np.random.default_rng(0)
    return Batch(
        obs=rng.normal(size=(b, 3)).astype(np.float32),
        action=np.zeros((b, 1), np.float32),
        reward=rewards,
        next_obs=rng.normal(size=(b, 3)).astype(np.float32),
        terminated=np.asarray(terminated, np.float32),
        preference=np.full((b, 2), 0.5, np.float32),
    )


def soft_by_hand(agent: Agent, state, batch: Batch, key) -> float:
    x = agent.normalise_obs(state.obs_stats, batch.next_obs)
    _, logp = agent.sample_unit(state.actor, x, batch.preference, key)
    return float(-jnp.exp(state.log_alpha) * jnp.mean(logp))


# Terminal transitions: the target is ρ itself (Δz = 0.1 on [-5, 5]).
# ρ = -4.975 → b = 0.25: 0.75 on atom 0; ρ = 7 → clipped: 1 on atom 100;
# ρ = 4.95 → b = 99.5: 0.5 on atom 100; ρ = 0 → atom 50.
RHO = [-4.975, 7.0, 4.95, 0.0]


def test_categorical_target_mass_on_end_atoms_by_hand():
    agent = agent_of()
    state = hand_state(agent)
    batch = hand_batch([[r, r] for r in RHO], [1, 1, 1, 1])
    key = jax.random.PRNGKey(5)
    _, diag = agent.critic_target(state, batch, key)
    assert float(diag["target_mass_vmin"]) == pytest.approx(0.75 / 4, abs=1e-5)
    assert float(diag["target_mass_vmax"]) == pytest.approx((1 + 0.5) / 4, abs=1e-5)
    assert float(diag["reward_term"]) == pytest.approx(np.mean(RHO), abs=1e-6)
    assert float(diag["soft_term"]) == pytest.approx(soft_by_hand(agent, state, batch, key), 1e-6)


def test_a_large_soft_term_pushes_the_whole_target_onto_an_end_atom():
    # Not terminated, ρ = 0, α huge: z'_j = γ(z_j + soft) with |soft| ≫ 5 for every atom, so
    # all mass lands on v_max (soft > 0) or v_min (soft < 0: a narrow policy, log π > 0).
    agent = agent_of()
    state = hand_state(agent).replace(log_alpha=jnp.asarray(np.log(1e4), jnp.float32))
    batch = hand_batch([[0.0, 0.0]] * 4, [0, 0, 0, 0])
    key = jax.random.PRNGKey(1)
    _, diag = agent.critic_target(state, batch, key)
    soft = soft_by_hand(agent, state, batch, key)
    assert abs(soft) > 100.0 and float(diag["soft_term"]) == pytest.approx(soft, rel=1e-5)
    full, empty = ("target_mass_vmax", "target_mass_vmin")[:: 1 if soft > 0 else -1]
    assert float(diag[full]) == pytest.approx(1.0, abs=1e-6)
    assert float(diag[empty]) == pytest.approx(0.0, abs=1e-6)


def test_vector_critic_averages_the_end_mass_over_objectives():
    agent = agent_of(critic_output="vector")
    state = hand_state(agent)
    # objective 0: r̃ = -4.975 (0.75 on atom 0), objective 1: r̃ = 7 (1 on atom 100)
    batch = hand_batch([[-4.975, 7.0], [0.0, 0.0]], [1, 1])
    _, diag = agent.critic_target(state, batch, jax.random.PRNGKey(0))
    assert float(diag["target_mass_vmin"]) == pytest.approx(0.75 / 4, abs=1e-5)
    assert float(diag["target_mass_vmax"]) == pytest.approx(1.0 / 4, abs=1e-5)


def test_mse_critic_reports_the_fraction_of_targets_outside_the_support():
    agent = agent_of(critic_loss="mse")
    state = hand_state(agent)
    batch = hand_batch([[-6.0, -6.0], [7.0, 7.0], [4.95, 4.95], [0.0, 0.0]], [1, 1, 1, 1])
    target, diag = agent.critic_target(state, batch, jax.random.PRNGKey(0))
    np.testing.assert_allclose(target, [-6.0, 7.0, 4.95, 0.0], rtol=1e-6)
    assert float(diag["target_mass_vmin"]) == 0.25
    assert float(diag["target_mass_vmax"]) == 0.25


def test_saturation_warning_names_the_end_and_the_cause():
    assert saturation_warning({"target_mass_vmin": 0.3, "target_mass_vmax": 0.5}, -5, 5) is None
    text = saturation_warning(
        {"target_mass_vmin": 0.0, "target_mass_vmax": 0.94, "soft_term": 0.75, "reward_term": 0.05},
        -5.0,
        5.0,
    )
    assert "\n" not in text
    assert "94%" in text and "v_max" in text and "entropy" in text and "0.75" in text
    low = saturation_warning({"target_mass_vmin": 0.6, "target_mass_vmax": 0.1}, -5.0, 5.0)
    assert "v_min" in low


@pytest.mark.slow
def test_actor_learns_against_the_reprojected_critic():
    """SimbaV2 order: critic step → re-project → actor step against the projected critic."""
    # A large critic step moves the critic far off the unit sphere, so the two orders differ.
    agent = agent_of(batch_size=8, critic_lr=1.0)
    state = agent.init(3)
    rng = np.random.default_rng(2)
    batch = hand_batch(rng.normal(size=(8, 2)), (rng.uniform(size=8) < 0.3).astype(float))
    new, _ = jax.jit(agent.update)(state, batch)
    # the same update, step by step, by hand
    _, k_target, k_actor = jax.random.split(state.key, 3)
    target, _ = agent.critic_target(state, batch, k_target)
    grads = jax.grad(lambda p: agent.critic_loss(p, state, batch, target)[0])(state.critic)
    updates, _ = optax.adam(1.0).update(grads, state.critic_opt)
    stepped = optax.apply_updates(state.critic, updates)
    critic = project_weights(stepped)

    def actor_after_step(critic_seen):
        seen = state.replace(critic=critic_seen)
        grads = jax.grad(lambda p: agent.actor_loss(p, seen, batch, k_actor)[0])(state.actor)
        updates, _ = optax.adam(1e-4).update(grads, state.actor_opt)
        return project_weights(optax.apply_updates(state.actor, updates))

    def gap(a, b) -> float:
        leaves = zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
        return max(float(np.max(np.abs(np.asarray(x) - np.asarray(y)))) for x, y in leaves)

    assert gap(critic, new.critic) < 1e-4  # Adam's unit step of lr 1 amplifies float noise
    right = gap(actor_after_step(critic), new.actor)
    wrong = gap(actor_after_step(stepped), new.actor)
    # the old order (actor against the un-projected critic) is detectably different
    assert right < 1e-6 and wrong > 1e-5, (right, wrong)


@pytest.mark.slow  # an end-to-end training or an export: the slow tier
def test_metrics_rows_carry_diagnostics_and_a_clipped_run_warns_once(tiny, tmp_path, capsys):
    # A support of [-0.05, 0.05] cannot hold any soft return: the target sits on an end atom.
    config = tiny(steps=1000, eval_every=500, agent={"v_min": -0.05, "v_max": 0.05})
    result = train(config, tmp_path / "run", progress=False)
    rows = RunFolder(tmp_path / "run").read_metrics()
    assert [r["step"] for r in rows] == [0, 500, 1000]
    last = rows[-1]
    for key in ("target_mass_vmin", "target_mass_vmax", "soft_term", "reward_term"):
        assert np.isfinite(last[key]) and last[key] == pytest.approx(result.rows[-1][key])
    assert np.isnan(rows[0]["target_mass_vmax"])  # before learning starts: empty
    assert max(last["target_mass_vmin"], last["target_mass_vmax"]) > 0.5
    warnings = [line for line in capsys.readouterr().err.splitlines() if "target mass" in line]
    assert len(warnings) == 1, warnings
    assert "step 500" in warnings[0] or "step 1000" in warnings[0]


def test_default_support_run_writes_diagnostics_without_warning(tiny, capsys):
    result = train(dataclasses.replace(tiny(), steps=200, eval_every=200), progress=False)
    row = result.rows[-1]
    assert 0.0 <= row["target_mass_vmin"] <= 1.0 and 0.0 <= row["target_mass_vmax"] <= 1.0
    assert np.isfinite(row["soft_term"]) and np.isfinite(row["reward_term"])
    assert "target mass" not in capsys.readouterr().err
