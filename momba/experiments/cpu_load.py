"""What else kept the CPU busy while each sweep trial trained: a sampled log, and its reading.

A trial's ``train_s`` is only comparable with another's when both ran on a quiet machine:
on 2 cores, one test suite beside a trial doubles its time. This module records, on the
driver's machine, every ``every`` seconds and for each trial running there, how many cores
the machine as a whole, the trial and the sweep's own processes kept busy, so that the
report can mark the trials that ran beside other work (docs/protocol.md §5).

One row of ``ROOT/cpu_load.csv`` per (sample, running trial), or one with an empty trial when
none runs (:data:`COLUMNS`); cores are CPU seconds per wall second over the interval:

- ``busy_cores``: the machine's, from ``/proc/stat`` (user + nice + system + irq + softirq +
  steal);
- ``trial_cores``: the trial's Ray worker (titled ``ray::momba-trial <trial id>``) and its
  children;
- ``sweep_cores``: the rest of the driver's process tree (the driver, Ray's daemons, idle
  workers) and this logger;
- ``other_cores``: ``busy_cores − trial_cores − sweep_cores`` (never below 0): everything else,
  other trials running at the same time included.

Only the driver's node is sampled; trials on other Ray nodes are not in the log. A process
that starts and ends within one interval counts as ``other``. Linux only (``/proc``); without
it nothing is written.

``python -m momba.experiments.cpu_load ROOT`` logs beside a sweep already running (the driver
is found by its command line naming ROOT); ``momba sweep`` starts the same logger itself.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import io
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from momba.training.files import atomic_write

#: The log's file name in a sweep's results root (copied into results/ by the archive).
LOG_NAME = "cpu_load.csv"
#: Its columns, in order.
COLUMNS = (
    "utc",
    "interval_s",
    "cores",
    "busy_cores",
    "trial",
    "trial_cores",
    "sweep_cores",
    "other_cores",
)
#: The title prefix of a trial's Ray worker (:mod:`momba.experiments.sweep` names its tasks so).
TRIAL_TITLE = "ray::momba-trial "
#: A trial ran "beside other work" when other processes' mean share of the machine's cores
#: over its samples is above this: 0.05 is a tenth of a core on 2 cores, well above what an
#: editor and a shell take and well below one test process.
BESIDE_SHARE = 0.05
#: Seconds between samples of :class:`CpuLog`.
EVERY_S = 30.0

_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def machine_busy_seconds() -> float | None:
    """The machine's busy CPU seconds since boot (``/proc/stat``'s ``cpu`` line), or ``None``.

    Busy is ``user + nice + system + irq + softirq + steal``; guest time is already in user.
    """
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
        user, nice, system, _idle, _iowait, irq, softirq, steal = (int(x) for x in fields[:8])
    except (OSError, IndexError, ValueError):
        return None
    return (user + nice + system + irq + softirq + steal) / _TICK


@dataclass(frozen=True)
class Process:
    """One process of ``/proc``: its parent, start time (ticks), CPU seconds and command line."""

    pid: int
    ppid: int
    start: int
    cpu_s: float
    cmdline: str


def processes() -> dict[int, Process]:
    """Every readable process of ``/proc`` now, by pid (those that vanish mid-read are skipped)."""
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            raw = (entry / "cmdline").read_bytes()
            rest = stat[stat.rfind(")") + 2 :].split()  # after "pid (comm) "; comm: any text
            ppid, utime, stime, start = (int(rest[i]) for i in (1, 11, 12, 19))
        except (OSError, IndexError, ValueError):  # gone mid-read, or a line not of this form
            continue
        pid = int(entry.name)
        cmdline = raw.replace(b"\0", b" ").decode(errors="replace").strip()
        out[pid] = Process(pid, ppid, start, (utime + stime) / _TICK, cmdline)
    return out


def classify(procs: dict[int, Process], drivers: Iterable[int]) -> dict[int, str | None]:
    """Who each process of a driver's tree works for: a trial id, or ``None`` for the sweep.

    A process belongs to the trial of its nearest ancestor (itself included) titled
    :data:`TRIAL_TITLE`, else to the sweep when a driver in ``drivers`` is an ancestor (or
    itself); processes outside every driver's tree are left out.
    """
    roots, out = set(drivers), {}
    for pid in procs:
        trial, p, seen = None, procs.get(pid), 0
        while p is not None and seen < 64:
            if trial is None and p.cmdline.startswith(TRIAL_TITLE):
                trial = p.cmdline[len(TRIAL_TITLE) :].split(" ")[0]
            if p.pid in roots:
                out[pid] = trial
                break
            p, seen = procs.get(p.ppid), seen + 1
    return out


def sample_rows(
    before: tuple[float, float, dict[int, Process]],
    after: tuple[float, float, dict[int, Process]],
    drivers: Iterable[int],
    own_pid: int,
    cores: int,
) -> list[dict[str, object]]:
    """The log's rows for one interval between two ``(monotonic s, busy s, processes)`` samples.

    A process's CPU counts for the interval when it was there at both ends (same pid and start
    time); one that began inside it counts from zero.
    """
    (t0, busy0, p0), (t1, busy1, p1) = before, after
    wall = t1 - t0
    if wall <= 0:
        return []
    owner = classify(p1, drivers)
    used: dict[str | None, float] = {}
    for pid, proc in p1.items():
        if pid not in owner and pid != own_pid:
            continue
        old = p0.get(pid)
        delta = proc.cpu_s - (old.cpu_s if old is not None and old.start == proc.start else 0.0)
        key = owner.get(pid)  # the logger itself counts with the sweep
        used[key] = used.get(key, 0.0) + max(delta, 0.0)
    busy = max(busy1 - busy0, 0.0) / wall
    sweep = used.pop(None, 0.0) / wall
    utc = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    base = {"utc": utc, "interval_s": round(wall, 2), "cores": cores, "busy_cores": round(busy, 3)}
    if not used:
        other = max(busy - sweep, 0.0)
        return [base | _cores("", 0.0, sweep, other)]
    rows = []
    for trial, cpu in sorted(used.items()):
        mine = cpu / wall
        rows.append(base | _cores(trial, mine, sweep, max(busy - mine - sweep, 0.0)))
    return rows


def _cores(trial: str, mine: float, sweep: float, other: float) -> dict[str, object]:
    return {
        "trial": trial,
        "trial_cores": round(mine, 3),
        "sweep_cores": round(sweep, 3),
        "other_cores": round(other, 3),
    }


class CpuLog:
    """A daemon thread that appends :func:`sample_rows` to ``ROOT/cpu_load.csv`` every ``every`` s.

    ``drivers`` gives the driver pids at each sample (the sweep's own pid, or those found by
    :func:`drivers_naming`). Each row is flushed as it is written, so a crash loses at most one
    interval. Use as a context manager: the thread stops on exit.
    """

    def __init__(
        self, root: str | Path, drivers: Callable[[], list[int]], every: float = EVERY_S
    ) -> None:
        self.path = Path(root) / LOG_NAME
        self.drivers, self.every = drivers, every
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="momba-cpu-log", daemon=True)

    def __enter__(self) -> CpuLog:
        if machine_busy_seconds() is not None:
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5)

    def _snapshot(self) -> tuple[float, float, dict[int, Process]]:
        return time.monotonic(), machine_busy_seconds() or 0.0, processes()

    def _loop(self) -> None:
        cores = os.cpu_count() or 1
        before = self._snapshot()
        while not self._stop.wait(self.every):
            after = self._snapshot()
            try:
                rows = sample_rows(before, after, self.drivers(), os.getpid(), cores)
                new = not self.path.is_file()
                with self.path.open("a", newline="") as f:
                    writer = csv.DictWriter(f, fieldnames=COLUMNS, lineterminator="\n")
                    if new:
                        writer.writeheader()
                    writer.writerows(rows)
            except OSError:  # a full disk or a removed root: the sweep goes on without the log
                pass
            before = after


def drivers_naming(root: str | Path) -> Callable[[], list[int]]:
    """A :class:`CpuLog` ``drivers`` finding the ``momba sweep`` processes that name ``root``."""
    text = str(Path(root).resolve())
    names = {text, str(root)}

    def find() -> list[int]:
        return [
            p.pid
            for p in processes().values()
            if "momba sweep" in p.cmdline and any(n in p.cmdline.split() for n in names)
        ]

    return find


@dataclass(frozen=True)
class TrialLoad:
    """A trial's samples in the log: how many, their seconds, and other work's mean share."""

    samples: int
    seconds: float
    other_share: float
    max_share: float

    @property
    def beside_other_work(self) -> bool:
        """Whether other processes' mean share of the cores was above :data:`BESIDE_SHARE`."""
        return self.other_share > BESIDE_SHARE


