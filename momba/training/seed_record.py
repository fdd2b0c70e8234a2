"""One seed of a trainer on the host: its record, seeds, replay batches, recorder and files."""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import jax
import numpy as np
from tqdm.auto import tqdm

from momba.agent import Agent, ReplayBuffer
from momba.config import AgentConfig, Config
from momba.evaluation import FrontEvaluation
from momba.training.checkpoint import (
    POLICY_LEAVES,
    CheckpointMeta,
    FaultHook,
    flatten_state,
    keep_boundary,
    read_checkpoint,
    unflatten_state,
    write_checkpoint,
)
from momba.training.clock import Clock
from momba.training.divergence import saturation_warning
from momba.training.evaluations import EvaluationRecorder, Evaluator
from momba.training.run_folder import TRAIN_COLUMNS, RunFolder, config_difference


@dataclasses.dataclass
class SeedRecord:
    """Host-side state of one seed of a :class:`~momba.training.loop.Trainer`.

    What its checkpoint holds, then the loop's bookkeeping (rebuilt from ``step`` at an
    episode boundary).
    """

    config: Config
    folder: RunFolder | None
    buffer: ReplayBuffer
    rng: np.random.Generator
    step: int = 0
    episodes: int = 0
    rows: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    last_train: dict[str, float] = dataclasses.field(default_factory=dict)
    front: FrontEvaluation | None = None
    saturation_warned: bool = False
    checkpoint_step: int | None = None  # step of the last checkpoint written or restored
    # loop bookkeeping (not checkpointed)
    obs: np.ndarray | None = None
    pref: np.ndarray | None = None
    episode_over: bool = True
    next_checkpoint: int = 0  # the step after which its next checkpoint is due
    metrics: Mapping[str, Any] | None = None  # of the last train step it learned in (device)


def derived_seeds(seed: int) -> tuple[int, int, int]:
    """Independent seeds of (agent key, replay sampling, host generator) from one seed."""
    children = np.random.SeedSequence(seed).generate_state(3)
    return int(children[0]), int(children[1]), int(children[2])


def new_seed(config: Config, out: str | Path | None, agent: Agent) -> tuple[SeedRecord, Any]:
    """Seed ``config.seed``'s fresh record (run folder ``out``, or ``None``) and agent state."""
    agent_seed, buffer_seed, host_seed = derived_seeds(config.seed)
    state = agent.init(agent_seed)
    size = min(config.buffer_size, config.steps)
    buffer = ReplayBuffer(size, agent.obs_dim, agent.action_dim, agent.reward_dim, buffer_seed)
    rng = np.random.Generator(np.random.PCG64(host_seed))
    return SeedRecord(config, RunFolder(out) if out is not None else None, buffer, rng), state


def trained_together(
    configs: Config | list[Config], outs: str | Path | None | list[str | Path | None]
) -> tuple[list[Config], list[str | Path | None]]:
    """The validated configs and one run folder (or ``None``) per seed of a trainer.

    Raises:
        ValueError: one line, for no config, another count of folders, or configs that
            differ in more than ``seed``.
    """
    configs = [configs] if isinstance(configs, Config) else list(configs)
    if not configs:
        raise ValueError("no seeds to train; allowed: at least one config")
    outs = [outs] * len(configs) if not isinstance(outs, list) else outs
    if len(outs) != len(configs):
        raise ValueError(f"{len(outs)} run folders for {len(configs)} seeds; need one each")
    configs = [c.validate() for c in configs]
    same_run_but_seed(configs)
    return configs, outs


def same_run_but_seed(configs: list[Config]) -> None:
    """Seeds trained together must share every other field (they share one agent)."""
    first = {**configs[0].to_dict(), "seed": None}
    for config in configs[1:]:
        other = {**config.to_dict(), "seed": None}
        if other != first:
            diff = sorted(k for k in first if first[k] != other[k])
            raise ValueError(
                f"runs trained together differ in {', '.join(diff)}; allowed: configs that "
                "differ only in seed"
            )
    seeds = [c.seed for c in configs]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds {seeds} repeat; allowed: distinct seeds")


def restored_train_s(meta: CheckpointMeta) -> float:
    """``train_s`` (seconds) of a checkpoint's ``meta`` record: the clock goes on from it.

    A checkpoint written before ``train_s`` existed lacks it; it is then ``wall_s`` less the
    ``eval_s`` of the checkpoint's rows: exact for a single-seed run, an over-estimate by the
    other seeds' evaluations for a seed of a multi-seed run (their joint clock).
    """
    if meta.train_s is not None:
        return meta.train_s
    evaluated = sum(float(r.get("eval_s") or 0.0) for r in meta.rows)
    return max(0.0, meta.wall_s - evaluated)


