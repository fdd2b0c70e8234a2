"""The report's ablations (momba/report/ablations.py): cells recognised by config, Shapley values
with bootstrap intervals over seeds, the critic-type table, on synthetic run folders laid out as
``sweeps/ablations.yaml --scale cpu`` writes them (its own configs, shortened)."""

import csv
import dataclasses
import json

import numpy as np
import pytest

from momba.experiments import load_sweep
from momba.report import ablations, write_report
from momba.report.collect import collect
from momba.report.tables import analyse, default_reference
from momba.training.checkpoint import save_checkpoint
from momba.training.run_folder import RunFolder

REPS = 200  # bootstrap replications in tests (the report's default is 2000)
WALKER, ANT = "momba/Walker2d-v4", "momba/Ant-v4"
BASE_HV = {WALKER: 4000.0, ANT: 2500.0}  # the base's final HV on each task, every seed
#: The 3-player game v(S) = 0.25 + 0.1 FN + 0.5 ON + 0.05 WN + 0.1 FN·ON (normalised HV of
#: the cell with exactly S on; v(all) = 1, the base). By hand: each player's own term plus
#: half of the FN·ON interaction: φ_FN = 0.1 + 0.05, φ_ON = 0.5 + 0.05, φ_WN = 0.05,
#: adding up to v(all) − v(none) = 0.75 (ON's share 0.55 / 0.75 = 73%).
SHAPLEY = {"FN": 0.15, "ON": 0.55, "WN": 0.05}
NORM_LABELS = {  # label -> components on
    "momba-cpu": {"FN", "ON", "WN"},
    "momba-cpu-no-fn": {"ON", "WN"},
    "momba-cpu-no-on": {"FN", "WN"},
    "momba-cpu-no-wn": {"FN", "ON"},
    "momba-cpu-no-fn-on": {"WN"},
    "momba-cpu-no-fn-wn": {"ON"},
    "momba-cpu-no-on-wn": {"FN"},
    "momba-cpu-no-norm": set(),
}
#: Normalised HV of the critic cells (each cell's seeds all equal).
CRITIC_V = {
    "momba-cpu-simba-mse": 0.6,
    "momba-cpu-mlp-ce": 0.8,
    "momba-cpu-mlp-mse": 0.4,
    "momba-cpu-vector": 0.9,
}


def v_of(on: set[str]) -> float:
    fn, o, wn = ("FN" in on), ("ON" in on), ("WN" in on)
    return 0.25 + 0.1 * fn + 0.5 * o + 0.05 * wn + 0.1 * (fn and o)


def cell_values() -> dict[str, float]:
    """Normalised final HV of every cell of sweeps/ablations.yaml."""
    return {label: v_of(on) for label, on in NORM_LABELS.items()} | CRITIC_V


@pytest.fixture(scope="module")
def configs():
    """``{(env_id, label, seed): Config}`` of sweeps/ablations.yaml --scale cpu."""
    sweep = load_sweep("sweeps/ablations.yaml", scale="cpu")
    return {(t.config.env_id, t.config.label, t.config.seed): t.config for t in sweep.trials}