def _rows(path: str | Path) -> list[dict[str, str]]:
    """The rows of a log as written, each checked; ``ValueError`` (one line) for a bad file."""
    try:
        with Path(path).open(newline="") as f:
            reader = csv.DictReader(f)
            if tuple(reader.fieldnames or ()) != COLUMNS:
                raise ValueError(f"{path}: columns {reader.fieldnames}; allowed: {list(COLUMNS)}")
            rows = []
            for row in reader:
                try:
                    numbers = [float(row[c]) for c in ("interval_s", "cores", "other_cores")]
                except (TypeError, ValueError):
                    numbers = [math.nan]
                if not all(math.isfinite(x) and x >= 0 for x in numbers) or numbers[1] < 1:
                    raise ValueError(
                        f"{path}: line {reader.line_num} is not a row of numbers; allowed: "
                        f"seconds, cores and shares, as {LOG_NAME} writes them"
                    )
                rows.append(row)
    except (OSError, KeyError, csv.Error) as e:
        raise ValueError(f"{path}: not a readable {LOG_NAME} ({e})") from None
    return rows


def read_log(path: str | Path) -> dict[str, TrialLoad]:
    """Each run folder's load in a log: ``{"<label>/<env slug>/seed_<k>": TrialLoad}``.

    A chunk's trial id (``.../seed_0,1``) gives its load to each of its seeds' folders, which
    trained together. Raises ``ValueError`` (one line) for a file that is not such a log.
    """
    sums: dict[str, list[float]] = {}
    for row in _rows(path):
        if not row["trial"]:
            continue
        wall = float(row["interval_s"])
        share = float(row["other_cores"]) / float(row["cores"])
        for folder in _folders(row["trial"]):
            s = sums.setdefault(folder, [0, 0.0, 0.0, 0.0])
            s[0], s[1], s[2] = s[0] + 1, s[1] + wall, s[2] + share * wall
            s[3] = max(s[3], share)
    return {
        k: TrialLoad(int(n), round(w, 1), s / w if w else 0.0, m)
        for k, (n, w, s, m) in sums.items()
    }


