"""``momba sweep``: sweep files, and trials run on a local Ray, resumed and retried.

One Ray session serves the module. The tiny sweep (2 envs x 2 seeds x 2 presets,
400 steps, tiny networks) runs once (``finished``); the other tests copy its
results root and break parts of it.
"""

import argparse
import contextlib
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import psutil
import pytest
import yaml
from sweep_fixtures import tiny_sweep

from momba.config import CRITIC_SIZE_GRID, preset
from momba.experiments import add_parser, expand, load_sweep, run_sweep
from momba.experiments.locks import lock_path, trial_locked
from momba.experiments.trials import trial_state
from momba.overrides import flat_fields
from momba.training.checkpoint import read_checkpoint_meta
from momba.training.run_folder import TIMING_COLUMNS, RunFolder

REPO = Path(__file__).resolve().parents[1]
SWEEPS = sorted((REPO / "sweeps").glob("*.yaml"))
#: The sweeps of the paper's figures: seven tasks, ten seeds, 1M steps at full scale.
PAPER_SWEEPS = [
    p for p in SWEEPS if p.stem in ("main", "norm_ablation", "critic_size", "utd", "vector_critic")
]

#: Tiny networks as in conftest.tiny_config. The two envs have the same dimensions and
#: action bounds, so all trials of a preset share compiled programs (the sweep's JAX
#: cache): the sweep compiles twice, not four times. Walker2d's episodes end early, so
#: its runs checkpoint mid-run (HalfCheetah's 500-step episodes end only at step 400).
TINY = tiny_sweep(
    "tiny",
    ["momba/Walker2d-v4", "momba/HalfCheetah-v4"],
    steps=400,
    eval_every=200,
    retries=2,
    variants=("momba", "capql"),
    buffer_size=10_000,
    eval_prefs=4,
)
# One seed per task (tiny_sweep's): the tests below compare a re-run seed with the first
# sweep's bit for bit, and a seed trained beside another differs from it alone by float32
# rounding (tests/test_seeds.py). Chunks of seeds have their own test.
#: metrics.csv columns that measure time and so differ between two identical runs.
TIMING = TIMING_COLUMNS


