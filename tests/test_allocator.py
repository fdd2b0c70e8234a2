"""``momba.training.allocator``: the train step's scratch stops being re-mapped every call."""

import ctypes
import resource
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
from conftest import tiny_config

from momba.training.allocator import default_freed_memory, keep_freed_memory

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux") or not hasattr(ctypes.CDLL(None), "mallopt"),
    reason="glibc's mallopt only",
)
PAGE = resource.getpagesize()
BLOCK = 40 << 20  #: bytes of the malloc test block: above glibc's 32 MB mmap ceiling


def faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def malloc_faults(size: int = BLOCK, cycles: int = 4) -> float:
    """Page faults per malloc / fill / free cycle of ``size`` bytes, after one warm-up."""
    libc = ctypes.CDLL(None)
    libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    libc.memset.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t]

    def cycle() -> None:
        block = libc.malloc(size)
        libc.memset(block, 1, size)
        libc.free(block)

    cycle()
    before = faults()
    for _ in range(cycles):
        cycle()
    return (faults() - before) / cycles


def test_a_40_mb_block_is_mapped_anew_by_default_and_reused_when_kept():
    try:
        assert default_freed_memory()
        default = malloc_faults()
        assert keep_freed_memory() and keep_freed_memory()  # idempotent
        kept = malloc_faults()
    finally:
        keep_freed_memory()  # the state the training loop leaves a process in
    pages = BLOCK / PAGE
    assert default > 0.9 * pages  # glibc's 32 MB mmap ceiling: every cycle faults it in
    assert kept < 0.01 * pages


def test_the_training_loop_keeps_freed_memory():
    from momba.training.loop import Trainer

    default_freed_memory()
    assert malloc_faults() > 0.9 * BLOCK / PAGE
    Trainer(tiny_config(steps=10), None, progress=False)
    assert malloc_faults() < 0.01 * BLOCK / PAGE


# about 25 s (the paper-size agent's init and compile)
@pytest.mark.slow
def test_the_paper_size_train_step_stops_faulting_its_scratch_in(monkeypatch):
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parent.parent))
    from bench.update import random_batch, scratch_mb
    from momba.agent import Agent, compiled
    from momba.config import AgentConfig

    agent = Agent(AgentConfig(), 11, (-1.0,) * 3, (1.0,) * 3, 2)  # Hopper's dimensions
    batch = random_batch(agent, (agent.config.utd, agent.config.batch_size))
    state = [agent.init(0)]
    scratch = 1e6 * scratch_mb(agent)  # the donated step's scratch, as bench/update.py prints
    assert scratch > 32e6  # above glibc's mmap ceiling (with the state donated, as trained)
    step = compiled(agent)["train_step"]

    def call() -> None:
        state[0], metrics = step(state[0], batch)
        jax.block_until_ready((state[0], metrics))

    def faults_per_call(calls: int = 4) -> float:
        # warm-up: the compile, and a first scratch block in the glibc arena of each XLA
        # thread that may allocate it
        for _ in range(3):
            call()
        before = faults()
        for _ in range(calls):
            call()
        return (faults() - before) / calls

    try:
        default_freed_memory()
        default = faults_per_call()
        keep_freed_memory()
        kept = faults_per_call()
    finally:
        keep_freed_memory()
    assert default > 0.5 * scratch / PAGE
    assert kept < 0.02 * scratch / PAGE
    assert np.isfinite(float(jax.tree.leaves(state[0])[0].sum()))
