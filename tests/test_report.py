"""`momba report`: statistics against hand computations and rliable, and a synthetic report."""

import argparse
import csv
import dataclasses
import json

import numpy as np
import pytest
import scipy.stats
from conftest import saved_figures

from momba.config import Config, preset
from momba.evaluation.preferences import equally_spaced_preferences
from momba.report import add_parser, figures, run, stats, tables, write_report
from momba.report.collect import collect, read_run
from momba.report.page import build_tables, per_step_markdown
from momba.report.tables import analyse
from momba.training.checkpoint import save_checkpoint
from momba.training.run_folder import RunFolder

REPS = 60  # bootstrap replications in tests (the report's default is 2000)

# ----------------------------------------------------------------------------- statistics


def test_shapley_matches_hand_computation():
    # v(S): a synthetic 3-factor result table (aggregate normalised HV of each subset).
    v = {
        frozenset(): 0.2,
        frozenset({"FN"}): 0.3,
        frozenset({"ON"}): 0.6,
        frozenset({"WN"}): 0.25,
        frozenset({"FN", "ON"}): 0.75,
        frozenset({"FN", "WN"}): 0.35,
        frozenset({"ON", "WN"}): 0.7,
        frozenset({"FN", "ON", "WN"}): 1.0,
    }
    # By hand, weights 1/3 (|S| = 0), 1/6 (|S| = 1), 1/3 (|S| = 2):
    # FN: 0.1/3 + 0.15/6 + 0.10/6 + 0.30/3 = 0.175
    # ON: 0.4/3 + 0.45/6 + 0.45/6 + 0.65/3 = 0.5
    # WN: 0.05/3 + 0.05/6 + 0.10/6 + 0.25/3 = 0.125
    phi = stats.shapley_values(v, ["FN", "ON", "WN"])
    assert phi == pytest.approx({"FN": 0.175, "ON": 0.5, "WN": 0.125})
    assert sum(phi.values()) == pytest.approx(v[frozenset({"FN", "ON", "WN"})] - v[frozenset()])
    with pytest.raises(ValueError, match="missing"):
        stats.shapley_values({frozenset(): 0.0}, ["FN", "ON", "WN"])


def test_iqm_matches_trim_mean_by_hand():
    x = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 100.0]
    # 8 values: drop 2 at each end, mean of 3, 4, 5, 6.
    assert stats.iqm(x) == pytest.approx(4.5)
    assert stats.iqm(x) == pytest.approx(scipy.stats.trim_mean(x, 0.25))
    assert stats.trimmed_iqm(x) == pytest.approx(4.5)
    m = np.random.default_rng(1).normal(size=(9, 4))
    assert stats.trimmed_iqm(m, axis=0) == pytest.approx(scipy.stats.trim_mean(m, 0.25, axis=0))
    assert stats.trimmed_iqm(m) == pytest.approx(stats.iqm(m))


def test_intervals_match_rliable_called_directly():
    rly, metrics = stats.import_rliable()  # rliable.library, rliable.metrics

    scores = np.random.default_rng(0).normal(1.0, 0.3, size=(7, 3))  # (num_seeds, num_tasks)
    est = stats.iqm_ci(scores, reps=REPS, seed=3)
    np.random.seed(3)  # rliable draws from the global generator
    point, interval = rly.get_interval_estimates(
        {"x": scores}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=REPS
    )
    assert est.point == pytest.approx(float(point["x"][0]))
    assert est.point == pytest.approx(scipy.stats.trim_mean(scores.ravel(), 0.25))
    assert (est.low, est.high) == pytest.approx(tuple(interval["x"][:, 0]))
    assert est.low <= est.point <= est.high
    # deterministic, and the global generator's state is left as it was
    np.random.seed(11)
    before = np.random.random()
    np.random.seed(11)
    assert stats.iqm_ci(scores, reps=REPS, seed=3) == est
    assert np.random.random() == before
    # one interval per column: each column's own bootstrap over seeds
    cols = stats.columnwise_iqm_ci(scores, reps=REPS, seed=3)
    assert [c.point for c in cols] == pytest.approx(scipy.stats.trim_mean(scores, 0.25, axis=0))
    with pytest.raises(ValueError, match="reps"):
        stats.iqm_ci(scores, reps=0)


# ----------------------------------------------------------------------- synthetic runs

ENV_A, ENV_B = "momba/Hopper-v4", "momba/Walker2d-v4"
STEPS = (0, 500, 1000)
REF_HV = {ENV_A: 1000.0, ENV_B: 4000.0}
#: normalised final HV of each FN/ON/WN cell on ENV_A: the table of the Shapley test
NORM_V = {
    "momba": 1.0,
    "no-fn": 0.7,  # ON, WN
    "no-on": 0.35,  # FN, WN
    "no-wn": 0.75,  # FN, ON
    "no-fn-on": 0.25,  # WN
    "no-fn-wn": 0.6,  # ON
    "no-on-wn": 0.3,  # FN
    "no-norm": 0.2,
}


def _front(n: int, seed: int) -> dict[str, np.ndarray]:
    prefs = equally_spaced_preferences(2, n)
    returns = np.stack([np.linspace(0, 100, n), np.linspace(100, 0, n)], axis=1) + seed
    episode_returns = np.repeat(returns[:, None, :], 2, axis=1)
    return {
        "preferences": prefs,
        "returns": returns,
        "episode_returns": episode_returns,
        "episode_lengths": np.full((n, 2), 1000),
        "seed": np.asarray(seed),
    }


def _make_run(root, env_id, label, seed, final_hv, *, config=None, last=1000, points=10):
    config = config or preset(label)
    config = dataclasses.replace(config, env_id=env_id, seed=seed, steps=1000, eval_every=500)
    folder = RunFolder(root / env_id.replace("/", "_") / f"{label}-s{seed}")
    folder.create(config.to_dict(), "test")
    rows = []
    for step in [s for s in STEPS if s <= last]:
        frac = 0.1 + 0.9 * step / 1000
        rows.append({"step": step, "hv": final_hv * frac, "eum": final_hv * frac / 100})
        folder.write_front(step, _front(points, seed))
    folder.write_metrics(rows)
    if config.algo == "momba" and last >= config.steps:  # a finished momba run: checkpointed
        meta = {"config": config.to_dict(), "step": last, "rows": rows, "finished": True}
        save_checkpoint(folder.checkpoint_path, {}, meta)
    return folder


