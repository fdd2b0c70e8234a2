"""The sweep's load log: who kept the CPU busy while each trial trained (docs/protocol.md §5)."""

import csv
import subprocess
import sys
import time

import pytest

from momba.experiments.archive import archive
from momba.experiments.cpu_load import (
    COLUMNS,
    LOG_NAME,
    CpuLog,
    Process,
    classify,
    machine_busy_seconds,
    merge_log,
    processes,
    read_log,
    sample_rows,
)

TRIAL = "momba-cpu/momba-Hopper-v4/seed_0"


def _tree(cpu: dict[int, float], start: dict[int, int] | None = None) -> dict[int, Process]:
    """A driver (10), its raylet (11), a trial worker (12) and its child (13); a stranger (20)."""
    start = start or {}
    titles = {
        10: (1, "python momba sweep sweeps/x.yaml"),
        11: (10, "/ray/core/src/ray/raylet/raylet"),
        12: (11, f"ray::momba-trial {TRIAL}"),
        13: (12, "mujoco helper"),
        20: (1, "pytest"),
    }
    return {
        pid: Process(pid, ppid, start.get(pid, 1), cpu[pid], cmd)
        for pid, (ppid, cmd) in titles.items()
        if pid in cpu
    }


def test_classify_follows_the_tree():
    procs = _tree({10: 0, 11: 0, 12: 0, 13: 0, 20: 0})
    assert classify(procs, [10]) == {10: None, 11: None, 12: TRIAL, 13: TRIAL}  # 20: not ours
    assert classify(procs, [999]) == {}  # no driver: nothing is the sweep's


def test_sample_rows_by_hand():
    before = (100.0, 1000.0, _tree({10: 5.0, 11: 2.0, 12: 40.0, 13: 1.0, 20: 7.0}))
    # over 10 s: the machine 17 CPU s busy; the trial 12 + 2 = 14, the sweep 0.5 + 0.5 = 1,
    # the stranger 2, so other = 17 - 14 - 1 = 2 cores·s
    after = (110.0, 1017.0, _tree({10: 5.5, 11: 2.5, 12: 52.0, 13: 3.0, 20: 9.0}))
    (row,) = sample_rows(before, after, [10], own_pid=-1, cores=2)
    assert set(row) == set(COLUMNS)
    assert (row["interval_s"], row["cores"], row["trial"]) == (10.0, 2, TRIAL)
    assert row["busy_cores"] == pytest.approx(1.7)
    assert row["trial_cores"] == pytest.approx(1.4)
    assert row["sweep_cores"] == pytest.approx(0.1)
    assert row["other_cores"] == pytest.approx(0.2)
    # pid 12 reused by a new process (another start time): its CPU counts from zero
    again = (110.0, 1017.0, _tree({10: 5.5, 11: 2.5, 12: 3.0, 13: 3.0, 20: 9.0}, {12: 2}))
    (row,) = sample_rows(before, again, [10], own_pid=-1, cores=2)
    assert row["trial_cores"] == pytest.approx((3.0 + 2.0) / 10)
    # no trial running: one row with an empty trial, the sweep's idle processes apart
    idle = (110.0, 1003.0, _tree({10: 5.5, 11: 2.5, 20: 9.0}))
    (row,) = sample_rows(before, idle, [10], own_pid=-1, cores=2)
    assert row["trial"] == "" and row["other_cores"] == pytest.approx(0.2)
    assert sample_rows(after, after, [10], own_pid=-1, cores=2) == []  # no time passed


def test_the_log_sees_a_busy_process_beside_it(tmp_path):
    """Live: a busy-looping child outside every driver's tree shows as other work."""
    if machine_busy_seconds() is None:
        pytest.skip("needs /proc")
    assert any(p.pid > 0 for p in processes().values())
    spin = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        with CpuLog(tmp_path, lambda: [], every=0.5):
            time.sleep(2.2)
    finally:
        spin.kill()
        spin.wait()
    rows = list(csv.DictReader((tmp_path / LOG_NAME).open(newline="")))
    assert len(rows) >= 3 and all(r["trial"] == "" for r in rows)
    # the spinner keeps one core busy: other work of at least half a core on each sample after
    # the first (when the interpreter may still be starting)
    assert all(float(r["other_cores"]) > 0.5 for r in rows[1:])


