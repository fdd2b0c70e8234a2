"""Hooks of the training loop: what happens around collect → learn, one object per concern.

:meth:`momba.training.loop.Trainer.run` only collects environment steps and learns; everything
else is a :class:`Hook` it calls at fixed points (Stable-Baselines3's callbacks are the
model). The trainer's default hooks, in the order it calls them:

1. :class:`SigtermAsInterrupt`: SIGTERM interrupts the run like Ctrl-C;
2. :class:`Checkpoints`: a checkpoint at the first episode boundary after every
   ``checkpoint_every`` steps of a seed, and at its end;
3. :class:`DivergenceGuard`: a seed whose actions, rewards, observations (at reset too),
   losses or state (every float leaf, checked before each checkpoint) become NaN or infinite
   stops (the others go on), and the run then raises :class:`DivergenceError`;
4. :class:`Diagnostics`: the last update's metrics on the host every
   :data:`DIAGNOSTICS_EVERY` steps and at each evaluation, and a once-per-run warning when
   the critic's target saturates;
5. :class:`Progress`: the tqdm bar;
6. the caller's hooks (e.g. :class:`momba.training.tensorboard_log.TensorBoard`);
7. :class:`Evaluations`: the evaluation schedule (at step 0, every ``eval_every`` steps and at
   the end); the trainer's :meth:`~momba.training.loop.Trainer.evaluate` records each one.

A hook reads and may stop seeds of the trainer it is given: ``trainer.seeds[i]`` (step,
episodes, rows, last_train, buffer, folder, ``diverged``), ``trainer.state`` (the stacked
agent state), ``trainer.config``, ``trainer.agent`` and ``trainer.act`` (the jitted policy the
evaluations call; a hook's :meth:`Hook.on_start` may replace it).
"""

from __future__ import annotations

import dataclasses
import functools
import signal
import sys
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from momba.agent import Agent
from momba.agent.agent import nonfinite_names
from momba.training.run_folder import TRAIN_COLUMNS

if TYPE_CHECKING:
    from momba.training.loop import Trainer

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


@dataclasses.dataclass
class Tick:
    """One lockstep step of the trainer, as its hooks see it (filled in as the step goes).

    Attributes:
        active: ``(N,)`` the seeds that step (a hook that stops a seed takes it out).
        steps: ``(N,)`` every seed's step count when the tick began.
        actions: ``(N, action_dim)`` the actions sent to the envs.
        rewards: ``(N, d)`` the raw rewards.
        next_obs: ``(N, obs_dim)`` the observations after the step.
        done: ``(N,)`` the episodes that ended (terminated or truncated).
        learn: ``(N,)`` the seeds that updated.
        metrics: the update's metrics (``(N,)`` device arrays each), or ``None``.
        evaluate: ``(N,)`` the seeds due an evaluation now.
        read: ``(N,)`` the seeds whose update metrics are read on the host now.
    """

    active: np.ndarray
    steps: np.ndarray
    actions: np.ndarray | None = None
    rewards: np.ndarray | None = None
    next_obs: np.ndarray | None = None
    done: np.ndarray | None = None
    learn: np.ndarray | None = None
    metrics: dict[str, Any] | None = None
    evaluate: np.ndarray | None = None
    read: np.ndarray | None = None


