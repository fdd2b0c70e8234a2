"""Choosing one point of a run's last evaluated front (``momba pick``).

Two rules, both over the stored evaluation (``fronts/step_*.npz``; nothing is re-run):

* **weights** ``w``: the point with the largest linear utility ``wᵀ J`` of its mean
  vector return ``J`` (the best trade-off under that utility among the evaluated ones);
  any non-negative weights are accepted and scaled to sum to 1 (the argmax does not
  depend on their scale);
* **maximize** objective ``i`` subject to ``J_j >= v_j`` for each ``--at-least j=v``.

Ties go to the first point in the front's order. The chosen point's *preference*
is the one to condition the policy on (``momba play --pref``, ``Policy.act``).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from momba.evaluation.metrics import hypervolume
from momba.policy import Front, check_preferences


@dataclasses.dataclass(frozen=True)
class Choice:
    """The chosen point of a front.

    Attributes:
        index: row of the front.
        preference: ``(d,)`` preference the policy was evaluated with there.
        mean: ``(d,)`` mean vector return.
        std: ``(d,)`` standard deviation over the evaluation episodes.
        objectives: the ``d`` objective names.
        rule: how it was chosen (``{"weights": [...]}`` or ``{"maximize": name,
            "at_least": {name: value}}``).
        utility: ``wᵀ mean`` for the weights rule, else ``None``.
        step: environment step of the evaluation.
        episodes: evaluation episodes per preference.
        ref_point: ``(d,)`` the run's HV reference point, or ``None`` when not given.
        hv: the front's hypervolume over ``ref_point`` (``None`` without one).
    """

    index: int
    preference: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    objectives: tuple[str, ...]
    rule: dict[str, Any]
    utility: float | None
    step: int
    episodes: int
    ref_point: np.ndarray | None = None
    hv: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready record (what ``momba pick --json`` prints)."""
        ref = None if self.ref_point is None else [float(x) for x in self.ref_point]
        return {
            "step": self.step,
            "index": self.index,
            "preference": [float(x) for x in self.preference],
            "objectives": list(self.objectives),
            "mean": [float(x) for x in self.mean],
            "std": [float(x) for x in self.std],
            "episodes": self.episodes,
            "rule": self.rule,
            "utility": self.utility,
            "ref_point": ref,
            "hv": self.hv,
        }

    def to_json(self) -> str:
        """:meth:`to_dict` as one line of JSON."""
        return json.dumps(self.to_dict())

    def table(self) -> str:
        """The chosen preference and the point's mean ± std per objective, as text."""
        pref = ", ".join(f"{x:.4g}" for x in self.preference)
        lines = [f"preference: {pref}   (front point {self.index}, step {self.step})"]
        if self.utility is not None:
            lines[0] += f"   utility {self.utility:.6g}"
        width = max(9, *(len(n) for n in self.objectives))
        lines.append(f"{'objective':<{width}}  {'mean':>12}  {'std':>10}")
        for name, m, s in zip(self.objectives, self.mean, self.std, strict=True):
            lines.append(f"{name:<{width}}  {m:>12.6g}  {s:>10.4g}")
        lines.append(f"(mean ± std over {self.episodes} evaluation episode(s) per preference)")
        if self.hv is not None and self.ref_point is not None:
            ref = ",".join(f"{x:g}" for x in self.ref_point)
            lines.append(f"(the front's HV {self.hv:.6g} over the reference point {ref})")
        return "\n".join(lines)


def objective_index(name: str | int, objectives: Sequence[str]) -> int:
    """An objective given by name or by index (``"forward"``, ``"1"`` or ``1``).

    Raises:
        ValueError: one line listing the allowed names and indices.
    """
    names = list(objectives)
    text = str(name).strip()
    if text in names:
        return names.index(text)
    if text.lstrip("-").isdigit() and 0 <= int(text) < len(names):
        return int(text)
    allowed = f"{', '.join(names)} or an index 0..{len(names) - 1}"
    raise ValueError(f"objective {text!r} is unknown; allowed: {allowed}")


def parse_weights(
    text: str | Sequence[float],
    d: int,
    flag: str = "--weights",
    objectives: Sequence[str] | None = None,
) -> np.ndarray:
    """``"0.3,0.7"`` (or a sequence) as a ``(d,)`` preference, scaled to sum to 1.

    Any non-negative weights with a positive sum are accepted and divided by their sum
    (``0.33,0.33,0.33`` and ``1,1,1`` both mean ``1/3`` each): a linear utility's argmax
    does not depend on the weights' scale, and the policy is conditioned on the simplex.

    Args:
        text: comma-separated weights, or a sequence of numbers.
        d: the number of objectives.
        flag: the flag the message names (``--weights``, ``--pref``).
        objectives: the objective names, for the message.

    Raises:
        ValueError: one line naming ``flag`` and its value, for a wrong count, a
            non-number, a negative or non-finite weight, or an all-zero sum.
    """
    shown = text if isinstance(text, str) else ",".join(str(x) for x in text)
    names = f" ({', '.join(objectives)})" if objectives else ""
    allowed = (
        f"allowed: {d} comma-separated non-negative numbers, one per objective{names}, e.g. "
        + ",".join([f"{1 / d:.3g}"] * d)
        + " (scaled to sum to 1)"
    )
    try:
        if isinstance(text, str):
            values = [float(x) for x in text.split(",") if x.strip()]
        else:
            values = [float(x) for x in text]
    except (TypeError, ValueError):
        raise ValueError(f"{flag} {shown} is invalid; {allowed}") from None
    if len(values) != d:
        raise ValueError(f"{flag} {shown} has {len(values)} weight(s); {allowed}")
    w = np.asarray(values, np.float64)
    if not np.isfinite(w).all() or (w < 0).any() or w.sum() <= 0:
        raise ValueError(f"{flag} {shown} is invalid; {allowed}, not all 0")
    return check_preferences(w / w.sum(), d, dtype=np.float64)[0]