def test_a_folder_without_train_s_is_read_with_it_missing(tmp_path):
    new = _make_run(tmp_path, ENV_A, "momba", 0, 1.0, last=500)
    rows = new.read_metrics()
    new.write_metrics([{**r, "train_s": 12.5 * r["step"] / 500 + 0.5} for r in rows])
    old = _make_run(tmp_path, ENV_A, "momba", 1, 1.0)
    kept = _csv(old.metrics_path)  # drop the column, as in a folder written before it existed
    with open(old.metrics_path, "w", newline="") as f:
        writer = csv.DictWriter(f, [k for k in kept[0] if k != "train_s"], extrasaction="ignore")
        writer.writeheader()
        writer.writerows(kept)
    assert "train_s" not in old.read_metrics()[0]
    np.testing.assert_array_equal(read_run(new.path).train_s, [0.5, 13.0])
    run = read_run(old.path)
    assert run.finished and run.hv == pytest.approx([0.1, 0.55, 1.0])
    assert run.train_s.shape == (3,) and np.isnan(run.train_s).all()


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    root = tmp_path_factory.mktemp("results")
    for env_id in (ENV_A, ENV_B):
        ref = REF_HV[env_id]
        _make_run(root, env_id, "momba", 0, 0.9 * ref)
        _make_run(root, env_id, "momba", 1, 1.1 * ref)  # mean = ref, IQM of 2 = mean
        _make_run(root, env_id, "simba-w64", 0, 0.5 * ref)
        _make_run(root, env_id, "simba-w64", 1, 0.7 * ref)
    for label, v in NORM_V.items():
        if label != "momba":
            for seed, jitter in ((0, -0.01), (1, 0.01)):
                _make_run(root, ENV_A, label, seed, (v + jitter) * REF_HV[ENV_A])
    _make_run(root, ENV_B, "capql", 0, 0.3 * REF_HV[ENV_B])
    _make_run(root, ENV_B, "capql", 1, 0.5 * REF_HV[ENV_B])
    _make_run(root, ENV_B, "mlp-ce", 0, 0.8 * REF_HV[ENV_B])
    _make_run(root, ENV_B, "mlp-ce", 1, 0.8 * REF_HV[ENV_B])
    gpi = Config(algo="gpi-ls", label="gpi-ls")
    for seed in (0, 1):  # a baseline with fronts of another size
        _make_run(root, ENV_B, "gpi-ls", seed, 0.6 * REF_HV[ENV_B], config=gpi, points=7)
    # an unfinished seed of the reference: listed, not used
    _make_run(root, ENV_B, "momba", 2, 5.0 * REF_HV[ENV_B], last=500)
    return root


def _csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def report(results, tmp_path_factory):
    """The report of the synthetic results, written once for the tests below."""
    return write_report(results, tmp_path_factory.mktemp("out") / "report", reps=REPS)


def test_report_files(report):
    out = report.parent
    assert report.name == "report.md"
    text = report.read_text()
    for name in ("runs", "per_task", "curves", "reference_means", "aggregate"):
        assert _csv(out / "tables" / f"{name}.csv"), name
    for name in ("norm_ablation", "shapley", "critic_size", "ablation_cells", "critic_type"):
        assert _csv(out / "tables" / f"{name}.csv"), name
    stems = ["aggregate", "norm_shapley", "critic_size", "ablation_cells", "critic_type"]
    # simba-w64, the one variant on both tasks, is finished: its profile against momba is drawn
    stems.append("performance_profiles")
    for env in (ENV_A, ENV_B):
        slug = env.replace("/", "_")
        stems += [f"curves_{slug}", f"fronts_{slug}"]
    for stem in stems:
        for suffix in (".png", ".pdf"):
            path = out / "figures" / f"{stem}{suffix}"
            assert path.is_file() and path.stat().st_size > 0, path
        assert f"figures/{stem}.png" in text
    assert sorted(p.stem for p in (out / "figures").glob("*.png")) == sorted(stems)
    record = json.loads((out / "report.json").read_text())
    assert record["bootstrap"]["reps"] == REPS
    assert record["benchmark"]["finished"] == ["simba-w64"]
    assert record["benchmark"]["counted"] == [ENV_A, ENV_B]
    for heading in (
        "## Aggregate",
        "## Final scores per task",
        "## Training curves",
        "## Pareto fronts",
        "## Normalisation ablation",
        "## Critic-size study",
    ):
        assert heading in text
    assert "momba-s2" in text and "## Unfinished runs" in text


def test_report_values(report):
    out = report.parent
    per_task = {(r["env_id"], r["label"]): r for r in _csv(out / "tables" / "per_task.csv")}
    for env in (ENV_A, ENV_B):
        ref = per_task[(env, "momba")]
        assert float(ref["hv_normalised_mean"]) == pytest.approx(1.0)
        assert int(ref["num_seeds"]) == 2 and int(ref["final_step"]) == 1000
        assert float(ref["hv_iqm"]) == pytest.approx(REF_HV[env])  # IQM of 2 seeds = mean
        lo, hi = float(ref["hv_ci_low"]), float(ref["hv_ci_high"])
        assert 0.9 * REF_HV[env] <= lo <= hi <= 1.1 * REF_HV[env]
        assert float(ref["eum_iqm"]) == pytest.approx(REF_HV[env] / 100)
    assert float(per_task[(ENV_B, "capql")]["hv_normalised_mean"]) == pytest.approx(0.4)
    assert per_task[(ENV_B, "gpi-ls")]["algo"] == "gpi-ls"

    per_step = {
        (r["env_id"], r["label"], int(r["step"])): r for r in _csv(out / "tables" / "per_step.csv")
    }
    ref_b = REF_HV[ENV_B]
    for step in STEPS:  # capql's seeds end at 0.3 and 0.5 x the reference; both ramp alike
        frac = 0.1 + 0.9 * step / 1000
        row = per_step[(ENV_B, "capql", step)]
        assert row["seeds"] == "0 1" and float(row["hv_mean"]) == pytest.approx(0.4 * ref_b * frac)
        per_seed = [float(v) for v in row["hv_per_seed"].split()]
        assert per_seed == pytest.approx([0.3 * ref_b * frac, 0.5 * ref_b * frac], rel=1e-5)
        assert float(row["hv_ratio"]) == pytest.approx(0.4)
        assert float(row["eum_ratio"]) == pytest.approx(0.4)
        assert float(per_step[(ENV_B, "momba", step)]["hv_ratio"]) == pytest.approx(1.0)
    assert per_step[(ENV_B, "momba", 1000)]["seeds"] == "0 1"  # the unfinished seed 2 is not used
    assert "## Scores at each evaluation step" in report.read_text()

    curves = [r for r in _csv(out / "tables" / "curves.csv") if r["label"] == "momba"]
    hv_a = [float(r["iqm"]) for r in curves if r["env_id"] == ENV_A and r["metric"] == "hv"]
    assert hv_a == pytest.approx([100.0, 550.0, 1000.0])  # steps 0, 500, 1000

    agg = {(r["label"], r["metric"]): r for r in _csv(out / "tables" / "aggregate.csv")}
    assert float(agg[("momba", "hv")]["iqm"]) == pytest.approx(1.0)
    assert float(agg[("momba", "eum")]["iqm"]) == pytest.approx(1.0)
    assert int(agg[("momba", "hv")]["num_tasks"]) == 2
    assert float(agg[("simba-w64", "hv")]["iqm"]) == pytest.approx(0.6)  # IQM of .5 .7 .5 .7
    assert float(agg[("no-norm", "hv")]["iqm"]) == pytest.approx(0.2)

    shapley = {r["component"]: r for r in _csv(out / "tables" / "shapley.csv")}
    expected = {"FN": 0.175, "ON": 0.5, "WN": 0.125}  # the hand computation above
    for player, value in expected.items():
        assert float(shapley[player]["shapley"]) == pytest.approx(value)
        assert float(shapley[player]["share"]) == pytest.approx(value / 0.8)
        lo, hi = float(shapley[player]["ci_low"]), float(shapley[player]["ci_high"])
        assert lo <= value + 1e-9 and value - 1e-9 <= hi
    cells = {r["label"]: r for r in _csv(out / "tables" / "norm_ablation.csv")}
    assert set(cells) == set(NORM_V)
    assert cells["no-on"]["ON"] == "False" and cells["no-on"]["FN"] == "True"

    size = {r["label"]: r for r in _csv(out / "tables" / "critic_size.csv")}
    assert set(size) == {"momba", "simba-w64", "mlp-ce"}
    assert int(size["mlp-ce"]["num_tasks"]) == 1  # only ENV_B has every present cell
    assert float(size["mlp-ce"]["hv_normalised_iqm"]) == pytest.approx(0.8)

    runs = {r["path"]: r for r in _csv(out / "tables" / "runs.csv")}
    unfinished = runs[f"{ENV_B.replace('/', '_')}/momba-s2"]
    assert unfinished["finished"] == "False" and unfinished["used"] == "False"