def write_yaml(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def snapshot(folder: Path) -> dict[str, tuple[int, str]]:
    """(mtime, sha256) of every file under ``folder``."""
    return {
        str(p.relative_to(folder)): (
            p.stat().st_mtime_ns,
            hashlib.sha256(p.read_bytes()).hexdigest(),
        )
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def results(folder: Path) -> tuple[list[dict], dict[str, np.ndarray]]:
    """What must not depend on interruptions: metrics (less timings) and checkpoint arrays."""
    lines = (folder / "metrics.csv").read_text().splitlines()
    header = lines[0].split(",")
    rows = [
        {k: v for k, v in zip(header, line.split(","), strict=True) if k not in TIMING}
        for line in lines[1:]
    ]
    with np.load(folder / "checkpoint.npz") as data:
        arrays = {k: data[k] for k in data.files if k != "meta"}
    return rows, arrays


def assert_same_run(a: Path, b: Path) -> None:
    rows_a, arrays_a = results(a)
    rows_b, arrays_b = results(b)
    assert rows_a == rows_b
    assert arrays_a.keys() == arrays_b.keys()
    for key in arrays_a:
        np.testing.assert_array_equal(arrays_a[key], arrays_b[key], err_msg=key)


def assert_nothing_lost(trials) -> None:
    """Every trial finished, with one metrics row per evaluation step and no duplicates."""
    for trial in trials:
        assert trial_state(trial).state == "finished", trial.id
        steps = [row["step"] for row in RunFolder(trial.folder).read_metrics()]
        c = trial.config
        assert steps == [*range(0, c.steps, c.eval_every), c.steps], (trial.id, steps)


def cli(*argv: str) -> int:
    parser = argparse.ArgumentParser(prog="momba")
    add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(list(argv))
    return args.handler(args)


# ---------------------------------------------------------------- sweep files


def test_every_shipped_sweep_expands_at_both_scales():
    assert len(PAPER_SWEEPS) == 5
    for path in SWEEPS:
        for scale in (None, "cpu"):
            sweep = load_sweep(path, scale=scale)
            assert sweep.trials and all(t.config.validate() for t in sweep.trials[:10])


def test_learning_benchmark_sweep():
    full, cpu = (load_sweep(REPO / "sweeps/learning.yaml", scale=s) for s in (None, "cpu"))
    envs = {"momba/Walker2d-v4", "momba/Hopper-v4", "momba/HalfCheetah-v4", "momba/Ant-v4"}
    envs |= {"momba/Swimmer-v4", "momba/Humanoid-v4", "momba/Hopper-v3"}  # the paper's seven
    for sweep in (full, cpu):
        assert {t.config.env_id for t in sweep.trials} == envs
        assert {t.config.seed for t in sweep.trials} == {0, 1}
        labels = {t.config.label: t.config.algo for t in sweep.trials}
        assert labels == {
            "momba": "momba",
            "momba-fast": "momba",
            "capql": "momba",
            "capql-mb": "capql-mb",
        }
        assert len(sweep.trials) == 4 * 7 * 2
    assert {(t.config.steps, t.config.eval_every) for t in full.trials} == {(1_000_000, 50_000)}
    assert {(t.config.eval_prefs, t.config.eval_episodes) for t in full.trials} == {(100, 5)}
    assert {(t.config.steps, t.config.eval_every) for t in cpu.trials} == {(20_000, 5_000)}
    assert {(t.config.eval_prefs, t.config.eval_episodes) for t in cpu.trials} == {(20, 2)}
    assert cpu.resources["num_cpus"] == 2  # one trial at a time on a 2-core machine
    assert cpu.seeds_per_trial == 1  # the committed results' grouping: digits depend on it


def test_benchmark_sweep_follows_the_protocol():
    """sweeps/benchmark.yaml is what docs/protocol.md v1 says: 7 tasks, seeds 0-4, SPEC §4."""
    cpu = load_sweep(REPO / "sweeps/benchmark.yaml", scale="cpu")
    envs = {t.config.env_id for t in cpu.trials}
    assert len(envs) == 7 and "momba/Hopper-v3" in envs
    by_label: dict[str, set[tuple[int, int]]] = {}
    for t in cpu.trials:
        by_label.setdefault(t.config.label, set()).add((t.config.seed, t.config.steps))
        assert (t.config.eval_prefs, t.config.eval_episodes, t.config.eval_every) == (100, 5, 5000)
    assert by_label["capql-mb"] == {(s, 20_000) for s in range(5)}
    assert by_label["momba-cpu"] == by_label["momba-fast"] == by_label["capql-mb"]
    assert by_label["capql-mb-60k"] == {(s, 60_000) for s in range(3)}
    cell = [t.config.label for t in cpu.trials[:5]]  # one (task, seed) cell, cheapest first
    assert cell == ["capql-mb", "momba-cpu", "momba-fast", "capql-mb-60k", "capql"]
    assert cpu.seeds_per_trial == 1 and cpu.resources["num_cpus"] == 2


def test_a_variant_s_own_seeds_and_scale_steps(tmp_path):
    variant = {"preset": "momba", "label": "long", "seeds": [1], "scales": {"cpu": {"steps": 300}}}
    data = {
        **TINY,
        "envs": ["momba/Hopper-v4"],
        "seeds": "0-2",
        "variants": ["momba", variant],
        "scales": {"cpu": {"steps": 100}},
    }
    cpu = expand(data, path=tmp_path / "s.yaml", scale="cpu")
    assert [(t.config.label, t.config.seed, t.config.steps) for t in cpu.trials] == [
        ("momba", 0, 100),
        ("momba", 1, 100),
        ("long", 1, 300),
        ("momba", 2, 100),
    ]
    full = expand(data, path=tmp_path / "s.yaml")
    assert [t.config.label for t in full.trials].count("long") == 1
    bad = {**data, "variants": [{**variant, "scales": {"gpu": {"steps": 3}}}]}
    with pytest.raises(ValueError, match="scales.gpu is not a scale of this sweep; allowed: cpu"):
        expand(bad, path=tmp_path / "s.yaml")


def test_cpu_time_sweep():
    full, cpu = (load_sweep(REPO / "sweeps/cpu_time.yaml", scale=s) for s in (None, "cpu"))
    envs = {"momba/Walker2d-v4", "momba/Hopper-v4", "momba/HalfCheetah-v4"}
    for sweep in (full, cpu):
        assert {t.config.env_id for t in sweep.trials} == envs
        assert {t.config.seed for t in sweep.trials} == {0, 1}
        budgets = {(t.config.label, t.config.algo, t.config.steps) for t in sweep.trials}
        assert budgets == {
            ("momba-fast", "momba", 20_000),
            ("capql-mb", "capql-mb", 100_000),
            ("momba-fast-w128", "momba", 60_000),
            ("momba-fast-w64", "momba", 100_000),
        }
        assert {t.config.eval_every for t in sweep.trials} == {5_000}
        assert len(sweep.trials) == 3 * 4 * 2
        small = next(t.config.agent for t in sweep.trials if t.config.label == "momba-fast-w128")
        assert (small.critic.width, small.batch_size, small.alpha_init) == (128, 128, 0.01)
        tiny = next(t.config.agent for t in sweep.trials if t.config.label == "momba-fast-w64")
        assert (tiny.critic.width, tiny.batch_size, tiny.update_every) == (64, 128, 1)
    assert {(t.config.eval_prefs, t.config.eval_episodes) for t in full.trials} == {(100, 5)}
    assert {(t.config.eval_prefs, t.config.eval_episodes) for t in cpu.trials} == {(20, 2)}
    assert {t.config.checkpoint_every for t in cpu.trials} == {2_500}
    assert cpu.resources["num_cpus"] == 2  # one trial at a time on a 2-core machine
    assert cpu.seeds_per_trial == 1
    assert cpu.root == Path("runs") / "cpu_time-cpu"
    # momba-fast's trials are the learning benchmark's (same config at --scale cpu)
    learning = load_sweep(REPO / "sweeps/learning.yaml", scale="cpu")
    fast = {t.id: t.config for t in learning.trials if t.config.label == "momba-fast"}
    mine = [t for t in cpu.trials if t.config.label == "momba-fast" and t.id in fast]
    assert len(mine) == 6 and all(t.config == fast[t.id] for t in mine)


def test_cpu_screen_sweep_shares_cpu_time_trials():
    screen = load_sweep(REPO / "sweeps/cpu_screen.yaml", scale="cpu")
    assert {(t.config.env_id, t.config.seed) for t in screen.trials} == {("momba/Hopper-v4", 0)}
    budgets = {t.config.label: t.config.steps for t in screen.trials}
    assert budgets == {
        "momba-fast": 20_000,
        "capql-mb": 100_000,
        "momba-fast-w64": 100_000,
        "momba-fast-w128": 60_000,
        "momba-fast-ue4": 80_000,
        "momba-fast-bf16": 20_000,
    }
    agents = {t.config.label: t.config.agent for t in screen.trials}
    assert (agents["momba-fast-w128"].critic.width, agents["momba-fast-w128"].batch_size) == (
        128,
        128,
    )
    assert agents["momba-fast-ue4"].update_every == 4
    assert agents["momba-fast-ue4"].critic == agents["momba-fast"].critic
    assert agents["momba-fast-bf16"].matmul_dtype == "bfloat16"
    # the shared trials (all but ue4 and bf16) are cpu_time's, config for config
    cpu_time = {t.id: t.config for t in load_sweep(REPO / "sweeps/cpu_time.yaml", "cpu").trials}
    shared = [t for t in screen.trials if t.id in cpu_time]
    assert len(shared) == 4 and all(t.config == cpu_time[t.id] for t in shared)


def changes_from_base(sweep, trial, base_label: str = "momba-cpu") -> dict:
    """The config fields (but its label) in which ``trial`` differs from the base's trial on
    the same task and seed of ``sweep``, with ``trial``'s values."""
    cell = trial.id.split("/", 1)[1]
    (base,) = [t for t in sweep.trials if t.id == f"{base_label}/{cell}"]
    mine, ref = flat_fields(trial.config.to_dict()), flat_fields(base.config.to_dict())
    return {k: v for k, v in mine.items() if k != "label" and ref[k] != v}


#: What each cell of sweeps/ablations.yaml changes in momba-cpu, and nothing else.
ABLATION_CHANGES = {
    "momba-cpu": {},
    "momba-cpu-no-fn": {"agent.feature_norm": False},
    "momba-cpu-no-on": {"agent.observation_norm": False},
    "momba-cpu-no-wn": {"agent.weight_norm": False},
    "momba-cpu-no-fn-on": {"agent.feature_norm": False, "agent.observation_norm": False},
    "momba-cpu-no-fn-wn": {"agent.feature_norm": False, "agent.weight_norm": False},
    "momba-cpu-no-on-wn": {"agent.observation_norm": False, "agent.weight_norm": False},
    "momba-cpu-no-norm": {
        "agent.feature_norm": False,
        "agent.observation_norm": False,
        "agent.weight_norm": False,
    },
    "momba-cpu-simba-mse": {"agent.critic_loss": "mse"},
    "momba-cpu-mlp-ce": {
        "agent.architecture": "mlp",
        "agent.actor.width": 256,
        "agent.critic.width": 482,
    },
    "momba-cpu-mlp-mse": {
        "agent.architecture": "mlp",
        "agent.actor.width": 256,
        "agent.critic.width": 482,
        "agent.critic_loss": "mse",
    },
    "momba-cpu-vector": {"agent.critic_output": "vector"},
}


def test_ablations_sweep_cells_scale_and_order():
    full, cpu = (load_sweep(REPO / "sweeps/ablations.yaml", scale=s) for s in (None, "cpu"))
    labels = list(ABLATION_CHANGES)
    assert full.labels == cpu.labels == labels
    assert len(full.trials) == 7 * 10 * 12 and {t.config.steps for t in full.trials} == {1_000_000}
    assert {(t.config.eval_prefs, t.config.eval_episodes) for t in full.trials} == {(100, 5)}
    # --scale cpu: 2 tasks x seeds 0-2 x 12 cells, 20k steps, SPEC §4 evaluation every 5k
    assert cpu.envs == ["momba/Walker2d-v4", "momba/Ant-v4"] and cpu.seeds == [0, 1, 2]
    assert len(cpu.trials) == 72 and len(cpu.tasks) == 72
    settings = {
        (c.steps, c.eval_every, c.eval_prefs, c.eval_episodes, c.checkpoint_every)
        for c in (t.config for t in cpu.trials)
    }
    assert settings == {(20_000, 5_000, 100, 5, 2_500)}
    assert cpu.seeds_per_trial == 1 and cpu.resources == {"num_cpus": 2.0, "num_gpus": 0.0}
    assert cpu.root == Path("runs/ablations-cpu")
    # seed -> env -> variant: the first 12 trials are every cell of Walker2d seed 0
    order = [(t.config.seed, t.config.env_id, t.config.label) for t in cpu.trials]
    assert order[:12] == [(0, "momba/Walker2d-v4", label) for label in labels]
    assert order[12] == (0, "momba/Ant-v4", "momba-cpu")
    assert order[24] == (1, "momba/Walker2d-v4", "momba-cpu")
    # every cell is momba-cpu with exactly what its label says changed, at both scales
    for sweep in (full, cpu):
        for t in sweep.trials:
            assert changes_from_base(sweep, t) == ABLATION_CHANGES[t.config.label], t.id


@pytest.mark.parametrize("sweep_file", ["ablations.yaml", "ablations_utd.yaml"])
def test_ablations_base_is_the_benchmark_s_momba_cpu(sweep_file):
    """The base cell's trials are the benchmark's: same ids, identical configs, shareable."""
    cpu = load_sweep(REPO / "sweeps" / sweep_file, scale="cpu")
    bench = {t.id: t.config for t in load_sweep(REPO / "sweeps/benchmark.yaml", "cpu").trials}
    base = [t for t in cpu.trials if t.config.label == "momba-cpu"]
    assert len(base) == 6
    for t in base:
        assert t.id in bench, t.id
        assert t.config.to_dict() == bench[t.id].to_dict()  # label included: momba-cpu
        assert t.config.digest() == bench[t.id].digest()
    assert base[0].config.agent == preset("momba-cpu").agent


def test_ablations_base_folders_copied_from_the_benchmark_are_skipped(tmp_path):
    """Sharing: a finished benchmark folder copied into the ablation root is a finished trial."""
    from momba.training.checkpoint import save_checkpoint

    bench = load_sweep(REPO / "sweeps/benchmark.yaml", "cpu", root=tmp_path / "bench")
    abl = load_sweep(REPO / "sweeps/ablations.yaml", "cpu", root=tmp_path / "abl")
    tid = "momba-cpu/momba-Walker2d-v4/seed_0"
    (source,) = [t for t in bench.trials if t.id == tid]
    folder = RunFolder(source.folder)
    folder.create(source.config.to_dict(), "test")
    rows = [{"step": s, "hv": 1.0, "eum": 1.0} for s in range(0, 20_001, 5000)]
    folder.write_metrics(rows)
    meta = {"config": source.config.to_dict(), "step": 20_000, "rows": rows, "finished": True}
    save_checkpoint(folder.checkpoint_path, {}, meta)
    assert trial_state(source).state == "finished"
    trials = {t.id: t for t in abl.trials}
    shutil.copytree(source.folder, trials[tid].folder)
    assert trial_state(trials[tid]).state == "finished"  # the sweep skips it
    # a cell's folder holding the base's run is refused, not mixed in
    other = trials["momba-cpu-no-fn/momba-Walker2d-v4/seed_0"]
    shutil.copytree(source.folder, other.folder)
    with pytest.raises(ValueError, match="holds a run of another config"):
        trial_state(other)


def test_ablations_critic_cells_have_matched_parameter_counts():
    """One critic of the 2 x 2 cells: Simba (momba-cpu's 2 x 128) against MLP 2 x 482.

    The architectures are matched at the CE cells; an MSE critic differs only in its output
    layer (1 output instead of 101 atoms), as in the paper's study, which pairs widths.
    """
    from momba.training.shapes import env_dimensions, parameter_counts

    cpu = load_sweep(REPO / "sweeps/ablations.yaml", scale="cpu")
    agents = {(t.config.env_id, t.config.label): t.config.agent for t in cpu.trials}
    expected = {  # the numbers the sweep file states
        "momba/Walker2d-v4": {
            "momba-cpu": 296_421,
            "momba-cpu-mlp-ce": 294_121,
            "momba-cpu-simba-mse": 283_521,
            "momba-cpu-mlp-mse": 245_821,
        },
        "momba/Ant-v4": {
            "momba-cpu": 297_957,
            "momba-cpu-mlp-ce": 299_905,
            "momba-cpu-simba-mse": 285_057,
            "momba-cpu-mlp-mse": 251_605,
        },
    }
    for env_id, counts in expected.items():
        dims = env_dimensions(env_id)
        found = {label: parameter_counts(agents[(env_id, label)], dims) for label in counts}
        assert {label: c["critic"] for label, c in found.items()} == counts, env_id
        assert abs(counts["momba-cpu-mlp-ce"] / counts["momba-cpu"] - 1) < 0.01  # within 1%
        # the MSE head: 1 output instead of 101, so 100 outputs fewer, each of the same fan-in
        # (MLP: 482 weights and a bias)
        simba_head = counts["momba-cpu"] - counts["momba-cpu-simba-mse"]
        mlp_head = counts["momba-cpu-mlp-ce"] - counts["momba-cpu-mlp-mse"]
        assert mlp_head == 100 * (482 + 1) and simba_head % 100 == 0


@pytest.mark.parametrize("path", PAPER_SWEEPS, ids=[p.stem for p in PAPER_SWEEPS])
def test_shipped_sweeps_expand(path):
    full, cpu = load_sweep(path), load_sweep(path, scale="cpu")
    assert full.name == path.stem
    assert {t.config.env_id for t in full.trials} == {
        "momba/Ant-v4",
        "momba/HalfCheetah-v4",
        "momba/Hopper-v4",
        "momba/Hopper-v3",
        "momba/Swimmer-v4",
        "momba/Walker2d-v4",
        "momba/Humanoid-v4",
    }
    assert {t.config.seed for t in full.trials} == set(range(10))
    budgets = {"dpmorl": 10_000_000}  # variants with their own step count (paper budgets)
    assert {t.config.steps for t in full.trials if t.config.label not in budgets} == {1_000_000}
    assert all(
        t.config.steps == budgets[t.config.label] for t in full.trials if t.config.label in budgets
    )
    assert {(t.config.eval_prefs, t.config.eval_episodes) for t in full.trials} == {(100, 5)}
    labels = list(dict.fromkeys(t.config.label for t in full.trials))
    assert len(full.trials) == 7 * 10 * len(labels)
    assert list(dict.fromkeys(t.config.label for t in cpu.trials)) == labels
    assert len(cpu.trials) < len(full.trials) and max(t.config.steps for t in cpu.trials) <= 2000
    assert cpu.root == Path("runs") / f"{path.stem}-cpu" and full.root == Path("runs") / path.stem
    expected = {
        "main": ["momba", "capql", "dpmorl"],
        "norm_ablation": [
            "momba",
            *("no-fn", "no-on", "no-wn", "no-fn-on", "no-fn-wn", "no-on-wn", "no-norm"),
        ],
        "critic_size": [row[3] for row in CRITIC_SIZE_GRID],
        "utd": ["momba", "utd-2", "utd-4", "utd-8"],
        "vector_critic": [
            *("momba", "momba-vector", "simba-mse", "simba-mse-vector"),
            *("mlp-ce", "mlp-ce-vector", "mlp-mse", "mlp-mse-vector"),
        ],
    }[path.stem]
    assert sorted(labels) == sorted(expected)
    for trial in full.trials[:20]:
        trial.config.validate()


def test_expand_orders_overrides_and_folders(tmp_path):
    data = {
        **TINY,
        "seeds": "3-4",
        "variants": [
            "momba",
            {"preset": "momba", "label": "fast", "set": {"agent.utd": 2}, "steps": 200},
        ],
        "scales": {"cpu": {"envs": ["momba/Hopper-v4"], "seeds": 1, "set": {"eval_prefs": 2}}},
    }
    sweep = expand(data, path=tmp_path / "s.yaml", root=tmp_path / "r")
    assert [t.id for t in sweep.trials[:2]] == [
        "momba/momba-Walker2d-v4/seed_3",
        "fast/momba-Walker2d-v4/seed_3",
    ]
    assert [t.config.seed for t in sweep.trials] == [3] * 4 + [4] * 4
    fast = sweep.trials[1].config
    assert (fast.label, fast.agent.utd, fast.steps, fast.agent.critic.width) == ("fast", 2, 200, 32)
    assert sweep.trials[0].folder == tmp_path / "r" / "momba/momba-Walker2d-v4/seed_3"
    cpu = expand(data, path=tmp_path / "s.yaml", scale="cpu")
    assert len(cpu.trials) == 2 and {t.config.eval_prefs for t in cpu.trials} == {2}
    assert cpu.root == Path("runs/tiny-cpu")


def test_tasks_chunk_each_cell_s_seeds_and_scale_resources(tmp_path):
    data = {**TINY, "seeds": "0-4", "variants": ["momba", {"label": "mb", "algo": "capql-mb"}]}
    data.pop("seeds_per_trial")
    cpu = expand(data, path=tmp_path / "s.yaml")
    assert cpu.seeds_per_trial == 2  # the CPU default
    ids = [[t.id for t in task] for task in cpu.tasks]
    walker = "momba/momba-Walker2d-v4"
    assert ids[0] == [f"{walker}/seed_0", f"{walker}/seed_1"]
    assert ids[1] == ["mb/momba-Walker2d-v4/seed_0"]  # a baseline trains one seed at a time
    assert [f"{walker}/seed_4"] in ids
    assert sorted(t for task in ids for t in task) == sorted(t.id for t in cpu.trials)
    assert len(cpu.tasks) == 2 * 3 + 2 * 5  # momba: chunks 0-1, 2-3, 4 per env; mb: 5 per env
    assert cpu.task_resources(2) == {"num_cpus": 2.0, "num_gpus": 0.0}
    assert cpu.task_resources(2, node_cpus=1.0) == {"num_cpus": 1.0, "num_gpus": 0.0}

    gpu = expand({**data, "resources": {"num_cpus": 1, "num_gpus": 0.25}}, path=tmp_path / "s.yaml")
    assert gpu.seeds_per_trial == 5  # the GPU default: all of a cell's seeds in one task
    assert [len(task) for task in gpu.tasks][:2] == [5, 1]
    assert gpu.task_resources(5, node_cpus=16.0) == {"num_cpus": 5.0, "num_gpus": 1.0}
    assert gpu.task_resources(2) == {"num_cpus": 2.0, "num_gpus": 0.5}

    scaled = {**data, "seeds_per_trial": 3, "scales": {"cpu": {"seeds_per_trial": 1}}}
    assert expand(scaled, path=tmp_path / "s.yaml").seeds_per_trial == 3
    assert expand(scaled, path=tmp_path / "s.yaml", scale="cpu").seeds_per_trial == 1
    with pytest.raises(ValueError, match=r"^scales.cpu.seeds_per_trial=0 is invalid; allowed: an"):
        expand(
            {**scaled, "scales": {"cpu": {"seeds_per_trial": 0}}},
            path=tmp_path / "s.yaml",
            scale="cpu",
        )


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"sedes": 2}, "unknown key 'sedes' in sweep file s.yaml; allowed: name, description"),
        (
            {"variants": ["mombaa"]},
            "unknown preset 'mombaa'; allowed: momba, momba-fast, momba-cpu, momba-xqc, "
            "momba-xqc-cpu, capql",
        ),
        ({"variants": [{"preset": "momba", "lr": 1}]}, "unknown key 'lr' in variants[0]"),
        ({"variants": ["momba", "momba"]}, "variants share the label 'momba'"),
        ({"set": {"seed": 1}}, "'seed' is set by the sweep itself; use seeds:"),
        ({"set": {"critic.widht": 8}}, "unknown config key 'critic.widht'; allowed:"),
        ({"set": {"agent.critic_loss": "huber"}}, "agent.critic_loss='huber' is invalid"),
        ({"set": {"eval_prefs": 0}}, "variant momba: eval_prefs=0 is invalid"),
        ({"envs": ["momba/Nope-v0"]}, "envs:"),
        ({"steps": -5}, "steps=-5 is invalid; allowed: an integer > 0"),
        ({"resources": {"gpus": 1}}, "unknown key 'gpus' in resources; allowed: num_cpus"),
        ({"scales": {"cpu": {"step": 10}}}, "unknown key 'step' in scales.cpu; allowed: envs"),
    ],
)
def test_spec_errors_are_one_line(tmp_path, change, message):
    with pytest.raises(ValueError) as info:
        expand({**TINY, **change}, path=tmp_path / "s.yaml")
    assert message in str(info.value) and "\n" not in str(info.value)


