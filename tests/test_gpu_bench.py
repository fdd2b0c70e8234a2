"""``bench/gpu.py``, the prepared accelerator benchmark: its numbers, JSON and budget guard."""

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def gpu(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    import bench.gpu

    return bench.gpu


# about 70 s of CPU (compiles, and the agent's eager init): too long for the default run
@pytest.mark.slow
def test_quick_run_measures_every_n_and_the_training(gpu, tmp_path, capsys):
    from bench.update import update_flops

    out = tmp_path / "gpu.json"
    record = gpu.main(["--quick", "--seeds", "1", "2", "--steps", "150", "--out", str(out)])
    assert json.loads(out.read_text()) == record
    assert record["device_kind"] == "cpu" and record["size"] == "quick (tiny)"
    flops = update_flops(gpu.paper_agent(quick=True))
    peak = record["matmul_gflops"]
    assert [u["seeds"] for u in record["updates"]] == [1, 2]
    for u in record["updates"]:
        n, ms = u["seeds"], u["ms_per_update"]
        assert ms > 0 and u["ms_per_seed"] == pytest.approx(ms / n, abs=1e-4)
        assert u["floor_ms"] == pytest.approx(1e3 * n * flops / (peak * 1e9), rel=1e-3, abs=1e-4)
        assert u["ratio_to_floor"] == pytest.approx(ms / u["floor_ms"], rel=2e-3)
    t = record["training"]
    assert t["steps_done"] == 150 and not t["cut_by_budget"]
    assert t["learning_from_step"] == 125  # learning_starts 100, then half the learning steps
    assert t["steps_per_s_learning"] > 0
    assert t["steps_per_s_overall"] == pytest.approx(150 / t["train_s"], rel=0.01)
    printed = capsys.readouterr().out
    assert printed.startswith("device: cpu (cpu, jax ") and "150 steps:" in printed

    # a budget spent before the first update: every N skipped, the training cut at once
    record = gpu.main(["--quick", "--seeds", "1", "--budget-s", "0.001", "--out", str(out)])
    assert record["updates"] == [{"seeds": 1, "skipped": "budget"}]
    assert record["training"]["cut_by_budget"] and record["training"]["steps_done"] == 1
    assert "skipped (budget)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--steps", "0"], "--steps 0 is invalid; allowed: at least 1"),
        (["--seeds", "1", "0"], "--seeds 0 is invalid"),
        (["--budget-s", "-3"], "--budget-s -3 is invalid"),
    ],
)
def test_bad_flags_are_one_line_errors(gpu, tmp_path, capsys, flags, message):
    with pytest.raises(SystemExit) as info:
        gpu.main([*flags, "--out", str(tmp_path / "x.json")])
    assert info.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_budget_guard_and_table_without_measuring(gpu):
    agent = gpu.paper_agent(quick=False)
    assert agent.config.batch_size == 256 and agent.obs_dim == 11 and agent.action_dim == 3
    skipped = gpu.measure_updates(agent, [1, 4], 3, 100.0, give_up=0.0)  # deadline passed
    assert skipped == [{"seeds": 1, "skipped": "budget"}, {"seeds": 4, "skipped": "budget"}]
    record = {
        "device_kind": "NVIDIA H100 80GB HBM3",
        "platform": "gpu",
        "jax_version": "0.0",
        "size": "paper",
        "batch_size": 256,
        "matmul_gflops": 51234.5,
        "updates": [
            {"seeds": 2, "ms_per_update": 3.5, "ms_per_seed": 1.75, "ratio_to_floor": 41.0},
            *skipped[1:],
        ],
        "training": {
            "env_id": "momba/Hopper-v4",
            "steps": 20000,
            "steps_done": 12000,
            "steps_per_s_learning": 210.04,
            "learning_from_step": 700,
            "steps_per_s_overall": 150.5,
            "train_s": 79.7,
            "cut_by_budget": True,
        },
        "seconds": 470.2,
        "budget_s": 480.0,
    }
    lines = gpu.table(record).splitlines()
    assert lines[0] == "device: NVIDIA H100 80GB HBM3 (gpu, jax 0.0)"
    assert "51234.5 GFLOP/s" in lines[1]
    assert lines[4].split() == ["2", "3.500", "1.750", "41.00"]
    assert lines[5].split() == ["4", "skipped", "(budget)"]
    assert "cut by the budget at step 12000: 210.0 steps/s learning" in lines[6]
    assert lines[7] == "total 470 s of a 480 s budget"


def test_update_dots_trace_every_matmul_of_the_update_and_time_them(monkeypatch):
    """bench/update.py's own-shape floor: the traced dots' FLOPs are the analytic count's.

    ``update_flops`` counts forward, backward (2x) and target passes by hand; the traced
    dots add the C51 projection's one product and lack the unneeded input gradient of each
    network's first layer, so the two agree to well under 1 %. A UTD-2 step (a scan of
    length 2) traces every dot twice.
    """
    import dataclasses

    monkeypatch.syspath_prepend(str(ROOT))
    from bench.gpu import QUICK_AGENT
    from bench.update import random_batch, time_dots, traced_flops, update_dots, update_flops
    from momba.agent import Agent

    def agent(utd):
        config = dataclasses.replace(QUICK_AGENT, utd=utd)
        return Agent(config, 11, (-1.0,) * 3, (1.0,) * 3, 2)

    one, two = agent(1), agent(2)
    b = one.config.batch_size
    dots = update_dots(one.train_step, one.init(0), random_batch(one, (1, b)))
    traced = traced_flops(dots)
    assert traced == pytest.approx(update_flops(one), rel=0.01)
    assert traced != update_flops(one)  # traced, not the analytic formula again
    twice = update_dots(two.train_step, two.init(0), random_batch(two, (2, b)))
    assert len(twice) == 2 * len(dots)
    assert time_dots(dots[:4], repeats=2) > 0
