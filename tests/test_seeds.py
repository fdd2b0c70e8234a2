"""Many seeds in one process: a vmap-ed update over stacked agent states."""

import argparse

import numpy as np
import pytest
from conftest import tiny_config
from test_training import InterruptAt

from momba.cli import main, parse_seeds
from momba.config import parse_seeds as config_seeds
from momba.training.checkpoint import load_checkpoint
from momba.training.loop import Trainer, resume_seeds, seed_folders, train, train_seeds
from momba.training.run_folder import TIMING_COLUMNS, RunFolder

TIMING = set(TIMING_COLUMNS)
#: Relative tolerance of a seed trained beside others vs alone. XLA's CPU kernels for a
#: batched matmul (seed axis 2) and a plain one (one seed) sum float32 products in different
#: orders: one update differs from
#: the single-seed one by ~1 ulp (6e-8 measured), and the MuJoCo rollouts the policy drives
#: carry that on. Over a few hundred steps the metrics agree to ~1e-6 (measured); 1e-4
#: leaves room, and is still far below the change from any other seed or config.
RTOL = 1e-4


def comparable(rows):
    return [{k: v for k, v in row.items() if k not in TIMING} for row in rows]


def assert_rows_close(got, want):
    assert [r["step"] for r in got] == [r["step"] for r in want]
    for a, b in zip(got, want, strict=True):
        assert a.keys() == b.keys()
        for key in a:
            if key in TIMING:
                continue
            if key in ("step", "episodes", "cardinality"):
                assert a[key] == b[key], key
            else:
                np.testing.assert_allclose(a[key], b[key], rtol=RTOL, atol=1e-6, err_msg=key)


@pytest.fixture(scope="module")
def two_seeds(tmp_path_factory):
    """Seeds 3 and 4 of the tiny run trained together, with their run folders."""
    outs = seed_folders(tmp_path_factory.mktemp("multi"), [3, 4])
    return outs, train_seeds(tiny_config(), [3, 4], outs, progress=False)


def test_two_seeds_together_equal_each_seed_alone(tiny, two_seeds):
    outs, together = two_seeds
    alone = [train(tiny(seed=seed), progress=False) for seed in (3, 4)]
    for got, want in zip(together, alone, strict=True):
        assert_rows_close(got.rows, want.rows)
        np.testing.assert_allclose(
            got.front.episode_returns, want.front.episode_returns, rtol=RTOL, atol=1e-3
        )
    # the seeds really differ, so the comparison above could fail on a mix-up
    assert together[0].rows[-1]["eum"] != pytest.approx(together[1].rows[-1]["eum"], rel=1e-2)
    # each seed's folder is a complete single-seed run folder
    for seed, out, result in zip((3, 4), outs, together, strict=True):
        folder = RunFolder(out)
        assert folder.read_config()["seed"] == seed
        assert [r["step"] for r in folder.read_metrics()] == [0, 200, 400]
        assert folder.read_front()["returns"].shape == (4, 2)
        assert folder.checkpoint_path.is_file() and (out / "front.png").is_file()
        assert result.run_dir == out


@pytest.mark.slow  # an end-to-end training or an export: the slow tier
def test_interrupted_seeds_resume_from_their_own_checkpoints(tiny, tmp_path, two_seeds):
    reference = two_seeds[1]

    outs = seed_folders(tmp_path / "run", [3, 4])
    # after the step-200 evaluation, mid-episode for both seeds
    with pytest.raises(KeyboardInterrupt):
        train_seeds(tiny(), [3, 4], outs, progress=False, hooks=[InterruptAt(333)])
    steps = [load_checkpoint(RunFolder(out).checkpoint_path)[1]["step"] for out in outs]
    # each seed checkpointed at its own episode boundary: the resumed run must catch one up
    assert steps[0] != steps[1] and all(0 < s < 333 for s in steps), steps
    resumed = resume_seeds(outs, progress=False)
    for got, want in zip(resumed, reference, strict=True):
        assert comparable(got.rows) == comparable(want.rows)
        np.testing.assert_array_equal(got.front.episode_returns, want.front.episode_returns)
    # one joint clock: both seeds' evaluations are off its training time, over both sessions
    rows = [RunFolder(out).read_metrics() for out in outs]
    for own in rows:
        assert np.all(np.diff([r["train_s"] for r in own]) > 0)
    last = rows[1][-1]  # seed 4 is evaluated last at step 400
    evaluated = sum(r["eval_s"] for own in rows for r in own)
    assert last["wall_s"] - last["train_s"] == pytest.approx(evaluated, abs=0.02)


def test_seeds_must_share_the_config(tiny):
    with pytest.raises(ValueError, match="differ in steps; allowed: configs that differ only"):
        Trainer([tiny(seed=1), tiny(seed=2, steps=300)], [None, None], progress=False)
    with pytest.raises(ValueError, match=r"seeds \[1, 1\] repeat"):
        Trainer([tiny(seed=1), tiny(seed=1)], [None, None], progress=False)


def test_parse_seeds_one_parser_for_cli_and_sweep_files():
    assert config_seeds(3) == [0, 1, 2]  # a count (sweep files)
    assert config_seeds([5, 1]) == [5, 1]
    assert config_seeds("2-4") == [2, 3, 4]
    assert config_seeds("0,3,5-7") == [0, 3, 5, 6, 7]
    assert config_seeds("4") == [4]  # a string names seeds, never a count
    for bad in (0, "4-2", [1, 1], "x", "-2", "1,1", True, []):
        with pytest.raises(ValueError, match="seeds"):
            config_seeds(bad)
    assert parse_seeds("0-3") == [0, 1, 2, 3]  # the CLI's argparse type
    with pytest.raises(argparse.ArgumentTypeError, match="--seeds='3-1' is invalid; allowed"):
        parse_seeds("3-1")


@pytest.mark.slow
def test_cli_seeds_writes_one_folder_per_seed_and_resumes_them(tmp_path, capsys):
    out = tmp_path / "multi"
    flags = ["--steps", "120", "--eval-every", "120", "--eval-prefs", "2", "--eval-episodes", "1"]
    flags += ["--set", "learning_starts=100", "--set", "agent.actor.width=8"]
    flags += ["--set", "agent.critic.width=8", "--set", "agent.num_atoms=11"]
    flags += ["--set", "agent.batch_size=8", "--no-progress", "--env", "momba/Swimmer-v4"]
    assert main(["train", "--seeds", "0-1", "--out", str(out), *flags]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["seed_0", "seed_1"]
    assert capsys.readouterr().out.count("run folder:") == 2
    before = [(out / f"seed_{k}" / "metrics.csv").read_bytes() for k in (0, 1)]
    assert main(["train", "--resume", str(out), "--no-progress"]) == 0  # finished: no-op
    assert [(out / f"seed_{k}" / "metrics.csv").read_bytes() for k in (0, 1)] == before
    assert main(["train", "--resume", str(tmp_path), "--no-progress"]) == 2
    assert "is not a momba run folder" in capsys.readouterr().err
