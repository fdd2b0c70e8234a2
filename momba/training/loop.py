"""The training loop: env → replay buffer → jitted update → evaluation → run folder.

:func:`train` runs one seed of one config. Per environment step (SPEC §2):
the preference ω is drawn from Dirichlet(1) at episode start (or every step);
the agent acts (uniformly at random for the first ``learning_starts`` steps);
the raw transition goes to the replay buffer; the reward scaler sees the raw
reward; then ``utd`` updates run inside one jitted ``lax.scan``.

Randomness: the agent's PRNG key (actions, update noise) and one host NumPy
generator (episode reset seeds, preferences, replay sampling) both derive from
``config.seed``, so the same seed and config give the same run on CPU.
Checkpoints are written at episode boundaries (the first one after every
``checkpoint_every`` steps) and at the end: resuming from one replays the
remainder exactly as the uninterrupted run would.
"""

from __future__ import annotations

import contextlib
import dataclasses
import signal
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np
from tqdm.auto import tqdm

from momba.agent import Agent, ReplayBuffer, compiled
from momba.config import Config, from_dict
from momba.envs import make_batched_env, make_env
from momba.evaluation import FrontEvaluation, evaluate_front
from momba.evaluation.preferences import equally_spaced_preferences
from momba.training.checkpoint import (
    flatten_state,
    load_checkpoint,
    save_checkpoint,
    unflatten_state,
)
from momba.training.run_folder import RunFolder

_TRAIN_METRICS = ("critic_loss", "actor_loss", "alpha", "entropy", "q_mean")


@dataclasses.dataclass
class TrainResult:
    """What :func:`train` returns.

    Attributes:
        config: the run's config.
        rows: one dict per evaluation (the rows of ``metrics.csv``).
        front: the last evaluation.
        num_params: trainable parameter counts of the agent.
        run_dir: the run folder, or ``None`` for an in-memory run.
    """

    config: Config
    rows: list[dict[str, Any]]
    front: FrontEvaluation | None
    num_params: dict[str, int]
    run_dir: Path | None


def env_dims(env) -> tuple[int, np.ndarray, np.ndarray, int]:
    """``(obs_dim, action_low, action_high, reward_dim)`` of a Gymnasium MO env."""
    obs_dim = int(np.prod(env.observation_space.shape))
    low = np.asarray(env.action_space.low, np.float64).reshape(-1)
    high = np.asarray(env.action_space.high, np.float64).reshape(-1)
    reward_space = getattr(env.unwrapped, "reward_space", None)
    if reward_space is None:
        raise ValueError(
            f"env {env.spec.id if env.spec else env!r} has no reward_space; allowed: "
            "multi-objective envs (MO-Gymnasium convention)"
        )
    return obs_dim, low, high, int(np.prod(reward_space.shape))


def build_agent(config: Config, env) -> Agent:
    """The :class:`Agent` for ``config`` on ``env``'s dimensions."""
    obs_dim, low, high, d = env_dims(env)
    return Agent(config.agent, obs_dim, tuple(low.tolist()), tuple(high.tolist()), d)


def _seeds(seed: int) -> tuple[int, int, int]:
    """Independent seeds of (agent key, replay sampling, host generator) from one seed."""
    children = np.random.SeedSequence(seed).generate_state(3)
    return int(children[0]), int(children[1]), int(children[2])


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """Turn SIGTERM into KeyboardInterrupt while training (main thread only)."""

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


