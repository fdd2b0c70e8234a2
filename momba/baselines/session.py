"""What every baseline run shares: the template, options, seeding, offline mode, the run folder.

A baseline's module holds its algorithm only, ``train(run: BaselineRun) -> Trained``; the
template (:func:`momba.baselines.train_baseline`) hands it a :class:`BaselineRun`, which
prepares the config, creates the run folder and opens the session (:meth:`BaselineRun.start`),
builds the recorder (:meth:`BaselineRun.make_recorder`) and closes what the run opened; then
the template evaluates the final policy if the last evaluation is older than the
:class:`Trained` step and builds the :class:`momba.training.result.TrainResult`.

A baseline runs inside :func:`offline_session`: W&B is disabled (``WANDB_MODE=disabled``, and
every morl-baselines class gets ``log=False``), morl-baselines' ``print`` output goes to
``RUN/baseline.log`` (or nowhere for an in-memory run), and Python's, NumPy's and torch's
global generators are seeded from ``config.seed`` (morl-baselines draws from all three).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import random
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from momba import __version__
from momba.baselines.evaluation import Recorder
from momba.config import Config
from momba.envs import make_env, num_objectives
from momba.training.evaluations import REF_POINT_KEY, evaluation_settings
from momba.training.run_folder import BASELINE_LOG_NAME, RunFolder

if TYPE_CHECKING:
    from momba.baselines.evaluation import Recorder

_T = TypeVar("_T")

#: Name of the file in the run folder that receives morl-baselines' printed output.
LOG_NAME = BASELINE_LOG_NAME

# Config fields a baseline ignores (morl-baselines' own defaults apply instead).
_IGNORED = ("agent", "buffer_size", "learning_starts")


def split_options(
    algo: str,
    options: dict[str, Any],
    constructor: dict[str, Any],
    train: dict[str, Any],
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Apply user ``options`` to the published defaults.

    Args:
        algo: the algo's name, for the error message.
        options: user overrides, keys from ``constructor`` or ``train``.
        constructor: the class's published constructor defaults.
        train: the published settings of its training loop.

    Returns:
        ``(constructor kwargs, train settings)``, new dicts.

    Raises:
        ValueError: one line, for a key that is in neither dict.
    """
    ctor, loop = dict(constructor), dict(train)
    for key, value in options.items():
        if key in ctor:
            ctor[key] = value
        elif key in loop:
            loop[key] = value
        else:
            allowed = ", ".join(sorted({*ctor, *loop}))
            raise ValueError(f"unknown {algo} option {key!r}; allowed: {allowed}")
    return ctor, loop


def prepare_config(config: Config) -> Config:
    """The validated config, labelled with the algo if its label was left at ``"momba"``."""
    config = config.validate(warn=True)
    if config.label == "momba":
        config = dataclasses.replace(config, label=config.algo)
    defaults = Config()
    changed = [k for k in _IGNORED if getattr(config, k) != getattr(defaults, k)]
    if changed:
        print(
            f"note: {config.algo} ignores momba's {', '.join(changed)} settings; it uses "
            "morl-baselines' defaults (recorded in config.json under 'baseline')",
            file=sys.stderr,
        )
    return config


def create_folder(
    config: Config, out: str | Path | None, baseline: dict[str, Any]
) -> RunFolder | None:
    """Create the run folder with ``config.json`` (``baseline`` stored beside the config)."""
    if out is None:
        return None

    ref_point, _ = evaluation_settings(config, num_objectives(config.env_id, config.env_kwargs))
    folder = RunFolder(out)
    extra = {"baseline": baseline, REF_POINT_KEY: ref_point.tolist()}
    folder.create(config.to_dict(), __version__, extra=extra)
    return folder


def library_info(cls: type) -> dict[str, Any]:
    """Library, versions and class name of a morl-baselines class, for ``config.json``."""
    import morl_baselines
    import torch

    return {
        "library": "morl-baselines",
        "library_version": morl_baselines.__version__,
        "torch_version": torch.__version__,
        "class": f"{cls.__module__}.{cls.__qualname__}",
    }


def seed_everything(seed: int) -> None:
    """Seed Python's ``random``, NumPy's global generator and torch's CPU generator.

    torch is seeded where it is installed (every baseline of ``momba[baselines]`` requires
    it; a baseline built on NumPy alone runs without it).
    """
    random.seed(seed)
    np.random.seed(seed % 2**32)
    try:
        import torch
    except ImportError:
        return
    torch.manual_seed(seed)


@contextlib.contextmanager
def offline_session(folder: RunFolder | None, seed: int) -> Iterator[None]:
    """Run a baseline offline and seeded; capture its printed output.

    Args:
        folder: the run folder (its ``baseline.log`` receives the output) or ``None``.
        seed: the run's seed.
    """
    saved = {k: os.environ.get(k) for k in ("WANDB_MODE", "WANDB_SILENT")}
    os.environ["WANDB_MODE"] = "disabled"
    os.environ["WANDB_SILENT"] = "true"
    log_path = os.devnull if folder is None else folder.baseline_log_path
    try:
        with open(log_path, "a") as log, contextlib.redirect_stdout(log):
            seed_everything(seed)
            yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def seeded_env(env_id: str, seed: int, env_kwargs: dict[str, Any] | None = None):
    """A single env (``make_env`` with ``env_kwargs``), its reset and action space seeded."""
    env = make_env(env_id, env_kwargs)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    return env


