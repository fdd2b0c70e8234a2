"""Keep XLA's per-call scratch memory mapped between train steps (glibc only).

On the CPU backend, every call of a jitted function allocates its scratch buffer with
``malloc`` and frees it on return. Momba's train step at the paper's size needs about
34 MB of scratch (``jax.jit(...).lower(...).compile().memory_analysis().temp_size_in_bytes``),
more than the 32 MB ceiling of glibc's ``mmap`` threshold: so glibc serves it with a fresh
``mmap`` and returns it with ``munmap`` on every call, and the kernel zero-fills each of its
≈ 8,600 pages again at first touch. On a 2-core AMD EPYC that was ≈ 6 ms of a 39 ms update
at UTD 1, and the reason one update inside an 8-update ``lax.scan`` was cheaper than one
update per call (docs/agent.md, "Where the UTD-1 call lost its milliseconds";
``python bench/update.py`` measures both allocators in one process).

:func:`keep_freed_memory` tells glibc to serve large blocks from its heap instead
(``M_MMAP_MAX = 0``) and not to give freed heap memory back to the kernel below 2 GiB
(``M_TRIM_THRESHOLD``). The numbers are unchanged: only where the bytes live changes. The
cost is that the process keeps its peak heap mapped until it exits, which a training
process does anyway. Blocks larger than one glibc arena heap (64 MB) outside the main thread
still get their own ``mmap``: glibc falls back to it whatever ``M_MMAP_MAX`` says.
"""

from __future__ import annotations

import ctypes
import sys

#: glibc's ``mallopt`` parameter numbers (``<malloc.h>``).
M_TRIM_THRESHOLD = -1
M_MMAP_MAX = -4
#: glibc's defaults, which :func:`default_freed_memory` restores (``M_MMAP_MAX`` 65,536;
#: ``M_TRIM_THRESHOLD`` 128 KiB).
DEFAULT_MMAP_MAX = 65536
DEFAULT_TRIM_THRESHOLD = 128 * 1024
#: Freed heap memory up to this many bytes stays mapped.
KEPT_TRIM_THRESHOLD = 2**31 - 1


def _mallopt(settings: tuple[tuple[int, int], ...]) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the C library this process already runs on
    except (OSError, AttributeError):  # no glibc (musl has no mallopt)
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return all(mallopt(param, value) == 1 for param, value in settings)


def keep_freed_memory() -> bool:
    """Serve large ``malloc`` blocks from the heap and keep freed memory mapped.

    Called once by the training loop (:class:`momba.training.loop.Trainer`) before the first
    compile; idempotent, process-wide. Returns ``True`` where glibc took both settings,
    ``False`` where the C library has no ``mallopt`` (macOS, Windows, musl): nothing changes
    there.
    """
    return _mallopt(((M_MMAP_MAX, 0), (M_TRIM_THRESHOLD, KEPT_TRIM_THRESHOLD)))


def default_freed_memory() -> bool:
    """Undo :func:`keep_freed_memory` (glibc's default numbers; for benchmarks and tests)."""
    return _mallopt(((M_MMAP_MAX, DEFAULT_MMAP_MAX), (M_TRIM_THRESHOLD, DEFAULT_TRIM_THRESHOLD)))
