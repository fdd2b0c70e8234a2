"""Optional dependencies of the deploy commands and their one-line install hints."""

from __future__ import annotations

import importlib
from types import ModuleType

#: Extra -> what it holds (pyproject.toml's optional dependencies).
EXTRAS = {
    "deploy": "onnx, onnxruntime, jax2onnx",
    "video": "imageio, imageio-ffmpeg",
}


def require(module: str, extra: str | None, what: str) -> ModuleType:
    """Import ``module`` or raise a one-line error naming the extra that installs it.

    Args:
        module: the module to import, e.g. ``"onnx"``.
        extra: the ``momba[...]`` extra that installs it, or ``None`` for a core
            dependency (the hint then reinstalls momba).
        what: the feature that needs it, e.g. ``"momba export"``.

    Raises:
        ValueError: ``momba export needs the deploy extra; install it with:
            pip install -e ".[deploy]" (missing module: onnx)``.
    """
    try:
        return importlib.import_module(module)
    except ImportError as e:
        missing = getattr(e, "name", None) or module
        if extra is None:
            raise ValueError(
                f"{what} needs {missing}, a dependency of momba; install it with: pip install "
                f"{module.split('.')[0]}"
            ) from None
        raise ValueError(
            f'{what} needs the {extra} extra; install it with: pip install -e ".[{extra}]" '
            f"in the momba checkout (missing module: {missing})"
        ) from None