def make_run(root, config, final_hv, *, steps=1000):
    """A finished run folder of ``config``, shortened to ``steps``, final HV ``final_hv``."""
    config = dataclasses.replace(config, steps=steps, eval_every=steps // 2)
    folder = RunFolder(
        root / config.label / config.env_id.replace("/", "-") / f"seed_{config.seed}"
    )
    folder.create(config.to_dict(), "test")
    rows = []
    for step in (0, steps // 2, steps):
        frac = 0.1 + 0.9 * step / steps
        rows.append({"step": step, "hv": final_hv * frac, "eum": final_hv * frac / 100})
        returns = np.stack([np.linspace(0, 100, 5), np.linspace(100, 0, 5)], axis=1)
        folder.write_front(
            step,
            {
                "preferences": np.stack([np.linspace(0, 1, 5), np.linspace(1, 0, 5)], axis=1),
                "returns": returns,
                "episode_returns": returns[:, None, :],
                "episode_lengths": np.full((5, 1), 1000),
                "seed": np.asarray(config.seed),
            },
        )
    folder.write_metrics(rows)
    meta = {"config": config.to_dict(), "step": steps, "rows": rows, "finished": True}
    save_checkpoint(folder.checkpoint_path, {}, meta)
    return folder


def build(root, configs, values, *, envs=(WALKER, ANT), seeds=(0, 1, 2), jitter=None):
    """Every cell of ``values`` on ``envs`` x ``seeds``: HV = value x the base's HV (x jitter)."""
    for (env, label, seed), config in configs.items():
        if env in envs and seed in seeds and label in values:
            factor = 1.0 if jitter is None else jitter(label, env, seed)
            make_run(root, config, values[label] * factor * BASE_HV[env])
    return root


@pytest.fixture(scope="module")
def equal_seeds(tmp_path_factory, configs):
    """The miniature with every seed of a cell equal: each v(S) exactly as in the game."""
    return build(tmp_path_factory.mktemp("equal"), configs, cell_values())


def _csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# ------------------------------------------------------------------------- recognition


def test_cells_are_recognised_by_config(equal_seeds):
    col = collect(equal_seeds)
    designs, notes = ablations.label_designs(col)
    assert not notes and len(designs) == 12
    assert ablations.find_base(col) == "momba-cpu"
    cells = ablations.cells_of("momba-cpu", designs)
    families = {label: ablations.family(diff) for label, diff in cells.items()}
    assert {label for label, f in families.items() if f == "normalisation"} == set(NORM_LABELS)
    assert {label for label, f in families.items() if f == "critic"} == set(CRITIC_V)
    assert cells["momba-cpu-no-fn-wn"] == {
        "agent.feature_norm": False,
        "agent.weight_norm": False,
    }
    assert cells["momba-cpu-mlp-ce"] == {
        "agent.actor.width": 256,
        "agent.architecture": "mlp",
        "agent.critic.width": 482,
    }
    # a field missing from an older config.json is its default, not a change
    older = col.groups[(WALKER, "momba-cpu-no-fn")].runs[0].config
    older = {**older, "agent": {k: v for k, v in older["agent"].items() if k != "matmul_dtype"}}
    assert ablations.design(older) == designs["momba-cpu-no-fn"]
    # a label of another budget (not an agent field) is no cell of the base
    other = dict(designs, longer={**designs["momba-cpu"], "steps": 2000})
    assert "longer" not in ablations.cells_of("momba-cpu", other)
    assert ablations.changes(designs["momba-cpu"], other["longer"]) is None


def test_default_reference_falls_back_to_the_base_without_momba(equal_seeds):
    col = collect(equal_seeds)
    reference, note = default_reference(col)
    assert reference == "momba-cpu" and "normalised by 'momba-cpu'" in note
    assert analyse(col, reference="momba-cpu-no-fn", reps=REPS).reference == "momba-cpu-no-fn"
    with pytest.raises(ValueError, match="--reference 'nope' is not the label"):
        analyse(col, reference="nope", reps=REPS)
    # a reference that is no full Momba: the report runs, the ablations are skipped with a note
    analysis = analyse(col, reference="momba-cpu-mlp-ce", reps=REPS)
    assert analysis.ablation is None and analysis.norm_ablation is None
    assert any("is not a full Momba" in n for n in analysis.notes)


# ----------------------------------------------------------------- Shapley and the cells


def test_shapley_values_of_a_known_game_and_point_intervals(equal_seeds):
    analysis = analyse(collect(equal_seeds), reps=REPS)  # the default reference: momba
    assert analysis.reference == "momba-cpu"
    assert any("no finished run is labelled 'momba'" in n for n in analysis.notes)
    ab = analysis.norm_ablation
    assert ab is not None and ab.tasks == (ANT, WALKER)
    assert {label: set(on) for label, (on, _) in ab.cells.items()} == NORM_LABELS
    assert list(ab.cells)[0] == "momba-cpu" and list(ab.cells)[-1] == "momba-cpu-no-norm"
    for label, (on, score) in ab.cells.items():
        assert score.estimate.point == pytest.approx(v_of(on)), label
        assert score.num_seeds == 3
    assert ab.total == pytest.approx(0.75)
    for player, value in SHAPLEY.items():
        e = ab.shapley[player]
        # every seed of every (cell, task) equal: each resample is the data, the CI a point
        assert (e.point, e.low, e.high) == pytest.approx((value, value, value)), player
    assert ab.share("ON") == pytest.approx(0.55 / 0.75)


def test_shapley_intervals_come_from_resampling_seeds(tmp_path, configs):
    """Only the no-norm cell's seeds differ, so only v(∅) varies across resamples.

    Each φ_i = (terms without v(∅)) − v(∅)/3, so on every replication the three move
    together: their intervals have one width, a third of v(∅)'s spread, and contain the point.
    """
    spread = {0: 0.8, 1: 1.0, 2: 1.2}  # no-norm's seeds: 0.2, 0.25, 0.3 x the base

    def jitter(label, env, seed):
        return spread[seed] if label == "momba-cpu-no-norm" else 1.0

    build(tmp_path, configs, cell_values(), jitter=jitter)
    ab = analyse(collect(tmp_path), reps=REPS).norm_ablation
    widths = []
    for player, value in SHAPLEY.items():
        e = ab.shapley[player]
        assert e.point == pytest.approx(value)  # seeds symmetric around v(∅) = 0.25
        assert e.low < e.point < e.high
        widths.append(e.high - e.low)
    assert widths == pytest.approx([widths[0]] * 3)
    # v(∅) of a resample lies within [0.2, 0.3] (the IQM of values from 0.2 to 0.3)
    assert 0 < widths[0] <= (0.3 - 0.2) / 3 + 1e-12
    no_norm = ab.cells["momba-cpu-no-norm"][1].estimate
    assert (no_norm.point, no_norm.low < 0.25 < no_norm.high) == (pytest.approx(0.25), True)


def test_a_partly_finished_sweep_uses_the_tasks_every_cell_ran(tmp_path, configs):
    """Seed 0 of Walker2d for every cell, Ant for the base alone: Walker2d, one seed."""
    build(tmp_path, configs, cell_values(), envs=(WALKER,), seeds=(0,))
    build(tmp_path, configs, {"momba-cpu": 1.0}, envs=(ANT,), seeds=(0, 1))
    analysis = analyse(collect(tmp_path), reps=REPS)
    assert analysis.norm_ablation.tasks == (WALKER,)
    assert analysis.norm_ablation.shapley["ON"].point == pytest.approx(0.55)
    assert {(c.tasks, c.num_seeds) for c in analysis.ablation.cells} == {((WALKER,), 1)}


def test_a_missing_subset_skips_the_shapley_values_with_a_note(tmp_path, configs):
    values = {k: v for k, v in cell_values().items() if k != "momba-cpu-no-on-wn"}
    analysis = analyse(collect(build(tmp_path, configs, values, seeds=(0,))), reps=REPS)
    assert analysis.norm_ablation is None
    assert any("with exactly FN on" in n for n in analysis.notes)
    assert analysis.ablation is not None  # the other cells are still reported
    assert len(analysis.ablation.family("normalisation")) == 7


# --------------------------------------------------------------------------- critic type


def test_critic_type_rows_and_the_vector_critic_s_scalar_twin(equal_seeds):
    ab = analyse(collect(equal_seeds), reps=REPS).ablation
    assert ab.base == "momba-cpu"
    rows = {r.label: r for r in ab.critic}
    assert set(rows) == {"momba-cpu", *CRITIC_V}
    described = {
        label: (r.architecture, r.loss, r.output, r.width, r.twin) for label, r in rows.items()
    }
    assert described == {
        "momba-cpu": ("simba", "ce", "scalar", 128, None),
        "momba-cpu-simba-mse": ("simba", "mse", "scalar", 128, None),
        "momba-cpu-mlp-ce": ("mlp", "ce", "scalar", 482, None),
        "momba-cpu-mlp-mse": ("mlp", "mse", "scalar", 482, None),
        "momba-cpu-vector": ("simba", "ce", "vector", 128, "momba-cpu"),
    }
    for label, r in rows.items():
        e = r.cell.estimate
        want = CRITIC_V.get(label, 1.0)
        assert (e.point, e.low, e.high) == pytest.approx((want, want, want)), label
        assert r.cell.tasks == (ANT, WALKER) and r.cell.num_seeds == 3


def test_critic_type_interval_is_the_stratified_bootstrap_of_its_cell(tmp_path, configs):
    """mlp-ce's seeds at 0.7, 0.8, 0.9 on both tasks: IQM of the 6 values is their mean."""
    spread = {0: 0.7 / 0.8, 1: 1.0, 2: 0.9 / 0.8}

    def jitter(label, env, seed):
        return spread[seed] if label == "momba-cpu-mlp-ce" else 1.0

    build(tmp_path, configs, cell_values(), jitter=jitter)
    rows = {r.label: r for r in analyse(collect(tmp_path), reps=REPS).ablation.critic}
    e = rows["momba-cpu-mlp-ce"].cell.estimate
    assert e.point == pytest.approx(0.8)  # trims one value at each end of 6: 0.7,0.8,0.8,0.9
    assert 0.7 - 1e-9 <= e.low < 0.8 < e.high <= 0.9 + 1e-9
    assert rows["momba-cpu-mlp-mse"].cell.estimate.low == pytest.approx(0.4)


# -------------------------------------------------------------------------- the report


@pytest.mark.slow
def test_report_of_the_miniature_writes_the_three_figures_and_tables(equal_seeds, tmp_path):
    page = write_report(equal_seeds, tmp_path / "report", reps=REPS)  # `momba report ROOT`
    out = page.parent
    text = page.read_text()
    for stem in ("ablation_cells", "norm_shapley", "critic_type"):
        for suffix in (".png", ".pdf"):
            assert (out / "figures" / f"{stem}{suffix}").stat().st_size > 0, stem
        assert f"figures/{stem}.png" in text
    cells = {r["label"]: r for r in _csv(out / "tables" / "ablation_cells.csv")}
    assert len(_csv(out / "tables" / "ablation_cells.csv")) == 8 + 5  # the base in both families
    for label, value in cell_values().items():
        assert float(cells[label]["hv_normalised_iqm"]) == pytest.approx(value), label
    assert cells["momba-cpu-no-on"]["changes"] == "observation_norm=false"
    assert cells["momba-cpu-no-on"]["family"] == "normalisation"
    assert cells["momba-cpu-vector"]["changes"] == "critic_output=vector"
    shapley = {r["component"]: r for r in _csv(out / "tables" / "shapley.csv")}
    for player, value in SHAPLEY.items():
        row = shapley[player]
        got = [float(row[k]) for k in ("shapley", "ci_low", "ci_high")]
        assert got == pytest.approx([value] * 3)
    critic = {r["label"]: r for r in _csv(out / "tables" / "critic_type.csv")}
    assert critic["momba-cpu-vector"]["scalar_twin"] == "momba-cpu"
    assert critic["momba-cpu-mlp-ce"]["critic_width"] == "482"
    for heading in ("## Normalisation ablation", "## Ablation cells", "## Critic type"):
        assert heading in text
    assert "| an MLP with CE matches or beats Simba with MSE |" in text  # ## Beside the paper
    assert len(_csv(out / "tables" / "paper_findings.csv")) == 6
    assert "| normalisation | `momba-cpu-no-fn` | feature_norm=false |" in text
    record = json.loads((out / "report.json").read_text())
    assert record["tables"]["critic_type"] and record["figures"]["critic_type"]
    assert record["reference"] == "momba-cpu"


def test_a_label_whose_runs_differ_is_left_out_with_a_note(tmp_path, configs):
    build(tmp_path, configs, cell_values(), seeds=(0,))
    config = configs[(WALKER, "momba-cpu-vector", 1)]
    make_run(
        tmp_path, dataclasses.replace(config, agent=dataclasses.replace(config.agent, utd=2)), 1.0
    )
    analysis = analyse(collect(tmp_path), reps=REPS)
    assert "momba-cpu-vector" not in {c.label for c in analysis.ablation.cells}
    assert any(
        "'momba-cpu-vector' left out, its runs differ in agent.utd" in n for n in analysis.notes
    )


# ------------------------------------------------------------------- beside the paper


def test_the_paper_s_findings_read_off_the_known_game(equal_seeds):
    """Point intervals (equal seeds), so every verdict follows from the values by hand."""
    from momba.report.findings import findings

    analysis = analyse(collect(equal_seeds), reps=REPS)
    got = [(f.verdict, f.shows) for f in findings(analysis.ablation, analysis.norm_ablation)]
    verdicts = [v for v, _ in got]
    assert verdicts == [
        "agrees",  # ON's Shapley value 0.55 above FN's 0.15 and WN's 0.05
        "agrees",  # all on 1.0 above none 0.25
        "agrees",  # Simba + CE 1.0 above 0.6, 0.8, 0.4
        "differs",  # MSE's 0.6 is not the largest loss: no-on's 0.4 is below it
        "agrees",  # MLP + CE 0.8 above Simba + MSE 0.6
        "differs",  # vector 0.9 and scalar 1.0 are points apart: not alike
    ]
    assert got[0][1].startswith("FN 0.15 [0.15, 0.15]; ON 0.55 [0.55, 0.55]; WN 0.05")
    assert got[0][1].endswith("ON's share 73% of v(all) − v(none) = 0.75")
    assert "`momba-cpu-no-on` 0.40 [0.40, 0.40]" in got[3][1]
    # the section docs/results.md keeps: the same, a heading down, without the report's files
    from momba.report.splice import report_section

    text = "\n".join(report_section(equal_seeds, "momba-cpu", reps=REPS))
    assert "### Beside the paper" in text and "### Critic type" in text
    assert "| FN + ON + WN together beat no normalisation |" in text
    assert "tables/" not in text and "figures/" not in text
    assert "**Claims**" not in text  # the benchmark's protocol is not this root's


def test_findings_wait_for_every_trial_the_plan_holds(tmp_path, configs, equal_seeds):
    """Two of the plan's three seeds on one of its two tasks: 24 of 72 trials, nothing decided."""
    from momba.report.findings import findings, progress
    from momba.report.protocol import read_plan
    from momba.report.splice import report_section

    plan = read_plan("sweeps/ablations.yaml", "cpu")  # 12 cells x 2 tasks x seeds 0-2
    assert plan["momba-cpu-vector"] == ((ANT, WALKER), (0, 1, 2))
    full = analyse(collect(equal_seeds), reps=REPS, plan=plan)
    assert progress(full.collection, full.ablation, plan) == (72, 72)
    part_root = build(tmp_path / "part", configs, cell_values(), envs=(WALKER,), seeds=(0, 1))
    # a run the plan does not hold (seed 3) is not counted
    make_run(part_root, dataclasses.replace(configs[(WALKER, "momba-cpu", 0)], seed=3), 4000.0)
    part = analyse(collect(part_root), reps=REPS, plan=plan)
    assert progress(part.collection, part.ablation, plan) == (24, 72)
    so_far = ["agrees", "agrees", "agrees", "differs", "agrees", "differs"]  # the known game's
    assert [f.verdict for f in findings(full.ablation, full.norm_ablation, (72, 72))] == so_far
    got = [f.verdict for f in findings(part.ablation, part.norm_ablation, (24, 72))]
    assert got == [f"not yet decidable (24 of 72 planned trials; so far: {v})" for v in so_far]
    text = "\n".join(report_section(part_root, "momba-cpu", reps=REPS, plan=plan))
    assert "**not yet decidable (24 of 72 planned trials; so far: differs)**" in text
    # the base's unplanned seed 3 is a third seed of one cell: the spread is said
    assert f"This root: 1 task(s) ({WALKER}), 2–3 seeds per cell, 1,000 steps;" in text
    # without a plan the same root decides, as before
    assert [f.verdict for f in findings(part.ablation, part.norm_ablation)] == so_far


def test_findings_need_intervals_apart_and_say_what_did_not_run(tmp_path, configs):
    from momba.report.findings import AGREES, APART, DIFFERS, findings, order
    from momba.report.stats import Estimate

    a, b = Estimate(1.0, 0.8, 1.2), Estimate(0.7, 0.5, 0.85)
    assert order(a, b) == APART  # 0.8 <= 0.85: they overlap
    assert order(a, Estimate(0.6, 0.5, 0.79)) == AGREES
    assert order(Estimate(0.6, 0.5, 0.79), a) == DIFFERS
    values = {
        k: v
        for k, v in cell_values().items()
        if k not in ("momba-cpu-no-on-wn", "momba-cpu-vector")
    }
    analysis = analyse(collect(build(tmp_path, configs, values, seeds=(0,))), reps=REPS)
    got = findings(analysis.ablation, analysis.norm_ablation)
    assert got[0].verdict == "not measured" and "eight" in got[0].shows
    assert got[5].verdict == "not measured" and "vector" in got[5].shows
    # the 2 x 2 ran whole, on one seed: its points are no intervals, so nothing is decided
    assert got[2].verdict == "not decidable (one seed: no interval)"
    assert got[2].shows.startswith("Simba + CE 1.00 [1.00, 1.00]")


def test_the_scale_sentence_says_a_spread_of_seeds_as_one():
    from momba.report.findings import scale_sentence

    assert scale_sentence([ANT], [2, 2], 20_000).startswith(
        f"This root: 1 task(s) ({ANT}), 2 seed(s), 20,000 steps;"
    )
    # a partly run sweep: the base has two seeds, the cells one
    assert ", 1–2 seeds per cell, 20,000 steps;" in scale_sentence([ANT, WALKER], [2, 1, 1], 20_000)
