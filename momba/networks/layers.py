"""SimbaV2 building blocks (SPEC §2.2) as Flax modules.

Hyperspherical weights are stored under the parameter name
:data:`HYPER_KERNEL` with shape ``(in, out)``; every output unit's weight
vector is a column, and :func:`project_weights` re-projects each column to
unit ℓ2 norm (after every optimiser step and once at init).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import linen as nn

#: Parameter name of every weight matrix that weight normalisation re-projects.
HYPER_KERNEL = "hyper_kernel"
#: Small constant of the ℓ2 normalisations.
L2_EPS = 1e-8


def l2_normalize(x: jax.Array, axis: int = -1) -> jax.Array:
    """``x / ||x||₂`` along ``axis`` (with a small epsilon)."""
    return x / jnp.sqrt(jnp.sum(x * x, axis=axis, keepdims=True) + L2_EPS)


def project_weights(params):
    """Re-project every :data:`HYPER_KERNEL` leaf so each output unit has unit norm.

    Works on single and stacked (ensemble) kernels: the normalised axis is the
    input axis, ``-2``.
    """

    def project(path, leaf):
        name = getattr(path[-1], "key", None)
        return l2_normalize(leaf, axis=-2) if name == HYPER_KERNEL else leaf

    return jax.tree_util.tree_map_with_path(project, params)


class HyperDense(nn.Module):
    """Bias-free linear layer with orthogonal init; columns live on the unit sphere."""

    features: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:  # noqa: D102
        kernel = self.param(
            HYPER_KERNEL, nn.initializers.orthogonal(), (x.shape[-1], self.features), jnp.float32
        )
        return x @ kernel


class Scaler(nn.Module):
    """Learnable per-unit scale ``s``, stored as ``scale`` and applied as ``s·(init/scale)``."""

    features: int
    init_value: float
    scale_value: float

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:  # noqa: D102
        s = self.param(
            "scale", nn.initializers.constant(self.scale_value), (self.features,), jnp.float32
        )
        return x * (s * (self.init_value / self.scale_value))


class Embedder(nn.Module):
    """Append ``c_shift``, ℓ2-normalise, HyperDense to ``width``, Scaler, ℓ2-normalise.

    With ``feature_norm=False`` the two ℓ2 normalisations are dropped (the shift
    column then acts as a bias input); the HyperDense layer and Scaler stay, so
    weight normalisation still applies.
    """

    width: int
    c_shift: float = 3.0
    feature_norm: bool = True

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:  # noqa: D102
        shift = jnp.full((*x.shape[:-1], 1), self.c_shift, dtype=x.dtype)
        x = jnp.concatenate([x, shift], axis=-1)
        if self.feature_norm:
            x = l2_normalize(x)
        x = HyperDense(self.width)(x)
        s = (2.0 / self.width) ** 0.5
        x = Scaler(self.width, s, s)(x)
        return l2_normalize(x) if self.feature_norm else x


class Block(nn.Module):
    """SimbaV2 residual block with LERP: ``x ← ℓ2(x + α ⊙ (ℓ2(W₂(ReLU(s ⊙ W₁x) + ε)) − x))``.

    With ``feature_norm=False`` it is a plain residual block without any ℓ2 of
    features: ``x ← x + W₂ ReLU(s ⊙ W₁ x)`` (same HyperDense layers and Scaler, no LERP).
    """

    width: int
    num_blocks: int
    feature_norm: bool = True

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:  # noqa: D102
        h = self.width
        y = HyperDense(4 * h)(x)
        s = (2.0 / h) ** 0.5 / 2.0
        y = Scaler(4 * h, s, s)(y)
        y = nn.relu(y) + L2_EPS
        y = HyperDense(h)(y)
        if not self.feature_norm:
            return x + y
        y = l2_normalize(y)
        alpha = Scaler(h, 1.0 / (self.num_blocks + 1), 1.0 / h**0.5)
        return l2_normalize(x + alpha(y - x))


class HyperHead(nn.Module):
    """Output head: HyperDense h→h, Scaler(1, 1), HyperDense h→out plus a bias.

    The last projection is hyperspherical with a separate bias, as in SimbaV2's
    output layers. It normalises no features, so ``feature_norm`` does not change it.
    """

    width: int
    features: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:  # noqa: D102
        x = HyperDense(self.width)(x)
        x = Scaler(self.width, 1.0, 1.0)(x)
        x = HyperDense(self.features)(x)
        bias = self.param("bias", nn.initializers.zeros, (self.features,), jnp.float32)
        return x + bias


class SimbaTrunk(nn.Module):
    """Embedder followed by ``num_blocks`` residual blocks, output width ``width``."""

    width: int
    num_blocks: int
    c_shift: float = 3.0
    feature_norm: bool = True

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:  # noqa: D102
        x = Embedder(self.width, self.c_shift, self.feature_norm)(x)
        for _ in range(self.num_blocks):
            x = Block(self.width, self.num_blocks, self.feature_norm)(x)
        return x


class MLPTrunk(nn.Module):
    """CAPQL's trunk: ``num_blocks`` Dense+ReLU layers of ``width`` units."""

    width: int
    num_blocks: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:  # noqa: D102
        for _ in range(self.num_blocks):
            x = nn.relu(nn.Dense(self.width)(x))
        return x
