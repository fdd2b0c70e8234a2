"""The ``momba pick``, ``momba play`` and ``momba export`` subcommands.

``momba/cli.py`` registers them with :func:`add_parsers` and dispatches through
:data:`COMMANDS`. Nothing heavy (JAX, ONNX, imageio) is imported until a command runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from momba.cli_args import TRUST_ENV_MODULE, Flag, OneOf, command, out_flag, path_flag
from momba.deploy.export import card_path, check_outputs, export_onnx
from momba.deploy.html import write_front_html
from momba.deploy.pick import normalised_note, parse_weights, pick
from momba.deploy.play import along_front, describe, play, video_file
from momba.policy import best_step, load_policy, read_front
from momba.training.checkpoint import CheckpointMeta
from momba.training.evaluations import run_objective_names, run_ref_point
from momba.training.files import check_writable
from momba.training.run_folder import RunFolder, seed_run_folders


def _size(text: str) -> tuple[int, int]:
    width, sep, height = text.lower().partition("x")
    if not sep or not width.isdigit() or not height.isdigit():
        raise argparse.ArgumentTypeError(f"--size {text!r} is invalid; allowed: WIDTHxHEIGHT")
    return int(width), int(height)


#: The run folder that ``pick``, ``play`` and ``export`` read.
_RUN = path_flag(
    "run_dir",
    "a run folder written by momba train (for a --seeds run: one seed_<k> folder)",
    metavar="RUN",
)
#: The policy that ``play`` and ``export`` load.
_STEP = Flag(
    "--step",
    "the policy of this evaluated step (a run keeps the policy of every evaluation; default: "
    "the latest checkpoint's)",
    type=int,
)

#: The arguments of ``momba pick``.
PICK_FLAGS: tuple[Flag | OneOf, ...] = (
    _RUN,
    OneOf(
        (
            Flag(
                "--weights",
                "non-negative utility weights, one per objective, e.g. 0.3,0.7 (scaled to sum "
                "to 1)",
                metavar="W",
            ),
            Flag("--maximize", "objective to maximise (name or index)", metavar="OBJ"),
        )
    ),
    Flag(
        "--at-least",
        "lower bound on an objective's mean return (with --maximize; repeatable)",
        default=[],
        metavar="OBJ=VALUE",
        action="append",
    ),
    Flag(
        "--from",
        "pick from this evaluation instead of the last training evaluation, e.g. a "
        "re-evaluation evaluations/step_<N>-p<P>-e<E>-s<S>.npz written by momba evaluate "
        "(relative to RUN)",
        type=Path,
        dest="source",
        metavar="FILE.npz",
    ),
    Flag("--json", "print the choice as JSON", action="store_true"),
    path_flag("--html", "write the interactive front", metavar="OUT.html"),
    Flag("--step", "pick from the front evaluated at this step (default: the last)", type=int),
    Flag(
        "--best",
        "pick from the evaluated front with the highest HV (metrics.csv's hv; ties: the "
        "earliest step)",
        action="store_true",
    ),
)

#: The arguments of ``momba play``.
PLAY_FLAGS: tuple[Flag | OneOf, ...] = (
    _RUN,
    OneOf(
        (
            Flag(
                "--pref",
                "preference: non-negative weights, one per objective, e.g. 0.3,0.7 (scaled to "
                "sum to 1)",
                metavar="W",
            ),
            Flag(
                "--along-front",
                "play K preferences spread over the simplex, one after another",
                type=int,
                metavar="K",
            ),
        )
    ),
    Flag("--episodes", "episodes per preference (default 3)", default=3, type=int),
    Flag("--seed", "episode e is reset with seed + e (default 0)", default=0, type=int),
    path_flag("--video", "record to an .mp4 or .gif", metavar="OUT.mp4"),
    Flag(
        "--size",
        "frame size (default 480x480 for envs that take width/height, like momba's; other "
        "envs' frames keep their own size, or are scaled to --size)",
        type=_size,
        metavar="WxH",
    ),
    Flag("--max-steps", "cut episodes after N steps", type=int),
    _STEP,
    TRUST_ENV_MODULE,
)

#: The arguments of ``momba export``.
EXPORT_FLAGS: tuple[Flag, ...] = (
    _RUN,
    out_flag(
        "the ONNX file to write (its policy card FILE.json beside it)", "FILE.onnx", required=True
    ),
    Flag("--samples", "random inputs checked (1000)", default=1000, type=int),
    Flag("--force", "overwrite an existing FILE.onnx or policy card", action="store_true"),
    _STEP,
    TRUST_ENV_MODULE,
)


def add_parsers(sub) -> None:
    """Register ``pick``, ``play`` and ``export`` on ``sub`` (from ``add_subparsers``)."""
    command(
        sub,
        "pick",
        "choose a point of a run's last evaluated front",
        "Choose one point of the run's last evaluated front, by the weights of a linear "
        "utility (the point maximising w.J) or by maximising one objective subject to lower "
        "bounds on others, and print its preference and mean +- std vector return. The choice "
        "is made among the evaluated points only (the training's evaluation preferences, or a "
        "`momba evaluate` re-evaluation with --from); nothing is re-run, and each point's "
        "returns are means over a few evaluation episodes (the run's eval_episodes, 5 by "
        "default), so close scores may swap on a re-run. Objectives are named as in the task "
        "(e.g. forward, energy) or by index.",
        PICK_FLAGS,
    )
    command(
        sub,
        "play",
        "run a trained policy for a preference; print returns, record a video",
        "Run the deterministic policy of RUN conditioned on a preference and print each "
        "episode's vector return; --video records the episodes offscreen (MP4, or GIF for a "
        ".gif path or without imageio-ffmpeg).",
        PLAY_FLAGS,
    )
    command(
        sub,
        "export",
        "write a run's deterministic policy as an ONNX model",
        "Export the deterministic actor (observation normalisation, actor, tanh, rescaling to "
        "the action bounds) to ONNX: inputs obs (B, obs_dim) and preference (B, d) float32, "
        "output action (B, |A|). The file is checked against Policy.act in onnxruntime on "
        "random inputs.",
        EXPORT_FLAGS,
    )


def _run_objectives(run_dir: Path) -> tuple[str, tuple[str, ...], int]:
    """``(env_id, objective names, d)`` of a run folder of any algo (no JAX).

    The names are those the run recorded (its env's or config's,
    :func:`momba.training.evaluations.run_objective_names`).
    """
    folder = RunFolder(run_dir)
    if not run_dir.exists():
        folder.read_config()  # "does not exist", as momba evaluate says
    if not folder.config_path.is_file():
        seeds = seed_run_folders(run_dir) if run_dir.is_dir() else []
        hint = f" (it holds seed runs, e.g. {seeds[0]})" if seeds else ""
        raise ValueError(
            f"{run_dir} is not a momba run folder (no config.json); allowed: a folder written "
            f"by momba train{hint}"
        )
    env_id = folder.read_config().get("env_id", "")
    d = read_front(run_dir).returns.shape[1]
    return env_id, run_objective_names(json.loads(folder.config_path.read_text()), d), d


def _step_notes(run_dir: Path, front_step: int, source: Path | None) -> list[str]:
    """Warnings for a front that is not of the checkpoint's step, and re-evaluations not used."""
    folder = RunFolder(run_dir)
    notes = []
    if folder.checkpoint_path.is_file():
        kept = CheckpointMeta.read(folder.checkpoint_path).step
        if kept != front_step:
            notes.append(
                f"momba: warning: the front is of step {front_step} but the checkpoint that "
                f"play and export load is of step {kept}; re-evaluate it with `momba evaluate "
                f"{run_dir}` and pick --from the file it writes"
            )
    found = folder.evaluation_paths()
    if source is None and found:
        notes.append(
            f"momba: note: {run_dir} holds {len(found)} re-evaluation(s); pick from one with "
            f"--from evaluations/{found[-1].name}"
        )
    return notes


