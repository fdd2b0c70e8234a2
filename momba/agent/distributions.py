"""Tanh-squashed diagonal Gaussian policy distribution.

Actions live in ``[-1, 1]^|A|``; log-probabilities are of the squashed action
(with the tanh change-of-variables term), which is what entropy tuning toward
``-|A|`` refers to. Rescaling to the environment's bounds happens outside.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_LOG_2PI = jnp.log(2.0 * jnp.pi)


def sample_tanh_normal(
    key: jax.Array, mean: jax.Array, log_std: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Reparameterised sample ``a = tanh(μ + σ ε)`` and its log-probability.

    Args:
        key: PRNG key.
        mean: ``(..., |A|)`` pre-squash mean.
        log_std: ``(..., |A|)`` pre-squash log standard deviation.

    Returns:
        ``(action (..., |A|), log_prob (...))``.
    """
    eps = jax.random.normal(key, mean.shape, mean.dtype)
    u = mean + jnp.exp(log_std) * eps
    gauss = -0.5 * (eps * eps + _LOG_2PI) - log_std
    # log(1 − tanh(u)²) = 2(log 2 − u − softplus(−2u)), stable for large |u|.
    log_det = 2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u))
    return jnp.tanh(u), jnp.sum(gauss - log_det, axis=-1)
