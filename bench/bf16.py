"""Is XLA CPU's bfloat16 matmul faster than fp32 here? fp32 against bf16 inputs, fp32 sums.

Times, in one process and interleaved round after round (medians), jitted matmuls of the
shapes one Momba update runs at batch 256 (the critic's 256 -> 1024 -> 256 block layers and
a 256 x 1024 @ 1024 x 256 product), each as

- ``fp32``: ``x @ w`` in float32;
- ``bf16``: inputs cast to bfloat16 inside the jit (the weights are stored in float32, so a
  network would pay the casts too), ``preferred_element_type=float32``;
- ``bf16 pre-cast``: inputs already bfloat16, the dot alone.

Each row prints ms, GFLOP/s and the fp32/this time ratio (> 1 means faster than fp32), beside
the machine line (CPU model, cores, AVX-512 flags), and the element type of the compiled
dot's operands (XLA CPU converts a bf16 dot it cannot run in bf16 back to f32).

Then the whole update (the paper's agent at Hopper-v4 dimensions, batch 256, one jit) with
``AgentConfig.matmul_dtype`` ``float32`` against ``bfloat16``, interleaved, with each
compiled update's count of bf16 and f32 dots, and each against the fp32 matmul floor
(bench/update.py's FLOP count over the fp32 peak measured in the same process).

    python bench/bf16.py [--rounds 30] [--update-rounds 30]
"""

from __future__ import annotations

import argparse
import re
import time

import jax
import jax.numpy as jnp
import numpy as np
from update import matmul_peak, random_batch, update_flops

from momba.agent import Agent
from momba.config import AgentConfig
from momba.provenance import describe_machine

#: (rows, inner, cols) of the timed products: ``(rows x inner) @ (inner x cols)``.
SHAPES = ((256, 1024, 256), (256, 256, 1024), (512, 256, 1024), (256, 1024, 1024))


def variants():
    """``{name: (jitted fn of (x, w), cast inputs first?)}`` of the compared matmuls."""

    def fp32(x, w):
        return x @ w

    def bf16(x, w):
        return jnp.dot(
            x.astype(jnp.bfloat16), w.astype(jnp.bfloat16), preferred_element_type=jnp.float32
        )

    def bf16_dot(x, w):
        return jnp.dot(x, w, preferred_element_type=jnp.float32)

    return {
        "fp32": (jax.jit(fp32), False),
        "bf16": (jax.jit(bf16), False),
        "bf16 pre-cast": (jax.jit(bf16_dot), True),
    }


def dot_operand_types(hlo: str) -> list[str]:
    """Element type of the left operand of every dot in compiled HLO text (``bf16``, ``f32``)."""
    types = dict(re.findall(r"(%[\w.\-]+) = (\w+)\[", hlo))
    return [types[a] for a in re.findall(r" dot\((%[\w.\-]+), %[\w.\-]+\)", hlo)]


def update_ratio(rounds: int) -> None:
    """Print the whole update's ms with float32 and bfloat16 matmul inputs, interleaved."""
    todo, agents = {}, {}
    for dtype in ("float32", "bfloat16"):
        agent = agents[dtype] = Agent(
            AgentConfig(matmul_dtype=dtype), 11, (-1.0,) * 3, (1.0,) * 3, 2
        )
        state = agent.observe_reward(agent.init(0), jnp.ones(2), jnp.asarray(False))
        batch = jax.tree_util.tree_map(jnp.asarray, random_batch(agent, (256,)))
        update = jax.jit(agent.update)
        kinds = dot_operand_types(update.lower(state, batch).compile().as_text())
        jax.block_until_ready(update(state, batch))
        todo[dtype] = (update, state, batch, kinds)
    times: dict[str, list[float]] = {name: [] for name in todo}
    for _ in range(rounds):
        for name, (update, state, batch, _) in todo.items():
            t = time.perf_counter()
            jax.block_until_ready(update(state, batch))
            times[name].append(time.perf_counter() - t)
    base = np.asarray(times["float32"])
    peak = matmul_peak()
    floor_ms = 1e3 * update_flops(agents["float32"]) / (peak * 1e9)
    print(f"fp32 matmul peak (this process): {peak:.1f} GFLOP/s; update floor {floor_ms:.2f} ms")
    print("whole update (Hopper-v4 dimensions, batch 256; fp32/this: median of per-round ratios):")
    for name, (*_, kinds) in todo.items():
        ms = 1e3 * float(np.median(times[name]))
        ratio = float(np.median(base / np.asarray(times[name])))
        print(
            f"  matmul_dtype={name:9s} {ms:8.2f} ms  fp32/this {ratio:5.2f}x  "
            f"{ms / floor_ms:5.2f}x the fp32 floor  "
            f"dots: {kinds.count('bf16')} bf16, {kinds.count('f32')} f32"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=30, help="rounds of the matmuls")
    parser.add_argument("--update-rounds", type=int, default=30, help="rounds of the update")
    args = parser.parse_args()
    print(describe_machine())
    print(f"devices: {jax.devices()}")
    rng = np.random.default_rng(0)
    header = f"{'shape':>20s} {'variant':>14s} {'ms':>8s} {'GFLOP/s':>8s} {'fp32/this':>9s}"
    print(f"{header}  dot operands")
    for rows, inner, cols in SHAPES:
        x = jnp.asarray(rng.normal(size=(rows, inner)), jnp.float32)
        w = jnp.asarray(rng.normal(size=(inner, cols)) / inner**0.5, jnp.float32)
        todo = {}
        for name, (fn, precast) in variants().items():
            a, b = (x.astype(jnp.bfloat16), w.astype(jnp.bfloat16)) if precast else (x, w)
            jax.block_until_ready(fn(a, b))
            todo[name] = (fn, a, b)
        times: dict[str, list[float]] = {name: [] for name in todo}
        for _ in range(args.rounds):
            for name, (fn, a, b) in todo.items():
                t = time.perf_counter()
                for _ in range(10):
                    out = fn(a, b)
                jax.block_until_ready(out)
                times[name].append((time.perf_counter() - t) / 10)
        base = float(np.median(times["fp32"]))
        for name, (fn, a, b) in todo.items():
            s = float(np.median(times[name]))
            gflops = 2.0 * rows * inner * cols / s / 1e9
            shape = f"{rows}x{inner} @ {inner}x{cols}"
            print(
                f"{shape:>20s} {name:>14s} {1e3 * s:8.3f} {gflops:8.1f} {base / s:8.2f}x  "
                f"{'/'.join(sorted(set(dot_operand_types(fn.lower(a, b).compile().as_text()))))}"
            )
    update_ratio(args.update_rounds)


if __name__ == "__main__":
    main()
