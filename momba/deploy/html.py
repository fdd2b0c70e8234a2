"""A front as a self-contained interactive HTML page (plotly, plotly.js embedded).

Each evaluated preference is one point at its mean vector return; hovering it
shows the preference, the mean returns and their standard deviation over the
evaluation episodes. Two objectives are a scatter, three or more a 3-D scatter
of the first three (the others are in the hover text). The page needs no
server and no network: plotly.js is written into the file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from momba.deploy.extras import require


def _hover(prefs: np.ndarray, mean: np.ndarray, std: np.ndarray, names: Sequence[str]):
    text = []
    for w, m, s in zip(prefs, mean, std, strict=True):
        lines = ["preference (" + ", ".join(f"{x:.3f}" for x in w) + ")"]
        # + 0.0 turns -0.0 (e.g. a zero weight times a negative scale) into 0
        lines += [f"{n}: {a + 0.0:.4g} ± {b:.3g}" for n, a, b in zip(names, m, s, strict=True)]
        text.append("<br>".join(lines))
    return text


@dataclasses.dataclass(frozen=True)
class FrontSeries:
    """One front to draw: a run's evaluated preferences and their returns.

    Attributes:
        name: legend entry (e.g. ``"momba seed 3"``).
        preferences: ``(n, d)`` evaluation preferences.
        returns: ``(n, d)`` mean vector returns.
        std: ``(n, d)`` standard deviations of the episode returns.
    """

    name: str
    preferences: np.ndarray
    returns: np.ndarray
    std: np.ndarray


def fronts_figure(
    series: Sequence[FrontSeries],
    objectives: Sequence[str],
    title: str = "",
    highlight: tuple[int, int] | None = None,
):
    """The plotly ``Figure`` of one or more fronts (see the module docstring).

    One front is coloured by its preferences' weight on the first objective; several
    get one colour each and a legend.

    Args:
        series: the fronts, all with the same ``d``.
        objectives: the ``d`` objective names (axis titles, hover text).
        title: the figure title.
        highlight: ``(series index, row)`` drawn as a larger marker named "chosen".
    """
    require("plotly", None, "the interactive front")
    import plotly.graph_objects as go

    names = list(objectives)
    d = len(names)
    if d < 2:
        raise ValueError(f"a front with {d} objective(s) is invalid; allowed: 2 or more")
    traces = []
    for s in series:
        prefs, mean = np.asarray(s.preferences, np.float64), np.asarray(s.returns, np.float64)
        std = np.asarray(s.std, np.float64)
        if mean.ndim != 2 or mean.shape[1] != d:
            raise ValueError(f"front {s.name!r} has shape {mean.shape}; allowed: (n, {d})")
        marker: dict = {"size": 7 if d == 2 else 4}
        if len(series) == 1:
            marker.update(
                color=prefs[:, 0],
                colorscale="Viridis",
                colorbar={"title": {"text": f"weight on {names[0]}"}},
                showscale=True,
            )
        traces.append(_trace(go, mean, _hover(prefs, mean, std, names), marker, s.name))
    if highlight is not None:
        k, row = highlight
        s = series[k]
        mean = np.asarray(s.returns, np.float64)[[row]]
        text = _hover(s.preferences[[row]], mean, np.asarray(s.std)[[row]], names)
        marker = {"size": 16 if d == 2 else 9, "color": "crimson"}
        marker["symbol"] = "star" if d == 2 else "diamond"
        traces.append(_trace(go, mean, text, marker, "chosen"))
    if d == 2:
        layout = {"xaxis": {"title": {"text": names[0]}}, "yaxis": {"title": {"text": names[1]}}}
    else:
        layout = {
            "scene": {
                f"{axis}axis": {"title": {"text": name}}
                for axis, name in zip("xyz", names[:3], strict=True)
            }
        }
    fig = go.Figure(traces)
    fig.update_layout(
        title={"text": title},
        showlegend=len(traces) > 1,
        legend={"orientation": "h", "x": 0.0, "y": 1.02, "yanchor": "bottom"},
        **layout,
    )
    return fig


def _trace(go, mean: np.ndarray, text: list[str], marker: dict, name: str):
    common = {"mode": "markers", "marker": marker, "text": text, "name": name}
    common["hovertemplate"] = "%{text}<extra></extra>"
    if mean.shape[1] == 2:
        return go.Scatter(x=mean[:, 0], y=mean[:, 1], **common)
    return go.Scatter3d(x=mean[:, 0], y=mean[:, 1], z=mean[:, 2], **common)


def front_figure(
    preferences: np.ndarray,
    returns: np.ndarray,
    std: np.ndarray,
    objectives: Sequence[str],
    title: str = "",
    highlight: int | None = None,
):
    """:func:`fronts_figure` of one front; ``highlight`` is a row of it."""
    series = [FrontSeries("evaluated preferences", preferences, returns, std)]
    return fronts_figure(series, objectives, title, None if highlight is None else (0, highlight))


def front_html(
    preferences: np.ndarray,
    returns: np.ndarray,
    std: np.ndarray,
    objectives: Sequence[str],
    title: str = "",
    highlight: int | None = None,
) -> str:
    """The page of :func:`front_figure` as one self-contained HTML string."""
    fig = front_figure(preferences, returns, std, objectives, title, highlight)
    # a fixed div id: the same front gives a byte-identical page
    return fig.to_html(
        include_plotlyjs=True, full_html=True, div_id="momba-front", config={"responsive": True}
    )


def write_front_html(
    path: str | Path,
    preferences: np.ndarray,
    returns: np.ndarray,
    std: np.ndarray,
    objectives: Sequence[str],
    title: str = "",
    highlight: int | None = None,
) -> Path:
    """Write :func:`front_html` to ``path`` (parents created); return the path."""
    path = Path(path)
    html = front_html(preferences, returns, std, objectives, title, highlight)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(html, encoding="utf-8")
    return path


def report_fronts_html(analysis, env_id: str, path: str | Path) -> Path | None:
    """The interactive page of ``momba report``'s final fronts on one task.

    One series per variant and seed: the evaluation at the group's final step
    (what the static ``fronts_<env>.png`` shows). Returns ``None`` when no run of
    the task has a front file.

    Args:
        analysis: a :class:`momba.report.tables.Analysis`.
        env_id: the task.
        path: the ``.html`` file to write.
    """
    from momba.policy import objective_names

    series = []
    for label in analysis.labels:
        stats = analysis.groups.get((env_id, label))
        if stats is None:
            continue
        for run in stats.group.runs:
            arrays = run.front(stats.group.final_step)
            if arrays is None:
                continue
            returns = np.asarray(arrays["returns"], np.float64)
            episodes = arrays.get("episode_returns")
            std = np.zeros_like(returns) if episodes is None else np.std(episodes, axis=1)
            name = f"{label} seed {run.seed}"
            series.append(FrontSeries(name, arrays["preferences"], returns, std))
    if not series:
        return None
    d = series[0].returns.shape[1]
    series = [s for s in series if s.returns.shape[1] == d]
    title = f"{env_id}: final fronts (hover a point for its preference, mean and std)"
    page = fronts_figure(series, objective_names(env_id, d), title).to_html(
        include_plotlyjs=True, full_html=True, div_id="momba-fronts", config={"responsive": True}
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path