def test_per_step_section_is_the_reports(results, report):
    analysis = analyse(collect(results), reps=REPS)
    lines = per_step_markdown(analysis)
    text = "\n".join(lines)
    assert lines[0] == "## Scores at each evaluation step"
    assert text in report.read_text()  # docs/results.md copies exactly this section
    table = [line for line in text.splitlines() if line.startswith("| `momba` | 1000 |")]
    assert len(table) == 2  # one row per task at the final step of the reference
    assert "| 1.00 |" in table[0]  # the reference's ratio to itself
    # the digest above the tables: each variant's HV ratio at the reference's last step
    digest = text.split("\n\n### ")[0].splitlines()
    header = next(line for line in digest if line.startswith("| task |"))
    names = [c.strip() for c in header.strip("|").split("|")]
    cells = {}
    for line in digest[digest.index(header) + 2 :]:
        if not line.startswith("|"):
            break
        row = dict(zip(names, (c.strip() for c in line.strip("|").split("|")), strict=True))
        cells[row["task"]] = row
    assert set(cells) == {ENV_A, ENV_B}
    assert (
        cells[ENV_B]["step"] == "1000" and cells[ENV_B]["`momba` seeds"] == "2"
    )  # seed 2 unfinished
    assert cells[ENV_B]["`capql`"] == "0.40 (2)"  # mean(0.3, 0.5) x ref over the ref's mean
    assert cells[ENV_A]["`capql`"] == "–"  # capql did not run on ENV_A
    assert cells[ENV_A]["`simba-w64`"] == cells[ENV_B]["`simba-w64`"] == "0.60 (2)"
    assert cells[ENV_A]["`no-fn`"] == "0.70 (2)"  # mean(0.69, 0.71)
    assert "`momba`" not in names  # the reference is the denominator, not a column


def test_report_is_deterministic(results, report):
    record = json.loads((report.parent / "report.json").read_text())
    again = build_tables(analyse(collect(results), reps=REPS))
    assert json.loads(json.dumps(again, default=float)) == record["tables"]


def test_reference_and_incomplete_options(results, tmp_path):
    with pytest.raises(ValueError, match="allowed: .*capql.*momba") as err:
        write_report(results, tmp_path / "r1", reference="nope", reps=REPS)
    assert "\n" not in str(err.value)
    col = collect(results, include_incomplete=True)
    group = col.groups[(ENV_B, "momba")]
    assert group.seeds == [0, 1, 2] and group.final_step == 500
    assert any("final step 500" in n for n in col.notes)
    analysis = analyse(collect(results), reference="capql", reps=REPS)
    agg = {(r.label, r.metric): r for m in ("hv", "eum") for r in analysis.aggregate[m]}
    assert agg[("capql", "hv")].estimate.point == pytest.approx(1.0)
    assert agg[("capql", "hv")].tasks == (ENV_B,)
    assert ("no-norm", "hv") not in agg  # capql did not run on ENV_A
    assert analysis.norm_ablation is None
    assert any("ablation skipped" in n for n in analysis.notes)


def test_user_errors(tmp_path):
    with pytest.raises(ValueError, match="no run folders under"):
        collect(tmp_path)
    with pytest.raises(ValueError, match="does not exist"):
        collect(tmp_path / "missing")
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(ValueError, match="not a folder"):
        collect(tmp_path / "file.txt")
    old = tmp_path / "old"
    old.mkdir()
    (old / "config.json").write_text(json.dumps({"momba_format": 999, "config": {}}))
    with pytest.raises(ValueError, match="format 999.*this momba reads format") as err:
        collect(tmp_path)
    assert "\n" not in str(err.value)


def test_cli_parser(tmp_path, capsys):
    results = tmp_path / "runs"
    for seed in (0, 1):
        _make_run(results, ENV_B, "momba", seed, 100.0 + seed)
    parser = argparse.ArgumentParser(prog="momba")
    add_parser(parser.add_subparsers(dest="command", required=True))
    out = tmp_path / "cli"
    args = parser.parse_args(["report", str(results), "--out", str(out), "--reps", str(REPS)])
    assert args.reference is None and not args.include_incomplete  # momba, or the first present
    assert run(args) == 0
    assert (out / "report.md").is_file()
    assert str(out / "report.md") in capsys.readouterr().out
    assert "Skipped" in (out / "report.md").read_text()  # no ablation cells: a note, no error
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "x.txt").write_text("mine")
    args = parser.parse_args(["report", str(results), "--out", str(tmp_path / "busy")])
    with pytest.raises(ValueError, match="already holds other files"):
        run(args)


# ------------------------------------------------------------------- training time (train_s)

#: (steps, train_s, hv) of each seed: momba-fast takes more seconds per step than capql.
TIMED = {
    "momba-fast": {
        0: ((0, 500, 1000), (0.0, 500.0, 1000.0), (100.0, 300.0, 500.0)),
        1: ((0, 500, 1000), (0.0, 600.0, 1200.0), (100.0, 500.0, 700.0)),
    },
    "capql": {
        0: ((0, 1000, 2000, 3000), (0.0, 200.0, 400.0, 600.0), (50.0, 100.0, 150.0, 200.0)),
        1: ((0, 1000, 2000, 3000), (0.0, 250.0, 500.0, 750.0), (50.0, 150.0, 250.0, 350.0)),
    },
}


def _timed_run(root, label, seed, steps, seconds, hv):
    config = dataclasses.replace(
        preset(label), env_id=ENV_A, seed=seed, steps=steps[-1], eval_every=steps[1]
    )
    folder = RunFolder(root / label / f"seed_{seed}")
    folder.create(config.to_dict(), "test")
    folder.write_metrics(
        [
            {"step": s, "hv": h, "eum": h / 100, "train_s": t}
            for s, t, h in zip(steps, seconds, hv, strict=True)
        ]
    )
    for s in steps:
        folder.write_front(s, _front(5, seed))
    return folder


