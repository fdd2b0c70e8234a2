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
import functools
import signal
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from momba.agent import Agent, ReplayBuffer, compiled, compiled_seeds, seed_slice, stack_states
from momba.agent.agent import nonfinite_code, nonfinite_names
from momba.config import Config, from_dict
from momba.envs import make_batched_env, make_env, num_objectives, objective_names
from momba.evaluation import FrontEvaluation, evaluate_front
from momba.evaluation.preferences import check_num_preferences, equally_spaced_preferences
from momba.training.checkpoint import (
    flatten_state,
    load_checkpoint,
    read_checkpoint_meta,
    save_checkpoint,
    unflatten_state,
)
from momba.training.run_folder import TRAIN_COLUMNS, RunFolder, check_seed_root

#: The update metrics every metrics.csv row carries (losses, α, entropy, Q, and how the
#: critic's target sits on its support, Agent.critic_target).
_TRAIN_METRICS = TRAIN_COLUMNS
#: Read the last update's metrics on the host every this many steps of a seed (and at every
#: evaluation), for the progress bar and the saturation warning.
DIAGNOSTICS_EVERY = 500
#: Warn when more than this share of the critic's target mass sits on one end atom.
SATURATION_WARNING = 0.5


class DivergenceError(ValueError):
    """A run (or some seeds of it) stopped because a quantity became NaN or infinite.

    A ``ValueError`` like every user-facing error: its cause is the config (e.g. a learning
    rate that explodes) or the environment, and the CLI prints it as one line per seed.

    The message is one line per diverged seed: the step, the quantity, and what the run
    folder still holds (its last finite checkpoint and every finished metrics row).
    """


@functools.lru_cache(maxsize=16)
def _state_guard(agent: Agent):
    """Jitted ``nonfinite`` codes ``(N,)`` of a stacked state's α, critics and actor."""

    def one(state):
        zero = jnp.zeros((), jnp.float32)
        return nonfinite_code(zero, zero, jnp.exp(state.log_alpha), state.critic, state.actor)

    return jax.jit(jax.vmap(one))


def saturation_warning(last_train: dict[str, float], v_min: float, v_max: float) -> str | None:
    """The one-line warning for a critic target clipped at an end of its support, or ``None``.

    ``last_train`` holds the diagnostics of :meth:`momba.agent.Agent.critic_target`. For a
    categorical critic more than half of the projected target mass on the lowest or highest
    atom means the target carries (almost) no information about the action: Q is flat and the
    actor learns from the entropy bonus alone. The likely cause is the soft return
    ``Σ γ^t (ρ − α log π)`` lying outside ``[v_min, v_max]``, which the message spells out.
    """
    low = last_train.get("target_mass_vmin", 0.0)
    high = last_train.get("target_mass_vmax", 0.0)
    if max(low, high) <= SATURATION_WARNING:
        return None
    end, mass = ("v_max", high) if high >= low else ("v_min", low)
    soft, reward = last_train.get("soft_term", 0.0), last_train.get("reward_term", 0.0)
    return (
        f"warning: {mass:.0%} of the critic's target mass sits on the {end} atom of "
        f"[{v_min:g}, {v_max:g}]: per step the entropy bonus -alpha*log(pi) is {soft:.3g} "
        f"against a scaled reward of {reward:.3g}, so the soft return leaves the support; "
        "expect a flat critic until alpha shrinks (see docs/agent.md, preset momba-fast)"
    )


def restart_rate(bar: tqdm) -> None:
    """Base ``bar``'s rate and ETA only on the steps that follow (its count and elapsed stay).

    tqdm's rate is a moving average over refreshes, and its refresh interval (dynamic
    ``miniters``) adapts to the fastest rate seen. The step-0 evaluation, the random warm-up
    (no updates: many times faster than training) and the first update's compile would
    otherwise set both, so the ETA would promise a fraction of the real time. The trainer
    calls this once, right after its first update.
    """
    if bar.disable:
        return
    from tqdm.std import EMA

    bar._ema_dn, bar._ema_dt = EMA(bar.smoothing), EMA(bar.smoothing)
    bar._ema_miniters = EMA(bar.smoothing)
    if bar.dynamic_miniters:
        bar.miniters = 0
    bar.last_print_n, bar.last_print_t = bar.n, bar._time()


