"""Checkpoint format 2: the replay buffer in append-only segment files beside the state file.

The first tests work on a :class:`ReplayBuffer` and :func:`write_checkpoint` alone (fast):
incremental writes, crashes injected at every point of a write, damaged and missing segments,
format-1 checkpoints. The last ones train: a run whose checkpoint writes crash at each point,
and a run folder rewritten in the format-1 layout, both resume bit-identical to an
uninterrupted run.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_training_seconds

from momba.agent import ReplayBuffer
from momba.training.checkpoint import (
    BUFFER_DIR,
    CHECKPOINT_NAME,
    CHECKPOINT_VERSION,
    SEGMENT_ROWS,
    CheckpointError,
    load_checkpoint,
    read_checkpoint,
    read_checkpoint_meta,
    write_checkpoint,
)
from momba.training.run_folder import TIMING_COLUMNS, RunFolder

OBS, ACT, REW = 11, 3, 2


class CrashError(Exception):
    """The injected crash."""


def crash_at(point: str, nth: int = 1):
    """A fault hook that raises at the ``nth`` time ``point`` is reached."""
    seen = {"n": 0}

    def hook(where: str) -> None:
        if where == point:
            seen["n"] += 1
            if seen["n"] == nth:
                raise CrashError(f"{point} #{nth}")

    return hook


def add_transitions(buffer: ReplayBuffer, n: int, rng: np.random.Generator) -> None:
    """``n`` synthetic transitions: episodes of 1-20 steps, the last one ending an episode.

    As in training, where checkpoints are taken at episode boundaries: the newest row at
    each checkpoint ends an episode, and its link is set only by the next add.
    """
    obs = getattr(buffer, "_test_obs", rng.normal(size=OBS).astype(np.float32))
    for k in range(n):
        next_obs = rng.normal(size=OBS).astype(np.float32)
        terminated = rng.uniform() < 0.05
        buffer.add(obs, rng.normal(size=ACT), rng.normal(size=REW), next_obs, terminated, [0.5] * 2)
        ended = terminated or rng.uniform() < 0.1 or k == n - 1
        obs = rng.normal(size=OBS).astype(np.float32) if ended else next_obs
    buffer._test_obs = obs


def snapshot(buffer: ReplayBuffer) -> dict[str, np.ndarray]:
    """Everything that decides what the buffer samples."""
    rows = np.arange(buffer.size)
    out = {"obs": buffer.obs[: buffer.size].copy(), "next_obs": buffer.next_obs(rows)}
    out |= {k: v[: buffer.size].copy() for k, v in buffer.data.items()}
    out["counters"] = np.array([buffer.size, buffer.cursor, buffer.added])
    out["rng"] = np.array(json.dumps(buffer.rng.bit_generator.state))
    return out


def assert_same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def reread(folder: Path, capacity: int) -> ReplayBuffer:
    buffer = ReplayBuffer(capacity, OBS, ACT, REW, seed=123)  # another seed: restored too
    read_checkpoint(folder, buffer)
    return buffer


def save(folder: Path, buffer: ReplayBuffer, segment_rows: int = 16, fault=None) -> int:
    meta = {"step": buffer.added}
    arrays = {"agent/w": np.arange(4.0)}
    return write_checkpoint(folder, arrays, meta, buffer, segment_rows=segment_rows, fault=fault)


def buffer_files(folder: Path) -> list[str]:
    return sorted(p.name for p in (folder / BUFFER_DIR).iterdir())


def assert_one_copy(folder: Path) -> dict:
    """The buffer folder holds exactly the segments the state file names, and they hold the
    buffer's rows plus at most the overwritten part of the oldest one."""
    layout = read_checkpoint_meta(folder / CHECKPOINT_NAME)["buffer"]
    segments = layout["segments"]
    assert buffer_files(folder) == sorted(g["file"] for g in segments)
    total = sum(g["rows"] for g in segments)
    assert 0 <= total - layout["size"] < max(segments[0]["rows"], 1) if segments else True
    return layout