def count_params(*modules: Any) -> int:
    """Trainable parameters of torch modules."""
    return int(sum(p.numel() for m in modules for p in m.parameters() if p.requires_grad))


def population_params(*members: Any) -> dict[str, int]:
    """Parameter counts of a population of equal torch policies (PGMORL, DPMORL).

    Args:
        members: each policy's torch modules (one member is counted, all are alike).

    Returns:
        ``per_policy``, ``policies`` (the population size) and ``total``.
    """
    per_policy = count_params(members[0])
    return {"per_policy": per_policy, "policies": len(members), "total": per_policy * len(members)}


def tick_on_update(agent: Any, recorder: Any, every: int = 100) -> None:
    """Move ``recorder``'s progress bar from inside ``agent.update`` every ``every`` steps.

    morl-baselines' off-policy agents call ``update`` once per environment step (after their
    ``learning_starts``); wrapping it keeps the bar moving between evaluations.
    """
    original = agent.update

    def update(*args: Any, **kwargs: Any) -> Any:
        result = original(*args, **kwargs)
        if agent.global_step % every == 0:
            recorder.tick(agent.global_step)
        return result

    agent.update = update


@dataclasses.dataclass(frozen=True)
class Trained:
    """What a baseline's ``train(run)`` hands back to the template.

    Attributes:
        step: environment steps trained.
        evaluate: evaluates (and records, through ``run.recorder``) the current policy at
            ``step``; the template calls it when the last evaluation is older than ``step``.
        num_params: trainable parameters of the baseline's networks, by part (e.g.
            ``{"actor": ..., "critics": ..., "total": ...}``).
    """

    step: int
    evaluate: Callable[[], Any]
    num_params: dict[str, int]


class BaselineRun:
    """The shared part of one baseline run, handed to the baseline's ``train(run)``.

    Use it as a context manager (the template does): leaving it closes, last opened first,
    everything the run opened (its envs via :meth:`closing`, the recorder, the session).

    Args:
        config: the run's config (validated; a label left at ``"momba"`` becomes the algo's
            name, see :func:`prepare_config`).
        out: a new run folder (checked by the caller), or ``None`` for an in-memory run.
        progress: show the recorder's progress bar.
        options: the user's hyperparameter overrides (see :meth:`settings`).

    Attributes:
        config: the prepared config.
        options: the user's overrides.
        folder: the run folder once :meth:`start` made it (``None`` before, and in memory).
    """

    def __init__(
        self,
        config: Config,
        out: str | Path | None,
        progress: bool,
        options: dict[str, Any],
    ):
        self.config = prepare_config(config)
        self.options = dict(options)
        self.progress = progress
        self.folder: RunFolder | None = None
        self._out = out
        self._recorder: Recorder | None = None
        self._stack = contextlib.ExitStack()

    def __enter__(self) -> BaselineRun:
        return self

    def __exit__(self, *exc: object) -> None:
        self._stack.close()

    def settings(
        self, constructor: dict[str, Any], train: dict[str, Any]
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """The published defaults with the user's options applied (:func:`split_options`)."""
        return split_options(self.config.algo, self.options, constructor, train)

    def start(self, record: dict[str, Any]) -> None:
        """Create the run folder and enter the offline, seeded session (:func:`offline_session`).

        Args:
            record: the library, versions and hyperparameters the run uses (JSON-able),
                stored under ``"baseline"`` in ``config.json``.
        """
        self.folder = create_folder(self.config, self._out, record)
        self._stack.enter_context(offline_session(self.folder, self.config.seed))

    def closing(self, thing: _T) -> _T:
        """Return ``thing`` (an env or anything with ``close()``), closed when the run ends."""
        self._stack.callback(thing.close)  # type: ignore[attr-defined]
        return thing

    def make_recorder(self, reward_dim: int, gamma: float) -> Recorder:
        """Build the run's recorder (closed when the run ends); see :attr:`recorder`.

        Its clock starts now: build it once the baseline's networks are built (or before
        a set-up that counts as training, e.g. DPMORL's utility generation).

        Args:
            reward_dim: number of objectives ``d``.
            gamma: the baseline's discount, for the stored ``discounted_returns``.
        """
        self._recorder = Recorder(self.config, self.folder, reward_dim, gamma, self.progress)
        self._stack.callback(self._recorder.close)
        return self._recorder

    @property
    def recorder(self) -> Recorder:
        """The recorder of :meth:`make_recorder`.

        Raises:
            RuntimeError: before :meth:`make_recorder`.
        """
        if self._recorder is None:
            raise RuntimeError(
                f"{self.config.algo}'s train(run) made no recorder; call run.make_recorder(...)"
            )
        return self._recorder
