"""``momba train``: its flags (:data:`TRAIN_FLAGS`), the config they build, ``--resume``.

The train flags are one table, :data:`TRAIN_FLAGS`: the parser, :data:`DEMO`, :data:`FLAGS`
and :func:`check_resume` are made from it. A flag that sets a config field shows that field's
documentation (:func:`momba.fields.help_text`) in ``--help``. :mod:`momba.cli` re-exports
the public names.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import shutil
import time
from pathlib import Path
from typing import Any

from momba.algorithms import ALGOS, algorithm
from momba.cli_args import NO_PROGRESS, TRUST_ENV_MODULE, Flag, path_flag
from momba.config import Config
from momba.envs import num_objectives, validate_env_id
from momba.evaluation.metrics import hv_zero_reason
from momba.evaluation.preferences import check_num_preferences
from momba.fields import help_text
from momba.overrides import from_dict, override
from momba.overrides import parse_seeds as parse_config_seeds
from momba.presets import preset
from momba.training.branch import branch_run, extend_run
from momba.training.checkpoint import CheckpointError
from momba.training.evaluations import evaluation_settings
from momba.training.files import check_writable
from momba.training.run_folder import RunFolder, lock_all, seed_folders, seed_run_folders
from momba.training.runs import ensure_runs


@dataclasses.dataclass(frozen=True)
class TrainFlag(Flag):
    """A training flag of ``momba train``: :func:`check_resume` refuses it beside ``--resume``.

    Attributes:
        field: the :class:`momba.config.Config` field the flag sets (its ``dest``), or
            ``None``. Errors in a field's value name the flag (:func:`flag_error`). A field
            flag's default is the demo's; given as ``None``, it is :class:`Config`'s. Its
            ``help`` is the field's documentation followed by the ``help`` given here.
    """

    field: str | None = None

    def __post_init__(self) -> None:
        if self.field is not None:
            object.__setattr__(self, "help", help_text(self.field, self.help))
            object.__setattr__(self, "dest", self.field)
            if self.default is None:
                object.__setattr__(self, "default", getattr(Config(), self.field))

    def add(self, parser: argparse._ActionsContainer) -> None:
        """Add it with ``argparse.SUPPRESS`` as argparse's default, its own shown in ``--help``.

        A flag not given is then absent from argparse's namespace, whatever value a given one
        has; the parser fills the default in and lists the given ones (:data:`GIVEN`).
        """
        shown = self.help.replace("%(default)s", str(self.default))
        plain = {f.name: getattr(self, f.name) for f in dataclasses.fields(Flag)}
        Flag(**{**plain, "help": shown, "default": argparse.SUPPRESS}).add(parser)


#: The attribute of ``momba train``'s parsed arguments naming the training flags
#: (:class:`TrainFlag` rows) given on the command line, in :data:`TRAIN_FLAGS` order.
GIVEN = "given"


def parse_seeds(text: str) -> list[int]:
    """``--seeds``: :func:`momba.config.parse_seeds` of a string, as an argparse type."""
    try:
        return parse_config_seeds(text, "--seeds")
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


#: Every argument of ``momba train``, in ``--help`` order: the parser, :data:`DEMO`,
#: :data:`FLAGS` and :func:`check_resume` are made from it. :class:`TrainFlag` rows are
#: training flags; the others control how the run is shown and logged.
TRAIN_FLAGS: tuple[Flag, ...] = (
    TrainFlag(
        "--env",
        "(default %(default)s); env keyword arguments: --set env_kwargs.NAME=VALUE",
        default="momba/Walker2d-v4",
        field="env_id",
    ),
    TrainFlag(
        "--steps",
        "(default %(default)s; the paper uses 1000000)",
        default=3000,
        type=int,
        field="steps",
    ),
    TrainFlag("--seed", "(default %(default)s)", type=int, field="seed"),
    TrainFlag(
        "--seeds",
        "train several seeds together in one process, e.g. 0-9 or 0,3,5-7 (one vmap-ed "
        "update; each seed gets its own run folder OUT/seed_<k>)",
        type=parse_seeds,
        metavar="LIST",
    ),
    TrainFlag(
        "--algo",
        f"(default %(default)s; allowed: {', '.join(ALGOS)}; the baselines need pip install "
        '-e ".[baselines]")',
        field="algo",
    ),
    TrainFlag("--out", "new run folder (default runs/<env>-<preset>-s<seed>-<time>)", type=Path),
    TrainFlag(
        "--eval-every",
        "(default %(default)s)",
        default=1500,
        type=int,
        field="eval_every",
    ),
    TrainFlag(
        "--eval-prefs",
        "(default %(default)s)",
        type=int,
        field="eval_prefs",
    ),
    TrainFlag(
        "--eval-episodes",
        "(default %(default)s)",
        type=int,
        field="eval_episodes",
    ),
    TrainFlag(
        "--ref-point",
        "",
        metavar="R",
        field="ref_point",
    ),
    TrainFlag(
        "--checkpoint-every",
        "(default %(default)s)",
        default=1000,
        type=int,
        field="checkpoint_every",
    ),
    TrainFlag("--preset", "named config (default %(default)s; see `momba presets`)", "momba"),
    TrainFlag(
        "--set",
        "override any config field, e.g. --set critic.width=512 (agent fields may drop the "
        "'agent.' prefix)",
        default=[],
        dest="overrides",
        action="append",
        metavar="KEY=VALUE",
    ),
    path_flag(
        "--resume",
        "continue the interrupted run in DIR, or all seed_<k> runs in DIR, with its stored "
        "config (a finished run is left as it is); with --steps N: train it to N steps "
        "(bit-identical to a run given N steps from the start); other training flags are "
        "refused",
        metavar="DIR",
    ),
    Flag(
        "--from-step",
        "with --resume RUN and --out NEW_DIR: start NEW_DIR as RUN at the step of a kept "
        "training checkpoint (its latest; a finished run's last episode boundary too), with "
        "the config changed by --set and --steps, e.g. after a divergence",
        type=int,
        metavar="N",
    ),
    TRUST_ENV_MODULE,
    NO_PROGRESS,
    Flag(
        "--tensorboard",
        "also log the metrics.csv columns as TensorBoard scalars in each run folder's "
        'tensorboard/ (momba runs; needs pip install -e ".[tensorboard]")',
        action="store_true",
    ),
    Flag(
        "--wandb",
        "also log them to Weights & Biases, one W&B run per seed, files in each run folder's "
        "wandb/ (WANDB_MODE=offline: local only; momba runs; needs pip install -e "
        '".[wandb]")',
        action="store_true",
    ),
)

_FIELD_FLAGS = [f for f in TRAIN_FLAGS if isinstance(f, TrainFlag) and f.field is not None]

#: The embedded default of ``momba train``: the config fields its flags set, by field
#: (from :data:`TRAIN_FLAGS`; the paper's runs pass --steps 1000000).
DEMO: dict[str, Any] = {f.field: f.default for f in _FIELD_FLAGS}

#: Config fields set by a ``momba train`` flag: their errors name the flag, not the field.
FLAGS: dict[str, str] = {f.field: f.name for f in _FIELD_FLAGS}


def train_flag(name: str) -> Flag:
    """The row of :data:`TRAIN_FLAGS` named ``name`` (``--eval-prefs``), as a plain :class:`Flag`.

    Another command's flag with its default and type: not a training flag (argparse fills
    its default in, see :meth:`TrainFlag.add`).
    """
    row = next(f for f in TRAIN_FLAGS if f.name == name)
    return Flag(**{f.name: getattr(row, f.name) for f in dataclasses.fields(Flag)})


def flag_error(message: str) -> str:
    """``message`` of a config error, with a leading ``field=value`` written as ``--flag value``.

    >>> flag_error("eval_prefs=0 is invalid; allowed: an integer >= 2")
    '--eval-prefs 0 is invalid; allowed: an integer >= 2'
    """
    key, sep, rest = message.partition("=")
    if sep and key in FLAGS:
        value, space, tail = rest.partition(" ")
        return f"{FLAGS[key]} {value.strip(chr(39))}{space}{tail}"
    return message


def build_config(args: argparse.Namespace):
    """The :class:`momba.config.Config` described by ``momba train`` flags.

    Errors in a value a flag gave name the flag (``--eval-prefs 0 is invalid; ...``); errors
    in ``--set`` values name the field, as it was written.
    """
    config = preset(args.preset)
    for key in FLAGS:
        config = override(config, key, getattr(args, key))
    try:
        config.validate()
    except ValueError as e:
        raise ValueError(flag_error(str(e))) from None
    return apply_overrides(config, args.overrides)


def _resume_dirs(path: Path) -> list[Path]:
    """The run folders ``--resume PATH`` continues: PATH itself, or its ``seed_<k>`` runs."""
    if not path.exists():
        raise ValueError(f"--resume {path} does not exist; allowed: a momba run folder")
    if RunFolder(path).config_path.is_file():
        return [path]
    seeds = seed_run_folders(path)
    if not seeds:
        raise ValueError(
            f"--resume {path} is not a momba run folder; allowed: a folder with config.json "
            f"or with seed_<k> run folders{RunFolder(path).repair_hint()}"
        )
    return seeds


#: The training flags ``--resume`` takes: ``--steps`` (train the run to that many steps) and,
#: with ``--from-step`` (a branch into a new folder), ``--set``, ``--steps`` and ``--out``.
RESUME_FLAGS, BRANCH_FLAGS = ("--steps",), ("--steps", "--set", "--out")


def check_resume(args: argparse.Namespace) -> None:
    """Refuse the training flags (:class:`TrainFlag` rows) given beside ``--resume``.

    ``--resume`` trains with the run's stored config: a training flag given is refused
    whatever its value (``--seed 0`` too), but ``--steps N`` (:data:`RESUME_FLAGS`) and,
    with ``--from-step``, :data:`BRANCH_FLAGS`.

    Raises:
        ValueError: one line naming every refused flag and the flags allowed.
    """
    takes = BRANCH_FLAGS if args.from_step is not None else RESUME_FLAGS
    refused = [name for name in getattr(args, GIVEN) if name not in takes]
    if refused:
        others = [f.name for f in TRAIN_FLAGS if not isinstance(f, TrainFlag)]
        others = [name for name in others if name not in ("--resume", "--from-step")]
        raise ValueError(
            f"{', '.join(refused)} cannot be used with --resume {args.resume}, which continues "
            "the run with its stored config; allowed with --resume: --steps N (train it to N "
            "steps), --from-step N --set KEY=VALUE --out NEW_DIR (a branch with a changed "
            f"config), {', '.join(others)} (or start a new run with --out NEW_DIR)"
        )
    if args.from_step is not None and "--out" not in getattr(args, GIVEN):
        raise ValueError(
            f"--from-step {args.from_step} needs --out NEW_DIR (a branch is a new run folder; "
            f"{args.resume} is left as it is); allowed: --resume {args.resume} --from-step "
            f"{args.from_step} --set KEY=VALUE --out NEW_DIR"
        )


def apply_overrides(config: Config, overrides: list[str]) -> Config:
    """``config`` with each ``--set KEY=VALUE`` of ``overrides`` applied, validated.

    Raises:
        ValueError: one line naming the bad item or field.
    """
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--set {item!r} is invalid; allowed: KEY=VALUE")
        config = override(config, key.strip(), value.strip())
    return config.validate()


def _resume_train(args: argparse.Namespace, progress: bool, hooks: list) -> list:
    """``momba train --resume``: continue, extend (``--steps``) or branch (``--from-step``)."""
    check_resume(args)
    dirs = _resume_dirs(args.resume)
    given = getattr(args, GIVEN)
    if args.from_step is not None:
        if len(dirs) != 1:
            raise ValueError(
                f"--from-step branches one run folder and {args.resume} holds {len(dirs)} seed "
                f"runs; allowed: one of them, e.g. --resume {dirs[0]}"
            )
        config = from_dict(RunFolder(dirs[0]).read_config())
        if "--steps" in given:
            config = dataclasses.replace(config, steps=args.steps)
        config = apply_overrides(config, args.overrides)
        check_writable(args.out, "--out", directory=True)
        with RunFolder(args.out).lock():
            branch_run(dirs[0], args.from_step, config, args.out)
        dirs = [Path(args.out)]
    extending = args.from_step is None and "--steps" in given
    # an extension rewrites the folders first; a plain resume leaves the locks to ensure_runs,
    # which takes none for runs that are all finished (read only: works on a read-only share)
    held = lock_all(dirs) if extending else contextlib.nullcontext()
    try:
        with held:  # re-entrant: ensure_runs takes them again
            if extending:
                for d in dirs:
                    extend_run(d, args.steps)
            stored = [from_dict(RunFolder(d).read_config()) for d in dirs]
            ensured = ensure_runs(stored, dirs, reset=False, progress=progress, hooks=hooks)
    except CheckpointError as e:
        if args.from_step is None or any(
            s > args.from_step for s in RunFolder(args.out).front_steps()
        ):
            raise  # not a branch's first restore: what trained is kept
        shutil.rmtree(args.out)  # the branch never trained: leave no folder behind
        raise ValueError(
            f"{e} (--set changed the agent's shapes, which a branch cannot; {args.out} was "
            "removed; allowed: fields that keep the networks' shapes, or start afresh)"
        ) from None
    return [run.result for run in ensured]


def summary(result) -> str:
    """The lines ``momba train`` prints for one finished run."""
    last = result.rows[-1] if result.rows else {}
    hv = last.get("hv", float("nan"))
    note = ""
    if hv == 0:
        if result.front is not None:
            d = result.front.returns.shape[1]
            ref, names = evaluation_settings(result.config, d)
            reason = hv_zero_reason(result.front.returns, list(names), ref)
        else:
            reason = "HV 0: no point is above the reference point 0 in every objective"
        note = f" ({reason.removeprefix('HV 0: ')})" if reason else ""
    params = result.num_params.get("total")
    head = f"run folder: {result.run_dir}"
    if result.finished:
        head += f" (already finished at step {last.get('step')}; nothing was trained or changed)"
    return (
        f"{head}\n"
        f"step {last.get('step')}: HV {hv:.6g}{note}  "
        f"EUM {last.get('eum', float('nan')):.6g}  cardinality {last.get('cardinality')}"
        + (f"  parameters {params:,}" if params is not None else "")
    )


def cmd_train(args: argparse.Namespace) -> int:
    """``momba train``: a new run (or several seeds), or ``--resume``; prints each summary."""
    progress = not args.no_progress
    hooks = []
    if args.tensorboard:
        from momba.training.tensorboard_log import TensorBoard

        hooks.append(TensorBoard())
    if args.wandb:
        from momba.training.wandb_log import WandB

        hooks.append(WandB())
    if args.resume is not None:
        results = _resume_train(args, progress, hooks)
    else:
        if args.from_step is not None:
            raise ValueError(
                f"--from-step {args.from_step} needs --resume RUN (the run to branch); allowed: "
                f"--resume RUN --from-step {args.from_step} --set KEY=VALUE --out NEW_DIR"
            )
        if not any(item.strip().startswith("env_") for item in args.overrides):
            validate_env_id(args.env_id)  # first: --eval-prefs is checked against its objectives
            d = num_objectives(args.env_id)
            check_num_preferences(args.eval_prefs, d, "--eval-prefs", args.env_id)
        config = build_config(args)
        validate_env_id(config.env_id, config.env_kwargs)
        flag = "--eval-prefs" if config.eval_prefs == args.eval_prefs else "eval_prefs"
        d = num_objectives(config.env_id, config.env_kwargs)
        check_num_preferences(config.eval_prefs, d, flag, config.env_id)
        try:  # a reference point or names of another length than d, before anything is built
            evaluation_settings(config, d)
        except ValueError as e:
            raise ValueError(flag_error(str(e))) from None
        seeds = args.seeds or [config.seed]
        out = args.out
        if out is None:
            name = config.env_id.replace("/", "-")
            tag = f"s{config.seed}" if args.seeds is None else f"s{seeds[0]}-{seeds[-1]}"
            out = Path("runs") / f"{name}-{args.preset}-{tag}-{time.strftime('%Y%m%d-%H%M%S')}"
        args.out = out  # the Ctrl-C message names it
        check_writable(out, "--out", directory=True)  # before the env is built or anything compiles
        entry = algorithm(config.algo)
        if args.seeds is not None and not entry.seeds_together:
            entry.refuse("seeds", out)
        outs = [out] if args.seeds is None else seed_folders(out, seeds)
        results = entry.train_runs(config, seeds, outs, progress=progress, hooks=hooks)
    for result in results:
        print(summary(result))
    return 0
