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
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Annotated, Any, get_args, get_origin

import numpy as np
from numpy.typing import NDArray

# The annotations kernel sources use (plain for mypy; compile_kernel turns them into Taichi
# types): ndarrays of a dtype and ndim, a 64-bit integer scalar, a compile-time argument.
F64_1 = Annotated[NDArray[np.float64], "f64", 1]
F64_2 = Annotated[NDArray[np.float64], "f64", 2]
I32_1 = Annotated[NDArray[np.int32], "i32", 1]
I32_2 = Annotated[NDArray[np.int32], "i32", 2]
I64_1 = Annotated[NDArray[np.int64], "i64", 1]
U8_1 = Annotated[NDArray[np.uint8], "u8", 1]
I64 = Annotated[int, "i64"]
Template = Annotated[Any, "template"]
"""``ti.template()``: resolved when the kernel or function is compiled, and passed by
reference into a ``ti.func`` (a bundle of arrays, a function to call, a flag that selects a
``ti.static`` branch, or a variable the function updates for its caller)."""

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


def compile_kernel(fn: Callable[..., Any], kind: str) -> Any:
    """``ti.kernel`` (``kind="kernel"``) or ``ti.func`` (``"func"``) over ``fn``, its
    annotations rewritten into Taichi types (initialises Taichi if needed).

    The source keeps plain, mypy-checkable annotations: ``Annotated[NDArray, dtype, ndim]``
    becomes an ndarray argument, ``Annotated[int, dtype]`` / ``Annotated[float, dtype]`` a
    scalar of that Taichi dtype (e.g. ``"i64"``), :data:`Template` ``ti.template()``, ``int``
    ``i32``, ``float`` ``f64``; anything else (``Any``, used for vectors in ``ti.func``) is
    dropped, so that Taichi passes the value in by copy. Call it inside a
    ``functools.cache`` factory, never at import time.
    """
    if kind not in ("kernel", "func"):
        raise ValueError(f"kind must be 'kernel' or 'func', got {kind!r}")
    ti = taichi()
    taichi_annotations: dict[str, Any] = {}
    for name, ann in fn.__annotations__.items():
        if isinstance(ann, str):
            raise TypeError(
                f"{fn.__qualname__}: annotation of {name!r} is a string; kernel modules must not"
                " use 'from __future__ import annotations'"
            )
        if get_origin(ann) is Annotated:
            args = get_args(ann)
            if len(args) == 2 and args[1] == "template":
                taichi_annotations[name] = ti.template()
            elif len(args) == 2:
                taichi_annotations[name] = getattr(ti, args[1])
            else:
                _, dtype, ndim = args
                taichi_annotations[name] = ti.types.ndarray(dtype=getattr(ti, dtype), ndim=ndim)
        elif ann is int:
            taichi_annotations[name] = ti.i32
        elif ann is float:
            taichi_annotations[name] = ti.f64
        elif name == "return" and ann is None:
            # ``-> None`` in the source: an empty tuple of return types to Taichi.
            taichi_annotations[name] = ()
    fn.__annotations__ = taichi_annotations
    return ti.kernel(fn) if kind == "kernel" else ti.func(fn)
