"""The algorithm registry: one entry per algo, one-line refusals, the only dispatch on algo."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest

from momba import algorithms
from momba.algorithms import ALGORITHMS, ALGOS, algorithm, refusal
from momba.baselines import BASELINE_ALGOS
from momba.config import Config, preset
from momba.policy import LOADABLE_ALGOS
from momba.training.run_folder import RunFolder, RunFolderError

PACKAGE = Path(__file__).resolve().parents[1] / "momba"


def test_every_algo_of_the_config_has_one_entry():
    import momba.config

    assert momba.config.ALGOS is ALGOS  # one list, kept by the registry
    assert ALGOS == ("momba", "capql-mb", "gpi-ls", "pgmorl", "dpmorl")
    assert all(ALGORITHMS[name].name == name for name in ALGOS)
    assert BASELINE_ALGOS == ("capql-mb", "gpi-ls", "pgmorl", "dpmorl")
    assert LOADABLE_ALGOS == ("momba",)
    for name in ALGOS:
        Config(algo=name).validate()
        assert algorithm(name).can("train")


def test_an_unknown_algo_is_one_line_error():
    message = "algo='ppo' is unknown; allowed: momba, capql-mb, gpi-ls, pgmorl, dpmorl"
    with pytest.raises(ValueError) as info:
        algorithm("ppo")
    assert str(info.value) == message
    with pytest.raises(ValueError) as info:
        Config(algo="ppo").validate()
    assert str(info.value) == message
    assert not algorithms.can("ppo", "resume")


def test_every_entry_point_resolves_to_a_function():
    # importing momba.baselines is cheap: torch loads only when a baseline trains
    for entry in ALGORITHMS.values():
        for action in ("train", "resume", "evaluate", "load"):
            if entry.can(action):
                fn = entry.entry(action)
                assert callable(fn), (entry.name, action)
                module, _, name = getattr(entry, action).partition(":")
                assert (fn.__module__, fn.__name__) == (module, name)
    momba = algorithm("momba")
    assert momba.seeds_together and not momba.baseline
    assert momba.entry("load").__name__ == "load_policy"
    assert momba.entry("resume").__name__ == "resume_seeds"


@pytest.mark.parametrize("name", BASELINE_ALGOS)
def test_a_baseline_refuses_what_it_cannot_do_in_one_line(name, tmp_path):
    entry = algorithm(name)
    assert entry.baseline and not entry.seeds_together
    run = tmp_path / "run"
    expected = {
        "resume": f"{run} is a {name!r} baseline run, which keeps no checkpoint and cannot be "
        f"resumed; start it again in a new folder with: momba train --algo {name} --out "
        "NEW_DIR ...",
        "evaluate": f"{run} is a {name!r} baseline run: baselines keep no checkpoint and are "
        f"not re-evaluated (their evaluated fronts are in {run / 'fronts'}); allowed: a momba "
        "run folder",
        "load": f"{run} is a {name} run (a morl-baselines policy, no momba checkpoint); "
        "allowed: runs of algo momba",
    }
    for action, message in expected.items():
        assert not entry.can(action)
        with pytest.raises(ValueError) as info:
            entry.entry(action, run)
        assert str(info.value) == message
        assert "\n" not in message
    with pytest.raises(ValueError) as info:
        entry.resume_runs([run])
    assert str(info.value) == expected["resume"]
    config = dataclasses.replace(preset("momba"), algo=name, steps=100)
    with pytest.raises(ValueError) as info:  # checked before anything trains
        entry.train_runs(config, [0, 1], [run / "seed_0", run / "seed_1"])
    assert str(info.value) == f"--seeds is for --algo momba; run {name} once per seed"
    assert not run.exists()


def test_a_folder_of_a_baseline_run_is_not_reused(tmp_path):
    config = dataclasses.replace(preset("momba"), algo="gpi-ls", label="gpi-ls")
    RunFolder(tmp_path).create(config.to_dict(), "test")
    with pytest.raises(RunFolderError) as info:
        RunFolder(tmp_path).check_new(config.to_dict())
    assert str(info.value) == refusal("gpi-ls", "reuse", tmp_path)
    assert str(info.value) == (
        f"--out {tmp_path} already holds a 'gpi-ls' baseline run (baselines keep no checkpoint "
        "and cannot be resumed); allowed: a new or empty folder"
    )


def algo_dispatches(source: str, filename: str = "<source>") -> list[str]:
    """Comparisons of an ``algo`` (name or attribute) with an algo's name, as ``file:line``."""
    found = []
    for node in ast.walk(ast.parse(source, filename)):
        if not isinstance(node, ast.Compare):
            continue
        operands = [node.left, *node.comparators]
        names = {
            c.value
            for o in operands
            for c in ([o] if not isinstance(o, ast.Tuple | ast.List | ast.Set) else o.elts)
            if isinstance(c, ast.Constant) and c.value in ALGOS
        }
        is_algo = any(
            (isinstance(o, ast.Name) and o.id == "algo")
            or (isinstance(o, ast.Attribute) and o.attr == "algo")
            for o in operands
        )
        if names and is_algo:
            found.append(f"{filename}:{node.lineno}")
    return found


#: Files still comparing ``algo`` with a name, each with its reason (none today).
KNOWN_DISPATCH: set[str] = set()


def test_the_registry_is_the_only_place_that_dispatches_on_algo():
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        name = str(path.relative_to(PACKAGE.parent))
        if path.name != "algorithms.py" and name not in KNOWN_DISPATCH:
            found += algo_dispatches(path.read_text(), name)
    assert not found, f"dispatch on algo outside momba/algorithms.py: {found}"
    # the check sees the forms it looks for
    snippet = (
        "if config.algo != 'momba':\n    pass\n"
        "if algo in ('gpi-ls', 'pgmorl'):\n    pass\n"
        "if name == 'momba':\n    pass\n"
    )
    assert algo_dispatches(snippet) == ["<source>:1", "<source>:3"]