class Trainer:
    """One training run; :meth:`run` drives it to ``config.steps``.

    Args:
        config: the run's config (validated).
        out: run folder, or ``None`` to keep everything in memory.
        progress: show a tqdm progress bar.
    """

    def __init__(self, config: Config, out: str | Path | None = None, progress: bool = True):
        self.config = config.validate()
        self.folder = RunFolder(out) if out is not None else None
        self.progress = progress
        self.env = make_env(config.env_id)
        self.agent = build_agent(config, self.env)
        self.fns = compiled(self.agent)
        agent_seed, buffer_seed, host_seed = _seeds(config.seed)
        self.state = self.agent.init(agent_seed)
        self.buffer = ReplayBuffer(
            min(config.buffer_size, config.steps),
            self.agent.obs_dim,
            self.agent.action_dim,
            self.agent.reward_dim,
            buffer_seed,
        )
        self.rng = np.random.Generator(np.random.PCG64(host_seed))
        self.eval_prefs = equally_spaced_preferences(self.agent.reward_dim, config.eval_prefs)
        self.eval_env = None
        self.step = 0
        self.episodes = 0
        self.wall_s = 0.0
        self.rows: list[dict[str, Any]] = []
        self.last_train: dict[str, float] = {}
        self.front: FrontEvaluation | None = None

    # ------------------------------------------------------------ checkpoint
    def save(self) -> None:
        """Write the checkpoint (only valid at an episode boundary or at the end)."""
        if self.folder is None:
            return
        buf = self.buffer.state_dict()
        arrays = {**flatten_state(self.state), **buf["arrays"]}
        meta = {
            "config": self.config.to_dict(),
            "step": self.step,
            "episodes": self.episodes,
            "wall_s": self.wall_s,
            "rows": self.rows,
            "last_train": self.last_train,
            "host_rng": self.rng.bit_generator.state,
            "buffer": buf["meta"],
            "finished": self.step >= self.config.steps,
        }
        save_checkpoint(self.folder.checkpoint_path, arrays, meta)

    def restore(self) -> None:
        """Load the folder's checkpoint into this trainer."""
        path = self.folder.checkpoint_path
        arrays, meta = load_checkpoint(path)
        if meta.get("config") != self.config.to_dict():
            raise ValueError(f"checkpoint {path} belongs to another run (its config differs)")
        self.state = unflatten_state(self.state, arrays, str(path))
        self.buffer.load_state_dict(arrays, meta["buffer"])
        self.rng.bit_generator.state = meta["host_rng"]
        self.step, self.episodes = int(meta["step"]), int(meta["episodes"])
        self.wall_s = float(meta["wall_s"])
        self.rows, self.last_train = list(meta["rows"]), dict(meta["last_train"])
        self.folder.write_metrics(self.rows)  # drop rows written after the checkpoint

    # ------------------------------------------------------------ evaluation
    def policy(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """Deterministic batched policy of the current state (for the evaluator)."""
        return np.asarray(self.fns["act"](self.state, obs, prefs))

    def evaluate(self, sps: float, seconds: float) -> dict[str, Any]:
        """Evaluate now, store the raw front, append and write a metrics row."""
        c = self.config
        if self.eval_env is None:
            self.eval_env = make_batched_env(c.env_id, c.eval_prefs * c.eval_episodes)
        t0 = time.perf_counter()
        front = evaluate_front(
            self.eval_env,
            self.policy,
            self.eval_prefs,
            episodes=c.eval_episodes,
            seed=c.seed,
            gamma=c.agent.gamma,
        )
        eval_s = time.perf_counter() - t0
        self.wall_s += eval_s
        row = {
            "step": self.step,
            **front.metrics(),
            "episodes": self.episodes,
            "sps": round(sps, 3),
            "wall_s": round(self.wall_s + seconds, 3),
            "eval_s": round(eval_s, 3),
            **self.last_train,
        }
        self.rows.append(row)
        self.front = front
        if self.folder is not None:
            from momba.plotting import plot_front

            self.folder.write_front(self.step, front.to_arrays())
            self.folder.write_metrics(self.rows)
            plot_front(
                front.returns,
                front.preferences,
                self.folder.path / "front.png",
                title=f"{c.env_id}  step {self.step}  HV {row['hv']:.4g}",
            )
        return row

    # ------------------------------------------------------------------ loop
    def run(self) -> TrainResult:
        """Train until ``config.steps`` (from wherever a restored checkpoint left off)."""
        c, a = self.config, self.config.agent
        explore, observe, train_step = (
            self.fns["explore"],
            self.fns["observe_reward"],
            self.fns["train_step"],
        )
        d = self.agent.reward_dim
        bar = tqdm(
            total=c.steps,
            initial=self.step,
            disable=not self.progress,
            unit="step",
            desc=c.env_id,
            dynamic_ncols=True,
        )
        next_ckpt = (self.step // c.checkpoint_every + 1) * c.checkpoint_every
        interval_start, interval_steps = time.perf_counter(), 0
        metrics = None
        try:
            with _sigterm_as_interrupt():
                if c.eval_at_start and self.step == 0 and not self.rows:
                    self.evaluate(0.0, 0.0)  # the untrained policy: the curve's first point
                    interval_start = time.perf_counter()
                while self.step < c.steps:
                    # ---- episode boundary: the only place a checkpoint is consistent
                    if self.step >= next_ckpt:
                        self.save()
                        next_ckpt += c.checkpoint_every
                    obs, _ = self.env.reset(seed=int(self.rng.integers(2**31)))
                    pref = self.rng.dirichlet(np.ones(d))  # ω ~ Dir(1_d), whole episode
                    self.episodes += 1
                    done = False
                    while not done and self.step < c.steps:
                        if a.preference_sampling == "step":
                            pref = self.rng.dirichlet(np.ones(d))
                        random = self.step < c.learning_starts
                        self.state, action = explore(self.state, obs, pref, random=random)
                        action = np.asarray(action)
                        next_obs, reward, terminated, truncated, _ = self.env.step(action)
                        self.buffer.add(obs, action, reward, next_obs, terminated, pref)
                        done = bool(terminated or truncated)
                        self.state = observe(self.state, np.asarray(reward, np.float32), done)
                        self.step += 1
                        interval_steps += 1
                        if self.step >= c.learning_starts:
                            batch = self.buffer.sample(a.utd, a.batch_size)
                            self.state, metrics = train_step(self.state, batch)
                        obs = next_obs
                        bar.update(1)
                        if self.step % c.eval_every == 0 or self.step == c.steps:
                            jax.block_until_ready(self.state)
                            seconds = time.perf_counter() - interval_start
                            if metrics is not None:
                                self.last_train = {k: float(metrics[k]) for k in _TRAIN_METRICS}
                            row = self.evaluate(interval_steps / max(seconds, 1e-9), seconds)
                            self.wall_s += seconds
                            bar.set_postfix(hv=f"{row['hv']:.4g}", eum=f"{row['eum']:.4g}")
                            interval_start, interval_steps = time.perf_counter(), 0
            self.save()
        finally:
            bar.close()
            if self.eval_env is not None:
                self.eval_env.close()
                self.eval_env = None
        return TrainResult(
            self.config,
            self.rows,
            self.front,
            self.agent.num_params(self.state),
            self.folder.path if self.folder else None,
        )


def train(config: Config, out: str | Path | None = None, *, progress: bool = True) -> TrainResult:
    """Train one Momba agent and evaluate it with SPEC §4's protocol.

    Args:
        config: the run (see :class:`momba.Config`).
        out: a new or empty run folder; ``None`` keeps results in memory only.
        progress: show a progress bar with steps/s and the latest HV.

    Returns:
        A :class:`TrainResult`.
    """
    from momba import __version__

    trainer = Trainer(config, out, progress)
    if trainer.folder is not None:
        trainer.folder.create(config.to_dict(), __version__)
    return trainer.run()


def resume(run_dir: str | Path, *, progress: bool = True) -> TrainResult:
    """Continue the run in ``run_dir`` from its checkpoint to its configured step count."""
    folder = RunFolder(run_dir)
    config = from_dict(folder.read_config())
    trainer = Trainer(config, run_dir, progress)
    if folder.checkpoint_path.exists():
        trainer.restore()
    else:  # interrupted before the first checkpoint: start over in the same folder
        for path in folder.fronts_dir.glob("step_*.npz"):
            path.unlink()
        folder.write_metrics([])
    return trainer.run()


def load_agent(run_dir: str | Path):
    """The config, agent and agent state of a run folder's latest checkpoint."""
    folder = RunFolder(run_dir)
    config = from_dict(folder.read_config())
    env = make_env(config.env_id)
    agent = build_agent(config, env)
    env.close()
    arrays, meta = load_checkpoint(folder.checkpoint_path)
    template = agent.init(0)
    state = unflatten_state(template, arrays, str(folder.checkpoint_path))
    return config, agent, state, int(meta["step"])
