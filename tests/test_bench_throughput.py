"""``bench/throughput.py``: the per-second figures of docs/protocol.md §5, read by the report."""

import json
from pathlib import Path

import pytest
import yaml
from test_report import ENV_A, _bench_run

from momba.report.benchmark import THROUGHPUT_FORMAT, read_throughput
from momba.report.collect import collect
from momba.report.tables import analyse

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def throughput(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    import bench.throughput

    return bench.throughput


def test_bad_arguments_are_one_line_errors(throughput):
    with pytest.raises(SystemExit, match="--methods 'nope' is invalid; allowed: capql-mb,"):
        throughput.main(["--methods", "nope"])
    with pytest.raises(SystemExit, match="--steps 10000 --rounds 3 is invalid"):
        throughput.main(["--steps", "10000"])
    sweep = yaml.safe_load((ROOT / "sweeps" / "benchmark.yaml").read_text())
    assert list(throughput.TASKS) == sweep["envs"]  # the benchmark's seven tasks, in order


# one momba-cpu cell: about a minute of CPU (its compilation and 500 random steps)
@pytest.mark.slow
def test_quick_run_writes_what_the_report_reads(throughput, tmp_path, capsys):
    out = tmp_path / "throughput.json"
    argv = ["--quick", "--tasks", ENV_A, "--methods", "momba-cpu", "--out", str(out)]
    assert throughput.main(argv) == 0
    written = json.loads(out.read_text())
    assert written["format"] == THROUGHPUT_FORMAT and len(written["runs"]) == 1
    (record,) = written["runs"]
    assert record["steps"] == 20
    assert record["rounds"] == 1 and record["machine"].startswith("cpu ")
    assert record["cpu"]["model"] and set(record["load_average"]) == {"start", "end"}
    assert 0.0 <= record["other_cpu_share"] <= 1.0
    assert "of the CPU during the run" in record["machine"]  # what the report prints
    (segment,) = record["segments_s"][ENV_A]["momba-cpu"]
    per_1000 = record["seconds_per_1000_steps"][ENV_A]["momba-cpu"]
    # segments_s keeps 0.1 ms: the figure is the unrounded segment per 1000 steps
    assert segment > 0 and per_1000 == pytest.approx(1000 * segment / 20, abs=1000 * 5e-5 / 20)
    assert "s per 1000 steps: momba-cpu" in capsys.readouterr().out
    # the report reads it: momba-cpu, the pace-setter, reaches exactly N steps in T = N c.
    # The share is this machine's now (a test run beside other work is not quiet): set quiet
    written["runs"][0]["other_cpu_share"] = 0.0
    out.write_text(json.dumps(written))
    tp = read_throughput(out)
    assert tp.per_step(ENV_A, "momba-cpu") == pytest.approx(per_1000 / 1000)
    results = tmp_path / "results"
    for label in ("capql-mb", "momba-cpu"):
        _bench_run(results, ENV_A, label, 0, 20000)
    both = json.loads(out.read_text())
    both["runs"][0]["seconds_per_1000_steps"][ENV_A]["capql-mb"] = per_1000 / 2  # twice as fast
    out.write_text(json.dumps(both))
    analysis = analyse(
        collect(results), reference="capql-mb", reps=20, throughput=read_throughput(out)
    )
    rows = {(r.n_steps, r.label): r for r in analysis.benchmark.equal_time}
    assert rows[(10000, "momba-cpu")].read_step == 10000
    assert rows[(10000, "capql-mb")].step == pytest.approx(20000.0)
    assert rows[(20000, "capql-mb")].capped  # 40,000 steps: past its last evaluation
    # a second run is added to the file, the first kept as it was
    assert throughput.main(argv) == 0
    again = json.loads(out.read_text())
    assert len(again["runs"]) == 2 and again["runs"][0] == both["runs"][0]
    again["runs"][1]["other_cpu_share"] = 0.0
    out.write_text(json.dumps(again))
    assert len(read_throughput(out).runs) == 2
    # a file of another format is refused before any measuring
    out.write_text(json.dumps({"format": "momba-throughput/1"}))
    with pytest.raises(SystemExit, match="has format 'momba-throughput/1'; allowed"):
        throughput.main(argv)


def test_other_processes_cpu_share_by_hand_and_live(throughput):
    # 10 s on 2 cores: 12 busy CPU s of which 7 were this process's -> 5 / 20 = 0.25
    assert throughput.other_cpu_share((0.0, 100.0, 3.0), (10.0, 112.0, 10.0), 2) == 0.25
    assert throughput.other_cpu_share((0.0, 0.0, 0.0), (1.0, 1.0, 1.5), 2) == 0.0  # clipped
    assert throughput.other_cpu_share(None, (1.0, 1.0, 1.0), 2) is None
    start = throughput.cpu_sample()
    deadline = start[0] + 0.3
    while throughput.cpu_sample()[0] < deadline:  # this process's own work is not "other"
        sum(range(1000))
    share = throughput.other_cpu_share(start, throughput.cpu_sample(), 2)
    assert 0.0 <= share <= 1.0
    assert start[2] < throughput.cpu_sample()[2]  # the own CPU time grew by the busy loop
