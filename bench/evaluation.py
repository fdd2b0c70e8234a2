"""Wall time of the batched front evaluation against a one-at-a-time loop and the physics floor.

For each env (default ``momba/Hopper-v4`` and ``momba/HalfCheetah-v4``) a fixed random-weight
Momba actor (``AgentConfig()``: width 128, 2 SimbaV2 blocks of expansion 4, seed 0) is evaluated
for 100 preferences x 5 episodes (SPEC §4) in three ways, in one process:

* batched:  ``momba.evaluation.evaluate_front`` on a prebuilt ``make_batched_env(id, 500)``
  (all 500 episodes at once; the jitted policy is called on the whole batch each step).
* loop:     morl-baselines' protocol: one ``make_env(id)``, one episode after another, the same
  jitted policy called on a batch of 1 each step.  Episode ``j`` of preference ``i`` is reset
  with seed ``seed + i*k + j`` exactly as in the batched run, so the returns must agree (checked).
  ``--episodes-loop N`` runs an evenly spread subset and extrapolates linearly per env step.
* floor:    the same physics with no policy and no Python: the batched run's own initial states
  and (clipped) actions replayed open loop with ``mujoco.rollout`` on one ``MjData`` per usable
  CPU, grouped by episode length, ``frame_skip`` MuJoCo steps per env step.  The replay is
  checked to reproduce the batched run's final ``qpos`` bit for bit.  A second floor, ``random
  floor``, steps 500 rollouts of ``round(mean episode length x frame_skip)`` MuJoCo steps with
  uniformly random controls from the reset state (the same number of physics steps, but other
  states, so other contact work).

Times are the best of ``--repeats`` runs after a warm-up (JIT compile of both batch shapes, the
thread pools), with batched, floor and random floor interleaved in each repeat so that they see
the same machine load; the loop is timed once.  A breakdown of one extra batched run (policy calls,
threaded physics + field copies, the rest) shows where the batched time goes.

    python bench/evaluation.py                      # full protocol, loop of all 500 episodes
    python bench/evaluation.py --episodes-loop 100  # loop extrapolated from 100 episodes
    python bench/evaluation.py --quick              # smoke run (10 prefs x 2 episodes)
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import jax
import mujoco
import numpy as np
from mujoco import rollout

from momba.agent import Agent, compiled
from momba.config import AgentConfig
from momba.envs import ENV_ID_TO_TASK, MujocoBatchedEnv, get_task, make_batched_env, make_env
from momba.evaluation import FrontEvaluation, equally_spaced_preferences, evaluate_front
from momba.provenance import describe_machine

ENVS = ("momba/Hopper-v4", "momba/HalfCheetah-v4")
STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass
class Row:
    env_id: str
    env_steps: int = 0
    batched: list[float] = field(default_factory=list)
    loop_s: float = 0.0
    loop_measured_s: float = 0.0
    loop_episodes: int = 0
    episodes: int = 0
    loop_steps: int = 0
    floor: list[float] = field(default_factory=list)
    random_floor: list[float] = field(default_factory=list)
    breakdown: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def now() -> float:
    return time.perf_counter()


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f}, {five:.2f}, {fifteen:.2f}"


def random_actor(env_id: str, seed: int) -> tuple[Agent, object]:
    """Momba's default-size agent for ``env_id`` with random weights (``agent.init(seed)``)."""
    task = get_task(ENV_ID_TO_TASK[env_id])
    low, high = task.action_bounds(task.build_model())
    agent = Agent(
        AgentConfig(),
        task.obs_dim,
        tuple(float(x) for x in low),
        tuple(float(x) for x in high),
        task.reward_dim,
    )
    return agent, agent.init(seed)


# ----------------------------------------------------------------------------------------------
# The three measurements.
# ----------------------------------------------------------------------------------------------


