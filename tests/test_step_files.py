"""A training tick enters the files docs/architecture.md lists, and no more than eight."""

import re
import sys
from pathlib import Path

import momba
from momba.training.hooks import Hook
from momba.training.launch import train

PACKAGE = Path(momba.__file__).resolve().parent
LOOP = "training/loop.py"


def documented_step_files() -> list[str]:
    """The numbered list of docs/architecture.md's "One step with an evaluation" section."""
    text = (PACKAGE.parent / "docs" / "architecture.md").read_text()
    section = text.split("## One step with an evaluation, file by file")[1].split("\n## ")[0]
    return re.findall(r"^\d+\. `([^`]+)`", section, flags=re.MULTILINE)


class CallsOutOfTheLoop(Hook):
    """Records the momba file of every Python call made from loop.py, from start to end."""

    def __init__(self) -> None:
        self.entered: dict[str, set[str]] = {}

    def _profile(self, frame, event, arg) -> None:
        if event != "call" or frame.f_back is None:
            return
        caller, callee = frame.f_back.f_code.co_filename, frame.f_code.co_filename
        if caller.endswith(LOOP) and callee.startswith(str(PACKAGE)):
            name = Path(callee).relative_to(PACKAGE).as_posix()
            if name != LOOP:
                self.entered.setdefault(name, set()).add(frame.f_code.co_name)

    def on_start(self, run) -> None:  # noqa: D102
        sys.setprofile(self._profile)

    def on_end(self, run) -> None:  # noqa: D102
        sys.setprofile(None)


def test_a_tick_enters_the_documented_files_and_at_most_eight(tiny, tmp_path):
    config = tiny(steps=150, learning_starts=50, eval_every=100, checkpoint_every=50)
    tracer = CallsOutOfTheLoop()
    try:
        result = train(config, tmp_path / "run", progress=True, hooks=[tracer])
    finally:
        sys.setprofile(None)
    # the traced run learned, evaluated and checkpointed, so every kind of tick was seen
    assert [row["step"] for row in result.rows] == [0, 100, 150]
    assert {"evaluate", "due"} <= tracer.entered["training/evaluations.py"]
    assert "record" in tracer.entered["training/evaluations.py"]
    assert "save_seed" in tracer.entered["training/seed_record.py"]
    assert "replay_batches" in tracer.entered["training/seed_record.py"]
    documented = documented_step_files()
    assert documented[0] == LOOP
    assert sorted(tracer.entered) == sorted(documented[1:])
    assert len(documented) <= 8
