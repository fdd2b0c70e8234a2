"""Figure of the entropy probe: the critic target's top-atom mass, α and HV against steps.

Reads the ``metrics.csv`` of every run folder under the given roots (``momba sweep
sweeps/entropy_probe.yaml`` writes them) and plots one line per label.

    python bench/entropy_probe_figure.py runs/entropy_probe --out docs/figures/entropy_probe.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from momba.training.run_folder import RunFolder  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("roots", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=Path("entropy_probe.png"))
    args = parser.parse_args()
    runs = {}
    for root in args.roots:
        for config in sorted(root.rglob("config.json")):
            label = json.loads(config.read_text())["config"]["label"]
            rows = [r for r in RunFolder(config.parent).read_metrics() if r["step"] > 0]
            runs[label] = rows
    panels = [
        ("target_mass_vmax", "critic target mass on the top atom"),
        ("alpha", "temperature α"),
        ("hv", "hypervolume (20 prefs × 2 episodes)"),
    ]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, (key, title) in zip(axes, panels, strict=True):
        for label, rows in runs.items():
            ax.plot([r["step"] for r in rows], [r[key] for r in rows], marker="o", label=label)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    axes[1].set_yscale("log")
    axes[2].legend(fontsize=8)
    fig.suptitle("momba/Walker2d-v4, seed 0: the paper's temperature against the candidates")
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