@pytest.fixture(scope="module")
def timed(tmp_path_factory):
    """Two variants with train_s on ENV_A, and a third whose folders lack the column."""
    root = tmp_path_factory.mktemp("timed")
    for label, seeds in TIMED.items():
        for seed, (steps, seconds, hv) in seeds.items():
            _timed_run(root, label, seed, steps, seconds, hv)
    for seed in (0, 1):  # written before metrics.csv had train_s: the column is absent
        old = _make_run(root / "old", ENV_A, "momba", seed, 800.0)
        kept = _csv(old.metrics_path)
        with open(old.metrics_path, "w", newline="") as f:
            columns = [k for k in kept[0] if k != "train_s"]
            writer = csv.DictWriter(f, columns, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(kept)
    return root


def test_hv_at_equal_training_time_by_hand(timed):
    # the last evaluation at or before each time, never between two; NaN before the first
    at = tables.at_or_before(
        np.array([0.0, 10.0, 30.0]), np.array([1.0, 3.0, 4.0]), [-1, 0, 5, 10, 20, 31]
    )
    np.testing.assert_allclose(at, [np.nan, 1.0, 1.0, 3.0, 3.0, 4.0])
    analysis = analyse(collect(timed), reference="capql", reps=REPS)
    et = analysis.equal_time[ENV_A]
    # T: the slowest variant's last evaluation, mean over seeds: momba-fast (1000 + 1200) / 2
    assert et.t_s == pytest.approx(1100.0) and et.slowest == "momba-fast"
    assert et.common_s == pytest.approx(600.0)  # capql seed 0 ends first
    fast, capql = et.rows["momba-fast"], et.rows["capql"]
    # seed 0 ends at 1000 s < T: its last HV, 500, marked; seed 1's last evaluation at or
    # before 1100 s is the one at 600 s: 500 (not 500 + 200 * 500/600, interpolated)
    assert fast.hv_at_t == pytest.approx([500.0, 500.0])
    assert fast.before_t.tolist() == [True, False]
    assert capql.hv_at_t == pytest.approx([200.0, 350.0]) and capql.before_t.all()
    # at T0 = 600 s: capql seed 0 at its 600 s evaluation (200), seed 1 at its 500 s one
    # (250); momba-fast seed 0 at 500 s (300), seed 1 at 600 s (500)
    assert capql.hv_at_common == pytest.approx([200.0, 250.0])
    assert fast.hv_at_common == pytest.approx([300.0, 500.0])
    assert ("momba", ENV_A) not in {(lab, ENV_A) for lab in et.rows}

    rows = {r["label"]: r for r in build_tables(analysis)["equal_time"]}
    assert set(rows) == {"momba-fast", "capql"}  # momba has no train_s
    assert rows["momba-fast"]["hv_at_t_mean"] == pytest.approx(500.0)
    assert rows["momba-fast"]["hv_at_t_ratio"] == pytest.approx(500.0 / 275.0)
    assert rows["momba-fast"]["hv_at_common_ratio"] == pytest.approx(400.0 / 225.0)
    assert rows["capql"]["hv_at_t_ratio"] == pytest.approx(1.0)
    assert rows["momba-fast"]["before_t"] and rows["capql"]["before_t"]
    assert rows["capql"]["end_s"] == pytest.approx(675.0)
    assert [float(v) for v in rows["momba-fast"]["end_s_per_seed"].split()] == [1000.0, 1200.0]


def test_report_against_training_time(timed, tmp_path, monkeypatch):
    saved = saved_figures(monkeypatch)
    parser = argparse.ArgumentParser(prog="momba")
    add_parser(parser.add_subparsers(dest="command", required=True))
    out = tmp_path / "report"
    argv = ["report", str(timed), "--out", str(out), "--reps", str(REPS), "--x", "train_s"]
    args = parser.parse_args([*argv, "--reference", "capql"])
    assert run(args) == 0
    slug = ENV_A.replace("/", "_")
    for suffix in (".png", ".pdf"):
        path = out / "figures" / f"curves_{slug}{suffix}"
        assert path.is_file() and path.stat().st_size > 0

    # the curves reach 1000 s (momba-fast's common range ends where seed 0 ends): minutes
    def xlabels(stem):  # of the figure last saved as `stem`
        return [ax.get_xlabel() for ax in saved.stems[stem].axes]

    assert xlabels(f"curves_{slug}") == ["training time (min), evaluations excluded"] * 2
    assert figures.time_unit(600.0) == ("s", 1.0) and figures.time_unit(4e4) == ("h", 3600.0)
    curves = [r for r in _csv(out / "tables" / "curves_train_s.csv") if r["metric"] == "hv"]
    fast = {float(r["train_s"]): float(r["iqm"]) for r in curves if r["label"] == "momba-fast"}
    # every seed's own evaluation times inside [0, 1000] s, each seed at its last evaluation
    # by then: at 500 s seed 0 has 300 and seed 1 still its step-0 100; at 1000 s seed 1 its
    # 600 s evaluation, 500
    assert fast == pytest.approx({0.0: 100.0, 500.0: 200.0, 600.0: 400.0, 1000.0: 500.0})
    assert {r["label"] for r in curves} == {"momba-fast", "capql"}
    text = (out / "report.md").read_text()
    assert "## HV at equal training time" in text and "equal_time.csv" in text
    assert "T = 1100 s (18.3 min), `momba-fast`'s last" in text and "T₀ = 600 s (10 min)" in text
    assert "`capql` seed 0: its last evaluation, at 600 s (10 min)" in text
    assert "`momba-fast` seed 1:" not in text  # seed 1 reaches T

    equal = {r["label"]: r for r in _csv(out / "tables" / "equal_time.csv")}
    assert float(equal["momba-fast"]["hv_at_common_mean"]) == pytest.approx(400.0)
    # the folders without train_s: one line naming a folder, left out, no crash
    notes = [n for n in json.loads((out / "report.json").read_text())["notes"] if "train_s" in n]
    assert len(notes) == 1 and "\n" not in notes[0]
    assert str(timed / "old") in notes[0] and "momba" in notes[0]
    assert "and figures" in notes[0] and notes[0] in text
    # the default stays steps, and the table is there too
    write_report(timed, tmp_path / "steps", reference="capql", reps=REPS)
    assert xlabels(f"curves_{slug}") == ["environment steps"] * 2
    assert _csv(tmp_path / "steps" / "tables" / "equal_time.csv")
    assert not (tmp_path / "steps" / "tables" / "curves_train_s.csv").read_text()
    with pytest.raises(ValueError, match="--x 'time' is invalid; allowed: step, train_s"):
        write_report(timed, tmp_path / "bad", reference="capql", reps=REPS, x="time")


def test_splice_with_x_train_s_writes_the_equal_time_tables(timed, tmp_path):
    from momba.report.splice import marked, markers, report_section

    command = f"momba report {timed} --reference capql --x train_s"
    begin, end = markers(command)
    doc = tmp_path / "doc.md"
    doc.write_text(f"# Doc\n\n{begin}\n{end}\n")
    parser = argparse.ArgumentParser(prog="momba")
    add_parser(parser.add_subparsers(dest="command", required=True))
    argv = ["report", str(timed), "--out", str(tmp_path / "r"), "--reps", str(REPS)]
    splice = ["--reference", "capql", "--splice", str(doc)]
    args = parser.parse_args([*argv, "--x", "train_s", *splice])
    assert run(args) == 0
    section = marked(doc, command)
    text = "\n".join(section)
    assert section[0].startswith("Which variant gives the better front for the same training")
    assert "T = 1100 s (18.3 min), `momba-fast`'s last" in text
    assert not [line for line in section if line.startswith("## ")]  # the doc's own heading
    assert "equal_time.csv" not in text  # no link: the doc has no tables/ beside it
    assert "Scores at each evaluation step" not in text  # --x train_s: the equal-time tables
    assert section == report_section(timed, "capql", "train_s")
    # the per-step command names other markers: the doc holds none of them
    args = parser.parse_args([*argv, *splice])
    with pytest.raises(ValueError, match="must hold the line '<!-- begin: momba report"):
        run(args)


# ------------------------------------------------------- the benchmark (docs/protocol.md)


def test_probability_of_improvement_by_hand():
    _, metrics = stats.import_rliable()
    # X = [3, 4], Y = [1, 5]: of the 4 pairs, 3 > 1 and 4 > 1 win, both lose to 5: P = 0.5
    per_task, agg = stats.probability_of_improvement([[3.0], [4.0]], [[1.0], [5.0]], reps=REPS)
    assert per_task[0].point == pytest.approx(0.5) and agg.point == pytest.approx(0.5)
    assert 0.0 <= per_task[0].low <= 0.5 <= per_task[0].high <= 1.0
    # ties count 1/2: X = [2, 3], Y = [2, 1]: (2,2) 1/2, (2,1) 1, (3,2) 1, (3,1) 1 -> 3.5 / 4
    x = np.array([[2.0, 3.0], [3.0, 4.0]])  # task 2 is the first hand case
    y = np.array([[2.0, 1.0], [1.0, 5.0]])
    per_task, agg = stats.probability_of_improvement(x, y, reps=REPS, seed=1)
    assert [e.point for e in per_task] == pytest.approx([0.875, 0.5])
    assert agg.point == pytest.approx(0.6875)  # the mean over tasks, rliable's aggregate
    assert agg.point == pytest.approx(metrics.probability_of_improvement(x, y))
    assert agg.low <= agg.point <= agg.high
    again = stats.probability_of_improvement(x, y, reps=REPS, seed=1)
    assert again == (per_task, agg)  # seeded: the same intervals
    with pytest.raises(ValueError, match="the same number of task columns"):
        stats.probability_of_improvement(np.ones((2, 2)), np.ones((2, 3)), reps=REPS)


def test_pairwise_improvement_is_rliable_s_on_every_column_with_ties():
    _, metrics = stats.import_rliable()
    rng = np.random.default_rng(7)
    x = rng.integers(0, 4, size=(5, 6)).astype(float)  # few values: many ties
    y = rng.integers(0, 4, size=(3, 6)).astype(float)
    y[:, 2] = x[:3, 2]  # a column shared in part
    want = [metrics.probability_of_improvement(x[:, [t]], y[:, [t]]) for t in range(6)]
    assert stats.pairwise_improvement(x, y).tolist() == want  # exactly, not approximately
    same = x[:3]
    assert stats.pairwise_improvement(same, same).tolist() == [0.5] * 6  # rliable's equal case
    # and the bootstrap of the counted statistic is the bootstrap of rliable's, draw for draw
    per_task, agg = stats.probability_of_improvement(x, y, reps=REPS, seed=4)

    def rliable_per_task(a, b):
        values = [metrics.probability_of_improvement(a[:, [t]], b[:, [t]]) for t in range(6)]
        return np.array([*values, np.mean(values)])

    point, low, high = stats.bootstrap([x, y], rliable_per_task, reps=REPS, seed=4)
    got = [(e.point, e.low, e.high) for e in [*per_task, agg]]
    assert got == list(zip(point, low, high, strict=True))


def test_mean_ci_and_profiles_match_rliable():
    rly, _ = stats.import_rliable()
    scores = np.array([[1.0, 10.0], [2.0, 20.0], [6.0, 30.0]])
    est = stats.mean_ci(scores, reps=REPS, seed=2)
    assert [e.point for e in est] == pytest.approx([3.0, 20.0])
    assert 1.0 <= est[0].low <= est[0].high <= 6.0
    taus = np.array([0.0, 1.5, 5.0])
    profiles = stats.performance_profiles({"a": scores[:, :1]}, taus, reps=REPS, seed=2)
    frac, low, high = profiles["a"]
    assert frac == pytest.approx([1.0, 2 / 3, 1 / 3])  # fraction of scores above each tau
    np.random.seed(2)
    _, bands = rly.create_performance_profile({"a": scores[:, :1]}, taus, reps=REPS)
    np.testing.assert_array_equal(low, bands["a"][0])  # rliable's own profile, draw for draw
    np.testing.assert_array_equal(high, bands["a"][1])


#: The benchmark fixture's HV slope per step: HV(seed, step) = (1 + seed) * SLOPE * step.
SLOPE = {"capql-mb": 1.0, "capql-mb-60k": 1.0, "momba-cpu": 3.0, "momba-fast": 2.0}
#: train_s per step of the fixture's runs (the sweep's own timing, s)
SWEEP_S = {"capql-mb": 0.02, "capql-mb-60k": 0.02, "momba-cpu": 0.06, "momba-fast": 0.05}
#: the fixture's throughput file: seconds per 1,000 steps on ENV_A
THROUGHPUT = {"capql-mb": 12.0, "momba-cpu": 30.0, "momba-fast": 25.0}


def _bench_run(root, env_id, label, seed, last):
    algo = "capql-mb" if label.startswith("capql-mb") else "momba"
    base = Config(algo=algo, label=label) if algo != "momba" else preset(label)
    config = dataclasses.replace(base, env_id=env_id, seed=seed, steps=last, eval_every=5000)
    folder = RunFolder(root / label / env_id.replace("/", "-") / f"seed_{seed}")
    folder.create(config.to_dict(), "test")
    steps = range(0, last + 1, 5000)
    hv = {s: (1 + seed) * SLOPE[label] * s for s in steps}
    folder.write_metrics(
        [{"step": s, "hv": hv[s], "eum": hv[s] / 100, "train_s": SWEEP_S[label] * s} for s in steps]
    )
    for s in steps:
        folder.write_front(s, _front(5, seed))


@pytest.fixture(scope="module")
def bench_root(tmp_path_factory):
    """ENV_A: three seeds of everything and capql-mb's 60k curve; ENV_B: momba-fast lacks seed 2."""
    root = tmp_path_factory.mktemp("benchmark")
    for seed in (0, 1, 2):
        for label in ("capql-mb", "momba-cpu", "momba-fast"):
            _bench_run(root, ENV_A, label, seed, 20000)
            if label != "momba-fast" or seed < 2:
                _bench_run(root, ENV_B, label, seed, 20000)
        _bench_run(root, ENV_A, "capql-mb-60k", seed, 60000)
    throughput = root / "throughput.json"
    throughput.write_text(
        json.dumps(
            {
                "format": "momba-throughput/2",
                "runs": [
                    {
                        "machine": "cpu Test CPU (2 cores; avx2)",
                        "cpu": {"model": "Test CPU", "cores": 2, "features": ["avx2"]},
                        "seconds_per_1000_steps": {ENV_A: THROUGHPUT},
                    }
                ],
            }
        )
    )
    return root


def test_benchmark_tables_by_hand(bench_root):
    from momba.report.benchmark import read_throughput

    tp = read_throughput(bench_root / "throughput.json")
    analysis = analyse(collect(bench_root), reference="capql-mb", reps=REPS, throughput=tp)
    b = analysis.benchmark
    assert b.curves == {"capql-mb": "capql-mb-60k"}  # the naming convention: LABEL-<N>k
    assert b.compare == ("momba-fast", "momba-cpu") and b.required_seeds == 3  # preset order
    # ENV_B: momba-fast has 2 of the 3 seeds, so it is unfinished: it waits, and both tasks
    # count for the finished momba-cpu (docs/protocol.md v1.5)
    assert b.members == ("momba-cpu",) and b.counted == (ENV_A, ENV_B)
    assert b.steps == {ENV_A: 20000, ENV_B: 20000}
    assert {lab for _, lab in b.scores} == {"capql-mb", "momba-cpu", "momba-fast"}  # no 60k
    assert "capql-mb-60k" not in {r.label for r in analysis.aggregate["hv"]}
    # at 20k: capql-mb 20k, 40k, 60k (mean 40k); momba-cpu 60k, 120k, 180k (3x)
    cpu = b.scores[(ENV_A, "momba-cpu")]
    assert cpu.hv_mean.point == pytest.approx(120000.0) and cpu.hv_ratio == pytest.approx(3.0)
    assert cpu.hv_mean.low >= 60000.0 and cpu.hv_mean.high <= 180000.0
    # P(cpu > capql-mb): 60k beats 20k and 40k, ties 60k (1/2); 120k and 180k beat all: 8.5/9
    imp = b.improvement["momba-cpu"]
    assert imp.per_task[ENV_A].point == pytest.approx(8.5 / 9)
    assert imp.aggregate.point == pytest.approx(8.5 / 9)  # the same on both counted tasks
    assert "momba-fast" not in b.improvement and "momba-fast" not in b.iqm  # it waits
    assert b.scores[(ENV_A, "momba-fast")].hv_ratio == pytest.approx(2.0)  # still shown
    # normalised HV of momba-cpu: (1, 2, 3) * 60k / 40k; IQM of 3 trims nothing
    assert b.normalised("momba-cpu")[:, 0] == pytest.approx([1.5, 3.0, 4.5])
    assert b.iqm["momba-cpu"].point == pytest.approx(3.0)
    assert b.iqm["capql-mb"].point == pytest.approx(1.0)
    frac = b.profiles["momba-cpu"][0]
    assert frac[0] == pytest.approx(1.0) and frac[-1] == pytest.approx(0.0)

    # equal time: T = N * 0.03 s (momba-cpu). N = 10k: T = 300 s; capql-mb reaches 25,000
    # steps (its 60k curve's evaluation there), momba-fast 12,000: its 10k evaluation.
    # N = 20k: T = 600 s; capql-mb 50,000; momba-fast 24,000: capped at its last, 20k.
    rows = {(r.n_steps, r.label): r for r in b.equal_time}
    ref10, ref20 = rows[(10000, "capql-mb")], rows[(20000, "capql-mb")]
    assert ref10.source == "capql-mb-60k" and ref10.seeds == (0, 1, 2)
    assert (ref10.t_s, ref10.step, ref10.read_step) == pytest.approx((300.0, 25000.0, 25000))
    assert ref10.hv_mean == pytest.approx(2 * 25000.0) and not ref10.capped
    fast10, fast20 = rows[(10000, "momba-fast")], rows[(20000, "momba-fast")]
    assert fast10.step == pytest.approx(12000.0) and fast10.read_step == 10000
    assert fast10.hv_mean == pytest.approx(2 * 2 * 10000.0) and not fast10.capped
    assert fast20.read_step == 20000 and fast20.capped
    assert fast20.ratio == pytest.approx(2 * 2 * 20000.0 / (2 * 50000.0))  # 0.8
    cpu20 = rows[(20000, "momba-cpu")]
    assert cpu20.read_step == 20000 and not cpu20.capped
    assert cpu20.ratio == pytest.approx(3 * 2 * 20000.0 / (2 * 50000.0))  # 1.2
    # the sweep's train_s: 0.06 s per momba-cpu step, T = 1200 s at N = 20k: capql-mb 60,000
    # steps (0.02 s each), momba-fast 24,000 (capped at 20k)
    assert cpu20.sweep["s_per_1000"] == pytest.approx(60.0)
    assert ref20.sweep["read_step"] == 60000 and fast20.sweep["capped"]
    assert cpu20.sweep["ratio"] == pytest.approx(3 * 20000.0 / 60000.0)  # 1.0
    assert fast20.sweep["ratio"] == pytest.approx(2 * 20000.0 / 60000.0)
    assert b.equal_counted == (ENV_A,)

    verdicts = {(c.number, c.label): c for c in b.claims}
    # both tasks counted for momba-cpu; momba-fast waits
    assert "2 of 2 tasks counted (n = 3)" in verdicts[(1, "momba-cpu")].reason
    assert verdicts[(1, "momba-fast")].verdict == "not yet decidable"
    assert verdicts[(1, "momba-fast")].reason == "unfinished: 3 seeds on 1 of 2 tasks; it waits"
    # claim 2: ENV_B has no throughput, so 1 of 2 tasks count; momba-cpu above on it
    assert verdicts[(2, "momba-cpu")].verdict == "not yet decidable"
    assert "below on 0" in verdicts[(2, "momba-cpu")].reason


def test_a_finished_variant_counts_again_where_it_was_waiting(bench_root, tmp_path):
    """momba-fast's missing seed 2 on ENV_B added: every variant finished, both tasks count."""
    import shutil

    root = tmp_path / "root"
    shutil.copytree(bench_root, root)
    _bench_run(root, ENV_B, "momba-fast", 2, 20000)
    analysis = analyse(collect(root), reference="capql-mb", reps=REPS)
    b = analysis.benchmark
    assert b.members == ("momba-fast", "momba-cpu") and b.counted == (ENV_A, ENV_B)
    assert not any("unfinished" in n for n in analysis.notes)
    # momba-fast 40k, 80k, 120k: 40k beats 20k, ties 40k, loses to 60k (1.5); 80k, 120k: 3 each
    imp = b.improvement["momba-fast"]
    assert imp.per_task[ENV_A].point == pytest.approx(7.5 / 9)
    assert imp.aggregate.point == pytest.approx(7.5 / 9)  # the same on ENV_B
    assert b.iqm["momba-fast"].point == pytest.approx(2.0)  # (1, 2, 3) x 40k / 40k, twice


def test_claim_2_counts_a_task_whose_third_method_lacks_a_seed(bench_root, tmp_path):
    """ENV_A without momba-fast's seed 2: the capql-mb / momba-cpu pair still reads seeds 0-2."""
    import shutil

    root = tmp_path / "root"
    shutil.copytree(bench_root, root)
    shutil.rmtree(root / "momba-fast" / ENV_A.replace("/", "-") / "seed_2")
    analysis = analyse(collect(root), reference="capql-mb", reps=REPS)
    b = analysis.benchmark
    assert b.equal_counted == (ENV_A,)  # as with every seed of momba-fast in
    rows = {(r.n_steps, r.label): r for r in b.equal_time}
    assert {lab for _, lab in rows} == {"capql-mb", "momba-cpu"}
    cpu20 = rows[(20000, "momba-cpu")]
    assert cpu20.seeds == (0, 1, 2) and cpu20.ratio == pytest.approx(1.2)  # as by hand above
    assert f"{ENV_A}: 'momba-fast' lacks seed(s) 2 of the seeds 'capql-mb' and 'momba-cpu'" in (
        " ".join(analysis.notes)
    )
    claim2 = next(c for c in b.claims if c.number == 2)
    assert "at least capql-mb's on 1, below on 0" in claim2.reason


def test_claims_decision_rules():
    from momba.report.benchmark import Benchmark, Improvement, claims
    from momba.report.stats import Estimate

    tasks = tuple(f"t{i}" for i in range(7))

    def bench(lows: list[float], agg_low: float, counted: int = 7) -> Benchmark:
        per_task = {t: Estimate(0.7, lo, 0.9) for t, lo in zip(tasks[:counted], lows, strict=True)}
        imp = Improvement("x", tasks[:counted], 5, per_task, Estimate(0.7, agg_low, 0.9))
        fields = {f.name: None for f in dataclasses.fields(Benchmark)}
        return dataclasses.replace(
            Benchmark(**fields),
            reference="ref",
            compare=("x",),
            pace="none",
            all_tasks=tasks,
            counted=tasks[:counted],
            improvement={"x": imp},
            members=("x",),
        )

    def verdict(*args, **kwargs) -> str:
        return claims(bench(*args, **kwargs))[0].verdict

    assert verdict([0.6] * 7, 0.55) == "holds"
    assert verdict([0.6] * 5 + [0.4] * 2, 0.55) == "holds"  # 5 of 7 above
    assert verdict([0.6] * 4 + [0.4] * 3, 0.55) == "fails"  # 3 tasks against
    assert verdict([0.6] * 7, 0.5) == "fails"  # the aggregate's lower bound at 0.5
    assert verdict([0.6] * 5, 0.4, counted=5) == "not yet decidable"  # 2 tasks missing
    assert verdict([0.4] * 3, 0.4, counted=3) == "fails"  # decided with tasks missing
    one_seed = bench([0.6] * 7, 0.55)
    one_seed.improvement["x"] = dataclasses.replace(one_seed.improvement["x"], num_seeds=1)
    assert claims(one_seed)[0].verdict == "not decidable"  # 1 seed: its interval is a point


def test_benchmark_section_cli_and_splice(bench_root, tmp_path):
    from momba.provenance import cpu_info
    from momba.report.benchmark import cpu_text
    from momba.report.splice import marked, markers

    tp = bench_root / "throughput.json"
    command = f"momba report {bench_root} --reference capql-mb --throughput {tp} --reps {REPS}"
    begin, end = markers(command)
    doc = tmp_path / "doc.md"
    doc.write_text(f"# Doc\n\n{begin}\n{end}\n")
    parser = argparse.ArgumentParser(prog="momba")
    add_parser(parser.add_subparsers(dest="command", required=True))
    out = tmp_path / "r"
    argv = ["report", str(bench_root), "--out", str(out), "--reps", str(REPS)]
    argv += ["--reference", "capql-mb", "--throughput", str(tp), "--splice", str(doc)]
    assert run(parser.parse_args(argv)) == 0
    text = (out / "report.md").read_text()
    assert "## Benchmark (docs/protocol.md §4–§6)" in text
    assert "figures/performance_profiles.png" in text
    for name in ("claims", "benchmark_aggregate", "benchmark_tasks", "performance_profiles"):
        assert _csv(out / "tables" / f"{name}.csv"), name
    equal = _csv(out / "tables" / "equal_time_throughput.csv")
    fast = next(r for r in equal if r["label"] == "momba-fast" and r["n_steps"] == "20000")
    assert fast["capped"] == "True" and fast["read_step"] == "20000"
    here = cpu_text(cpu_info())  # the synthetic runs' provenance: this machine
    assert fast["sweep_flag"] == f"trials on {here}, throughput on Test CPU, 2 cores, AVX2"
    section = "\n".join(marked(doc, command))
    # both tasks count: momba-fast, short of a seed on the other, is unfinished and waits
    assert "2 of 2 task(s) count" in section and "24,000 → 20,000 ◦" in section
    assert "(`momba-cpu`; unfinished, it waits: `momba-fast`)" in section
    assert "| momba/Hopper-v4 | 20,000 | `capql-mb` (capql-mb-60k) | 3 |" in section
    assert "performance_profiles.png" not in section  # the doc has no figures beside it
    assert "### momba/Hopper-v4" in section  # then the per-step tables
    digest = section.split("**Scores at each evaluation step.**")[1].split("### ")[0]
    assert "`momba-cpu`" in digest and "capql-mb-60k" not in digest  # no curve column
    # one-line errors for bad inputs
    base = [*argv[:6], "--reference", "capql-mb"]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "other"}))
    with pytest.raises(ValueError, match="has format 'other'; allowed: .*'momba-throughput/2'"):
        run(parser.parse_args([*base, "--throughput", str(bad)]))
    with pytest.raises(ValueError, match="--curve-of 'capql-mb' is invalid"):
        run(parser.parse_args([*base, "--curve-of", "capql-mb"]))
    with pytest.raises(ValueError, match="--compare 'capql-mb-60k' is not a compared variant"):
        run(parser.parse_args([*base, "--compare", "capql-mb-60k"]))


