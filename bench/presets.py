"""Per-step update cost of candidate presets, interleaved in one process (issue 23, item 4).

A preset wins per second only if its front per CPU-second beats capql-mb's; the first half
of that question is what one environment step of training costs. This bench times the
jitted train step (``utd`` updates, per environment step) of each candidate on one env's
dimensions, round-robin in one process so that machine load hits every candidate alike, and
prints each one's median ms per step, its parameter count and its cost relative to the
first candidate (``momba-fast``). The learning half (HV at equal training time against
capql-mb) is a sweep: ``sweeps/cpu_time.yaml``.

A candidate is ``NAME`` (a preset) or ``NAME:key=value,key=value`` (a preset with dotted
config overrides, as ``momba train --set``):

    python bench/presets.py                       # the default candidates, Hopper-v4
    python bench/presets.py --env momba/Walker2d-v4 --rounds 20 \\
        momba-fast "momba-fast:agent.critic.width=128,agent.batch_size=128"
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np
from update import random_batch  # `python bench/presets.py`: bench/ itself is on sys.path

from momba.agent import Agent, compiled
from momba.config import Config, override, preset
from momba.provenance import describe_machine
from momba.training.shapes import env_dimensions

#: The default candidates: momba-fast, then smaller critics and batches at its alpha0.
CANDIDATES = (
    "momba-fast",
    "momba-fast:agent.batch_size=128",
    "momba-fast:agent.critic.width=128",
    "momba-fast:agent.critic.width=128,agent.batch_size=128",
    "momba-fast:agent.critic.width=64,agent.batch_size=128",
    "momba-fast:agent.critic.width=128,agent.actor.width=64,agent.batch_size=128",
)


def candidate(spec: str) -> Config:
    """The validated :class:`momba.config.Config` of ``NAME[:key=value,...]``."""
    name, _, rest = spec.partition(":")
    config = preset(name)
    for item in filter(None, rest.split(",")):
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"candidate {spec!r}: {item!r} is not key=value")
        config = override(config, key.strip(), value.strip())
    return config.validate()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("candidates", nargs="*", default=list(CANDIDATES))
    parser.add_argument("--env", default="momba/Hopper-v4")
    parser.add_argument("--rounds", type=int, default=15, help="timed calls of each")
    args = parser.parse_args()
    print(describe_machine())
    obs_dim, low, high, d = env_dimensions(args.env)
    steps, agents = {}, {}
    for spec in args.candidates:
        agent = Agent(candidate(spec).agent, obs_dim, low, high, d)
        fn = compiled(agent)["train_step"]
        state = agent.init(0)
        batch = random_batch(agent, (agent.config.utd, agent.config.batch_size))
        for _ in range(3):  # compile and warm up
            state, _ = fn(state, batch)
        jax.block_until_ready(state)
        steps[spec], agents[spec] = [fn, state, batch, []], agent
    for _ in range(args.rounds):  # round-robin: load hits every candidate alike
        for entry in steps.values():
            fn, state, batch, times = entry
            t = time.perf_counter()
            state, _ = fn(state, batch)
            jax.block_until_ready(state)
            times.append(time.perf_counter() - t)
            entry[1] = state
    base = None
    print(f"{'candidate':<75} {'params':>10} {'ms/step':>8} {'x first':>8}")
    for spec, (_, _, _, times) in steps.items():
        ms = 1e3 * float(np.median(times))
        base = base or ms
        params = agents[spec].num_params(agents[spec].init(0))["total"]
        print(f"{spec:<75} {params:>10,} {ms:>8.2f} {ms / base:>8.3f}")


if __name__ == "__main__":
    main()