def test_unknown_scale_lists_the_scales(tmp_path):
    path = write_yaml(tmp_path / "s.yaml", {**TINY, "scales": {"cpu": {"steps": 10}}})
    with pytest.raises(ValueError, match=r"unknown scale 'gpu'; allowed: cpu$"):
        load_sweep(path, scale="gpu")


def test_dry_run_prints_trials_and_bad_files_exit_2(tmp_path, capsys):
    path = write_yaml(tmp_path / "s.yaml", TINY)
    assert cli("sweep", str(path), "--root", str(tmp_path / "r"), "--dry-run") == 0
    out = capsys.readouterr().out
    assert "8 trials" in out and "capql/momba-HalfCheetah-v4/seed_1" in out and "8 new" in out
    assert not (tmp_path / "r").exists()
    root = str(tmp_path / "r")
    assert cli("sweep", str(path), "--root", root, "--dry-run", "--only", "capql") == 0
    out = capsys.readouterr().out
    trial_lines = [line.split()[0] for line in out.splitlines() if line.startswith("  ")]
    assert "4 trials" in out and "4 new" in out and len(trial_lines) == 4
    assert all(line.startswith("capql/") for line in trial_lines)
    sub = load_sweep(path, root=tmp_path / "r").select(variants=["capql"])
    full = load_sweep(path, root=tmp_path / "r")
    assert sub.trials == [t for t in full.trials if t.config.label == "capql"]  # same order
    assert cli("sweep", str(path), "--dry-run", "--only", "capql,mlp") == 2
    err = capsys.readouterr().err.strip()
    assert err == "momba sweep: error: --only 'mlp' is not in sweep tiny; allowed: momba, capql"
    assert cli("sweep", str(path), "--dry-run", "--only", ",") == 2
    assert "--only names nothing; allowed: momba, capql" in capsys.readouterr().err
    bad = write_yaml(tmp_path / "bad.yaml", {**TINY, "variants": ["nope"]})
    assert cli("sweep", str(bad), "--dry-run") == 2
    assert "momba sweep: error: variants[0]: unknown preset 'nope'" in capsys.readouterr().err