def test_a_task_whose_reference_hv_is_zero_does_not_count(tmp_path, monkeypatch):
    monkeypatch.setitem(SLOPE, "capql-mb", 0.0)  # the reference's HV is 0 at every step
    for seed in (0, 1):
        for label in ("capql-mb", "momba-cpu"):
            _bench_run(tmp_path, ENV_A, label, seed, 20000)
    analysis = analyse(collect(tmp_path), reference="capql-mb", reps=REPS)
    b = analysis.benchmark
    assert b.counted == () and not b.iqm and not b.profiles
    assert any("mean HV at 20000 steps is 0, not > 0" in n for n in analysis.notes)
    assert b.claims[0].verdict == "not yet decidable"
    assert b.scores[(ENV_A, "momba-cpu")].hv_mean.point == pytest.approx(3 * 1.5 * 20000.0)


def test_equal_time_takes_the_median_of_the_quiet_throughput_runs(bench_root, tmp_path):
    """Two quiet runs (capql-mb 12 and 18 s / 1k steps) and one beside other work (left out)."""
    from momba.report.benchmark import read_throughput
    from momba.report.splice import report_section

    cpu = {"model": "Test CPU", "cores": 2, "features": ["avx2"]}
    runs = [
        {"machine": "m1", "cpu": cpu, "seconds_per_1000_steps": {ENV_A: THROUGHPUT}},
        {
            "machine": "m2",
            "cpu": cpu,
            "other_cpu_share": 0.0,
            "seconds_per_1000_steps": {ENV_A: THROUGHPUT | {"capql-mb": 18.0}},
        },
        {
            "machine": "m3",
            "cpu": cpu,
            "other_cpu_share": 0.3,
            "seconds_per_1000_steps": {ENV_A: THROUGHPUT | {"capql-mb": 100.0}},
        },
    ]
    path = tmp_path / "throughput.json"
    path.write_text(json.dumps({"format": "momba-throughput/2", "runs": runs}))
    tp = read_throughput(path)
    assert len(tp.runs) == 2 and tp.left_out == 1
    assert tp.per_step(ENV_A, "capql-mb") == pytest.approx(0.015)  # median of 12 and 18 ms
    assert tp.machine.startswith("2 run(s), c the median over them, on Test CPU, 2 cores, AVX2")
    assert "in each: not recorded, 0%; 1 run(s) beside other work left out" in tp.machine
    b = analyse(collect(bench_root), reference="capql-mb", reps=REPS, throughput=tp).benchmark
    rows = {(r.n_steps, r.label): r for r in b.equal_time}
    # N = 10k: T = 300 s of momba-cpu (30 ms a step in both runs). capql-mb at the median
    # 15 ms reaches 20,000 steps (HV 2 x 20k); run 1 alone (12 ms) 25,000, run 2 (18 ms)
    # 16,667, read at 15,000: the reading depends on the run
    ref10 = rows[(10000, "capql-mb")]
    assert ref10.step == pytest.approx(20000.0) and ref10.read_step == 20000
    assert ref10.hv_mean == pytest.approx(2 * 20000.0)
    assert ref10.run_reads == (25000, 15000) and not ref10.robust
    assert rows[(10000, "momba-fast")].run_reads == (10000, 10000)  # the same in both
    assert rows[(10000, "momba-fast")].robust
    text = "\n".join(report_section(bench_root, "capql-mb", reps=REPS, throughput=tp))
    assert "20,000 → 20,000 ‡" in text
    assert f"‡ Steps read with each throughput run's c: {ENV_A} N = 10,000 `capql-mb`: " in text
    assert "`capql-mb`: 25,000, 15,000" in text
    # one-line errors: no runs, no quiet run, a share outside [0, 1]
    for runs_, match in (
        ([], "has no runs"),
        ([runs[2]], "has no quiet run"),
        ([runs[0] | {"other_cpu_share": 2}], "run 1 has other_cpu_share 2, not in"),
    ):
        path.write_text(json.dumps({"format": "momba-throughput/2", "runs": runs_}))
        with pytest.raises(ValueError, match=match):
            read_throughput(path)


