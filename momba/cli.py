"""The ``momba`` command line: ``train``, ``evaluate``, ``presets``.

Bare ``momba train`` runs the embedded demo (:data:`DEMO`): a few thousand
steps of the paper's agent on ``momba/Hopper-v4`` that finish in a few minutes
on a 2-core CPU and leave a run folder with a front to look at. Every flag
overrides one field; ``--set KEY=VALUE`` reaches any config field.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

#: The embedded default of ``momba train`` (CLI defaults; the paper's runs pass --steps 1000000).
DEMO = {
    "env_id": "momba/Hopper-v4",
    "steps": 3000,
    "eval_every": 1500,
    "checkpoint_every": 1000,
    "eval_prefs": 100,
    "eval_episodes": 5,
    "seed": 0,
}


def _train_parser(sub) -> None:
    p = sub.add_parser(
        "train",
        help="train an agent (bare: a few-minute demo on momba/Hopper-v4)",
        description="Train one seed and evaluate it with the paper's protocol.",
    )
    p.add_argument(
        "--env",
        dest="env_id",
        default=DEMO["env_id"],
        help="momba or MO-Gymnasium continuous-action env id (default %(default)s)",
    )
    p.add_argument(
        "--steps",
        type=int,
        default=DEMO["steps"],
        help="environment steps (default %(default)s; the paper uses 1000000)",
    )
    p.add_argument("--seed", type=int, default=DEMO["seed"], help="seed (default %(default)s)")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="new run folder (default runs/<env>-<preset>-s<seed>-<time>)",
    )
    p.add_argument(
        "--eval-every",
        type=int,
        default=DEMO["eval_every"],
        help="evaluate every N steps, and at the end (default %(default)s)",
    )
    p.add_argument(
        "--eval-prefs",
        type=int,
        default=DEMO["eval_prefs"],
        help="evaluation preferences (default %(default)s)",
    )
    p.add_argument(
        "--eval-episodes",
        type=int,
        default=DEMO["eval_episodes"],
        help="episodes per preference (default %(default)s)",
    )
    p.add_argument(
        "--checkpoint-every",
        type=int,
        default=DEMO["checkpoint_every"],
        help="checkpoint at the first episode end after every N steps (default %(default)s)",
    )
    p.add_argument("--preset", default="momba", help="named config (see `momba presets`)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any config field, e.g. --set agent.critic.width=512",
    )
    p.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="DIR",
        help="continue the interrupted run in DIR (other flags are ignored)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _evaluate_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="re-evaluate the latest checkpoint of a run folder")
    p.add_argument("run_dir", type=Path)
    p.add_argument("--eval-prefs", type=int, default=100)
    p.add_argument("--eval-episodes", type=int, default=5)
    p.add_argument("--seed", type=int, default=0, help="base seed of the evaluation episodes")
    p.add_argument("--no-progress", action="store_true")


def build_config(args: argparse.Namespace):
    """The :class:`momba.config.Config` described by ``momba train`` flags."""
    from momba.config import override, preset

    config = preset(args.preset)
    for key, value in [
        ("env_id", args.env_id),
        ("steps", args.steps),
        ("seed", args.seed),
        ("eval_every", args.eval_every),
        ("eval_prefs", args.eval_prefs),
        ("eval_episodes", args.eval_episodes),
        ("checkpoint_every", args.checkpoint_every),
    ]:
        config = override(config, key, value)
    for item in args.overrides:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--set {item!r} is invalid; allowed: KEY=VALUE")
        config = override(config, key.strip(), value.strip())
    return config.validate()


def _cmd_train(args: argparse.Namespace) -> int:
    from momba.training.loop import resume, train

    if args.resume is not None:
        result = resume(args.resume, progress=not args.no_progress)
    else:
        config = build_config(args)
        from momba.envs import validate_env_id

        validate_env_id(config.env_id)
        out = args.out
        if out is None:
            name = config.env_id.replace("/", "-")
            out = (
                Path("runs")
                / f"{name}-{args.preset}-s{config.seed}-{time.strftime('%Y%m%d-%H%M%S')}"
            )
        result = train(config, out, progress=not args.no_progress)
    last = result.rows[-1] if result.rows else {}
    print(
        f"run folder: {result.run_dir}\n"
        f"step {last.get('step')}: HV {last.get('hv', float('nan')):.6g}  "
        f"EUM {last.get('eum', float('nan')):.6g}  cardinality {last.get('cardinality')}  "
        f"parameters {result.num_params['total']:,}"
    )
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from momba.agent import compiled
    from momba.evaluation import equally_spaced_preferences, evaluate_front
    from momba.training.loop import load_agent
    from momba.training.run_folder import _atomic_write

    config, agent, state, step = load_agent(args.run_dir)
    act = compiled(agent)["act"]
    prefs = equally_spaced_preferences(agent.reward_dim, args.eval_prefs)
    front = evaluate_front(
        config.env_id,
        lambda o, w: np.asarray(act(state, o, w)),
        prefs,
        episodes=args.eval_episodes,
        seed=args.seed,
        gamma=config.agent.gamma,
        progress=not args.no_progress,
    )
    metrics = front.metrics()
    out_dir = Path(args.run_dir) / "evaluations"
    out_dir.mkdir(exist_ok=True)
    stem = f"step_{step:09d}-p{args.eval_prefs}-e{args.eval_episodes}-s{args.seed}"
    np.savez(out_dir / f"{stem}.npz", **front.to_arrays())
    _atomic_write(out_dir / f"{stem}.json", json.dumps({"step": step, **metrics}).encode())
    print(json.dumps({"step": step, **metrics}))
    return 0


def _cmd_presets(args: argparse.Namespace) -> int:
    from momba.config import presets

    items = presets()
    width = max(map(len, items))
    for name, text in items.items():
        print(f"{name:<{width}}  {text}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``momba`` command."""
    parser = argparse.ArgumentParser(prog="momba", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    _train_parser(sub)
    _evaluate_parser(sub)
    sub.add_parser("presets", help="list the named configs")
    args = parser.parse_args(argv)
    commands = {"train": _cmd_train, "evaluate": _cmd_evaluate, "presets": _cmd_presets}
    try:
        return commands[args.command](args)
    except KeyboardInterrupt:
        print(
            "momba: interrupted; finished results and the last checkpoint are kept", file=sys.stderr
        )
        return 130
    except ValueError as e:  # every user-input error is a one-line ValueError
        print(f"momba: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
