"""Speed of DPMORL (``--algo dpmorl``) with its defaults, and the time of a full 1e7-step run.

Builds the default run (10 utility functions, 10 SB3 PPO policies of 2048 steps per
iteration) on one env, times the utility generation, ``--iterations`` PPO iterations
(policies 0, 1, ... in the run's round-robin order: 2048 steps and one update each) and one
evaluation of the 10 policies x 5 episodes (momba's evaluator, no files written), then
extrapolates a run of ``--steps`` environment steps with evaluations every ``--eval-every``.
It also prints steps per CPU second of the process, a figure less sensitive to other jobs on a
shared machine (with ``--threads 1`` close to what one idle core would give):

    python bench/dpmorl.py [--env momba/Hopper-v4] [--iterations 4] [--threads N]
"""

from __future__ import annotations

import argparse
import math
import time

import torch

from momba.baselines.dpmorl import DEFAULTS, TRAIN_DEFAULTS, DPMORLRun, population_policy
from momba.baselines.evaluation import Recorder
from momba.config import Config


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="momba/Hopper-v4")
    p.add_argument("--iterations", type=int, default=4)
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    p.add_argument("--steps", type=int, default=10_000_000)
    p.add_argument("--eval-every", type=int, default=50_000)
    args = p.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    config = Config(env_id=args.env, algo="dpmorl", steps=args.steps, eval_every=args.eval_every)
    t0 = time.perf_counter()
    run = DPMORLRun(config, dict(DEFAULTS), dict(TRAIN_DEFAULTS))
    build_s = time.perf_counter() - t0
    n = len(run.models)
    times, cpu = [], 0.0
    for i in range(args.iterations):
        t, c = time.perf_counter(), time.process_time()
        run.train_policy(i % n)
        times.append(time.perf_counter() - t)
        cpu += time.process_time() - c
    steps = run.num_timesteps
    sps = steps / sum(times)
    recorder = Recorder(config, None, run.d, DEFAULTS["gamma"], progress=False)
    act = population_policy(run.models, config.eval_episodes)
    t = time.perf_counter()
    recorder.evaluate_population(steps, run.episodes, act, run.labels())
    eval_s = time.perf_counter() - t
    recorder.close()
    run.close()
    per_round = DEFAULTS["n_steps"] * n
    rounds = math.ceil(args.steps / per_round)
    trained = rounds * per_round
    # evaluations: step 0, the first round end at or after each multiple of eval_every, the end
    evals, last = 1, 0
    for r in range(1, rounds + 1):
        total = r * per_round
        if recorder.evaluator.due(total, last):  # the schedule train() uses (the end included)
            evals, last = evals + 1, total
    total_s = build_s + trained / sps + evals * eval_s
    print(f"env {args.env}, torch threads {torch.get_num_threads()}")
    print(f"utility generation + 10 PPO models: {build_s:.1f} s")
    print(
        f"{args.iterations} PPO iterations ({steps} steps): "
        + ", ".join(f"{x:.1f}" for x in times)
        + f" s -> {sps:.0f} env steps/s (collection + updates); per CPU second of this "
        f"process: {steps / cpu:.0f} steps (what an idle core would give with --threads 1)"
    )
    print(f"one evaluation (10 policies x 5 episodes): {eval_s:.1f} s")
    print(
        f"{args.steps:.0e} steps = {rounds} rounds = {trained:,} steps, {evals} evaluations: "
        f"{total_s / 3600:.1f} h ({trained / sps / 3600:.1f} h training, "
        f"{evals * eval_s / 3600:.2f} h evaluation)"
    )


if __name__ == "__main__":
    main()