def test_digest_and_the_roots_own_throughput_file(bench_root, tmp_path):
    from momba.report.splice import marked, markers

    # without --throughput the root's throughput.json is read (docs/protocol.md §5)
    b = analyse(collect(bench_root), reference="capql-mb", reps=REPS).benchmark
    assert b.throughput is not None and b.throughput.path == bench_root / "throughput.json"
    assert {r.n_steps for r in b.equal_time} == {10000, 20000}
    command = f"momba report {bench_root} --reference capql-mb --digest --reps {REPS}"
    begin, end = markers(command)
    doc = tmp_path / "README.md"
    doc.write_text(f"# Read me\n\n{begin}\n{end}\n")
    parser = argparse.ArgumentParser(prog="momba")
    add_parser(parser.add_subparsers(dest="command", required=True))
    argv = ["report", str(bench_root), "--out", str(tmp_path / "r"), "--reps", str(REPS)]
    argv += ["--reference", "capql-mb", "--digest"]
    assert run(parser.parse_args([*argv, "--splice", str(doc)])) == 0
    section = marked(doc, command)
    text = "\n".join(section)
    assert section[0].startswith("**Claims** (docs/protocol.md §6")
    assert "| 2 | `momba-cpu` | not yet decidable |" in text
    # HV over capql-mb's at 20k, seeds in brackets: momba-fast 2x on ENV_A (3 seeds)
    assert f"| {ENV_A} | 20000 | 3 | 2.00 (3) | 3.00 (3) |" in text
    assert f"| {ENV_B} | 20000 | 3 | 1.50 (2) | 3.00 (3) |" in text
    assert "capql-mb-60k" not in text and "| trial | commit | CPU |" not in text
    with pytest.raises(ValueError, match="--digest without --splice is invalid"):
        run(parser.parse_args(argv))
    with pytest.raises(ValueError, match="--scale cpu is invalid without --plan"):
        run(parser.parse_args([*argv, "--splice", str(doc), "--scale", "cpu"]))


