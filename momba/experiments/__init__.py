"""Experiments: sweep files run on Ray, resumably.

``momba sweep SWEEP.yaml`` (:mod:`momba.experiments.cli`) and :func:`run_sweep`
(:mod:`momba.experiments.sweep`) expand envs x variants x seeds
(:mod:`momba.experiments.spec`) into trials, one run folder each under a results
root. docs/sweeps.md describes the file format and the paper's sweeps in ``sweeps/``.
Names are imported on first use, so ``momba --help`` does not load Ray or JAX.
"""

from __future__ import annotations

from momba._lazy import lazy_attributes

_LAZY = {
    "add_parser": "momba.experiments.cli",
    "run": "momba.experiments.cli",
    "Sweep": "momba.experiments.spec",
    "Trial": "momba.experiments.spec",
    "expand": "momba.experiments.spec",
    "load_sweep": "momba.experiments.spec",
    "SweepResult": "momba.experiments.sweep",
    "TrialOutcome": "momba.experiments.sweep",
    "execute": "momba.experiments.sweep",
    "run_sweep": "momba.experiments.sweep",
    "trial_state": "momba.experiments.trials",
}

__all__ = sorted(_LAZY)
__getattr__ = lazy_attributes(__name__, _LAZY)