def test_incremental_writes_restore_the_buffer_exactly(tmp_path):
    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(100, OBS, ACT, REW, seed=1)
    row_bytes = 4 * (OBS + ACT + REW + 1 + 2)
    # a few rows, no adds, one 16-row piece, several pieces, to the ring's end, wrapping,
    # from the ring's start, more than the ring
    for n in (7, 0, 9, 30, 54, 9, 7, 45, 250, 1, 16):
        add_transitions(buffer, n, rng)
        buffer.sample(1, 4)  # the sampling generator moves: its state is checkpointed too
        written = save(tmp_path, buffer)
        restored = reread(tmp_path, 100)
        assert_same(snapshot(restored), snapshot(buffer))
        for a, b in zip(restored.sample(2, 64), buffer.sample(2, 64), strict=True):
            np.testing.assert_array_equal(a, b)
        # only the new rows are written, with their episodes' final observations, in pieces
        # of 16 rows (each an .npz of 8 members: ~2.5 kB of headers)
        state_bytes = (tmp_path / CHECKPOINT_NAME).stat().st_size
        rows, pieces = min(n, 100), -(-min(n, 100) // 16)
        assert rows * row_bytes <= written - state_bytes <= 1.3 * rows * row_bytes + pieces * 3000
        layout = assert_one_copy(tmp_path)  # overwritten segments are gone
    assert layout["size"] == 100 and layout["save"] == 11
    # keep adding after a restore: the links continue as in the original
    restored._test_obs = buffer._test_obs
    add_transitions(buffer, 5, np.random.default_rng(9))
    add_transitions(restored, 5, np.random.default_rng(9))
    assert_same(snapshot(restored), snapshot(buffer))


def test_bytes_per_checkpoint_do_not_grow_with_the_buffer(tmp_path):
    written = {}
    for capacity in (500, 20_000):
        rng, folder = np.random.default_rng(0), tmp_path / str(capacity)
        buffer = ReplayBuffer(capacity, OBS, ACT, REW, seed=1)
        add_transitions(buffer, capacity, rng)
        save(folder, buffer, segment_rows=SEGMENT_ROWS)
        add_transitions(buffer, 256, rng)
        written[capacity] = save(folder, buffer, segment_rows=SEGMENT_ROWS)
    # 256 rows either way (their episodes' final observations differ a little)
    assert 0.98 * written[500] < written[20_000] < 1.02 * written[500], written


@pytest.mark.parametrize("point", ["segment", "before-state", "after-state"])
def test_a_crash_anywhere_in_a_write_leaves_a_consistent_folder(tmp_path, point):
    rng = np.random.default_rng(1)
    buffer = ReplayBuffer(64, OBS, ACT, REW, seed=1)
    add_transitions(buffer, 150, rng)  # the ring has wrapped
    save(tmp_path, buffer)
    committed = snapshot(buffer)
    add_transitions(buffer, 40, rng)  # overwrites rows the committed checkpoint still uses
    with pytest.raises(CrashError):
        save(tmp_path, buffer, fault=crash_at(point, nth=2 if point == "segment" else 1))
    # what a kill -9 leaves besides: a half-written temporary segment and state file
    (tmp_path / BUFFER_DIR / "segment_000002_002.npz.tmp").write_bytes(b"PK\x03\x04half")
    (tmp_path / (CHECKPOINT_NAME + ".tmp")).write_bytes(b"PK\x03")
    restored = reread(tmp_path, 64)
    # the state file is the commit point: before it the old checkpoint, after it the new one
    assert_same(snapshot(restored), snapshot(buffer) if point == "after-state" else committed)
    # the next checkpoint of the restored buffer is clean and complete again
    add_transitions(restored, 10, rng)
    save(tmp_path, restored)
    assert_same(snapshot(reread(tmp_path, 64)), snapshot(restored))
    assert_one_copy(tmp_path)


def test_a_damaged_or_missing_segment_is_a_one_line_error_naming_the_file(tmp_path):
    buffer = ReplayBuffer(64, OBS, ACT, REW, seed=1)
    add_transitions(buffer, 64, np.random.default_rng(2))
    save(tmp_path, buffer)
    good = tmp_path.parent / "good"
    shutil.copytree(tmp_path, good)

    def error(damage) -> str:
        shutil.rmtree(tmp_path)
        shutil.copytree(good, tmp_path)
        segment = tmp_path / BUFFER_DIR / buffer_files(tmp_path)[1]
        damage(segment)
        with pytest.raises(CheckpointError) as info:
            reread(tmp_path, 64)
        message = str(info.value)
        assert "\n" not in message and str(segment) in message, message
        return message

    assert "is missing" in error(lambda p: p.unlink())
    truncated = error(lambda p: p.write_bytes(p.read_bytes()[:300]))
    assert "is corrupt (not a complete .npz archive" in truncated

    def flip(path: Path) -> None:
        raw = bytearray(path.read_bytes())
        raw[len(raw) // 3] ^= 0xFF  # inside the obs member's data
        path.write_bytes(bytes(raw))

    assert "CRC-32" in error(flip)

    def fewer_rows(path: Path) -> None:
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
        arrays["obs"] = arrays["obs"][:-1]
        np.savez(path, **arrays)

    assert "has obs of shape (15, 11) float32; needs (16, 11) float32" in error(fewer_rows)
    not_zip = error(lambda p: p.write_bytes(b"hello"))
    assert "is corrupt" in not_zip


def format1_checkpoint(buffer: ReplayBuffer, meta: dict, agent: dict, path: Path) -> None:
    """Write ``path`` in the format-1 layout (buffer rows inside, ``next_obs`` written out)."""
    rows = np.arange(buffer.size)
    arrays = dict(agent)
    arrays["buffer/obs"] = buffer.obs[: buffer.size]
    arrays["buffer/action"] = buffer.data["action"][: buffer.size]
    arrays["buffer/reward"] = buffer.data["reward"][: buffer.size]
    arrays["buffer/next_obs"] = buffer.next_obs(rows)
    arrays["buffer/terminated"] = buffer.data["terminated"][: buffer.size]
    arrays["buffer/preference"] = buffer.data["preference"][: buffer.size]
    rng = buffer.rng.bit_generator.state
    record = {**meta, "format_version": 1}
    record["buffer"] = {"size": buffer.size, "cursor": buffer.cursor, "rng": rng}
    arrays["meta"] = np.frombuffer(json.dumps(record).encode(), np.uint8)
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def test_a_format1_checkpoint_is_read_and_migrated_by_the_next_write(tmp_path):
    buffer = ReplayBuffer(64, OBS, ACT, REW, seed=1)
    add_transitions(buffer, 100, np.random.default_rng(3))
    format1_checkpoint(
        buffer, {"step": 100}, {"agent/w": np.arange(3.0)}, tmp_path / "checkpoint.npz"
    )
    restored = ReplayBuffer(64, OBS, ACT, REW, seed=0)
    arrays, meta = read_checkpoint(tmp_path, restored)
    assert meta["format_version"] == 1 and list(arrays) == ["agent/w"]
    want = snapshot(buffer)
    want["counters"][2] = 64  # format 1 kept no count of adds: the filled rows stand in
    assert_same(snapshot(restored), want)
    save(tmp_path, restored)  # migration: every row as segments, then the format-2 state file
    arrays, meta = load_checkpoint(tmp_path / CHECKPOINT_NAME)
    assert meta["format_version"] == CHECKPOINT_VERSION
    assert not any(k.startswith("buffer/") for k in arrays)
    assert_same(snapshot(reread(tmp_path, 64)), snapshot(restored))


# --------------------------------------------------------------------------- training
TIMING = set(TIMING_COLUMNS)
HOPPER = {"obs": 11, "act": 3, "rew": 2}


def run_config(tiny):
    """300 steps into a 150-transition ring (it wraps), a checkpoint about every episode."""
    return tiny(steps=300, buffer_size=150, checkpoint_every=40, eval_every=150, eval_prefs=3)


def session(config, out: Path, fault=None, restore: bool = False):
    """One training session of a Trainer with 32-row segment files and a fault hook."""
    from momba.training.loop import Trainer
    from momba.training.run_folder import RunFolder

    if not restore:
        RunFolder(out).create(config.to_dict(), "test")
    trainer = Trainer(
        [config], [out], progress=False, checkpoint_fault=fault, checkpoint_segment_rows=32
    )
    if restore:
        trainer.restore(0)
    return trainer.run()[0]


def disk_buffer(folder: Path) -> dict[str, np.ndarray]:
    buffer = ReplayBuffer(150, HOPPER["obs"], HOPPER["act"], HOPPER["rew"], seed=0)
    read_checkpoint(folder, buffer)
    return snapshot(buffer)


def assert_same_run(got, folder: Path, reference, ref_folder: Path) -> None:
    strip = [{k: v for k, v in r.items() if k not in TIMING} for r in got.rows]
    assert strip == [{k: v for k, v in r.items() if k not in TIMING} for r in reference.rows]
    np.testing.assert_array_equal(got.front.episode_returns, reference.front.episode_returns)
    mine, theirs = (
        load_checkpoint(folder / CHECKPOINT_NAME),
        load_checkpoint(ref_folder / CHECKPOINT_NAME),
    )
    assert mine[0].keys() == theirs[0].keys()
    for key in mine[0]:
        np.testing.assert_array_equal(mine[0][key], theirs[0][key], err_msg=key)
    assert mine[1]["step"] == theirs[1]["step"] == 300
    assert_same(disk_buffer(folder), disk_buffer(ref_folder))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    from conftest import tiny_config

    from momba.training.loop import train

    out = tmp_path_factory.mktemp("reference") / "run"
    return train(run_config(tiny_config), out, progress=False), out


def test_crashes_inside_checkpoint_writes_resume_bit_identical(tiny, tmp_path, reference):
    from momba.training.loop import resume

    config, out = run_config(tiny), tmp_path / "run"
    steps = []
    # mid-buffer (the 3rd segment file of the run), between the segments and the state file,
    # after the state file (before the clean-up): each session crashes once, then resumes
    for k, (point, nth) in enumerate([("segment", 3), ("before-state", 2), ("after-state", 2)]):
        with pytest.raises(CrashError):
            session(config, out, crash_at(point, nth), restore=k > 0)
        steps.append(read_checkpoint_meta(out / CHECKPOINT_NAME)["step"])
    assert 0 < steps[0] < steps[1] < steps[2] < 300, steps
    assert steps[2] > 150  # the ring had wrapped before the last crash
    got = resume(out, progress=False)
    assert_same_run(got, out, *reference)
    assert assert_one_copy(out)["size"] == 150
    assert_training_seconds(RunFolder(out).read_metrics())  # one clock over the four sessions


def test_a_format1_run_folder_is_migrated_on_resume(tiny, tmp_path, reference):
    from momba.training.loop import resume

    config, out = run_config(tiny), tmp_path / "run"
    with pytest.raises(CrashError):  # a run interrupted after its third checkpoint
        session(config, out, crash_at("after-state", 3))
    # rewrite that folder in the format-1 layout: the buffer inside checkpoint.npz
    buffer = ReplayBuffer(150, HOPPER["obs"], HOPPER["act"], HOPPER["rew"], seed=0)
    arrays, meta = read_checkpoint(out, buffer)
    del meta["buffer"], meta["format_version"]
    format1_checkpoint(buffer, meta, arrays, out / CHECKPOINT_NAME)
    shutil.rmtree(out / BUFFER_DIR)
    assert read_checkpoint_meta(out / CHECKPOINT_NAME)["format_version"] == 1
    got = resume(out, progress=False)
    assert_same_run(got, out, *reference)
    arrays, meta = load_checkpoint(out / CHECKPOINT_NAME)
    assert meta["format_version"] == CHECKPOINT_VERSION
    assert not [k for k in arrays if k.startswith("buffer/")]


def test_the_run_folder_holds_about_one_copy_of_the_buffer(reference):
    _, folder = reference
    layout = assert_one_copy(folder)
    assert layout["size"] == 150
    on_disk = sum(p.stat().st_size for p in (folder / BUFFER_DIR).iterdir())
    rows = sum(g["rows"] for g in layout["segments"])
    row_bytes = 4 * (HOPPER["obs"] + HOPPER["act"] + HOPPER["rew"] + 1 + 2)
    # the rows, the episodes' final observations and ~2 kB of .npz headers per file
    assert rows * row_bytes < on_disk < 1.3 * rows * row_bytes + 2000 * len(layout["segments"])
    arrays, _ = load_checkpoint(folder / CHECKPOINT_NAME)  # agent and loop state only
    state_bytes = sum(a.nbytes for a in arrays.values())
    assert (folder / CHECKPOINT_NAME).stat().st_size < state_bytes + 100_000