def test_select_by_env_and_seed_keeps_the_full_sweeps_trials(tmp_path, capsys):
    path = write_yaml(tmp_path / "s.yaml", {**TINY, "seeds_per_trial": 2})
    full = load_sweep(path, root=tmp_path / "r")
    sub = full.select(envs=["momba/HalfCheetah-v4"], seeds=[1])
    assert [t.id for t in sub.trials] == [
        "momba/momba-HalfCheetah-v4/seed_1",
        "capql/momba-HalfCheetah-v4/seed_1",
    ]
    assert all(t in full.trials for t in sub.trials)  # same configs and folders
    # momba trains seeds together: seed 1 alone is now a task of its own
    assert [len(task) for task in full.tasks if task[0].config.label == "momba"] == [2, 2]
    assert [[t.config.seed for t in task] for task in sub.tasks] == [[1], [1]]
    argv = ("sweep", str(path), "--root", str(tmp_path / "r"), "--dry-run")
    assert cli(*argv, "--envs", "momba/Walker2d-v4", "--seeds", "0-1", "--only", "capql") == 0
    out = capsys.readouterr().out
    trial_lines = [line.split()[0] for line in out.splitlines() if line.startswith("  ")]
    assert trial_lines == ["capql/momba-Walker2d-v4/seed_0", "capql/momba-Walker2d-v4/seed_1"]
    assert not (tmp_path / "r").exists()
    for flag, value, message in (
        (
            "--envs",
            "momba/Hopper-v4",
            "--envs 'momba/Hopper-v4' is not in sweep tiny; "
            "allowed: momba/Walker2d-v4, momba/HalfCheetah-v4",
        ),
        ("--seeds", "1,5", "--seeds 5 is not in sweep tiny; allowed: 0, 1"),
        ("--seeds", "-1", "--seeds='-1' is invalid; allowed: a count (10)"),
        ("--envs", " , ", "--envs names nothing; allowed: momba/Walker2d-v4"),
    ):
        assert cli(*argv, flag, value) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("momba sweep: error: " + message) and "\n" not in err


