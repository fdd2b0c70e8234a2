"""The one evaluation recorder: its row, files and clock (momba's loop and the baselines')."""

import time

import numpy as np
import pytest

from momba.evaluation import FrontEvaluation, equally_spaced_preferences, front_metrics
from momba.training.clock import Clock
from momba.training.evaluations import EvaluationRecorder, EvaluationResult
from momba.training.run_folder import METRIC_COLUMNS, TRAIN_COLUMNS, RunFolder

RETURNS = np.array([[1.0, 2.0], [2.0, 1.0]])


def front(seconds: float = 0.0) -> FrontEvaluation:
    time.sleep(seconds)
    prefs = equally_spaced_preferences(2, 2)
    return FrontEvaluation(prefs, RETURNS, RETURNS[:, None, :], np.ones((2, 1), int))


def result(step: int, front: FrontEvaluation, seconds: float = 0.0, eum=None) -> EvaluationResult:
    """What an Evaluator returns for ``front`` at ``step`` (metrics on ``0_d``)."""
    prefs = front.preferences if eum is None else eum
    return EvaluationResult(step, front, front_metrics(front.returns, prefs), seconds, eum)


class Timer:
    """A scripted monotonic clock: time moves only when a test says so (exact seconds)."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now

    def wait(self, seconds: float) -> None:
        self.now += seconds


def test_clock_splits_training_evaluation_and_writing():
    for count_writing in (True, False):
        timer = Timer()
        clock = Clock(wall_s=100.0, count_writing=count_writing, timer=timer)
        timer.wait(1.0)  # training
        with clock.evaluation() as timed:
            timer.wait(2.0)
        with clock.writing():
            timer.wait(4.0)
        assert timed.seconds == 2.0
        if count_writing:  # writing is training time
            assert clock.read() == (107.0, 5.0)
        else:  # off the clock
            assert clock.read() == (103.0, 1.0)
        assert clock.read() == (clock.wall_s(), clock.train_s())


def test_clock_train_s_goes_on_from_the_sessions_before():
    timer = Timer()
    clock = Clock(wall_s=100.0, train_s=60.0, timer=timer)  # resumed: 40 s were evaluations
    timer.wait(0.5)
    with clock.evaluation() as timed:
        timer.wait(0.25)
    assert clock.train_s() == 60.5 and timed.seconds == 0.25
    assert clock.wall_s() - clock.train_s() == 40.25


def test_recorder_rows_carry_training_seconds(tmp_path):
    timer = Timer()
    recorder = EvaluationRecorder(None, Clock(timer=timer), env_id="momba/Hopper-v4", label="x")

    def evaluate(step: int, seconds: float) -> EvaluationResult:
        with recorder.clock.evaluation() as timed:  # as Evaluator.evaluate times its episodes
            timer.wait(seconds)
        return result(step, front(), timed.seconds)

    first = recorder.record(evaluate(0, 0.125), episodes=0)
    timer.wait(0.5)  # training
    second = recorder.record(evaluate(40, 0.25), episodes=2)
    assert (first["train_s"], first["eval_s"], first["wall_s"]) == (0, 0.125, 0.125)
    assert first["sps"] == 0.0  # no step yet
    assert (second["train_s"], second["eval_s"], second["wall_s"]) == (0.5, 0.25, 0.875)
    assert second["sps"] == 80.0  # 40 steps over the 0.5 s of training between the two


def test_recorder_writes_row_front_csv_and_plot(tmp_path):
    folder = RunFolder(tmp_path / "run")
    rows = [{"step": 0, "hv": 1.0, "eum": 1.0}]  # a resumed run's rows: appended in place
    recorder = EvaluationRecorder(
        folder, Clock(), env_id="momba/Hopper-v4", label="momba/Hopper-v4  seed 3", rows=rows
    )
    with recorder.clock.evaluation() as timed:
        evaluated = front(0.05)
    row = recorder.record(result(50, evaluated, timed.seconds), episodes=4, train={"alpha": 0.5})
    assert recorder.rows is rows and rows[-1] is row and recorder.last_step() == 50
    assert list(row) == [*METRIC_COLUMNS[: -len(TRAIN_COLUMNS)], "alpha"]  # metrics.csv's order
    assert row["step"] == 50 and row["hv"] == 3.0 and row["episodes"] == 4 and row["alpha"] == 0.5
    assert row["sps"] > 0 and row["eval_s"] >= 0.05 and row["wall_s"] >= row["eval_s"]
    assert [r["step"] for r in folder.read_metrics()] == [0, 50]
    np.testing.assert_array_equal(folder.read_front(50)["returns"], RETURNS)
    assert (folder.path / "front.png").stat().st_size > 1000
    # a population's front: EUM over the standard preferences, stored beside it
    weights = np.array([[0.9, 0.1], [0.2, 0.8], [0.5, 0.5]])
    row = recorder.record(result(60, front(), eum=weights), episodes=None)
    assert row["eum"] == pytest.approx(front_metrics(RETURNS, weights)["eum"])
    assert row["episodes"] is None and "alpha" not in row
    np.testing.assert_array_equal(folder.read_front(60)["eum_preferences"], weights)


def test_in_memory_recorder_writes_nothing(tmp_path):
    recorder = EvaluationRecorder(None, Clock(), env_id="momba/Hopper-v4", label="x")
    row = recorder.record(result(0, front()), episodes=0)
    assert row["sps"] == 0.0 and recorder.rows == [row] and recorder.front.returns.shape == (2, 2)


def test_evaluator_schedule_is_every_eval_every_steps_and_the_end():
    from momba.config import Config
    from momba.training.evaluations import Evaluator

    evaluator = Evaluator(Config(steps=25, eval_every=10), 2, None)
    assert evaluator.points() == [10, 20, 25]
    steps = np.arange(1, 26)
    assert steps[evaluator.due(steps)].tolist() == [10, 20, 25]  # one step at a time
    # a trainer that moves in pieces (PGMORL iterations, DPMORL rounds): the first piece end
    # at or after each multiple of eval_every, and the end; `last` is the last evaluated step
    last, evaluated = 0, []
    for end in (4, 12, 19, 20, 24, 31):
        if evaluator.due(end, last):
            evaluated.append(end)
            last = end
    assert evaluated == [12, 20, 31]


def test_evaluator_returns_a_general_policy_and_a_population_the_recorder_writes():
    from momba.config import Config
    from momba.training.evaluations import Evaluator

    config = Config(env_id="momba/Hopper-v4", eval_prefs=2, eval_episodes=1)
    evaluator = Evaluator(config, 2, 0.99)
    clock = Clock()
    recorder = EvaluationRecorder(None, clock, env_id=config.env_id, label="x")

    def still(obs, prefs):  # no torque: the returns differ only by the preferences' seeds
        return np.zeros((len(obs), 3))

    try:
        first = evaluator.evaluate(7, still, seed=3, clock=clock)
        front = first.front
        assert first.step == 7 and first.seconds > 0 and first.eum_preferences is None
        assert first.metrics == front_metrics(front.returns, front.preferences)
        np.testing.assert_array_equal(front.preferences, equally_spaced_preferences(2, 2))
        again = evaluator.front(still, seed=3)  # same seed, same env (kept): same returns
        np.testing.assert_array_equal(again.returns, front.returns)
        assert evaluator.env(2) is evaluator.env(2)
        weights = np.array([[0.25, 0.75], [0.5, 0.5], [1.0, 0.0]])
        second = evaluator.evaluate(9, still, seed=3, population=weights)
        np.testing.assert_array_equal(second.front.preferences, weights)  # row i is policy i
        assert (
            second.metrics["eum"]
            == front_metrics(second.front.returns, evaluator.preferences)["eum"]
        )
        assert recorder.rows == []  # evaluating writes nothing: the recorder does
        row = recorder.record(first, episodes=2)
        assert (
            row["step"] == 7 and row["episodes"] == 2 and row["eval_s"] == round(first.seconds, 3)
        )
        assert recorder.record(second, episodes=None)["eum"] == second.metrics["eum"]
        assert [r["step"] for r in recorder.rows] == [7, 9] and recorder.front is second.front
    finally:
        evaluator.close()


def test_metrics_columns_are_the_declared_metrics():
    from momba.evaluation.metric_registry import names
    from momba.training.run_folder import TIMING_COLUMNS

    assert METRIC_COLUMNS == ("step", *names(), "episodes", *TIMING_COLUMNS, *TRAIN_COLUMNS)
    metrics = front_metrics(RETURNS, equally_spaced_preferences(2, 3))
    assert tuple(metrics) == names()  # the evaluator's row holds exactly these, in order


def test_metrics_writer_refuses_an_undeclared_column(tmp_path):
    folder = RunFolder(tmp_path / "run")
    folder.create({"steps": 10}, "test")
    rows = [{"step": 0, "hv": 1.0}, {"step": 5, "hv": 2.0, "grad_norm": 0.5}]
    with pytest.raises(ValueError) as info:
        folder.write_metrics(rows)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("metrics row of step 5 has the undeclared column 'grad_norm'")
    assert "allowed: step, hv, eum," in message
    assert not folder.metrics_path.exists()  # nothing written
    folder.write_metrics(rows[:1])  # a row may leave columns out
    assert folder.read_metrics()[0]["hv"] == 1.0
    assert np.isnan(folder.read_metrics()[0]["eum"])


def test_front_files_are_listed_by_the_run_folder(tmp_path):
    folder = RunFolder(tmp_path / "run")
    folder.create({"steps": 10}, "test")
    for step in (20, 3, 100):
        folder.write_front(step, front().to_arrays())
    (folder.fronts_dir / "notes.txt").write_text("not a front")
    assert [p.name for p in folder.front_paths()] == [
        "step_000000003.npz",
        "step_000000020.npz",
        "step_000000100.npz",
    ]
    assert folder.front_steps() == [3, 20, 100]