def _pick_step(args: argparse.Namespace) -> int | None:
    """The evaluated step ``pick`` reads: ``--step``, ``--best``'s, or ``None`` (the last)."""
    if args.source is not None and (args.step is not None or args.best):
        flag = "--step" if args.step is not None else "--best"
        raise ValueError(f"{flag} cannot be used with --from {args.source}; allowed: one of them")
    if args.step is not None and args.best:
        raise ValueError(f"--step {args.step} cannot be used with --best; allowed: one of them")
    return best_step(args.run_dir) if args.best else args.step


def cmd_pick(args: argparse.Namespace) -> int:
    """``momba pick``."""
    if args.html is not None:
        check_writable(args.html, "--html")
    env_id, names, d = _run_objectives(args.run_dir)
    step = _pick_step(args)
    front = read_front(args.run_dir, names, file=args.source, step=step)
    if front.returns.shape[1] != d:
        raise ValueError(
            f"--from {args.source} has {front.returns.shape[1]} objectives; allowed: an "
            f"evaluation of this run ({d} objectives)"
        )
    weights = None
    if args.weights is not None:
        weights = parse_weights(args.weights, d, "--weights", names)
        note = normalised_note(args.weights, weights, "--weights")
        if note:
            print(f"momba: {note}", file=sys.stderr)
    if step is None:
        for line in _step_notes(args.run_dir, front.step, args.source):
            print(line, file=sys.stderr)
    else:
        best = f"the best evaluated step by HV is {step}; " if args.best else ""
        print(f"momba: {best}play or export it with --step {step}", file=sys.stderr)
    record = json.loads(RunFolder(args.run_dir).config_path.read_text())
    choice = pick(
        front,
        weights=weights,
        maximize=args.maximize,
        at_least=args.at_least,
        ref_point=run_ref_point(record, d),
    )
    if args.html is not None:
        title = f"{env_id}: {args.run_dir} (step {front.step})"
        write_front_html(
            args.html,
            front.preferences,
            front.returns,
            front.std,
            names,
            title,
            choice.index,
            run_dir=args.run_dir,
        )
        print(f"wrote {args.html}", file=sys.stderr)
    print(choice.to_json() if args.json else choice.table())
    return 0