# ------------------------------------------------------------------ on Ray


@pytest.fixture(scope="module")
def ray_session():
    import logging

    import ray

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    with warnings.catch_warnings():  # Ray forks and execs at once: safe with JAX's threads
        warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called")
        ray.init(
            num_cpus=2,
            include_dashboard=False,
            log_to_driver=False,
            logging_level=logging.WARNING,
            object_store_memory=100 * 1024**2,
        )
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def finished(ray_session, tmp_path_factory):
    """The tiny sweep, run to the end once: (sweep file, results root, result)."""
    base = tmp_path_factory.mktemp("sweep")
    path = write_yaml(base / "tiny.yaml", TINY)
    t0 = time.perf_counter()
    result = run_sweep(path, root=base / "root", progress=False)
    print(f"tiny sweep: {time.perf_counter() - t0:.1f} s")
    return path, base / "root", result


@pytest.mark.slow
def test_tiny_sweep_runs_every_trial(finished):
    path, root, result = finished
    assert result.ok and result.counts() == {"finished": 8, "trained": 8}
    status = json.loads((root / "sweep.json").read_text())
    assert status["counts"] == {"finished": 8}
    ids = {t["id"] for t in status["trials"]}
    assert ids == {
        f"{label}/{env}/seed_{seed}"
        for label in ("momba", "capql")
        for env in ("momba-Walker2d-v4", "momba-HalfCheetah-v4")
        for seed in (0, 1)
    }
    for o in result.outcomes:
        folder = o.trial.folder
        meta = read_checkpoint_meta(folder / "checkpoint.npz")
        assert meta["finished"] and meta["step"] == 400 and o.final["step"] == 400
        stored = json.loads((folder / "config.json").read_text())["config"]
        assert stored == o.trial.config.to_dict()
        assert sorted(p.name for p in (folder / "fronts").iterdir()) == [
            "step_000000000.npz",
            "step_000000200.npz",
            "step_000000400.npz",
        ]


