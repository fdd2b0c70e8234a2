"""Every hyperparameter of a momba run, in one typed, frozen dataclass tree.

:class:`Config` holds what a run needs: the environment, the step budget, the
evaluation protocol and the :class:`AgentConfig`. Defaults are the paper's
(SPEC §2.1). Fields are addressed by dotted paths (``agent.critic.width``),
which is what ``momba train --set KEY=VALUE`` and :func:`override` use.
A config round-trips through JSON (:meth:`Config.to_dict`, :func:`from_dict`).
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from typing import Any, Literal

Architecture = Literal["simba", "mlp"]
CriticLoss = Literal["ce", "mse"]
CriticOutput = Literal["scalar", "vector"]
PreferenceSampling = Literal["episode", "step"]


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """Size of one network (actor or critic).

    Attributes:
        width: hidden width ``h`` (SimbaV2 blocks expand to ``4h`` inside).
        blocks: number of residual blocks (``simba``) or hidden layers (``mlp``).
    """

    width: int
    blocks: int


@dataclasses.dataclass(frozen=True)
class AgentConfig:
    """The Momba agent (SPEC §2). Defaults reproduce the paper's table.

    Attributes:
        architecture: ``simba`` (SimbaV2 networks) or ``mlp`` (CAPQL's ReLU MLP).
        actor: actor size, default 2 blocks of width 128.
        critic: size of each critic, default 2 blocks of width 256.
        num_critics: critics in the clipped double-Q ensemble.
        feature_norm: SimbaV2 ℓ2 feature normalisation and LERP residuals (FN).
        observation_norm: running observation normalisation (ON).
        weight_norm: unit-norm re-projection of hyperspherical weights (WN).
        critic_loss: ``ce`` (categorical cross-entropy) or ``mse``.
        critic_output: ``scalar`` (scalarised return) or ``vector`` (per objective).
        num_atoms: atoms of the categorical support.
        v_min: lowest atom, in scaled-return units.
        v_max: highest atom, in scaled-return units.
        reward_scale: best-return scale ``v_max^r`` of the reward scaler (SPEC §2.3).
        c_shift: constant appended to inputs before ℓ2 normalisation.
        gamma: discount factor.
        tau: Polyak momentum of the target critics.
        actor_lr: Adam learning rate of the actor.
        critic_lr: Adam learning rate of the critics.
        alpha_lr: Adam learning rate of ``log α``.
        alpha_init: initial entropy temperature ``α₀``.
        autotune_alpha: learn ``α`` toward the target entropy; else keep ``α₀``.
        target_entropy: target entropy; ``None`` means ``-|A|``.
        batch_size: transitions per gradient update.
        utd: gradient updates per environment step (run inside one jit).
        preference_sampling: draw ω once per ``episode`` or at every ``step``.
    """

    architecture: Architecture = "simba"
    actor: NetworkConfig = NetworkConfig(width=128, blocks=2)
    critic: NetworkConfig = NetworkConfig(width=256, blocks=2)
    num_critics: int = 2
    feature_norm: bool = True
    observation_norm: bool = True
    weight_norm: bool = True
    critic_loss: CriticLoss = "ce"
    critic_output: CriticOutput = "scalar"
    num_atoms: int = 101
    v_min: float = -5.0
    v_max: float = 5.0
    reward_scale: float = 3.0
    c_shift: float = 3.0
    gamma: float = 0.99
    tau: float = 0.05
    actor_lr: float = 1e-4
    critic_lr: float = 1e-4
    alpha_lr: float = 1e-4
    alpha_init: float = 0.2
    autotune_alpha: bool = True
    target_entropy: float | None = None
    batch_size: int = 256
    utd: int = 1
    preference_sampling: PreferenceSampling = "episode"


@dataclasses.dataclass(frozen=True)
class Config:
    """A whole training run.

    Attributes:
        env_id: a momba id (``momba/Hopper-v4``) or MO-Gymnasium continuous-action id.
        steps: environment steps to train for.
        seed: seed of every random stream of the run (CPU results are bit-reproducible).
        buffer_size: replay capacity in transitions.
        learning_starts: uniform-random steps before the first update.
        eval_every: evaluate every this many environment steps (and always at the end).
        eval_prefs: evaluation preferences (SPEC §4: 100).
        eval_episodes: episodes per evaluation preference (SPEC §4: 5).
        checkpoint_every: write a checkpoint every this many steps (and at the end).
        agent: the agent's hyperparameters.
    """

    env_id: str = "momba/Hopper-v4"
    steps: int = 1_000_000
    seed: int = 0
    buffer_size: int = 1_000_000
    learning_starts: int = 500
    eval_every: int = 50_000
    eval_prefs: int = 100
    eval_episodes: int = 5
    checkpoint_every: int = 10_000
    agent: AgentConfig = AgentConfig()

    def to_dict(self) -> dict[str, Any]:
        """The config as plain JSON-serialisable data."""
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        """The config as indented JSON."""
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    def validate(self) -> Config:
        """Check value ranges; raise a one-line ``ValueError`` naming the bad field."""
        positive = {
            "steps": self.steps,
            "buffer_size": self.buffer_size,
            "eval_every": self.eval_every,
            "eval_prefs": self.eval_prefs,
            "eval_episodes": self.eval_episodes,
            "checkpoint_every": self.checkpoint_every,
            "agent.batch_size": self.agent.batch_size,
            "agent.actor.width": self.agent.actor.width,
            "agent.critic.width": self.agent.critic.width,
            "agent.num_critics": self.agent.num_critics,
            "agent.num_atoms": self.agent.num_atoms,
            "agent.utd": self.agent.utd,
        }
        for key, value in positive.items():
            if value <= 0:
                raise ValueError(f"{key}={value!r} is invalid; allowed: an integer > 0")
        for key, value in {
            "learning_starts": self.learning_starts,
            "agent.actor.blocks": self.agent.actor.blocks,
            "agent.critic.blocks": self.agent.critic.blocks,
        }.items():
            if value < 0:
                raise ValueError(f"{key}={value!r} is invalid; allowed: an integer >= 0")
        a = self.agent
        if a.num_atoms < 2 and a.critic_loss == "ce":
            raise ValueError(f"agent.num_atoms={a.num_atoms} is invalid; allowed: >= 2")
        if not a.v_min < a.v_max:
            raise ValueError(
                f"agent.v_min={a.v_min} >= agent.v_max={a.v_max}; allowed: v_min < v_max"
            )
        if not 0.0 <= a.gamma <= 1.0:
            raise ValueError(f"agent.gamma={a.gamma} is invalid; allowed: a number in [0, 1]")
        if not 0.0 < a.tau <= 1.0:
            raise ValueError(f"agent.tau={a.tau} is invalid; allowed: a number in (0, 1]")
        if self.eval_prefs < 2:
            raise ValueError(f"eval_prefs={self.eval_prefs} is invalid; allowed: an integer >= 2")
        return self


def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _coerce(value: Any, hint: Any, key: str) -> Any:
    """Convert ``value`` (often a CLI string) to the type ``hint``, or fail in one line."""
    origin = typing.get_origin(hint)
    if origin is Literal:
        allowed = typing.get_args(hint)
        if value not in allowed:
            raise ValueError(f"{key}={value!r} is invalid; allowed: {', '.join(allowed)}")
        return value
    if origin in (typing.Union, types.UnionType):
        args = [t for t in typing.get_args(hint) if t is not type(None)]
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            return None
        return _coerce(value, args[0], key)
    if hint is bool:
        if isinstance(value, bool):
            return value
        text = str(value).lower()
        if text in ("true", "1", "yes", "on"):
            return True
        if text in ("false", "0", "no", "off"):
            return False
        raise ValueError(f"{key}={value!r} is invalid; allowed: true or false")
    if hint in (int, float):
        try:
            number = float(value) if hint is float else int(str(value).replace("_", ""))
        except (TypeError, ValueError):
            raise ValueError(f"{key}={value!r} is invalid; allowed: a {hint.__name__}") from None
        return number
    if hint is str:
        return str(value)
    raise ValueError(f"{key} cannot be set directly; set one of its fields ({key}.FIELD=VALUE)")


def _keys(cls: type, prefix: str = "") -> list[str]:
    out = []
    for name, hint in _field_types(cls).items():
        if dataclasses.is_dataclass(hint):
            out += _keys(hint, f"{prefix}{name}.")
        else:
            out.append(prefix + name)
    return out


def config_keys() -> list[str]:
    """All settable dotted keys of :class:`Config`, e.g. ``agent.critic.width``."""
    return _keys(Config)


def override(config: Any, key: str, value: Any) -> Any:
    """Return ``config`` with the dotted ``key`` set to ``value`` (converted and checked).

    Raises:
        ValueError: one line, for an unknown key (listing the allowed keys) or a
            value of the wrong type.
    """
    return _override(config, key, value, key)


def _override(config: Any, key: str, value: Any, full_key: str) -> Any:
    head, _, rest = key.partition(".")
    hints = _field_types(type(config))
    unknown = f"unknown config key {full_key!r}; allowed: {', '.join(config_keys())}"
    if head not in hints:
        raise ValueError(unknown)
    hint = hints[head]
    if rest:
        if not dataclasses.is_dataclass(hint):
            raise ValueError(unknown)
        new = _override(getattr(config, head), rest, value, full_key)
    elif dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ValueError(
                f"{full_key} cannot be set directly; set one of its fields ({full_key}.FIELD)"
            )
        new = getattr(config, head)
        for sub, sub_value in value.items():
            new = _override(new, sub, sub_value, f"{full_key}.{sub}")
    else:
        new = _coerce(value, hint, full_key)
    return dataclasses.replace(config, **{head: new})


def from_dict(data: dict[str, Any]) -> Config:
    """Build a :class:`Config` from :meth:`Config.to_dict` output (unknown keys are errors)."""
    config = Config()
    for key, value in data.items():
        config = override(config, key, value)
    return config


# ---------------------------------------------------------------------------
# Presets: named starting points; `momba presets` lists them.
# ---------------------------------------------------------------------------

_PRESETS: dict[str, tuple[str, dict[str, Any]]] = {
    "momba": ("the paper's Momba: SimbaV2 networks, categorical scalarised critic", {}),
}


def presets() -> dict[str, str]:
    """Preset names mapped to their one-line description."""
    return {name: text for name, (text, _) in _PRESETS.items()}


def preset(name: str) -> Config:
    """The :class:`Config` of a named preset.

    Raises:
        ValueError: one line listing the known presets when ``name`` is unknown.
    """
    if name not in _PRESETS:
        raise ValueError(f"unknown preset {name!r}; allowed: {', '.join(_PRESETS)}")
    config = Config()
    for key, value in _PRESETS[name][1].items():
        config = override(config, key, value)
    return config