def cmd_play(args: argparse.Namespace) -> int:
    """``momba play``."""
    if args.video is not None:  # before the policy is loaded or an episode is rendered
        check_writable(video_file(args.video), "--video")
    policy = load_policy(args.run_dir, step=args.step)
    if args.along_front is not None:
        prefs = along_front(policy.reward_dim, args.along_front)
    else:
        prefs = parse_weights(args.pref, policy.reward_dim, "--pref", policy.objectives)[None, :]
        note = normalised_note(args.pref, prefs[0], "--pref")
        if note:
            print(f"momba: {note}", file=sys.stderr)
    episodes = play(
        policy,
        prefs,
        episodes=args.episodes,
        seed=args.seed,
        video=args.video,
        size=args.size,
        max_steps=args.max_steps,
        on_episode=lambda ep: print(describe(ep, policy.objectives), flush=True),
    )
    if args.video is not None:
        frames = sum(e.frames for e in episodes)
        shape = next((e.frame_size for e in episodes if e.frame_size), None)
        size = f", {shape[0]}x{shape[1]}" if shape else ""
        print(f"video: {video_file(args.video)} ({frames} frames{size})")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """``momba export``."""
    check_outputs(args.out, args.force)  # before the policy is loaded and converted
    policy = load_policy(args.run_dir, step=args.step)
    check = export_onnx(policy, args.out, samples=args.samples, force=args.force)
    print(
        f"wrote {check.path}: obs (B, {policy.obs_dim}) float32, preference "
        f"(B, {policy.reward_dim}) float32 -> action (B, {policy.action_dim}); max |onnx - "
        f"Policy.act| over {check.samples} random inputs: {check.max_abs_diff:.3g} "
        f"(allowed {check.tolerance:g}); policy card {card_path(check.path)}"
    )
    return 0


#: Subcommand name -> handler.
COMMANDS = {"pick": cmd_pick, "play": cmd_play, "export": cmd_export}