def merge_log(source: str | Path, dest: str | Path) -> bool:
    """Add the rows of the log ``source`` that ``dest`` lacks to ``dest``; whether it changed.

    The union is written sorted by time and trial, so a log archived from several sessions'
    run roots (or from a root made anew) keeps every interval it ever held. Raises
    ``ValueError`` (one line) when either file is not such a log.
    """
    rows = {}
    for path in (dest, source):
        if Path(path).is_file():
            rows.update({tuple(r.values()): r for r in _rows(path)})
    ordered = [rows[k] for k in sorted(rows, key=lambda k: (k[0], k[4]))]
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(ordered)
    dest = Path(dest)
    if dest.is_file() and dest.read_text() == out.getvalue():
        return False
    dest.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(dest, out.getvalue().encode())
    return True


def _folders(trial: str) -> list[str]:
    head, _, seeds = trial.rpartition("/seed_")
    return [f"{head}/seed_{s}" for s in seeds.split(",")] if head else [trial]


def main(argv: list[str] | None = None) -> int:
    """``python -m momba.experiments.cpu_load ROOT``: log beside the sweep writing ROOT."""
    parser = argparse.ArgumentParser(
        prog="python -m momba.experiments.cpu_load",
        description=f"Append, every --every s, the CPU use of the trials of the `momba sweep` "
        f"naming ROOT, and of everything else, to ROOT/{LOG_NAME}, until interrupted.",
    )
    parser.add_argument("root", help="the sweep's results root, as its --root names it")
    parser.add_argument("--every", type=float, default=EVERY_S, help="seconds between samples")
    args = parser.parse_args(argv)
    if not args.every > 0:
        print(f"error: --every {args.every}; allowed: seconds above 0", file=sys.stderr)
        return 2
    if not Path(args.root).is_dir():
        print(f"error: {args.root} is not a folder; allowed: a results root", file=sys.stderr)
        return 2
    with CpuLog(args.root, drivers_naming(args.root), args.every):
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            return 0


if __name__ == "__main__":
    sys.exit(main())
