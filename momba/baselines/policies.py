"""Batched, deterministic policies of morl-baselines' torch models, for momba's evaluator.

Every function here returns a :data:`momba.evaluation.Policy`:
``act(observations (B, obs_dim), preferences (B, d)) -> actions (B, act_dim)`` with NumPy
float arrays in and out, evaluated under ``torch.no_grad`` with the networks in eval mode
(no dropout), so the same state and inputs always give the same actions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from momba.evaluation import Policy

#: Rows of ``(state, candidate action, support weight)`` scored per chunk by :func:`gpi_policy`.
GPI_CHUNK_ROWS = 65_536


class _EvalMode:
    """Put torch modules in eval mode for a block and restore their previous modes."""

    def __init__(self, modules: Sequence[Any]):
        self.modules = list(modules)
        self.modes: list[bool] = []

    def __enter__(self) -> None:
        self.modes = [m.training for m in self.modules]
        for m in self.modules:
            m.eval()

    def __exit__(self, *exc: object) -> None:
        for m, mode in zip(self.modules, self.modes, strict=True):
            m.train(mode)


def _tensors(obs: np.ndarray, prefs: np.ndarray):
    import torch as th

    return (
        th.as_tensor(np.asarray(obs), dtype=th.float32),
        th.as_tensor(np.asarray(prefs), dtype=th.float32),
    )


def capql_policy(agent: Any) -> Policy:
    """CAPQL's deterministic action ``tanh(mean(s, ω))`` rescaled to the action bounds.

    Args:
        agent: a ``morl_baselines.multi_policy.capql.capql.CAPQL``.

    Returns:
        The batched policy (the same action as ``CAPQL.eval``).
    """
    import torch as th

    net = agent.policy

    def act(obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        o, w = _tensors(obs, prefs)
        with th.no_grad(), _EvalMode([net]):
            return net.get_action(o, w).numpy()

    return act


def gpi_policy(agent: Any, gpi: bool) -> Policy:
    """GPI-LS's action for each preference, batched.

    With ``gpi=False`` this is the preference-conditioned TD3 actor ``π(s, ω)`` (what
    ``GPIPDContinuousAction.eval`` returns with ``use_gpi=False``, the library's default for
    continuous actions). With ``gpi=True`` it is the library's GPI action selection, for every
    row at once: with ``M = {w_1 .. w_m}`` the weight support learnt so far, the candidates are
    ``a_i = π(s, w_i)`` and the action is the ``a_i`` of the pair ``(p, i)`` maximising
    ``ωᵀ Q_1(s, a_i, w_p)`` (first critic, as the library does). An empty support falls back to
    ``π(s, ω)``.

    Args:
        agent: a ``morl_baselines...gpi_pd_continuous_action.GPIPDContinuousAction``.
        gpi: use GPI action selection over the weight support.

    Returns:
        The batched policy.
    """
    import torch as th

    actor, critic = agent.policy, agent.q_nets[0]

    def act(obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        o, w = _tensors(obs, prefs)
        support = agent.weight_support
        with th.no_grad(), _EvalMode([actor, critic]):
            if not gpi or len(support) == 0:
                return actor(o, w).numpy()
            m_w = th.stack([th.as_tensor(x, dtype=th.float32) for x in support])  # (m, d)
            m, d = m_w.shape
            b, obs_dim = o.shape
            cands = actor(o.repeat_interleave(m, dim=0), m_w.repeat(b, 1)).view(b, m, -1)
            out = np.empty((b, cands.shape[-1]), dtype=np.float32)
            step = max(1, GPI_CHUNK_ROWS // (m * m))
            for lo in range(0, b, step):
                hi = min(b, lo + step)
                n = hi - lo
                # rows indexed [state, support weight p, candidate i]
                s = o[lo:hi, None, None, :].expand(n, m, m, obs_dim)
                a = cands[lo:hi, None, :, :].expand(n, m, m, cands.shape[-1])
                wp = m_w[None, :, None, :].expand(n, m, m, d)
                q = critic(s.reshape(-1, obs_dim), a.reshape(n * m * m, -1), wp.reshape(-1, d))
                scores = th.einsum("npid,nd->npi", q.view(n, m, m, d), w[lo:hi])
                best_i = scores.reshape(n, m * m).argmax(dim=1) % m
                out[lo:hi] = cands[lo:hi][th.arange(n), best_i].numpy()
            return out

    return act


def population_policy(
    networks: Sequence[Any],
    episodes: int,
    normalize: Callable[[np.ndarray], np.ndarray],
) -> Policy:
    """PGMORL's population as one batched policy: rows ``i*k .. i*k+k-1`` belong to policy ``i``.

    Each policy acts with the mean of its Gaussian (PPO's deterministic action) on the
    observation normalised as in training (``normalize``); the environment clips the action to
    its bounds, as the library's ``ClipAction`` wrapper does. The preference column is ignored
    (each policy has its own weight vector).

    Args:
        networks: ``n`` ``MOPPONet`` actor-critics, one per policy of the population.
        episodes: ``k``, evaluation episodes per policy.
        normalize: observation normalisation, ``(B, obs_dim) -> (B, obs_dim)`` float32.

    Returns:
        The batched policy, for a batch of exactly ``n * k`` rows.
    """
    import torch as th

    nets = list(networks)

    def act(obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        x = th.as_tensor(normalize(np.asarray(obs)), dtype=th.float32)
        if len(x) != len(nets) * episodes:
            raise ValueError(
                f"batch of {len(x)} rows is invalid; allowed: {len(nets)} policies x "
                f"{episodes} episodes = {len(nets) * episodes}"
            )
        with th.no_grad(), _EvalMode(nets):
            parts = [
                net.actor_mean(x[i * episodes : (i + 1) * episodes]) for i, net in enumerate(nets)
            ]
        return th.cat(parts).numpy()

    return act
