"""Archiving finished runs' small files into a committable results tree."""

import dataclasses

import numpy as np

from momba.config import Config
from momba.experiments.archive import archive, main
from momba.report.collect import collect, read_run
from momba.training.checkpoint import save_checkpoint
from momba.training.run_folder import RunFolder


def _run(root, seed, last_step, hv):
    config = Config(algo="gpi-ls", label="gpi-ls", env_id="momba/Hopper-v4", seed=seed)
    config = dataclasses.replace(config, steps=1000, eval_every=500)
    folder = RunFolder(root / "gpi-ls" / f"seed_{seed}")
    folder.create(config.to_dict(), "test")
    rows = []
    for step in range(0, last_step + 1, 500):
        rows.append({"step": step, "hv": hv * (1 + step / 1000), "eum": 1.0})
        folder.write_front(step, {"returns": np.full((3, 2), float(step + seed))})
    folder.write_metrics(rows)
    (folder.path / "buffer").mkdir()
    (folder.path / "buffer" / "segment_000000000.npz").write_bytes(b"large")
    (folder.path / "front.png").write_bytes(b"png")
    return folder


def test_archive_copies_finished_runs_small_files_only(tmp_path, capsys):
    src, dst = tmp_path / "runs", tmp_path / "results"
    _run(src, 0, 1000, 10.0)
    _run(src, 1, 1000, 30.0)
    _run(src, 2, 500, 99.0)  # unfinished: left out
    changed = archive(src, dst)
    assert sorted(p.name for p in changed) == ["seed_0", "seed_1"]
    files = sorted(str(p.relative_to(dst)) for p in dst.rglob("*") if p.is_file())
    assert files == [
        f"gpi-ls/seed_{s}/{name}"
        for s in (0, 1)
        for name in (
            "config.json",
            "fronts/step_000000000.npz",
            "fronts/step_000000500.npz",
            "fronts/step_000001000.npz",
            "metrics.csv",
        )
    ]
    # the report reads the copy exactly as the original: final HV 20 and 60, mean 40
    (group,) = collect(dst).groups.values()
    assert group.seeds == [0, 1]
    assert group.final("hv").tolist() == [20.0, 60.0]
    assert next(iter(collect(src).groups.values())).final("hv").tolist() == [20.0, 60.0]
    # unchanged files are not rewritten; the CLI says how many folders it wrote
    assert archive(src, dst) == []
    assert main([str(src), str(dst)]) == 0
    assert "0 run folder(s) written" in capsys.readouterr().out
    assert main([str(tmp_path / "absent"), str(dst)]) == 2
    assert "absent is not a folder" in capsys.readouterr().err


def test_a_momba_run_copied_without_its_checkpoint_is_complete_for_the_report(tmp_path):
    config = dataclasses.replace(Config(env_id="momba/Hopper-v4"), steps=1000, eval_every=500)
    src = RunFolder(tmp_path / "runs" / "momba" / "seed_0")
    src.create(config.to_dict(), "test")
    rows = [{"step": s, "hv": float(s), "eum": 1.0} for s in (0, 500, 1000)]
    src.write_metrics(rows)
    for row in rows:
        src.write_front(row["step"], {"returns": np.zeros((3, 2))})
    save_checkpoint(
        src.checkpoint_path,
        {},
        {"config": config.to_dict(), "step": 1000, "rows": rows, "finished": True},
    )
    (copy,) = archive(tmp_path / "runs", tmp_path / "results")
    assert not (copy / "checkpoint.npz").exists()
    # no agent in the copy: never finished for resume, but its results are complete
    assert RunFolder(copy).state().state == "started"
    run = read_run(copy)
    assert run.finished and run.hv.tolist() == [0.0, 500.0, 1000.0]
    # a copy whose evaluations stop short of the budget stays unfinished
    short = RunFolder(tmp_path / "short")
    short.create(config.to_dict(), "test")
    short.write_metrics(rows[:2])
    assert not read_run(short.path).finished