def normalised_note(text: str | Sequence[float], w: np.ndarray, flag: str) -> str | None:
    """The line that echoes weights scaled to sum to 1, or ``None`` when they already did."""
    given = np.asarray(
        [float(x) for x in (text.split(",") if isinstance(text, str) else text) if str(x).strip()],
        np.float64,
    )
    if abs(given.sum() - 1.0) <= 1e-6:
        return None
    return f"{flag} {','.join(f'{x:g}' for x in given)} scaled to sum to 1: " + ",".join(
        f"{x:.4g}" for x in w
    )


def parse_constraint(text: str, objectives: Sequence[str]) -> tuple[int, float]:
    """``"energy=-40"`` as ``(objective index, lower bound)``."""
    name, sep, value = str(text).partition("=")
    try:
        bound = float(value)
    except ValueError:
        bound = None
    if not sep or bound is None or not np.isfinite(bound):
        raise ValueError(f"--at-least {text!r} is invalid; allowed: OBJ=VALUE, e.g. forward=100")
    return objective_index(name, objectives), bound


def _maximize(
    returns: np.ndarray,
    finite: np.ndarray,
    names: tuple[str, ...],
    maximize: str | int,
    at_least: Sequence[str] | Sequence[tuple[str | int, float]],
) -> tuple[int, dict[str, Any]]:
    """:func:`pick`'s ``maximize`` rule: the row and the rule's record.

    Args:
        returns: ``(n, d)`` mean returns of the front.
        finite: ``(n,)`` rows whose returns are all finite (the only candidates).
        names: the ``d`` objective names.
        maximize: the objective to maximise (name or index).
        at_least: its lower bounds, as :func:`pick` takes them.
    """
    target = objective_index(maximize, names)
    bounds = [
        parse_constraint(c, names)
        if isinstance(c, str)
        else (objective_index(c[0], names), float(c[1]))
        for c in at_least
    ]
    seen: dict[int, float] = {}
    for j, bound in bounds:
        if j in seen:
            raise ValueError(
                f"--at-least {names[j]}={bound:g} repeats {names[j]} (already "
                f"{names[j]}={seen[j]:g}); allowed: one bound per objective"
            )
        seen[j] = bound
    ok = finite.copy()
    for j, bound in bounds:
        now = ok & (returns[:, j] >= bound)
        if not now.any():
            best = float(returns[ok, j].max())
            given = " given the earlier constraints" if len(bounds) > 1 else ""
            raise ValueError(
                f"--at-least {names[j]}={bound:g} is unsatisfiable; the best {names[j]} "
                f"reachable on this front{given} is {best:.6g}"
            )
        ok = now
    index = int(np.argmax(np.where(ok, returns[:, target], -np.inf)))
    return index, {"maximize": names[target], "at_least": {names[j]: b for j, b in bounds}}


def pick(
    front: Front,
    weights: str | Sequence[float] | None = None,
    maximize: str | int | None = None,
    at_least: Sequence[str] | Sequence[tuple[str | int, float]] = (),
    ref_point: np.ndarray | Sequence[float] | None = None,
) -> Choice:
    """Choose a point of ``front`` by ``weights`` or by ``maximize`` under ``at_least``.

    Args:
        front: the run's front (:meth:`momba.policy.Policy.front` or
            :func:`momba.policy.read_front`).
        weights: non-negative utility weights (``"0.3,0.7"`` or a sequence), scaled to
            sum to 1 (:func:`parse_weights`).
        maximize: an objective name or index.
        at_least: lower bounds on mean returns, ``"name=value"`` strings or
            ``(objective, value)`` pairs; only with ``maximize``.
        ref_point: ``(d,)`` the run's HV reference point: the choice then also carries the
            front's HV over it (:func:`momba.training.evaluations.run_ref_point`).

    Returns:
        The :class:`Choice`.

    Raises:
        ValueError: one line, for a bad rule, an unknown objective, or constraints no
            point satisfies (naming the best value reachable).
    """
    names = tuple(front.objectives)
    d = len(names)
    returns = np.asarray(front.returns, np.float64)
    finite = np.isfinite(returns).all(axis=1)
    if not finite.any():
        raise ValueError("the front has no finite returns; nothing to pick")
    if (weights is None) == (maximize is None):
        raise ValueError("give exactly one of weights (--weights) or maximize (--maximize)")
    if weights is not None and at_least:
        raise ValueError("--at-least is for --maximize; allowed: --weights alone")
    utility = None
    if weights is not None:
        w = parse_weights(weights, d)
        scores = np.where(finite, returns @ w, -np.inf)
        index = int(np.argmax(scores))
        utility = float(scores[index])
        rule: dict[str, Any] = {"weights": [float(x) for x in w]}
    else:
        index, rule = _maximize(returns, finite, names, maximize, at_least)
    std = np.asarray(front.episode_returns, np.float64).std(axis=1)
    hv = ref = None
    if ref_point is not None:
        ref = np.asarray(ref_point, np.float64)
        hv = hypervolume(returns[finite], ref)
    return Choice(
        index=index,
        preference=np.asarray(front.preferences[index], np.float64),
        mean=returns[index],
        std=std[index],
        objectives=names,
        rule=rule,
        utility=utility,
        step=int(front.step),
        episodes=int(np.shape(front.episode_returns)[1]),
        ref_point=ref,
        hv=hv,
    )
