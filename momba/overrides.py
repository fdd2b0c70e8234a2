"""Dotted-key access to a :class:`~momba.config.Config`: ``--set KEY=VALUE``, JSON, seed lists.

:func:`override` sets one field by its dotted path (``agent.critic.width``), converting and
checking the value; :func:`from_dict` rebuilds a config from :meth:`Config.to_dict`;
:func:`config_keys` lists the paths; :func:`parse_seeds` reads the seed lists of the CLI and
the sweep files. :mod:`momba.config` re-exports them.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, Literal

from momba.config import AgentConfig, Config, EnvKwargs


def _json_value(text: Any) -> Any:
    """A ``--set env_kwargs.NAME=VALUE`` value: JSON when it parses, else the string.

    ``3``, ``0.5``, ``true``, ``[1, 2]`` and ``null`` are JSON; ``abc`` stays ``"abc"``.
    """
    if not isinstance(text, str):
        return text
    try:
        return json.loads(text)
    except ValueError:
        return text


def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _choices(cls: type, name: str) -> Callable[[], tuple[str, ...]] | None:
    """The allowed values of field ``name`` when the registry names them (field metadata)."""
    field = next((f for f in dataclasses.fields(cls) if f.name == name), None)
    return None if field is None else field.metadata.get("choices")


def _coerce(value: Any, hint: Any, key: str, choices: Callable[[], tuple] | None = None) -> Any:
    """Convert ``value`` (often a CLI string) to the type ``hint``, or fail in one line.

    ``choices``: the registry's allowed values of a name field (:mod:`momba.variants`).
    """
    origin = typing.get_origin(hint)
    if origin is Literal or choices is not None:
        allowed = choices() if choices is not None else typing.get_args(hint)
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
            kind = "a number" if hint is float else "an integer"
            raise ValueError(f"{key}={value!r} is invalid; allowed: {kind}") from None
        return number
    if hint is str:
        return str(value)
    if origin is tuple:  # tuple[float, ...] or tuple[str, ...]: "a,b", or a JSON list
        item = typing.get_args(hint)[0]
        items = value.split(",") if isinstance(value, str) else value
        if isinstance(items, int | float) and not isinstance(items, bool):
            items = [items]
        if not isinstance(items, list | tuple):
            raise ValueError(f"{key}={value!r} is invalid; allowed: comma-separated values")
        if item is str:
            return tuple(str(x).strip() for x in items)
        try:
            return tuple(_coerce(str(x).strip(), item, key) for x in items)
        except ValueError:
            raise ValueError(
                f"{key}={value!r} is invalid; allowed: comma-separated numbers"
            ) from None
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

    On a :class:`Config`, a key of the agent may leave out its ``agent.`` prefix
    (``critic.width`` means ``agent.critic.width``, ``utd`` means ``agent.utd``):
    :class:`Config` and :class:`AgentConfig` share no field name, so the short form
    is never ambiguous (a shared name would resolve to the :class:`Config` field).

    Raises:
        ValueError: one line, for an unknown key (listing the allowed keys) or a
            value of the wrong type.
    """
    path = key
    if isinstance(config, Config):
        head = key.partition(".")[0]
        if head not in _field_types(Config) and head in _field_types(AgentConfig):
            path = f"agent.{key}"
    return _override(config, path, value, key)


def _override(config: Any, key: str, value: Any, full_key: str) -> Any:
    head, _, rest = key.partition(".")
    hints = _field_types(type(config))
    unknown = (
        f"unknown config key {full_key!r}; allowed: {', '.join(config_keys())} "
        "(agent.* keys also without the 'agent.' prefix)"
    )
    if head not in hints:
        raise ValueError(unknown)
    hint = hints[head]
    if hint is EnvKwargs:
        return dataclasses.replace(config, env_kwargs=_env_kwargs(config.env_kwargs, rest, value))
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
        new = _coerce(value, hint, full_key, _choices(type(config), head))
    return dataclasses.replace(config, **{head: new})


def _env_kwargs(current: EnvKwargs, name: str, value: Any) -> EnvKwargs:
    """``env_kwargs`` with ``name`` set to ``value`` (or all replaced by ``value``: no name)."""
    if name:
        if not name.isidentifier():
            raise ValueError(
                f"env_kwargs.{name} is invalid; allowed: env_kwargs.NAME=VALUE with NAME a "
                "keyword argument of the env (a Python identifier)"
            )
        return EnvKwargs({**current, name: _json_value(value)})
    value = _json_value(value)
    if not isinstance(value, dict) or not all(
        isinstance(k, str) and k.isidentifier() for k in value
    ):
        raise ValueError(
            f"env_kwargs={value!r} is invalid; allowed: a JSON object of keyword arguments, "
            "or env_kwargs.NAME=VALUE"
        )
    return EnvKwargs(value)


def parse_seeds(value: Any, key: str = "seeds") -> list[int]:
    """Distinct seeds ``>= 0`` from any of the forms the CLI and sweep files accept.

    Args:
        value: a count (``10`` -> seeds 0..9), a list (``[0, 3]``), or a string of
            comma-separated seeds and inclusive ranges (``"0-9"``, ``"0,3,5-7"``,
            ``"4"`` -> seed 4).
        key: the name the error message gives the value.

    Raises:
        ValueError: one line naming the value and the allowed forms.
    """
    allowed = "allowed: a count (10), a list of seeds ([0, 3]) or ranges like '0-9' or '0,3,5-7'"
    bad = ValueError(f"{key}={value!r} is invalid; {allowed}")
    if isinstance(value, bool):
        raise bad
    if isinstance(value, int):
        if value <= 0:
            raise bad
        seeds = list(range(value))
    elif isinstance(value, str):
        seeds = []
        for part in value.split(","):
            low, sep, high = part.strip().partition("-")
            if not low.strip().isdigit() or (sep and not high.strip().isdigit()):
                raise bad
            first, last = int(low), int(high) if sep else int(low)
            if last < first:
                raise bad
            seeds.extend(range(first, last + 1))
    elif isinstance(value, list) and value:
        if not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in value):
            raise bad
        seeds = list(value)
    else:
        raise bad
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{key}={value!r} repeats a seed; allowed: distinct seeds")
    return seeds


def from_dict(data: dict[str, Any]) -> Config:
    """Build a :class:`Config` from :meth:`Config.to_dict` output (unknown keys are errors)."""
    config = Config()
    for key, value in data.items():
        config = override(config, key, value)
    return config


def flat_fields(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested config dict as ``{dotted field: value}`` (``{"agent.critic.width": 512, ...}``).

    The keys are those :func:`override` takes (``--set KEY=VALUE``).
    """
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, Mapping):
            out |= flat_fields(value, f"{prefix}{key}.")
        else:
            out[prefix + key] = value
    return out


__all__ = ["config_keys", "flat_fields", "from_dict", "override", "parse_seeds"]