class Hook:
    """Base class of the trainer's hooks: every method does nothing unless overridden."""

    def on_start(self, trainer: Trainer) -> None:
        """Before the first step of :meth:`~momba.training.loop.Trainer.run`."""

    def on_episode_start(self, trainer: Trainer, seeds: list[int]) -> None:
        """At the episode boundary of ``seeds``, before their envs reset."""

    def on_reset(self, trainer: Trainer, seeds: list[int], obs: np.ndarray) -> None:
        """After the envs of ``seeds`` reset: ``obs[i]`` is seed ``i``'s first observation."""

    def on_actions(self, trainer: Trainer, tick: Tick) -> None:
        """After the agent chose ``tick.actions``, before the envs step."""

    def on_transition(self, trainer: Trainer, tick: Tick) -> None:
        """After the envs stepped, before the transitions reach the replay buffers."""

    def on_step(self, trainer: Trainer, tick: Tick) -> None:
        """After the update of one tick (the seeds' step counts already advanced)."""

    def on_evaluation_start(self, trainer: Trainer, i: int) -> None:
        """Before seed ``i`` is evaluated."""

    def on_evaluation(self, trainer: Trainer, i: int, row: dict[str, Any]) -> None:
        """After seed ``i``'s evaluation was recorded as ``row`` (and written)."""

    def on_end(self, trainer: Trainer) -> None:
        """After the last step, when the run was not interrupted.

        The default hooks' ``on_end`` write the final checkpoints, then raise
        :class:`DivergenceError` if a seed diverged (later hooks' ``on_end`` then do not run).
        """

    def close(self, trainer: Trainer) -> None:
        """Always, last (after an interruption or an error too)."""


class SigtermAsInterrupt(Hook):
    """SIGTERM raises ``KeyboardInterrupt`` while training (main thread only).

    So ``kill`` stops a run like Ctrl-C: the run folder keeps its last checkpoint and every
    finished metrics row.
    """

    def __init__(self) -> None:
        self._previous: Any = None

    def on_start(self, trainer: Trainer) -> None:  # noqa: D102
        def handler(signum, frame):
            raise KeyboardInterrupt(f"signal {signum}")

        try:
            self._previous = signal.signal(signal.SIGTERM, handler)
        except ValueError:  # not the main thread
            self._previous = None

    def close(self, trainer: Trainer) -> None:  # noqa: D102
        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)
            self._previous = None


#: Where each field of the agent state gets its values from, for the guard's messages.
STATE_ORIGINS = {
    "actor": "model parameters, from the updates",
    "critic": "model parameters, from the updates",
    "target_critic": "model parameters, from the updates",
    "log_alpha": "model parameters, from the updates",
    "actor_opt": "optimiser moments, from the gradients",
    "critic_opt": "optimiser moments, from the gradients",
    "alpha_opt": "optimiser moments, from the gradients",
    "obs_stats": "observation statistics, from the observations",
    "reward_stats": "reward statistics, from the rewards",
}


def state_leaf_names(state: Any) -> list[str]:
    """Names of the floating-point leaves of an agent state, in :func:`_state_guard`'s order.

    Each is the leaf's path and where its values come from, e.g.
    ``critic_opt[0].nu['params']['w'] (optimiser moments, from the gradients)``.
    """
    names = []
    for path, leaf in jax.tree_util.tree_flatten_with_path(state)[0]:
        if jnp.issubdtype(jnp.result_type(leaf), jnp.floating):
            field = getattr(path[0], "name", str(path[0]))
            origin = STATE_ORIGINS.get(field, "the agent state")
            names.append(f"{jax.tree_util.keystr(path).lstrip('.')} ({origin})")
    return names


@functools.lru_cache(maxsize=16)
def _state_guard(agent: Agent):
    """Jitted ``(N, L)`` finiteness of each of the ``L`` float leaves of a stacked state.

    Every floating-point leaf of what a checkpoint saves: parameters, target critic, α,
    optimiser moments and the observation/reward statistics.
    """

    def one(state):
        leaves = jax.tree_util.tree_leaves(state)
        return jnp.stack(
            [jnp.all(jnp.isfinite(x)) for x in leaves if jnp.issubdtype(x.dtype, jnp.floating)]
        )

    return jax.jit(jax.vmap(one))