@pytest.mark.slow
def test_rerun_recomputes_nothing(finished):
    path, root, _ = finished
    before = snapshot(root)
    result = run_sweep(path, root=root, progress=False)
    assert result.counts() == {"finished": 8, "skipped": 8}
    after = snapshot(root)
    after.pop("sweep.json"), before.pop("sweep.json")
    assert after == before


def _trial_process(trial_id: str) -> psutil.Process | None:
    """The Ray worker running a trial (Ray titles it ``ray::<task name>``)."""
    for proc in psutil.process_iter(["cmdline"]):
        title = " ".join(proc.info["cmdline"] or []).strip()
        if title == f"ray::momba-trial {trial_id}":
            return proc
    return None


def _kill_mid_run(folder: Path, trial_id: str, timeout: float = 600.0) -> int:
    """SIGKILL the worker of a trial once it has written a mid-run checkpoint (past step 0:
    every run checkpoints its initial state first)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if (folder / "checkpoint.npz").is_file():
            meta = read_checkpoint_meta(folder / "checkpoint.npz")
            assert not meta["finished"], "the trial finished before it could be killed"
            if int(meta["step"]) == 0:
                time.sleep(0.01)
                continue
            proc = _trial_process(trial_id)
            if proc is not None:
                proc.kill()
                return int(meta["step"])
        time.sleep(0.01)
    raise AssertionError(f"{trial_id} wrote no checkpoint in {timeout} s")


@pytest.mark.slow
def test_interrupted_sweep_resumes_retries_and_reports(finished, tmp_path, capsys):
    """A killed worker is retried and resumes bit-identically; a broken trial is reported."""
    path, done, _ = finished
    root = tmp_path / "root"
    shutil.copytree(done, root)
    killed, fresh, broken = (
        "momba/momba-Walker2d-v4/seed_1",
        "capql/momba-HalfCheetah-v4/seed_1",
        "capql/momba-Walker2d-v4/seed_0",
    )
    shutil.rmtree(root / killed)
    shutil.rmtree(root / fresh)
    record = json.loads((root / broken / "config.json").read_text())
    record["config"]["eval_prefs"] = 5  # as if the sweep file had changed since it ran
    (root / broken / "config.json").write_text(json.dumps(record))
    untouched = {
        o.trial.id: snapshot(root / o.trial.id)
        for o in finished[2].outcomes
        if o.trial.id not in (killed, fresh)
    }

    out: list = []
    driver = threading.Thread(
        target=lambda: out.append(run_sweep(path, root=root, progress=False)), daemon=True
    )
    driver.start()
    killed_at = _kill_mid_run(root / killed, killed)
    driver.join(timeout=600)
    assert out, "the sweep did not finish"
    result = out[0]

    by_id = {o.trial.id: o for o in result.outcomes}
    assert 0 < killed_at < 400
    assert (by_id[killed].status, by_id[killed].action) == ("finished", "resumed")
    assert (by_id[fresh].status, by_id[fresh].action) == ("finished", "trained")
    assert by_id[broken].status == "failed"
    assert by_id[broken].error.startswith(f"{root / broken} holds a run of another config")
    assert "eval_prefs: 5 there, 4 here" in by_id[broken].error
    assert "\n" not in by_id[broken].error
    assert [o.action for o in result.outcomes].count("skipped") == 5
    for tid in (killed, fresh):  # identical to the uninterrupted runs of the first sweep
        assert_same_run(root / tid, done / tid)
    assert_nothing_lost([o.trial for o in result.outcomes if o.trial.id != broken])
    for tid, files in untouched.items():
        assert snapshot(root / tid) == files, tid
    status = json.loads((root / "sweep.json").read_text())
    assert status["counts"] == {"failed": 1, "finished": 7}
    entry = next(t for t in status["trials"] if t["id"] == broken)
    assert entry["status"] == "failed" and "another config" in entry["traceback"]

    # The command line reports the failed trial and exits 1; nothing else runs again.
    assert cli("sweep", str(path), "--root", str(root), "--no-progress") == 1
    captured = capsys.readouterr()
    assert "7/8 trials finished (7 skipped)" in captured.out
    assert f"1 trials failed:\n  {broken}: {root / broken} holds a run" in captured.err


@pytest.mark.slow
def test_second_driver_on_one_root_is_refused(finished):
    import fcntl

    path, root, _ = finished
    with open(root / ".sweep.lock", "a+") as f:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(ValueError, match="another momba sweep is running on"):
            run_sweep(path, root=root, progress=False)


@pytest.mark.slow
def test_killed_driver_then_rerun(finished, tmp_path):
    """SIGKILL the whole driver (and its local Ray) mid-sweep; the rerun finishes the rest.

    No step races a checkpoint: the test reads folder states only through their atomic
    files, and waits for the killed session's workers (each holds its trial's lock until it
    dies) before it looks at what they left; the rerun's tasks would wait for them too.
    """
    path, done, _ = finished
    root = tmp_path / "root"
    trials = load_sweep(path, root=root).trials
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    code = (
        "import argparse, sys\n"
        "from momba.experiments import add_parser\n"
        "p = argparse.ArgumentParser(); add_parser(p.add_subparsers(required=True))\n"
        "a = p.parse_args(sys.argv[1:]); sys.exit(a.handler(a))\n"
    )
    argv = [sys.executable, "-c", code, "sweep", str(path), "--root", str(root), "--no-progress"]
    driver = subprocess.Popen(argv, env=env, start_new_session=True)

    def states() -> dict[str, str]:
        out = {}
        for t in trials:
            with contextlib.suppress(ValueError):  # a folder being created
                out[t.id] = trial_state(t).state
        return out

    try:
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline:  # until one trial finished and another is mid-run
            now = states()
            if "finished" in now.values() and "started" in now.values():
                break
            assert driver.poll() is None, "the sweep ended before it could be killed"
            time.sleep(0.05)
        else:
            raise AssertionError("no trial finished in time")
    finally:
        os.killpg(driver.pid, signal.SIGKILL)
        driver.wait()
    locks = [lock_path(root, t.id) for t in trials]
    deadline = time.monotonic() + 120
    while any(trial_locked(p) for p in locks):  # the old workers end with their raylet
        assert time.monotonic() < deadline, "a killed session's worker still runs"
        time.sleep(0.05)
    left = states()
    assert "started" in left.values(), left
    finished_before = {tid: snapshot(root / tid) for tid, s in left.items() if s == "finished"}

    result = run_sweep(path, root=root, progress=False)
    assert result.ok
    actions = {o.trial.id: o.action for o in result.outcomes}
    for tid, state in left.items():
        expected = {"finished": "skipped", "started": "resumed", "new": "trained"}[state]
        assert actions[tid] == expected, tid
    for tid, files in finished_before.items():
        assert snapshot(root / tid) == files, tid
    assert_nothing_lost(trials)
    for o in result.outcomes:
        assert_same_run(root / o.trial.id, done / o.trial.id)


@pytest.mark.slow
def test_chunked_trial_is_resumed_per_seed_after_its_worker_dies(ray_session, tmp_path):
    """Two seeds in one task (``seeds_per_trial: 2``): kill the worker mid-run, Ray re-runs the
    task, each seed resumes from its own checkpoint, and both equal an uninterrupted run."""
    data = {**TINY, "envs": ["momba/Walker2d-v4"], "variants": ["momba"], "seeds_per_trial": 2}
    path = write_yaml(tmp_path / "chunk.yaml", data)
    reference = run_sweep(path, root=tmp_path / "reference", progress=False)
    assert reference.ok and reference.counts() == {"finished": 2, "trained": 2}

    root = tmp_path / "root"
    out: list = []
    driver = threading.Thread(
        target=lambda: out.append(run_sweep(path, root=root, progress=False)), daemon=True
    )
    driver.start()
    seed_0 = "momba/momba-Walker2d-v4/seed_0"
    killed_at = _kill_mid_run(root / seed_0, "momba/momba-Walker2d-v4/seed_0,1")
    driver.join(timeout=600)
    assert out, "the sweep did not finish"
    result = out[0]
    assert 0 < killed_at < 400
    assert result.ok and result.counts() == {"finished": 2, "resumed": 2}
    assert_nothing_lost(result.sweep.trials)
    for o in result.outcomes:
        assert_same_run(root / o.trial.id, tmp_path / "reference" / o.trial.id)


#: What each cell of sweeps/ablations_utd.yaml changes in momba-cpu, and nothing else.
UTD_CHANGES = {
    "momba-cpu": {},
    "momba-cpu-utd-2": {"agent.utd": 2},
    "momba-cpu-utd-4": {"agent.utd": 4},
}


def test_ablations_utd_sweep_cells_share_the_base_and_change_only_utd():
    """UTD 1/2/4 on momba-cpu: each cell changes only agent.utd, at the base's evaluation."""
    cpu = load_sweep(REPO / "sweeps/ablations_utd.yaml", scale="cpu")
    assert cpu.labels == list(UTD_CHANGES)
    assert cpu.envs == ["momba/Walker2d-v4", "momba/Ant-v4"] and cpu.seeds == [0, 1, 2]
    assert len(cpu.trials) == 18 and cpu.root == Path("runs/ablations_utd-cpu")
    assert {(t.config.steps, t.config.eval_every, t.config.eval_prefs) for t in cpu.trials} == {
        (20_000, 5_000, 100)
    }
    # that the base is the benchmark's trial: test_ablations_base_is_the_benchmark_s_momba_cpu
    for t in cpu.trials:
        assert changes_from_base(cpu, t) == UTD_CHANGES[t.config.label], t.id
