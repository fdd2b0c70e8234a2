"""Optional dependencies of the deploy commands and their one-line install hints."""

from __future__ import annotations

import importlib
from types import ModuleType

#: Extra -> what it holds (for messages).
EXTRAS = {
    "deploy": "onnx, onnxruntime, jax2onnx, plotly",
    "video": "imageio, imageio-ffmpeg",
}


def require(module: str, extra: str, what: str) -> ModuleType:
    """Import ``module`` or raise a one-line error naming the extra that installs it.

    Args:
        module: the module to import, e.g. ``"onnx"``.
        extra: the ``momba[...]`` extra that installs it.
        what: the feature that needs it, e.g. ``"momba export"``.

    Raises:
        ValueError: ``momba export needs the deploy extra; install it with:
            pip install "momba[deploy]" (missing module: onnx)``.
    """
    try:
        return importlib.import_module(module)
    except ImportError as e:
        missing = getattr(e, "name", None) or module
        raise ValueError(
            f'{what} needs the {extra} extra; install it with: pip install "momba[{extra}]" '
            f"(missing module: {missing})"
        ) from None
