import dataclasses

import pytest

from momba.config import AgentConfig, Config, NetworkConfig


def tiny_config(**overrides) -> Config:
    """A small but complete run: the real agent, narrow networks, a few hundred steps."""
    agent = AgentConfig(
        actor=NetworkConfig(width=16, blocks=1),
        critic=NetworkConfig(width=32, blocks=1),
        num_atoms=21,
        batch_size=32,
    )
    base = Config(
        env_id="momba/Hopper-v4",
        steps=400,
        seed=3,
        buffer_size=10_000,
        learning_starts=100,
        eval_every=200,
        eval_prefs=4,
        eval_episodes=1,
        checkpoint_every=100,
        agent=agent,
    )
    agent_overrides = overrides.pop("agent", {})
    return dataclasses.replace(
        base, agent=dataclasses.replace(base.agent, **agent_overrides), **overrides
    )


@pytest.fixture
def tiny():
    return tiny_config


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory):
    """A finished run folder (momba/Hopper-v4, 5 evaluation preferences x 2 episodes).

    Cheap on purpose: 120 uniform-random exploration steps and no gradient update
    (learning_starts > steps), so the actor is its seed's initialisation while the
    observation statistics, checkpoint, metrics and fronts are those of a real run.
    Shared by the policy and deploy tests.
    """
    import momba

    out = tmp_path_factory.mktemp("trained") / "run"
    config = tiny_config(
        steps=120,
        learning_starts=10_000,
        eval_every=120,
        checkpoint_every=120,
        eval_prefs=5,
        eval_episodes=2,
    )
    momba.train(config, out, progress=False)
    return out


def assert_training_seconds(rows) -> None:
    """``train_s`` of a single-seed run's rows: increasing, and ``wall_s`` less every ``eval_s``.

    ``rows`` are :meth:`momba.training.run_folder.RunFolder.read_metrics` rows of one run
    (every session of it); the three columns are rounded to the millisecond.
    """
    import numpy as np

    train = np.array([r["train_s"] for r in rows])
    wall = np.array([r["wall_s"] for r in rows])
    evaluated = np.cumsum([r["eval_s"] for r in rows])
    assert np.all(np.diff(train) > 0), train
    assert np.all(train <= wall) and train[0] >= 0, (train, wall)
    np.testing.assert_allclose(wall - train, evaluated, atol=2e-3 * len(rows))


def tiny_train_flags(steps: int) -> list[str]:
    """`momba train` flags of a tiny CLI run: ``steps`` steps, one evaluation and checkpoint
    at the end (3 preferences x 1 episode), no learning (learning_starts past the end),
    8-wide one-block networks."""
    n = str(steps)
    return [
        "--steps", n, "--eval-every", n, "--checkpoint-every", n,
        "--eval-prefs", "3", "--eval-episodes", "1", "--no-progress",
        "--set", "learning_starts=1000", "--set", "buffer_size=1000",
        "--set", "actor.width=8", "--set", "actor.blocks=1",
        "--set", "critic.width=8", "--set", "critic.blocks=1", "--set", "num_atoms=11",
    ]  # fmt: skip


class SavedFigures(list):
    """The matplotlib figures saved since :func:`saved_figures`, each once, in order.

    Attributes:
        stems: the stem of each file saved by path (not through a file object) -> its figure.
    """

    def __init__(self):
        super().__init__()
        self.stems = {}


def saved_figures(monkeypatch) -> SavedFigures:
    """Record every figure saved from now on (this test's): patches matplotlib's
    ``Figure.savefig``, the one call every momba plot ends in, and still saves."""
    from pathlib import Path

    import matplotlib.figure

    saved = SavedFigures()
    savefig = matplotlib.figure.Figure.savefig

    def recording(fig, fname, *args, **kwargs):
        if not any(f is fig for f in saved):
            saved.append(fig)
        if isinstance(fname, str | Path):
            saved.stems[Path(fname).stem] = fig
        return savefig(fig, fname, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", recording)
    return saved
