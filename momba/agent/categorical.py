"""The categorical (C51) value distribution over a fixed support (SPEC §2)."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def support(v_min: float, v_max: float, num_atoms: int) -> jax.Array:
    """``num_atoms`` equally spaced atoms ``z_0 = v_min … z_{n−1} = v_max``, float32."""
    return jnp.linspace(v_min, v_max, num_atoms, dtype=jnp.float32)


def project(atoms: jax.Array, probs: jax.Array, z: jax.Array) -> jax.Array:
    """C51 projection of the distribution ``{atoms_j: probs_j}`` onto the support ``z``.

    Atoms are clipped to ``[z_0, z_{n−1}]``; with ``b = (atom − v_min)/Δz`` the mass
    of each atom is split between ``⌊b⌋`` (weight ``⌈b⌉ − b``) and ``⌈b⌉`` (weight
    ``b − ⌊b⌋``), and goes whole to ``⌊b⌋`` when ``b`` is an integer. This equals
    ``m_i = Σ_j p_j · max(0, 1 − |b_j − i|)``, which is what is computed.

    Args:
        atoms: ``(..., m)`` target atom locations.
        probs: ``(..., m)`` their probabilities.
        z: ``(n,)`` the fixed support.

    Returns:
        ``(..., n)`` projected probabilities; each row sums to the mass of ``probs``.
    """
    n = z.shape[0]
    v_min, v_max = z[0], z[-1]
    delta = (v_max - v_min) / (n - 1)
    b = (jnp.clip(atoms, v_min, v_max) - v_min) / delta  # (..., m)
    weights = jnp.maximum(0.0, 1.0 - jnp.abs(b[..., :, None] - jnp.arange(n)))  # (..., m, n)
    return jnp.einsum("...m,...mn->...n", probs, weights)


def expectation(logits: jax.Array, z: jax.Array) -> jax.Array:
    """Expected value ``Σ_k softmax(logits)_k z_k`` over the last axis."""
    return jnp.sum(jax.nn.softmax(logits, axis=-1) * z, axis=-1)