def test_plan_sets_the_tasks_and_seeds_a_claim_needs(bench_root, tmp_path):
    from momba.report.benchmark import read_plan

    sweep = tmp_path / "plan.yaml"
    sweep.write_text(
        f"name: plan\nenvs: [{ENV_A}, {ENV_B}, momba/Ant-v4]\nseeds: 4\nsteps: 20000\n"
        "variants:\n  - {algo: capql-mb}\n  - momba-cpu\n"
    )
    plan = read_plan(sweep)
    assert plan["capql-mb"] == (("momba/Ant-v4", ENV_A, ENV_B), (0, 1, 2, 3))  # sorted
    b = analyse(collect(bench_root), reference="capql-mb", reps=REPS, plan=plan).benchmark
    assert b.planned and b.required_seeds == 4 and b.counted == ()  # 3 of 4 seeds so far
    assert len(b.all_tasks) == 3  # Ant is planned, without a run yet
    assert b.claims[0].reason == "0 of 3 planned tasks counted"
    b = analyse(
        collect(bench_root), reference="capql-mb", reps=REPS, plan=plan, required_seeds=3
    ).benchmark
    assert b.counted == (ENV_A, ENV_B)  # momba-fast, short of seed 2 on ENV_B, waits
    assert b.claims[0].reason == "unfinished: 3 seeds on 1 of 3 planned tasks; it waits"
    assert "2 of 3 planned tasks counted (n = 3)" in b.claims[1].reason
    with pytest.raises(ValueError, match="--plan plans no trial labelled 'momba-fast'"):
        analyse(collect(bench_root), reference="momba-fast", reps=REPS, plan=plan)
    # a scale that plans other cells (sweeps/ablations.yaml: cpu runs 2 of its 7 tasks)
    assert len(read_plan("sweeps/ablations.yaml")["momba-cpu"][0]) == 7
    assert read_plan("sweeps/ablations.yaml", "cpu")["momba-cpu"] == (
        ("momba/Ant-v4", "momba/Walker2d-v4"),
        (0, 1, 2),
    )
    with pytest.raises(ValueError, match="unknown scale 'gpu'; allowed: cpu"):
        read_plan("sweeps/ablations.yaml", "gpu")