@dataclasses.dataclass
class TrainResult:
    """What :func:`train` returns.

    Attributes:
        config: the run's config.
        rows: one dict per evaluation (the rows of ``metrics.csv``).
        front: the last evaluation.
        num_params: trainable parameter counts of the agent.
        run_dir: the run folder, or ``None`` for an in-memory run.
        finished: the run was already finished: resuming it trained nothing and changed
            nothing.
    """

    config: Config
    rows: list[dict[str, Any]]
    front: FrontEvaluation | None
    num_params: dict[str, int]
    run_dir: Path | None
    finished: bool = False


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


@dataclasses.dataclass
class _Seed:
    """Host-side state of one seed of a :class:`Trainer`: what its checkpoint holds."""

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
    diverged: str | None = None  # the one-line divergence report, once the seed stopped
    # loop bookkeeping (not checkpointed: rebuilt from `step` at an episode boundary)
    obs: np.ndarray | None = None
    pref: np.ndarray | None = None
    episode_over: bool = True
    next_checkpoint: int = 0
    interval_step: int = 0
    interval_train_s: float = 0.0


def _same_run_but_seed(configs: list[Config]) -> None:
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


class Trainer:
    """``N`` seeds of one config trained in lockstep; :meth:`run` drives them to ``steps``.

    The agent states of all seeds are stacked on a leading seed axis and updated
    by one ``vmap``-ed, jitted call (:func:`momba.agent.compiled_seeds`); the ``N``
    training environments step as one :class:`momba.envs.BatchedEnv`. Everything
    else is per seed and exactly what a single-seed run keeps: its replay buffer,
    host generator, episode and step counters, metrics rows, run folder and
    checkpoints (written at *its* episode boundaries). So every seed's folder is a
    single-seed run folder, and ``N = 1`` is the plain single-seed run.

    Seeds restored from checkpoints at different steps catch up first: each loop
    tick advances only the seeds at the lowest step, the others keep their state.

    Args:
        configs: one config per seed, equal except for ``seed`` (validated).
        outs: one run folder per seed, or ``None`` to keep everything in memory.
        progress: show a tqdm progress bar.
    """

    def __init__(
        self,
        configs: Config | list[Config],
        outs: str | Path | None | list[str | Path | None] = None,
        progress: bool = True,
    ):
        configs = [configs] if isinstance(configs, Config) else list(configs)
        if not configs:
            raise ValueError("no seeds to train; allowed: at least one config")
        outs = [outs] * len(configs) if not isinstance(outs, list) else outs
        if len(outs) != len(configs):
            raise ValueError(f"{len(outs)} run folders for {len(configs)} seeds; need one each")
        self.configs = [c.validate() for c in configs]
        _same_run_but_seed(self.configs)
        self.config = c = self.configs[0]
        self.progress = progress
        # cheap checks first: nothing below may build an env or compile before they pass
        check_num_preferences(c.eval_prefs, num_objectives(c.env_id), "eval_prefs", c.env_id)
        self.env = make_batched_env(c.env_id, len(configs))
        probe = make_env(c.env_id)
        self.agent = build_agent(c, probe)
        probe.close()
        self.fns = compiled_seeds(self.agent)
        self.act = compiled(self.agent)["act"]
        states, self.seeds = [], []
        for config, out in zip(self.configs, outs, strict=True):
            agent_seed, buffer_seed, host_seed = _seeds(config.seed)
            states.append(self.agent.init(agent_seed))
            buffer = ReplayBuffer(
                min(c.buffer_size, c.steps),
                self.agent.obs_dim,
                self.agent.action_dim,
                self.agent.reward_dim,
                buffer_seed,
            )
            rng = np.random.Generator(np.random.PCG64(host_seed))
            folder = RunFolder(out) if out is not None else None
            self.seeds.append(_Seed(config, folder, buffer, rng))
        self.template = states[0]
        self.state = stack_states(states)
        self.eval_prefs = equally_spaced_preferences(self.agent.reward_dim, c.eval_prefs)
        self.objective_names = objective_names(c.env_id, self.agent.reward_dim)
        self.eval_env = None
        self.wall_s = 0.0  # wall-clock seconds of all sessions of this (joint) run

    @property
    def num_seeds(self) -> int:
        """Seeds trained together, ``N``."""
        return len(self.seeds)

    # ------------------------------------------------------------ checkpoint
    def save(self, i: int) -> None:
        """Write seed ``i``'s checkpoint (valid at its episode boundary or at its end)."""
        s = self.seeds[i]
        if s.folder is None:
            return
        buf = s.buffer.state_dict()
        arrays = {**flatten_state(seed_slice(self.state, i)), **buf["arrays"]}
        meta = {
            "config": s.config.to_dict(),
            "step": s.step,
            "episodes": s.episodes,
            "wall_s": self._wall(),
            "rows": s.rows,
            "last_train": s.last_train,
            "saturation_warned": s.saturation_warned,
            "host_rng": s.rng.bit_generator.state,
            "buffer": buf["meta"],
            "finished": s.step >= s.config.steps,
        }
        save_checkpoint(s.folder.checkpoint_path, arrays, meta)
        s.checkpoint_step = s.step

    def restore(self, i: int) -> None:
        """Load seed ``i``'s checkpoint from its run folder."""
        s = self.seeds[i]
        path = s.folder.checkpoint_path
        arrays, meta = load_checkpoint(path)
        if meta.get("config") != s.config.to_dict():
            raise ValueError(f"checkpoint {path} belongs to another run (its config differs)")
        restored = unflatten_state(self.template, arrays, str(path))
        self.state = jax.tree_util.tree_map(
            lambda all_, one: all_.at[i].set(one), self.state, restored
        )
        s.buffer.load_state_dict(arrays, meta["buffer"])
        s.rng.bit_generator.state = meta["host_rng"]
        s.step, s.episodes = int(meta["step"]), int(meta["episodes"])
        s.checkpoint_step = s.step
        s.rows, s.last_train = list(meta["rows"]), dict(meta["last_train"])
        s.saturation_warned = bool(meta.get("saturation_warned", False))
        self.wall_s = max(self.wall_s, float(meta["wall_s"]))  # the joint clock
        s.folder.write_metrics(s.rows)  # drop rows written after the checkpoint

    def _wall(self) -> float:
        return self.wall_s + (time.perf_counter() - self._session_start)

    # ------------------------------------------------------------ evaluation
    def evaluate(self, i: int) -> dict[str, Any]:
        """Evaluate seed ``i`` now, store its raw front, append and write its metrics row."""
        s, c = self.seeds[i], self.config
        if self.eval_env is None:
            self.eval_env = make_batched_env(c.env_id, c.eval_prefs * c.eval_episodes)
        state = seed_slice(self.state, i)
        t0 = time.perf_counter()
        front = evaluate_front(
            self.eval_env,
            lambda obs, prefs: np.asarray(self.act(state, obs, prefs)),
            self.eval_prefs,
            episodes=c.eval_episodes,
            seed=s.config.seed,
            gamma=c.agent.gamma,
        )
        eval_s = time.perf_counter() - t0
        self._eval_s += eval_s
        train_s = self._train_s()
        seconds = train_s - s.interval_train_s
        row = {
            "step": s.step,
            **front.metrics(),
            "episodes": s.episodes,
            "sps": round((s.step - s.interval_step) / seconds, 3) if seconds > 0 else 0.0,
            "wall_s": round(self._wall(), 3),
            "eval_s": round(eval_s, 3),
            **s.last_train,
        }
        s.interval_step, s.interval_train_s = s.step, train_s
        s.rows.append(row)
        s.front = front
        if s.folder is not None:
            from momba.plotting import front_title, plot_front

            s.folder.write_front(s.step, front.to_arrays())
            s.folder.write_metrics(s.rows)
            head = f"{c.env_id}  seed {s.config.seed}  step {s.step}"
            plot_front(
                front.returns,
                front.preferences,
                s.folder.path / "front.png",
                title=front_title(head, row["hv"], front.returns, c.env_id),
                names=self.objective_names,
            )
        return row

    def _alive(self) -> np.ndarray:
        """``(N,)`` whether each seed is still running (has not diverged)."""
        return np.array([s.diverged is None for s in self.seeds])

    def _diverge(self, i: int, step: int, what: str) -> None:
        """Stop seed ``i`` (the others go on): report ``what`` became non-finite at ``step``."""
        s = self.seeds[i]
        kept = (
            "no checkpoint yet"
            if s.checkpoint_step is None
            else f"its last finite checkpoint (step {s.checkpoint_step})"
        )
        where = "" if s.folder is None else f"; {s.folder.path} keeps {kept} and every finished row"
        s.diverged = (
            f"seed {s.config.seed} diverged at step {step}: non-finite {what}{where}; fix the "
            "cause (e.g. a smaller learning rate, or the env), then start afresh or --resume"
        )
        if self.num_seeds > 1:
            tqdm.write(s.diverged, file=sys.stderr)

    def _guard_host(self, active: np.ndarray, steps: np.ndarray, **arrays: np.ndarray) -> None:
        """Stop the active seeds whose host ``arrays`` (``(N, ...)`` each) hold NaN or ±inf."""
        for what, values in arrays.items():
            finite = np.isfinite(values.reshape(len(values), -1)).all(axis=1)
            for i in np.flatnonzero(active & ~finite):
                if self.seeds[i].diverged is None:
                    self._diverge(i, int(steps[i]) + 1, what.replace("_", " "))

    def _guard_state(self, indices: list[int]) -> list[int]:
        """Stop those of ``indices`` whose α or parameters are non-finite; return the others."""
        if not indices or not any(s.step >= self.config.learning_starts for s in self.seeds):
            return indices
        codes = np.asarray(_state_guard(self.agent)(self.state))
        for i in indices:
            if codes[i]:
                self._diverge(i, self.seeds[i].step, ", ".join(nonfinite_names(codes[i])))
        return [i for i in indices if self.seeds[i].diverged is None]

    def _check_saturation(self, i: int) -> None:
        """Warn once per run (checkpointed) when seed ``i``'s critic target is clipped."""
        s, a = self.seeds[i], self.config.agent
        if s.saturation_warned or a.critic_loss != "ce":
            return
        message = saturation_warning(s.last_train, a.v_min, a.v_max)
        if message is not None:
            s.saturation_warned = True
            prefix = "" if self.num_seeds == 1 else f"seed {s.config.seed}: "
            tqdm.write(f"{prefix}{message} (step {s.step})", file=sys.stderr)

    def _postfix(self, i: int) -> dict[str, str]:
        """Progress-bar fields of seed ``i``: latest HV/EUM and the critic diagnostics."""
        s = self.seeds[i]
        out = {} if self.num_seeds == 1 else {"seed": str(s.config.seed)}
        if s.rows:
            out |= {"hv": f"{s.rows[-1]['hv']:.4g}", "eum": f"{s.rows[-1]['eum']:.4g}"}
        t = s.last_train
        if "target_mass_vmin" in t:
            out["ends"] = f"{t['target_mass_vmin']:.2f}/{t['target_mass_vmax']:.2f}"
            out["soft"] = f"{t['soft_term']:.3g}"
            out["rho"] = f"{t['reward_term']:.3g}"
        return out

    def _evaluate_shown(self, bar: tqdm, desc: str, i: int) -> dict[str, Any]:
        """:meth:`evaluate` seed ``i`` with the bar saying ``evaluating`` meanwhile."""
        who = "" if self.num_seeds == 1 else f" seed {self.seeds[i].config.seed}"
        bar.set_description_str(f"{desc} evaluating{who}")
        try:
            return self.evaluate(i)
        finally:
            bar.set_description_str(desc, refresh=False)

    def _train_s(self) -> float:
        """Seconds of this session spent outside evaluations."""
        return time.perf_counter() - self._session_start - self._eval_s

    # ------------------------------------------------------------------ loop
    def _start_episodes(self, indices: list[int]) -> None:
        """Episode boundary of the seeds ``indices``: checkpoint if due, then reset."""
        c, d = self.config, self.agent.reward_dim
        due = [i for i in indices if self.seeds[i].step >= self.seeds[i].next_checkpoint]
        due = self._guard_state(due)  # one check of every due seed; only a finite state is saved
        reset_seeds = []
        for i in indices:
            s = self.seeds[i]
            if i in due:
                self.save(i)
                s.next_checkpoint = (s.step // c.checkpoint_every + 1) * c.checkpoint_every
            reset_seeds.append(int(s.rng.integers(2**31)))
        obs = self.env.reset(reset_seeds, indices)
        for i in indices:
            s = self.seeds[i]
            s.obs = obs[i]
            s.pref = s.rng.dirichlet(np.ones(d))  # ω ~ Dir(1_d), whole episode
            s.episodes += 1
            s.episode_over = False

    def run(self) -> list[TrainResult]:
        """Train every seed to ``config.steps`` (from wherever its checkpoint left off)."""
        c, a = self.config, self.config.agent
        n, d = self.num_seeds, self.agent.reward_dim
        explore, observe, train_step = (
            self.fns["explore"],
            self.fns["observe_reward"],
            self.fns["train_step"],
        )
        self._session_start, self._eval_s = time.perf_counter(), 0.0
        for s in self.seeds:
            s.interval_step, s.interval_train_s = s.step, 0.0
            # checkpoints: at the first episode end after each multiple of checkpoint_every
            s.next_checkpoint = (s.step // c.checkpoint_every + 1) * c.checkpoint_every
            s.episode_over = True
        was_finished = [s.step >= c.steps for s in self.seeds]  # their checkpoints stay as is
        desc = c.env_id if n == 1 else f"{c.env_id} x{n} seeds"
        bar = tqdm(
            total=n * c.steps,
            initial=sum(s.step for s in self.seeds),
            disable=not self.progress,
            unit="step",
            desc=desc,
            dynamic_ncols=True,
        )
        steps = np.array([s.step for s in self.seeds])
        obs = np.zeros((n, self.agent.obs_dim))
        prefs = np.zeros((n, d))
        try:
            with _sigterm_as_interrupt():
                for i, s in enumerate(self.seeds):
                    if c.eval_at_start and s.step == 0 and not s.rows:
                        self._evaluate_shown(bar, desc, i)  # the untrained policy: first point
                rate_restarted = False  # the ETA counts learning steps only (restart_rate)
                while (todo := (steps < c.steps) & self._alive()).any():
                    # lockstep: only the seeds at the lowest unfinished step move this tick
                    active = todo & (steps == steps[todo].min())
                    starting = [i for i in np.flatnonzero(active) if self.seeds[i].episode_over]
                    if starting:
                        self._start_episodes(starting)
                        active &= self._alive()  # a diverged state is neither saved nor run
                    for i in np.flatnonzero(active):
                        s = self.seeds[i]
                        if a.preference_sampling == "step":
                            s.pref = s.rng.dirichlet(np.ones(d))
                        obs[i], prefs[i] = s.obs, s.pref
                    random = steps < c.learning_starts
                    self.state, actions = explore(self.state, obs, prefs, random, active)
                    actions = np.asarray(actions)
                    self._guard_host(active, steps, action_sent_to_the_env=actions)
                    active &= self._alive()
                    next_obs, rewards, terminated, truncated = self.env.step(actions, active)
                    self._guard_host(active, steps, reward=rewards, observation=next_obs)
                    active &= self._alive()
                    done = terminated | truncated
                    for i in np.flatnonzero(active):
                        s = self.seeds[i]
                        s.buffer.add(
                            obs[i], actions[i], rewards[i], next_obs[i], terminated[i], prefs[i]
                        )
                    self.state = observe(self.state, rewards, done, active)
                    steps[active] += 1
                    learn = active & (steps >= c.learning_starts)
                    metrics = None
                    if learn.any():
                        batches = [
                            s.buffer.sample(a.utd, a.batch_size) if learn[i] else None
                            for i, s in enumerate(self.seeds)
                        ]
                        like = next(b for b in batches if b is not None)
                        batches = [
                            jax.tree_util.tree_map(np.zeros_like, like) if b is None else b
                            for b in batches
                        ]
                        stacked = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *batches)
                        self.state, metrics = train_step(
                            self.state, stacked, None if learn.all() else learn
                        )
                    bar.update(int(active.sum()))
                    if metrics is not None and not rate_restarted:
                        jax.block_until_ready(self.state)  # the first update, compile included
                        restart_rate(bar)
                        rate_restarted = True
                    for i in np.flatnonzero(active):
                        s = self.seeds[i]
                        s.step = int(steps[i])
                        s.obs = next_obs[i]
                        s.episode_over = bool(done[i])
                        evaluate = s.step % c.eval_every == 0 or s.step == c.steps
                        if learn[i] and (evaluate or s.step % DIAGNOSTICS_EVERY == 0):
                            if code := int(metrics["nonfinite"][i]):  # the divergence guard
                                self._diverge(i, s.step, ", ".join(nonfinite_names(code)))
                                continue
                            s.last_train = {k: float(metrics[k][i]) for k in _TRAIN_METRICS}
                            self._check_saturation(i)
                        if evaluate:
                            jax.block_until_ready(self.state)
                            self._evaluate_shown(bar, desc, i)
                        if evaluate or (learn[i] and s.step % DIAGNOSTICS_EVERY == 0):
                            bar.set_postfix(self._postfix(i), refresh=False)
            for i in self._guard_state([i for i in range(n) if not was_finished[i]]):
                if self.seeds[i].diverged is None:
                    self.save(i)
            if diverged := [s.diverged for s in self.seeds if s.diverged is not None]:
                raise DivergenceError("\n".join(diverged))
        finally:
            bar.close()
            self.wall_s = self._wall()
            if self.eval_env is not None:
                self.eval_env.close()
                self.eval_env = None
        num_params = self.agent.num_params(self.template)
        return [
            TrainResult(s.config, s.rows, s.front, num_params, s.folder.path if s.folder else None)
            for s in self.seeds
        ]


def train(config: Config, out: str | Path | None = None, *, progress: bool = True) -> TrainResult:
    """Train one Momba agent and evaluate it with SPEC §4's protocol.

    Args:
        config: the run (see :class:`momba.Config`).
        out: a new or empty run folder; ``None`` keeps results in memory only.
        progress: show a progress bar with steps/s and the latest HV.

    Returns:
        A :class:`TrainResult`.
    """
    return train_seeds(config, [config.seed], None if out is None else [out], progress=progress)[0]


def seed_folders(root: str | Path, seeds: list[int]) -> list[Path]:
    """The run folders of a multi-seed run: ``root/seed_<k>`` for each seed ``k``.

    Raises:
        RunFolderError: one line, when ``root`` is a file, holds a single-seed run or holds
            anything but ``seed_<k>`` folders (see :func:`check_seed_root`); nothing is written.
    """
    check_seed_root(root)
    return [Path(root) / f"seed_{seed}" for seed in seeds]


def train_seeds(
    config: Config,
    seeds: list[int],
    outs: list[str | Path] | None = None,
    *,
    progress: bool = True,
) -> list[TrainResult]:
    """Train ``len(seeds)`` independent seeds of ``config`` together in one process.

    The seeds share one ``vmap``-ed update and one batched environment (see
    :class:`Trainer`); each gets its own run folder, identical in format to a
    single-seed run (``momba train --resume`` continues any of them alone).

    Args:
        config: the run; its ``seed`` field is replaced by each of ``seeds``.
        seeds: distinct seeds.
        outs: one new or empty run folder per seed (e.g. :func:`seed_folders`), or
            ``None`` to keep results in memory.
        progress: show a progress bar.

    Returns:
        One :class:`TrainResult` per seed, in the order of ``seeds``.
    """
    from momba import __version__

    configs = [dataclasses.replace(config, seed=int(seed)) for seed in seeds]
    outs = [None] * len(configs) if outs is None else list(outs)
    # every target is checked before anything is written or built (a failed start leaves
    # nothing behind, and a bad folder is reported in a second, not after the compile)
    for c, out in zip(configs, outs, strict=False):
        if out is not None:
            RunFolder(out).check_new(c.validate().to_dict())
    trainer = Trainer(configs, outs, progress)
    for s in trainer.seeds:
        if s.folder is not None:
            s.folder.create(s.config.to_dict(), __version__)
    return trainer.run()


def resume(run_dir: str | Path, *, progress: bool = True) -> TrainResult:
    """Continue the run in ``run_dir`` from its checkpoint to its configured step count."""
    return resume_seeds([run_dir], progress=progress)[0]


def resume_seeds(run_dirs: list[str | Path], *, progress: bool = True) -> list[TrainResult]:
    """Continue several run folders of one config (different seeds) together.

    Each folder restarts from its own checkpoint (from scratch when it was
    interrupted before its first one); seeds that are behind catch up first. A
    finished run is left exactly as it is (its result is read back from the folder).
    Every folder and checkpoint is checked (config and checkpoint metadata only) before
    any environment is built or anything compiles.
    """
    folders = [RunFolder(d) for d in run_dirs]
    configs = [from_dict(f.read_config()) for f in folders]
    for folder, config in zip(folders, configs, strict=True):
        if config.algo != "momba":  # baselines keep no checkpoint: never overwrite them
            from momba.baselines import resume_baseline

            resume_baseline(folder.path)
    metas = [
        read_checkpoint_meta(f.checkpoint_path) if f.checkpoint_path.exists() else None
        for f in folders
    ]
    for folder, config, meta in zip(folders, configs, metas, strict=True):
        if meta is not None and meta.get("config") != config.to_dict():
            raise ValueError(
                f"checkpoint {folder.checkpoint_path} belongs to another run (its config differs "
                f"from {folder.config_path})"
            )
    steps = [None if m is None else int(m["step"]) for m in metas]
    if all(k is not None and k >= c.steps for c, k in zip(configs, steps, strict=True)):
        # finished: nothing to train, nothing to rewrite (a partly finished multi-seed run
        # goes through the Trainer, whose finished seeds neither step nor save)
        return [finished_result(*args) for args in zip(folders, configs, metas, strict=True)]
    trainer = Trainer(configs, [f.path for f in folders], progress)
    for i, folder in enumerate(folders):
        if folder.checkpoint_path.exists():
            trainer.restore(i)
        else:  # interrupted before the first checkpoint: start over in the same folder
            for path in folder.fronts_dir.glob("step_*.npz"):
                path.unlink()
            folder.write_metrics([])
    return trainer.run()


def finished_result(folder: RunFolder, config: Config, meta: dict[str, Any]) -> TrainResult:
    """The :class:`TrainResult` of a finished run, read from its folder (nothing is trained).

    ``num_params`` is counted from the agent's shapes (``jax.eval_shape``: no compile).
    """
    from momba.cli import env_dimensions, parameter_counts

    counts = parameter_counts(config.agent, env_dimensions(config.env_id))
    counts.pop("critic", None)
    front = None
    with contextlib.suppress(ValueError, OSError):
        a = folder.read_front()
        front = FrontEvaluation(
            preferences=a["preferences"],
            returns=a["returns"],
            episode_returns=a["episode_returns"],
            episode_lengths=a["episode_lengths"],
            discounted_returns=a.get("discounted_returns"),
            gamma=float(a["gamma"]) if "gamma" in a else None,
            seed=int(a["seed"]) if "seed" in a else 0,
        )
    return TrainResult(config, list(meta["rows"]), front, counts, folder.path, finished=True)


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
