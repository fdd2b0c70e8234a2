"""The critic variants as strategies (momba.agent.critics), on hand-built outputs."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from momba.agent import (
    Agent,
    ScalarCategorical,
    ScalarRegression,
    VectorCategorical,
    VectorRegression,
    critic_variant,
)
from momba.config import AgentConfig, NetworkConfig

# support -2 -1 0 1 2 (Δz = 1)
CAT = ScalarCategorical(v_min=-2.0, v_max=2.0, num_atoms=5)
PREF = jnp.array([[0.25, 0.75], [0.5, 0.5]])  # (B = 2, d = 2)


def logits(probs) -> jnp.ndarray:
    return jnp.log(jnp.asarray(probs, jnp.float32))


@pytest.mark.parametrize(
    ("loss", "output", "double_q", "cls", "shape", "elementwise"),
    [
        ("ce", "scalar", "elementwise", ScalarCategorical, (7,), None),
        ("ce", "vector", "scalarised", VectorCategorical, (3, 7), False),
        ("mse", "scalar", "scalarised", ScalarRegression, (1,), None),
        ("mse", "vector", "elementwise", VectorRegression, (3,), True),
    ],
)
def test_config_picks_the_variant_and_its_output_shape(
    loss, output, double_q, cls, shape, elementwise
):
    config = AgentConfig(
        actor=NetworkConfig(8, 0),
        critic=NetworkConfig(8, 0),
        critic_loss=loss,
        critic_output=output,
        double_q=double_q,
        num_atoms=7,
        v_min=-1.0,
        v_max=2.0,
    )
    variant = critic_variant(config, reward_dim=3)
    assert type(variant) is cls and variant.output_shape == shape
    assert (variant.v_min, variant.v_max) == (-1, 2)
    assert getattr(variant, "elementwise", None) == elementwise
    # the agent's critic network is built with that shape
    agent = Agent(config, obs_dim=2, action_low=(-1.0,), action_high=(1.0,), reward_dim=3)
    assert agent.critic_net.output_shape == shape


def test_unknown_variant_is_refused_in_one_line():
    with pytest.raises(ValueError, match=r"^agent.critic_loss='huber' is invalid; allowed: ce"):
        critic_variant(dataclasses.replace(AgentConfig(), critic_loss="huber"), 2)


def test_categorical_expectation_and_edge_mass_of_a_hand_distribution():
    np.testing.assert_array_equal(CAT.atoms, [-2, -1, 0, 1, 2])
    out = logits([[[0.1, 0.2, 0.4, 0.2, 0.1], [0.5, 0.0, 0.0, 0.0, 0.5]]])  # (N=1, B=2, n)
    # E[Z] = Σ p z: a symmetric distribution has mean 0; (0.5 at -2, 0.5 at 2) too
    np.testing.assert_allclose(CAT.values(out), [[0.0, 0.0]], atol=1e-6)
    skew = logits([[[0.0, 0.0, 0.0, 0.25, 0.75]]])
    np.testing.assert_allclose(CAT.q_values(skew, PREF[:1]), [[1.75]], rtol=1e-6)
    low, high = CAT.edge_mass(jnp.asarray([[0.1, 0.2, 0.4, 0.2, 0.1], [0.5, 0, 0, 0, 0.5]]))
    assert float(low) == pytest.approx(0.3) and float(high) == pytest.approx(0.3)


def test_categorical_target_is_the_c51_projection_of_the_shifted_atoms():
    chosen = logits([[0.0, 0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0]])  # δ at 0, δ at 2
    rho = jnp.array([0.5, 1.0])
    discount = jnp.array([0.5, 0.0])  # the second sample terminated
    soft = jnp.array([1.0, 3.0])
    target = CAT.target(chosen, rho, jnp.zeros((2, 2)), discount, soft)
    # sample 0: 0.5 + 0.5 (0 + 1) = 1.0 → atom 3; sample 1: ρ = 1.0 → atom 3, soft ignored
    np.testing.assert_allclose(target, [[0, 0, 0, 1, 0], [0, 0, 0, 1, 0]], atol=1e-6)
    # a target atom between two atoms splits its mass: 0.25 + 0.5 (0 + 0) = 0.25
    split = CAT.target(chosen[:1], jnp.array([0.25]), None, jnp.array([0.5]), jnp.zeros(1))
    np.testing.assert_allclose(split, [[0, 0, 0.75, 0.25, 0]], atol=1e-6)


def test_categorical_loss_is_the_cross_entropy_and_a_vector_sums_it_over_objectives():
    target = jnp.array([[0.0, 0.0, 0.5, 0.5, 0.0]])  # (B=1, n)
    out = logits([[[0.1, 0.1, 0.4, 0.2, 0.2]]])  # (N=1, B=1, n)
    ce = -(0.5 * np.log(0.4) + 0.5 * np.log(0.2))
    np.testing.assert_allclose(CAT.loss(out, target), [[ce]], rtol=1e-6)
    vec = VectorCategorical(-2.0, 2.0, 5, reward_dim=2, elementwise=False)
    two = jnp.stack([out, out], axis=-2)  # (N, B, d=2, n)
    np.testing.assert_allclose(vec.loss(two, jnp.stack([target, target], 1)), [[2 * ce]], 1e-6)


def test_regression_target_and_loss_by_hand():
    reg = ScalarRegression(v_min=-1.0, v_max=1.0)
    chosen = jnp.array([[2.0], [4.0]])  # (B, 1)
    rho, discount, soft = jnp.array([1.0, -0.5]), jnp.array([0.9, 0.0]), jnp.array([0.5, 9.0])
    target = reg.target(chosen, rho, None, discount, soft)
    np.testing.assert_allclose(target, [1.0 + 0.9 * 2.5, -0.5], rtol=1e-6)  # 3.25, -0.5
    assert [float(x) for x in reg.edge_mass(target)] == [0.0, 0.5]  # 3.25 > v_max
    out = jnp.array([[[3.0], [0.5]], [[3.25], [-0.5]]])  # (N=2, B, 1)
    np.testing.assert_allclose(reg.loss(out, target), [[0.0625, 1.0], [0.0, 0.0]], rtol=1e-6)


def test_vector_regression_is_capqls_target_and_mean_squared_error():
    vec = VectorRegression(-1.0, 1.0, reward_dim=2, elementwise=True)
    chosen = jnp.array([[1.0, 2.0]])
    reward = jnp.array([[0.5, -0.5]])
    target = vec.target(chosen, None, reward, jnp.array([0.5]), jnp.array([1.0]))
    np.testing.assert_allclose(target, [[0.5 + 0.5 * 2.0, -0.5 + 0.5 * 3.0]])  # (1.5, 1.0)
    out = jnp.array([[[1.5, 3.0]]])
    np.testing.assert_allclose(vec.loss(out, target), [[(0.0 + 4.0) / 2]])


# two critics (N), two samples, two objectives; ω = (0.25, 0.75) and (0.5, 0.5)
Q = jnp.array(
    [
        [[0.0, 4.0], [1.0, 1.0]],  # critic 0: ωᵀQ = 3.0, 1.0
        [[4.0, 1.0], [0.0, 3.0]],  # critic 1: ωᵀQ = 1.75, 1.5
    ]
)


def test_double_q_scalarised_takes_the_critic_with_the_lower_weighted_value():
    vec = VectorRegression(-1.0, 1.0, reward_dim=2, elementwise=False)
    np.testing.assert_allclose(vec.q_values(Q, PREF), [[3.0, 1.0], [1.75, 1.5]])
    np.testing.assert_allclose(vec.min_q(Q, PREF), [1.75, 1.0])
    # whole vector of the chosen critic: critic 1 for sample 0, critic 0 for sample 1
    np.testing.assert_array_equal(vec.select(Q, PREF), [[4.0, 1.0], [1.0, 1.0]])


def test_double_q_elementwise_takes_the_minimum_per_objective():
    vec = VectorRegression(-1.0, 1.0, reward_dim=2, elementwise=True)
    np.testing.assert_array_equal(vec.select(Q, PREF), [[0.0, 1.0], [0.0, 1.0]])
    np.testing.assert_allclose(vec.min_q(Q, PREF), [0.75, 0.5])  # ωᵀ min_n Q_n


def test_vector_categorical_selects_per_objective_heads_by_expected_value():
    vec = VectorCategorical(-2.0, 2.0, 5, reward_dim=2, elementwise=True)
    at = {v: [1.0 if z == v else 0.0 for z in (-2, -1, 0, 1, 2)] for v in (-2, -1, 0, 1, 2)}
    # (N=2, B=1, d=2, n): critic 0 heads E = (2, -1); critic 1 heads E = (0, 1)
    out = logits([[[at[2], at[-1]]], [[at[0], at[1]]]])
    np.testing.assert_allclose(vec.values(out), [[[2.0, -1.0]], [[0.0, 1.0]]], atol=1e-6)
    # elementwise: objective 0 from critic 1, objective 1 from critic 0
    np.testing.assert_allclose(jnp.exp(vec.select(out, PREF[:1])), [[at[0], at[-1]]], atol=1e-6)
    scalarised = dataclasses.replace(vec, elementwise=False)
    # ωᵀE: critic 0: 0.5 - 0.75 = -0.25, critic 1: 0.75 → critic 0, both heads
    np.testing.assert_allclose(scalarised.min_q(out, PREF[:1]), [-0.25], atol=1e-6)
    sel = jnp.exp(scalarised.select(out, PREF[:1]))
    np.testing.assert_allclose(sel, [[at[2], at[-1]]], atol=1e-6)
