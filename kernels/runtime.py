"""The one place that imports and initialises Taichi.

Importing dtapp must stay cheap and must not print anything, so Taichi is imported only
when the first kernel is needed, with its banner silenced (``ENABLE_TAICHI_HEADER_PRINT=0``
before the import, stdout redirected around ``ti.init``, which prints unconditionally).
Times and positions are 64-bit floats without fast-math: the format's tolerances are 1e-6 s,
far below what f32 arithmetic keeps over a few hundred summed move times.

Side effect worth knowing: ``ti.init`` switches the calling thread's CPU to flush subnormal
floats to zero, so afterwards even Python's own ``float("5e-324")`` gives ``0.0``. Nothing in
dtapp depends on numbers below 2.2e-308, and tests must not generate them.
"""

from __future__ import annotations

import contextlib
import io
import os
import threading
from pathlib import Path
from types import ModuleType
from typing import Any

_lock = threading.Lock()
_ti: ModuleType | None = None


def _cache_dir() -> Path:
    explicit = os.environ.get("DTAPP_KERNEL_CACHE")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "dtapp" / "taichi"


def taichi() -> Any:
    """Return the initialised ``taichi`` module, initialising it on first use (thread-safe)."""
    global _ti
    if _ti is not None:
        return _ti
    with _lock:
        if _ti is None:
            os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
            # Imported outside the redirect: Taichi takes a redirected stdout at import time
            # for a graphical shell and logs that it wraps it.
            import taichi as ti

            with contextlib.redirect_stdout(io.StringIO()):
                cache = _cache_dir()
                cache.mkdir(parents=True, exist_ok=True)
                ti.init(
                    arch=ti.cpu,
                    default_fp=ti.f64,
                    default_ip=ti.i32,
                    fast_math=False,
                    offline_cache=True,
                    offline_cache_file_path=str(cache),
                    log_level=ti.WARN,
                )
            _ti = ti
    return _ti


def is_initialised() -> bool:
    """Whether Taichi has been initialised in this process (tests check imports stay lazy)."""
    return _ti is not None