class DivergenceGuard(Hook):
    """Stops a seed whose actions, rewards, observations, losses or state are non-finite.

    The host arrays are checked every step (reset observations included); the update's
    ``nonfinite`` code whenever its metrics are read (:class:`Diagnostics`' points); every
    floating-point leaf of the agent state before every checkpoint (:meth:`finite`: target
    critic, optimiser moments and statistics included), so a non-finite state is never
    saved. A stopped seed's divergence is recorded in its checkpoint's meta (``diverged``,
    :func:`momba.training.checkpoint.mark_diverged`). The other seeds go on; at the end the
    run raises :class:`DivergenceError` with one line per diverged seed.
    """

    def stop(self, trainer: Trainer, i: int, step: int, what: str) -> None:
        """Stop seed ``i``: ``what`` became non-finite at ``step``."""
        s = trainer.seeds[i]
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
        if s.folder is not None and s.checkpoint_step is not None:
            from momba.training.checkpoint import mark_diverged

            mark_diverged(s.folder.checkpoint_path, s.diverged)
        if trainer.num_seeds > 1:
            tqdm.write(s.diverged, file=sys.stderr)

    def _host(self, trainer: Trainer, tick: Tick, **arrays: np.ndarray) -> None:
        for what, values in arrays.items():
            finite = np.isfinite(values.reshape(len(values), -1)).all(axis=1)
            for i in np.flatnonzero(tick.active & ~finite):
                if trainer.seeds[i].diverged is None:
                    self.stop(trainer, i, int(tick.steps[i]) + 1, what)

    def on_reset(self, trainer: Trainer, seeds: list[int], obs: np.ndarray) -> None:  # noqa: D102
        for i in seeds:
            if trainer.seeds[i].diverged is None and not np.isfinite(obs[i]).all():
                what = "observation at reset (from the env's reset)"
                self.stop(trainer, i, trainer.seeds[i].step, what)

    def on_actions(self, trainer: Trainer, tick: Tick) -> None:  # noqa: D102
        self._host(trainer, tick, **{"action sent to the env (from the actor)": tick.actions})

    def on_transition(self, trainer: Trainer, tick: Tick) -> None:  # noqa: D102
        self._host(
            trainer,
            tick,
            **{"reward (from the env)": tick.rewards, "observation (from the env)": tick.next_obs},
        )

    def on_step(self, trainer: Trainer, tick: Tick) -> None:  # noqa: D102
        for i in np.flatnonzero(tick.read):
            if code := int(tick.metrics["nonfinite"][i]):
                what = ", ".join(nonfinite_names(code)) + " (from the update)"
                self.stop(trainer, i, trainer.seeds[i].step, what)

    def finite(self, trainer: Trainer, indices: list[int]) -> list[int]:
        """Stop those of ``indices`` whose state holds a NaN or ±inf; return the others.

        One jitted check of every floating-point leaf of the stacked state
        (:func:`_state_guard`), whatever the step (before learning starts too); the message
        names the first non-finite leaf and where its values come from.
        """
        seeds = trainer.seeds
        if not indices:
            return indices
        finite = np.asarray(_state_guard(trainer.agent)(trainer.state))
        names = None
        for i in indices:
            if not finite[i].all():
                names = names or state_leaf_names(trainer.template)
                bad = [names[k] for k in np.flatnonzero(~finite[i])]
                more = f" and {len(bad) - 1} more leaves" if len(bad) > 1 else ""
                self.stop(trainer, i, seeds[i].step, f"{bad[0]}{more}")
        return [i for i in indices if seeds[i].diverged is None]

    def on_end(self, trainer: Trainer) -> None:  # noqa: D102
        if diverged := [s.diverged for s in trainer.seeds if s.diverged is not None]:
            raise DivergenceError("\n".join(diverged))


