"""Bad inputs a user may type, and the one-line error momba answers each with.

Runs every case through ``momba.cli.main`` in this process (no training: each is refused
before an env is built or anything compiles) and prints a Markdown table: the command,
the exit status and the first line of stderr. A case fails the script (exit 1) when its
exit status is 0, or when its message is not one line, or does not name the bad value.
docs/results.md ("Reliability") holds this script's output.

    python bench/bad_inputs.py
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path

import yaml

from momba.cli import main
from momba.config import Config
from momba.training.checkpoint import CHECKPOINT_NAME
from momba.training.run_folder import RunFolder


def _folders(base: Path) -> dict[str, Path]:
    """Run folders broken on purpose: a corrupt checkpoint, an old format, a foreign folder."""
    corrupt = base / "corrupt"
    RunFolder(corrupt).create(Config(steps=1000).to_dict(), "0.1.0")
    (corrupt / CHECKPOINT_NAME).write_bytes(b"this is not a checkpoint")
    old = base / "old"
    RunFolder(old).create(Config(steps=1000).to_dict(), "0.0.1")
    record = json.loads((old / "config.json").read_text())
    record["momba_format"] = 0
    (old / "config.json").write_text(json.dumps(record))
    foreign = base / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("not a run")
    sweep = base / "bad.yaml"
    sweep.write_text(yaml.safe_dump({"envs": ["momba/Hopper-v4"], "sedes": 2, "variants": ["x"]}))
    return {"corrupt": corrupt, "old": old, "foreign": foreign, "sweep": sweep}


def cases(f: dict[str, Path]) -> list[tuple[list[str], str]]:
    """(argv, the bad value the message must name)."""
    return [
        (["train", "--env", "momba/Nope-v0"], "momba/Nope-v0"),
        (["train", "--env", "CartPole-v1"], "CartPole-v1"),
        (["train", "--steps", "-5"], "-5"),
        (["train", "--seed", "-1"], "-1"),
        (["train", "--seeds", "3-1"], "3-1"),
        (["train", "--eval-prefs", "1"], "1"),
        (["train", "--eval-every", "0"], "0"),
        (["train", "--algo", "ppo"], "ppo"),
        (["train", "--preset", "mombaa"], "mombaa"),
        (["train", "--set", "critic.widht=8"], "critic.widht"),
        (["train", "--set", "agent.critic_loss=huber"], "huber"),
        (["train", "--set", "agent.num_atoms=1"], "num_atoms"),
        (["train", "--resume", str(f["corrupt"])], CHECKPOINT_NAME),
        (["train", "--resume", str(f["old"])], "format 0"),
        (["train", "--resume", str(f["foreign"])], str(f["foreign"])),
        (["train", "--out", str(f["foreign"])], str(f["foreign"])),
        (["sweep", str(f["sweep"])], "sedes"),
        (["report", str(f["foreign"])], str(f["foreign"])),
    ]


def run(argv: list[str]) -> tuple[int, str]:
    """Exit status and stderr of ``momba ARGV``."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as e:  # argparse's own errors
            code = e.code if isinstance(e.code, int) else 1
    return int(code or 0), err.getvalue().strip()


def main_bench() -> int:
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        folders = _folders(Path(tmp))
        print("| command | exit | message |")
        print("|---|---|---|")
        todo = cases(folders)
        for argv, named in todo:
            code, message = run(argv)
            lines = [line for line in message.splitlines() if line.strip()]
            last = lines[-1] if lines else ""
            ok = code != 0 and len(lines) >= 1 and named in last
            # argparse prints its usage first; the error is the last line
            one_line = len(lines) == 1 or lines[0].startswith("usage:")
            bad += not (ok and one_line)
            shown = " ".join(a.replace(tmp, "TMP") for a in argv)
            text = last.replace(tmp, "TMP").replace("|", "\\|")
            flag = "" if ok and one_line else " **(not one line naming the value)**"
            print(f"| `momba {shown}` | {code} | {text}{flag} |")
    print(f"\n{len(todo) - bad}/{len(todo)} refused in one line naming the value")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main_bench())