def run_loop(
    env_id: str,
    act: Callable[[np.ndarray, np.ndarray], np.ndarray],
    prefs: np.ndarray,
    episodes: int,
    seed: int,
    indices: np.ndarray,
) -> tuple[float, np.ndarray, np.ndarray]:
    """morl-baselines' sequential evaluation of the episodes ``indices`` (``i * k + j``).

    Returns:
        ``(seconds, returns (len(indices), d), lengths (len(indices),))``.

    """
    env = make_env(env_id)
    d = prefs.shape[1]
    returns = np.zeros((len(indices), d))
    lengths = np.zeros(len(indices), dtype=np.int64)
    try:
        start = now()
        for row, index in enumerate(indices):
            pref = prefs[index // episodes][None, :].astype(np.float32)
            obs, _ = env.reset(seed=seed + int(index))
            total = np.zeros(d)
            steps = 0
            done = False
            while not done:
                action = act(obs[None, :], pref)[0]
                obs, reward, terminated, truncated, _ = env.step(action)
                total += reward
                steps += 1
                done = terminated or truncated
            returns[row] = total
            lengths[row] = steps
        seconds = now() - start
    finally:
        env.close()
    return seconds, returns, lengths


@dataclass
class Replay:
    """Initial states, per-episode clipped actions and final qpos of one batched run."""

    initial: np.ndarray  # (E, nstate)
    warmstart: np.ndarray  # (E, nv)
    actions: np.ndarray  # (T, E, nu): action applied at step t (rows past an episode's end unused)
    lengths: np.ndarray  # (E,)
    final_qpos: np.ndarray  # (E, nq)


def states(model: mujoco.MjModel, datas: list[mujoco.MjData]) -> np.ndarray:
    size = mujoco.mj_stateSize(model, STATE_SPEC)
    out = np.empty((len(datas), size))
    for row, data in zip(out, datas, strict=True):
        mujoco.mj_getState(model, data, row, STATE_SPEC)
    return out


def record_and_profile(
    batch: MujocoBatchedEnv,
    act: Callable[[np.ndarray, np.ndarray], np.ndarray],
    prefs: np.ndarray,
    episodes: int,
    seed: int,
) -> tuple[Replay, dict[str, float], FrontEvaluation]:
    """One extra batched run that records what the physics saw and times its parts."""
    size = batch.num_envs
    batch.reset([seed + i for i in range(size)])
    initial = states(batch.model, batch.datas)
    warmstart = np.stack([np.array(d.qacc_warmstart) for d in batch.datas])

    recorded: list[np.ndarray] = []
    clock = {"policy": 0.0, "physics": 0.0}

    def recording_act(obs: np.ndarray, pref: np.ndarray) -> np.ndarray:
        start = now()
        actions = act(obs, pref)
        clock["policy"] += now() - start
        recorded.append(np.clip(actions.astype(np.float64), batch.action_low, batch.action_high))
        return actions

    run_active = batch._run_active

    def timed_run_active(active: np.ndarray) -> None:
        start = now()
        run_active(active)
        clock["physics"] += now() - start

    batch._run_active = timed_run_active  # instance attribute shadows the method
    try:
        start = now()
        result = evaluate_front(
            batch, act=recording_act, preferences=prefs, episodes=episodes, seed=seed
        )
        total = now() - start
    finally:
        del batch._run_active
    lengths = result.episode_lengths.reshape(-1)
    replay = Replay(
        initial=initial,
        warmstart=warmstart,
        actions=np.stack(recorded),
        lengths=lengths,
        final_qpos=np.stack([np.array(d.qpos) for d in batch.datas]),
    )
    breakdown = {
        "total": total,
        "policy": clock["policy"],
        "physics": clock["physics"],
        "other": total - clock["policy"] - clock["physics"],
        "calls": float(len(recorded)),
    }
    return replay, breakdown, result


def prepare_replay(
    model: mujoco.MjModel, replay: Replay, frame_skip: int
) -> list[tuple[np.ndarray, dict[str, np.ndarray | int]]]:
    """Rollout arguments per group of equal episode length (built outside the timing)."""
    groups = []
    for length in np.unique(replay.lengths):
        members = np.flatnonzero(replay.lengths == length)
        nstep = int(length) * frame_skip
        control = np.repeat(replay.actions[:length, members].transpose(1, 0, 2), frame_skip, 1)
        args = {
            "initial_state": replay.initial[members],
            "control": np.ascontiguousarray(control),
            "initial_warmstart": replay.warmstart[members],
            "nstep": nstep,
            "state": np.empty((len(members), nstep, replay.initial.shape[1])),
        }
        groups.append((members, args))
    return groups


def floor_replay(model, datas, groups) -> float:
    start = now()
    for members, args in groups:
        rollout.rollout([model] * len(members), datas, persistent_pool=True, **args)
    return now() - start


def check_replay(model: mujoco.MjModel, groups, replay: Replay) -> float:
    """Largest |qpos difference| between the replay's last states and the batched run's."""
    worst = 0.0
    for members, args in groups:
        final = args["state"][:, -1, 1 : 1 + model.nq]  # FULLPHYSICS state = time, qpos, ...
        worst = max(worst, float(np.abs(final - replay.final_qpos[members]).max()))
    return worst


def floor_random(model, datas, initial, nstep: int, rng: np.random.Generator):
    low, high = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    control = rng.uniform(low, high, size=(len(initial), nstep, model.nu))
    out = np.empty((len(initial), nstep, initial.shape[1]))

    def run() -> float:
        start = now()
        rollout.rollout(
            [model] * len(initial),
            datas,
            initial,
            control,
            nstep=nstep,
            state=out,
            persistent_pool=True,
        )
        return now() - start

    return run


# ----------------------------------------------------------------------------------------------
# One environment.
# ----------------------------------------------------------------------------------------------


def bench_env(env_id: str, args: argparse.Namespace) -> Row:
    row = Row(env_id)
    task = get_task(ENV_ID_TO_TASK[env_id])
    agent, state = random_actor(env_id, args.agent_seed)
    jitted = compiled(agent)["act"]

    def act(obs: np.ndarray, pref: np.ndarray) -> np.ndarray:
        return np.asarray(jitted(state, obs, pref))

    prefs = equally_spaced_preferences(task.reward_dim, args.preferences)
    k = args.episodes
    size = len(prefs) * k
    row.episodes = size

    start = now()
    batch = make_batched_env(env_id, size)
    row.notes.append(f"make_batched_env({size}) took {now() - start:.2f} s (not in 'batched')")
    assert isinstance(batch, MujocoBatchedEnv)
    try:
        # Warm-up: compiles the batch-size policy, starts the thread pool, touches all pages.
        result = evaluate_front(batch, act, prefs, episodes=k, seed=args.seed)
        replay, row.breakdown, recorded = record_and_profile(batch, act, prefs, k, args.seed)
        np.testing.assert_array_equal(recorded.episode_returns, result.episode_returns)
        lengths = result.episode_lengths.reshape(-1)
        row.env_steps = int(lengths.sum())

        # Physics floors: one MjData per usable CPU, warm mujoco.rollout pool.
        model = task.build_model()
        nthread = len(os.sched_getaffinity(0))
        datas = [mujoco.MjData(model) for _ in range(nthread)]
        groups = prepare_replay(model, replay, task.frame_skip)
        floor_replay(model, datas, groups)  # warm-up
        worst = check_replay(model, groups, replay)
        row.notes.append(
            f"floor replays {len(groups)} length group(s) on {nthread} threads; final qpos vs "
            f"batched run: max |diff| = {worst:.1e}" + (" (bit-identical)" if worst == 0 else "")
        )
        mean_nstep = int(round(lengths.mean() * task.frame_skip))
        random_run = floor_random(
            model, datas, replay.initial, mean_nstep, np.random.default_rng(args.seed)
        )
        random_run()  # warm-up
        row.notes.append(
            f"random floor: {size} rollouts x {mean_nstep} MuJoCo steps "
            f"({size * mean_nstep} vs {row.env_steps * task.frame_skip} replayed)"
        )

        # Interleaved repeats, so that batched and floor see the same machine load.
        for _ in range(args.repeats):
            start = now()
            again = evaluate_front(batch, act, prefs, episodes=k, seed=args.seed)
            row.batched.append(now() - start)
            np.testing.assert_array_equal(again.episode_returns, result.episode_returns)
            row.floor.append(floor_replay(model, datas, groups))
            row.random_floor.append(random_run())
    finally:
        batch.close()

    # One-at-a-time loop on the same seeds.
    count = size if args.episodes_loop is None else min(args.episodes_loop, size)
    indices = np.unique(np.linspace(0, size - 1, count).round().astype(np.int64))
    obs = np.zeros((1, task.obs_dim))
    act(obs, prefs[:1].astype(np.float32))  # compile the batch-of-1 shape
    seconds, returns, loop_lengths = run_loop(env_id, act, prefs, k, args.seed, indices)
    expected = result.episode_returns.reshape(size, -1)[indices]
    np.testing.assert_array_equal(loop_lengths, lengths[indices])
    np.testing.assert_allclose(returns, expected, rtol=1e-5, atol=1e-4)
    diff = float(np.abs(returns - expected).max())
    row.notes.append(
        f"returns match ({len(indices)} episodes, max |diff| = {diff:.1e}, lengths equal)"
    )
    row.loop_measured_s = seconds
    row.loop_episodes = len(indices)
    row.loop_steps = int(loop_lengths.sum())
    row.loop_s = seconds / row.loop_steps * row.env_steps
    if len(indices) < size:
        row.notes.append(
            f"loop EXTRAPOLATED: {seconds:.2f} s measured for {len(indices)} of {size} episodes "
            f"({row.loop_steps} env steps), scaled linearly to {row.env_steps} env steps"
        )
    return row


# ----------------------------------------------------------------------------------------------
# Report.
# ----------------------------------------------------------------------------------------------


def report(rows: list[Row], repeats: int) -> None:
    header = (
        f"{'env':<22}{'env steps':>10}{'batched s':>11}{'loop s':>10}{'floor s':>9}"
        f"{'batched/floor':>15}{'loop/batched':>14}{'rand floor s':>14}"
    )
    print()
    print(header)
    print("-" * len(header))
    for r in rows:
        b, f = min(r.batched), min(r.floor)
        star = "*" if r.loop_episodes < r.episodes else " "
        print(
            f"{r.env_id:<22}{r.env_steps:>10}{b:>11.2f}{r.loop_s:>9.2f}{star}{f:>9.2f}"
            f"{b / f:>14.2f}x{r.loop_s / b:>13.2f}x{min(r.random_floor):>14.2f}"
        )
    print()
    print(f"{'env':<22}{'batched steps/s':>16}{'loop steps/s':>14}{'floor steps/s':>15}")
    for r in rows:
        print(
            f"{r.env_id:<22}{r.env_steps / min(r.batched):>16.0f}"
            f"{r.env_steps / r.loop_s:>14.0f}{r.env_steps / min(r.floor):>15.0f}"
        )
    print()
    print(
        f"batched and floor: best of {repeats} interleaved repeats after a warm-up (medians "
        "and paired ratios in the notes); "
        "loop: one timed pass; * = loop extrapolated per env step."
    )
    print("targets: batched/floor <= 1.5x, loop/batched >= 3x")
    for r in rows:
        b, f = min(r.batched), min(r.floor)
        ok_floor = "OK" if b / f <= 1.5 else "MISSED"
        ok_loop = "OK" if r.loop_s / b >= 3 else "MISSED"
        print(f"\n{r.env_id}: batched/floor {ok_floor}, loop/batched {ok_loop}")
        print(
            f"  median batched {statistics.median(r.batched):.2f} s, floor "
            f"{statistics.median(r.floor):.2f} s, random floor "
            f"{statistics.median(r.random_floor):.2f} s"
        )
        pairs = ", ".join(f"{b:.2f}/{f:.2f}" for b, f in zip(r.batched, r.floor, strict=True))
        paired = statistics.median(b / f for b, f in zip(r.batched, r.floor, strict=True))
        print(f"  interleaved repeats batched/floor s: {pairs}; median paired ratio {paired:.2f}x")
        bd = r.breakdown
        calls = int(bd["calls"])
        print(
            f"  breakdown of one extra batched run ({bd['total']:.2f} s, {calls} steps): "
            f"policy {bd['policy']:.2f} s ({bd['policy'] / calls * 1e3:.2f} ms/call), "
            f"threaded physics + field copies {bd['physics']:.2f} s, "
            f"rest (obs/reward/termination formulas, clipping, bookkeeping) {bd['other']:.2f} s"
        )
        for note in r.notes:
            print(f"  {note}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=list(ENVS))
    parser.add_argument("--preferences", type=int, default=100)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument(
        "--episodes-loop",
        type=int,
        default=None,
        help="loop over this many evenly spread episodes and extrapolate (default: all)",
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--agent-seed", type=int, default=0)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="smoke run: 10 preferences x 2 episodes, loop of 4, 1 repeat",
    )
    args = parser.parse_args()
    print(describe_machine())
    if args.quick:
        args.preferences, args.episodes, args.repeats = 10, 2, 1
        args.episodes_loop = 4 if args.episodes_loop is None else args.episodes_loop

    print(f"jax {jax.__version__} devices {jax.devices()}; mujoco {mujoco.__version__}")
    print(
        f"{platform.processor() or platform.machine()}, usable CPUs "
        f"{len(os.sched_getaffinity(0))}; {load()}"
    )
    print(
        f"protocol: {args.preferences} preferences x {args.episodes} episodes, seed {args.seed}, "
        f"random-weight Momba actor (AgentConfig(), agent seed {args.agent_seed})"
    )
    rows = []
    for env_id in args.envs:
        start = now()
        rows.append(bench_env(env_id, args))
        print(f"{env_id} done in {now() - start:.0f} s; {load()}", flush=True)
    report(rows, args.repeats)
    print(f"\nend: {load()}")


if __name__ == "__main__":
    main()
