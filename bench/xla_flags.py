"""XLA CPU options of the installed JAX against its defaults: ms per update and bit-identity.

XLA reads ``XLA_FLAGS`` once per process, so each option set runs in its own subprocess
(``--worker``), which builds the paper's agent at Hopper-v4 dimensions (batch 256),
compiles the jitted train step, times ``--updates`` updates and hashes the final state.
Option sets run interleaved, round after round, and each round's time is divided by the
default's time in the same round, so a load change on the machine cancels out. The
table gives each set's median ratio to the default (below 1: faster) and whether its
final state equals the default's to the bit.

    python bench/xla_flags.py [--rounds 3] [--updates 20]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time

import numpy as np

#: Option sets tried (name -> XLA_FLAGS); flags that the installed jaxlib does not know
#: make the worker fail, which the table reports instead of a time.
CANDIDATES = {
    "default": "",
    "onednn": "--xla_cpu_use_onednn=true",
    "xnnpack": "--xla_cpu_use_xnnpack=true",
    "no concurrency scheduler": "--xla_cpu_enable_concurrency_optimized_scheduler=false",
    "single-thread eigen": "--xla_cpu_multi_thread_eigen=false",
    "no fusion emitters": "--xla_cpu_use_fusion_emitters=false",
    "fast math": "--xla_cpu_enable_fast_math=true",
    "xnnpack + onednn": "--xla_cpu_use_xnnpack=true --xla_cpu_use_onednn=true",
}


def worker(updates: int, utd: int) -> dict[str, float | str]:
    """Time ``updates`` updates of the paper's agent in this process; hash the final state."""
    import jax
    import jax.numpy as jnp

    sys.path.insert(0, os.path.dirname(__file__))
    from update import random_batch

    from momba.agent import Agent, compiled
    from momba.config import AgentConfig

    agent = Agent(AgentConfig(utd=utd), 11, (-1.0,) * 3, (1.0,) * 3, 2)
    batch = random_batch(agent, (utd, agent.config.batch_size))
    step = compiled(agent)["train_step"]
    state = agent.init(0)
    state = agent.observe_reward(state, jnp.ones(2), jnp.asarray(False))
    t = time.perf_counter()
    state, _ = step(state, batch)
    jax.block_until_ready(state)
    compile_s = time.perf_counter() - t
    times = []
    for _ in range(updates):
        t = time.perf_counter()
        state, _ = step(state, batch)
        jax.block_until_ready(state)
        times.append(time.perf_counter() - t)
    digest = hashlib.sha256()
    for leaf in jax.tree_util.tree_leaves(state):
        digest.update(np.asarray(leaf).tobytes())
    return {
        "ms": 1e3 * float(np.median(times)) / utd,
        "compile_s": compile_s,
        "hash": digest.hexdigest()[:16],
    }


def run(flags: str, updates: int, utd: int) -> dict[str, float | str]:
    """One worker subprocess under ``XLA_FLAGS=flags``; ``{"error": ...}`` when it fails."""
    env = dict(os.environ, XLA_FLAGS=flags)
    cmd = [sys.executable, __file__, "--worker", "--updates", str(updates), "--utd", str(utd)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)
    if proc.returncode != 0:
        lines = (proc.stderr or proc.stdout).strip().splitlines() or ["no output"]
        return {"error": lines[-1][:120]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--updates", type=int, default=20)
    parser.add_argument("--utd", type=int, default=1)
    parser.add_argument("--only", default="", help="comma-separated candidate names")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.updates, args.utd)))
        return
    names = [n for n in CANDIDATES if not args.only or n in args.only.split(",") or n == "default"]
    results: dict[str, list[dict]] = {n: [] for n in names}
    for r in range(args.rounds):
        for name in names:
            results[name].append(run(CANDIDATES[name], args.updates, args.utd))
        print(f"round {r + 1}/{args.rounds} done", file=sys.stderr)
    base = results["default"]
    print(f"{'options':28s} {'ms/update':>10s} {'ratio':>7s} {'compile s':>10s}  bit-identical")
    for name in names:
        runs = results[name]
        if any("error" in x for x in runs):
            err = next(x["error"] for x in runs if "error" in x)
            print(f"{name:28s} failed: {err}")
            continue
        ratio = np.median([x["ms"] / b["ms"] for x, b in zip(runs, base, strict=True)])
        ms = np.median([x["ms"] for x in runs])
        comp = np.median([x["compile_s"] for x in runs])
        same = all(x["hash"] == b["hash"] for x, b in zip(runs, base, strict=True))
        print(f"{name:28s} {ms:10.2f} {ratio:7.3f} {comp:10.1f}  {'yes' if same else 'no'}")


if __name__ == "__main__":
    main()