class Checkpoints(Hook):
    """Checkpoints every seed at its episode boundaries and at its end (:meth:`Trainer.save`).

    A seed's checkpoint is due at the first episode boundary after every multiple of
    ``checkpoint_every`` steps, and a run that starts from step 0 checkpoints its initial
    state first; resuming from any of them replays the remainder exactly. Only a state
    the ``guard`` finds finite is written. A seed that was finished when the run started
    keeps its checkpoint as it is.

    Args:
        guard: the run's divergence guard, or ``None`` to save without checking.
    """

    def __init__(self, guard: DivergenceGuard | None = None):
        self.guard = guard
        self._next: list[int] = []
        self._was_finished: list[bool] = []

    def _finite(self, trainer: Trainer, indices: list[int]) -> list[int]:
        return indices if self.guard is None else self.guard.finite(trainer, indices)

    def _schedule(self, trainer: Trainer, i: int) -> None:
        every = trainer.config.checkpoint_every
        self._next[i] = (trainer.seeds[i].step // every + 1) * every

    def on_start(self, trainer: Trainer) -> None:  # noqa: D102
        self._next = [0] * trainer.num_seeds
        for i in range(trainer.num_seeds):
            self._schedule(trainer, i)
        self._was_finished = [s.step >= trainer.config.steps for s in trainer.seeds]
        # a run starting from step 0 checkpoints its initial state first: so a folder never
        # holds evaluations past step 0 without a checkpoint to resume them from, even when
        # the run is killed before its first scheduled checkpoint (steps < checkpoint_every)
        fresh = [
            i
            for i, s in enumerate(trainer.seeds)
            if s.folder is not None and s.step == 0 and s.checkpoint_step is None
        ]
        for i in self._finite(trainer, fresh):
            trainer.save(i)

    def on_episode_start(self, trainer: Trainer, seeds: list[int]) -> None:  # noqa: D102
        due = [i for i in seeds if trainer.seeds[i].step >= self._next[i]]
        for i in self._finite(trainer, due):  # one check of every due seed
            trainer.save(i)
            self._schedule(trainer, i)

    def on_end(self, trainer: Trainer) -> None:  # noqa: D102
        unfinished = [i for i in range(trainer.num_seeds) if not self._was_finished[i]]
        for i in self._finite(trainer, unfinished):
            if trainer.seeds[i].diverged is None:
                trainer.save(i)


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


class Diagnostics(Hook):
    """Copies the last update's metrics to ``last_train`` at ``tick.read`` and warns once.

    ``last_train`` is what the next metrics row's training columns hold. The saturation
    warning (categorical critics) is printed once per run: the flag is checkpointed.
    """

    def on_step(self, trainer: Trainer, tick: Tick) -> None:  # noqa: D102
        for i in np.flatnonzero(tick.read):
            s = trainer.seeds[i]
            if s.diverged is None:
                s.last_train = {k: float(tick.metrics[k][i]) for k in TRAIN_COLUMNS}
                self.check_saturation(trainer, i)

    @staticmethod
    def check_saturation(trainer: Trainer, i: int) -> None:
        """Warn once per run when seed ``i``'s critic target is clipped."""
        s, a = trainer.seeds[i], trainer.config.agent
        if s.saturation_warned or a.critic_loss != "ce":
            return
        message = saturation_warning(s.last_train, a.v_min, a.v_max)
        if message is not None:
            s.saturation_warned = True
            prefix = "" if trainer.num_seeds == 1 else f"seed {s.config.seed}: "
            tqdm.write(f"{prefix}{message} (step {s.step})", file=sys.stderr)


def restart_rate(bar: tqdm) -> None:
    """Base ``bar``'s rate and ETA only on the steps that follow (its count and elapsed stay).

    tqdm's rate is a moving average over refreshes, and its refresh interval (dynamic
    ``miniters``) adapts to the fastest rate seen. The step-0 evaluation, the random warm-up
    (no updates: many times faster than training) and the first update's compile would
    otherwise set both, so the ETA would promise a fraction of the real time. The progress
    hook calls this once, right after the first update.
    """
    if bar.disable:
        return
    from tqdm.std import EMA

    bar._ema_dn, bar._ema_dt = EMA(bar.smoothing), EMA(bar.smoothing)
    bar._ema_miniters = EMA(bar.smoothing)
    if bar.dynamic_miniters:
        bar.miniters = 0
    bar.last_print_n, bar.last_print_t = bar.n, bar._time()


class Progress(Hook):
    """The tqdm bar over all seeds' steps: HV/EUM and the critic diagnostics as its postfix.

    While a seed is evaluated the bar says ``evaluating`` (and which seed). Its rate and ETA
    count learning steps only (:func:`restart_rate` after the first update).

    Args:
        enabled: show the bar (``False``: a disabled bar, nothing is printed).
    """

    def __init__(self, enabled: bool = True):
        self.enabled = enabled
        self.bar: tqdm | None = None
        self.desc = ""
        self._restarted = False

    def on_start(self, trainer: Trainer) -> None:  # noqa: D102
        c, n = trainer.config, trainer.num_seeds
        self.desc = c.env_id if n == 1 else f"{c.env_id} x{n} seeds"
        self._restarted = False
        self.bar = tqdm(
            total=n * c.steps,
            initial=sum(s.step for s in trainer.seeds),
            disable=not self.enabled,
            unit="step",
            desc=self.desc,
            dynamic_ncols=True,
        )

    def on_step(self, trainer: Trainer, tick: Tick) -> None:  # noqa: D102
        self.bar.update(int(tick.active.sum()))
        if tick.metrics is not None and not self._restarted:
            jax.block_until_ready(trainer.state)  # the first update, compile included
            restart_rate(self.bar)
            self._restarted = True
        for i in np.flatnonzero(tick.read & ~tick.evaluate):  # evaluations: on_evaluation
            if trainer.seeds[i].diverged is None:
                self.bar.set_postfix(self.postfix(trainer, i), refresh=False)

    def on_evaluation_start(self, trainer: Trainer, i: int) -> None:  # noqa: D102
        who = "" if trainer.num_seeds == 1 else f" seed {trainer.seeds[i].config.seed}"
        self.bar.set_description_str(f"{self.desc} evaluating{who}")

    def on_evaluation(self, trainer: Trainer, i: int, row: dict[str, Any]) -> None:  # noqa: D102
        self.bar.set_description_str(self.desc, refresh=False)
        self.bar.set_postfix(self.postfix(trainer, i), refresh=False)

    @staticmethod
    def postfix(trainer: Trainer, i: int) -> dict[str, str]:
        """Progress-bar fields of seed ``i``: latest HV/EUM and the critic diagnostics."""
        s = trainer.seeds[i]
        out = {} if trainer.num_seeds == 1 else {"seed": str(s.config.seed)}
        if s.rows:
            out |= {"hv": f"{s.rows[-1]['hv']:.4g}", "eum": f"{s.rows[-1]['eum']:.4g}"}
        t = s.last_train
        if "target_mass_vmin" in t:
            out["ends"] = f"{t['target_mass_vmin']:.2f}/{t['target_mass_vmax']:.2f}"
            out["soft"] = f"{t['soft_term']:.3g}"
            out["rho"] = f"{t['reward_term']:.3g}"
        return out

    def close(self, trainer: Trainer) -> None:  # noqa: D102
        if self.bar is not None:
            self.bar.close()


class Evaluations(Hook):
    """The evaluation schedule (SPEC §4): step 0, every ``eval_every`` steps and the end.

    The untrained policy is evaluated first (``eval_at_start``) unless the seed already has
    rows; each evaluation is :meth:`momba.training.loop.Trainer.evaluate`.
    """

    def on_start(self, trainer: Trainer) -> None:  # noqa: D102
        if trainer.config.eval_at_start:
            for i, s in enumerate(trainer.seeds):
                if s.step == 0 and not s.rows:
                    trainer.evaluate(i)  # the untrained policy: first point

    def on_step(self, trainer: Trainer, tick: Tick) -> None:  # noqa: D102
        for i in np.flatnonzero(tick.evaluate):
            if trainer.seeds[i].diverged is None:
                trainer.evaluate(i)