def test_a_figure_saved_at_two_times_has_the_same_bytes(tmp_path, monkeypatch):
    """A regenerated report over the same results changes no figure file (no PDF date)."""
    plt = figures.pyplot()
    written = []
    for epoch in ("1000000000", "1700000000"):  # matplotlib's clock for the PDF date
        monkeypatch.setenv("SOURCE_DATE_EPOCH", epoch)
        fig, ax = plt.subplots()
        ax.plot([0, 1], [1, 0])
        written.append([p.read_bytes() for p in figures.save(fig, tmp_path / epoch / "fig")])
    assert written[0] == written[1] and len(written[0]) == 2


def test_load_log_flags_trials_beside_other_work(bench_root, tmp_path):
    """ROOT/cpu_load.csv: a trial whose samples show other work above 5% flags its task."""
    import shutil

    from momba.experiments.cpu_load import COLUMNS, LOG_NAME
    from momba.report.benchmark import read_throughput, sweep_flag

    root = tmp_path / "root"
    shutil.copytree(bench_root, root)
    slug = ENV_A.replace("/", "-")
    with (root / LOG_NAME).open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        for trial, other in ((f"momba-cpu/{slug}/seed_0", 0.3), (f"capql-mb/{slug}/seed_1", 0.0)):
            row = {"utc": "2026-12-24T10:00:00Z", "interval_s": 30, "cores": 2, "trial": trial}
            counts = {"busy_cores": 2, "trial_cores": 1.7, "sweep_cores": 0, "other_cores": 0}
            writer.writerow(row | counts)
            writer.writerow(row | counts | {"other_cores": other, "utc": "2026-12-24T10:00:30Z"})
    tp = read_throughput(root / "throughput.json")
    b = analyse(collect(root), reference="capql-mb", reps=REPS, throughput=tp).benchmark
    load = b.loads[ENV_A]
    assert (load.recorded, load.beside) == (2, ((f"momba-cpu/{slug}/seed_0", 0.075),))
    assert b.loads[ENV_B].recorded == 0 and not b.loads[ENV_B].beside
    # 0.3 of 2 cores on one of two samples: a mean share of 7.5%, above 5%
    assert sweep_flag(b, ENV_A).endswith(
        "1 of 2 logged trials beside other work (other processes' mean share of the CPU up to 8%)"
    )
    assert "beside other work" not in sweep_flag(b, ENV_B)
    # the provenance table beside the spliced sections: each trial's share, over its minutes
    from momba.report.splice import provenance_lines

    rows = {line.split(" | ")[0]: line for line in provenance_lines(root) if line.startswith("| `")}
    assert rows[f"| `momba-cpu/{slug}/seed_0`"].endswith("| 8% (1 min) ⚠ |")
    assert rows[f"| `capql-mb/{slug}/seed_1`"].endswith("| 0% (1 min) |")
    assert rows[f"| `capql-mb/{slug}/seed_0`"].endswith("| not logged |")