def save_seed(
    s: SeedRecord,
    state: Any,
    clock: Clock,
    batch_seeds: list[int],
    *,
    segment_rows: int,
    fault: FaultHook | None,
) -> int:
    """Write the checkpoint of seed ``s`` with its agent ``state``; return the bytes written.

    Only the transitions added since the folder's last checkpoint are written, then the state
    file (the commit): :func:`momba.training.checkpoint.write_checkpoint`.
    """
    meta = CheckpointMeta(
        config=s.config.to_dict(),
        step=s.step,
        episodes=s.episodes,
        wall_s=clock.wall_s(),
        train_s=clock.train_s(),
        rows=s.rows,
        last_train=s.last_train,
        saturation_warned=s.saturation_warned,
        host_rng=s.rng.bit_generator.state,
        finished=s.step >= s.config.steps,
        batch_seeds=batch_seeds,  # trained together, in order
    )
    if meta.finished:  # the end falls mid-episode: keep the last boundary to extend from
        keep_boundary(s.folder.path)
    written = write_checkpoint(
        s.folder.path,
        flatten_state(state),
        meta.to_dict(),
        s.buffer,
        segment_rows=segment_rows,
        fault=fault,
    )
    s.checkpoint_step = s.step
    return written


def replay_batches(seeds: list[SeedRecord], learn: np.ndarray, utd: int, batch_size: int) -> Any:
    """``(N, utd, batch_size, ...)`` replay batches of the seeds ``learn`` (zeros for the rest)."""
    batches = [s.buffer.sample(utd, batch_size) if learn[i] else None for i, s in enumerate(seeds)]
    zeros = jax.tree_util.tree_map(np.zeros_like, next(b for b in batches if b is not None))
    batches = [zeros if b is None else b for b in batches]
    return jax.tree_util.tree_map(lambda *xs: np.stack(xs), *batches)


def read_update(s: SeedRecord, i: int, agent: AgentConfig, *, many: bool) -> None:
    """Seed ``s``'s (index ``i``) last update metrics as its ``last_train``, read on the host.

    A categorical critic's saturated target is warned of once per run (``many``: the line
    names the seed).
    """
    s.last_train = {k: float(s.metrics[k][i]) for k in TRAIN_COLUMNS}
    if not s.saturation_warned and agent.critic_loss == "ce":
        if (message := saturation_warning(s.last_train, agent.v_min, agent.v_max)) is not None:
            s.saturation_warned = True
            prefix = f"seed {s.config.seed}: " if many else ""
            tqdm.write(f"{prefix}{message} (step {s.step})", file=sys.stderr)


def recorder(s: SeedRecord, clock: Clock, evaluator: Evaluator) -> EvaluationRecorder:
    """Seed ``s``'s recorder this session: its rows go on from its (restored) step."""
    env_id = s.config.env_id
    return EvaluationRecorder(
        s.folder,
        clock,
        env_id=env_id,
        label=f"{env_id}  seed {s.config.seed}",
        rows=s.rows,
        step=s.step,
        ref_point=evaluator.ref_point,
        names=evaluator.names,
    )


def write_policy(s: SeedRecord, state: Any) -> None:
    """Keep seed ``s``'s policy ``state`` (actor and observation statistics) at its step."""
    dropped = {f.name: None for f in dataclasses.fields(state) if f.name not in POLICY_LEAVES}
    s.folder.write_policy(s.step, flatten_state(dataclasses.replace(state, **dropped)))


def restore_seed(s: SeedRecord, template: Any, batch_seeds: list[int]) -> tuple[Any, float, float]:
    """Load seed ``s``'s checkpoint into ``s`` (either checkpoint format).

    Returns:
        ``(state, wall_s, train_s)``: its agent state (``template``'s structure) and the
        clock's seconds it was saved at.
    """
    path = s.folder.checkpoint_path
    if config_difference(CheckpointMeta.read(path).config, s.config):
        raise ValueError(f"checkpoint {path} belongs to another run (its config differs)")
    arrays, record = read_checkpoint(s.folder.path, s.buffer)
    meta = CheckpointMeta.from_dict(record)
    state = unflatten_state(template, arrays, str(path))
    s.rng.bit_generator.state = meta.host_rng
    s.step, s.episodes = meta.step, meta.episodes
    s.checkpoint_step = s.step
    s.rows, s.last_train = list(meta.rows), dict(meta.last_train)
    s.saturation_warned = meta.saturation_warned
    if meta.batch_seeds is not None and sorted(meta.batch_seeds) != sorted(batch_seeds):
        tqdm.write(
            f"warning: {s.folder.path} trained with seeds {list(meta.batch_seeds)} together and "
            f"now resumes with seeds {batch_seeds}, so its results will not be bit-identical to "
            "an uninterrupted run (a batched update rounds differently)",
            file=sys.stderr,
        )
    # drop the fronts and metrics rows written after the checkpoint, together: `pick`
    # (the latest front) and `play` (the checkpoint's agent) then see the same step
    s.folder.drop_after(s.step, s.rows)
    return state, meta.wall_s, restored_train_s(meta)