def _write_log(path, rows):
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        for utc, trial, other in rows:
            writer.writerow(
                {
                    "utc": utc,
                    "interval_s": 30.0,
                    "cores": 2,
                    "busy_cores": 2.0,
                    "trial": trial,
                    "trial_cores": 1.8,
                    "sweep_cores": 0.0,
                    "other_cores": other,
                }
            )


def test_read_log_weights_shares_and_splits_chunks(tmp_path):
    log = tmp_path / LOG_NAME
    _write_log(
        log,
        [
            ("2026-12-24T10:00:00Z", TRIAL, 0.0),
            ("2026-12-24T10:00:30Z", TRIAL, 0.4),  # a fifth of the cores for one of 2 samples
            ("2026-12-24T10:01:00Z", "capql-mb/momba-Ant-v4/seed_0,1", 0.02),
            ("2026-12-24T10:01:30Z", "", 1.0),  # nothing running: no trial's
        ],
    )
    loads = read_log(log)
    assert sorted(loads) == [
        "capql-mb/momba-Ant-v4/seed_0",
        "capql-mb/momba-Ant-v4/seed_1",
        TRIAL,
    ]
    hopper = loads[TRIAL]
    assert (hopper.samples, hopper.seconds) == (2, 60.0)
    assert hopper.other_share == pytest.approx(0.1) and hopper.max_share == pytest.approx(0.2)
    assert hopper.beside_other_work  # 10% > 5%
    assert not loads["capql-mb/momba-Ant-v4/seed_1"].beside_other_work  # 1%
    bad = tmp_path / "bad.csv"
    bad.write_text("step,hv\n0,1\n")
    with pytest.raises(ValueError, match=r"bad.csv: columns \['step', 'hv'\]; allowed"):
        read_log(bad)
    _write_log(bad, [("2026-12-24T10:00:00Z", TRIAL, "lots")])
    with pytest.raises(ValueError, match="bad.csv: line 2 is not a row of numbers; allowed"):
        read_log(bad)
    bad.write_text(",".join(COLUMNS) + "\n2026-12-24T10:00:00Z,soon,2,2.0,x,1.8,0.0,0.1\n")
    with pytest.raises(ValueError, match="bad.csv: line 2 is not a row of numbers; allowed"):
        read_log(bad)  # an interval that is no number, on the first row
    with pytest.raises(ValueError, match="bad.csv: line 2 is not a row of numbers"):
        merge_log(bad, tmp_path / "merged.csv")  # the archive refuses it the same way
    assert not (tmp_path / "merged.csv").exists()


def test_merge_and_archive_keep_every_interval(tmp_path):
    runs, results = tmp_path / "runs", tmp_path / "results"
    runs.mkdir()
    first = [("2026-12-24T10:00:00Z", TRIAL, 0.0), ("2026-12-24T10:00:30Z", TRIAL, 0.1)]
    _write_log(runs / LOG_NAME, first)
    assert archive(runs, results) == [results / LOG_NAME]
    assert archive(runs, results) == []  # unchanged
    # a new session's root (the old one gone) holds only later rows: the union is kept, sorted
    _write_log(runs / LOG_NAME, [("2026-12-24T11:00:00Z", "", 0.0), first[1]])
    assert merge_log(runs / LOG_NAME, results / LOG_NAME)
    utcs = [r["utc"] for r in csv.DictReader((results / LOG_NAME).open(newline=""))]
    assert utcs == ["2026-12-24T10:00:00Z", "2026-12-24T10:00:30Z", "2026-12-24T11:00:00Z"]
    assert not merge_log(runs / LOG_NAME, results / LOG_NAME)
