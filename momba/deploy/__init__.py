"""Using a trained run: pick a trade-off, watch it, export it.

* :mod:`~momba.deploy.pick`: choose a point of the last evaluated front
  (``momba pick``) by a utility's weights or by one objective under constraints.
* :mod:`~momba.deploy.play`: run the deterministic policy, print returns, record
  an MP4 or GIF (``momba play``).
* :mod:`~momba.deploy.export`: the deterministic actor as an ONNX model
  (``momba export``).
* :mod:`~momba.deploy.html`: the front as a self-contained interactive plotly page.
* :mod:`~momba.deploy.cli`: the subcommands.

The policy itself is :func:`momba.load_policy`. Names are imported on first use.
"""

from __future__ import annotations

from momba._lazy import lazy_attributes

_LAZY = {
    "Choice": "momba.deploy.pick",
    "pick": "momba.deploy.pick",
    "play": "momba.deploy.play",
    "export_onnx": "momba.deploy.export",
    "front_html": "momba.deploy.html",
    "write_front_html": "momba.deploy.html",
    "add_parsers": "momba.deploy.cli",
    "COMMANDS": "momba.deploy.cli",
}

__all__ = sorted(_LAZY)
__getattr__ = lazy_attributes(__name__, _LAZY)
