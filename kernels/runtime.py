"""The one place that imports and initialises Taichi.

Importing dtapp must stay cheap and must not print anything, so Taichi is imported only
when the first kernel is needed, with its banner silenced (``ENABLE_TAICHI_HEADER_PRINT=0``
before the import, stdout redirected around ``ti.init``, which prints unconditionally).
Times and positions are 64-bit floats without fast-math: the format's tolerances are 1e-6 s,
far below what f32 arithmetic keeps over a few hundred summed move times.

Side effect worth knowing: ``ti.init`` switches the calling thread's CPU to flush subnormal
floats to zero, so afterwards even Python's own ``float("5e-324")`` gives ``0.0``. Nothing in
dtapp depends on numbers below 2.2e-308, and tests must not generate them.

Start-up patches (Taichi 1.7 only; any other version runs unpatched). Taichi turns every
kernel's Python source into its IR again in every process, even when the offline cache holds
the compiled code: the cache key is a hash of that IR, so the transform cannot be skipped,
and the cached LLVM IR is still optimised and JIT-compiled on each first launch. Two parts
of the transform redo work whose result never changes within a process; both are replaced
by exact, memoised versions when Taichi is first imported (:func:`_patch_taichi`):

- the source-position text of every AST node (``ASTTransformerContext.get_pos_info``: file,
  line, the source lines with a caret line under the node, each wrapped to 80 columns by
  ``textwrap``). It is built for every node, about 30,000 per MCS run, handed to the C++ IR
  as debug info and shown only in compile error messages; building it took half of the
  transform. It is now built once per distinct node position (a ``ti.func`` is transformed
  again at every call site) and lines of at most 80 ASCII columns skip ``textwrap``, which
  leaves them as they are. The text itself is unchanged, so error messages and cache keys
  are too (``tests/test_kernel_runtime.py`` compares it with Taichi's own for every node).
  It cannot be made lazy: Taichi converts it to a C++ string as each expression is built.
- the source lookup of every ``ti.func`` call (``inspect.getsourcefile`` and
  ``getsourcelines``, which scan ``sys.modules``), now once per code object;
- the check whether a kernel or ``ti.func`` is being defined in a class body
  (``kernel_impl._inside_class``, through ``inspect.getframeinfo``, which also scans
  ``sys.modules``): it reads the caller's line from ``linecache``, as ``getframeinfo`` does.
"""

from __future__ import annotations

import contextlib
import io
import linecache
import os
import sys
import textwrap
import threading
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Annotated, Any, get_args, get_origin

_lock = threading.Lock()
_ti: ModuleType | None = None
_made: list[tuple[str, Any]] = []
"""Every kernel :func:`compile_kernel` made: its name and Taichi's wrapper."""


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

            _patch_taichi(ti)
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


PATCHED_TAICHI = (1, 7)
"""The Taichi minor version whose internals :func:`_patch_taichi` knows."""


def _patch_taichi(ti: Any) -> bool:
    """Install the memoised start-up paths of the module docstring; whether it did (only
    on Taichi 1.7, once)."""
    if tuple(ti.__version__[:2]) != PATCHED_TAICHI:
        return False
    from taichi.lang import kernel_impl
    from taichi.lang.ast import ast_transformer_utils

    context = ast_transformer_utils.ASTTransformerContext
    if getattr(context.get_pos_info, "memoised", False):
        return False
    ast_transformer_utils.TextWrapper = _ShortLineWrapper
    context.get_pos_info = _memoised_pos_info(context.get_pos_info)
    kernel_impl.getsourcefile = _memoised_by_code(kernel_impl.getsourcefile)
    kernel_impl.getsourcelines = _memoised_by_code(kernel_impl.getsourcelines)
    kernel_impl._inside_class = _inside_class_of(kernel_impl._KERNEL_CLASS_STACKFRAME_STMT_RES)
    return True


def _inside_class_of(patterns: list[Any]) -> Callable[[int], bool]:
    """Taichi's ``_inside_class(level)``: whether the caller ``level`` frames up is at a line
    matching one of ``patterns`` (``class ...``, ``@data_oriented``)."""

    def _inside_class(level_of_class_stackframe: int) -> bool:
        try:
            frame = sys._getframe(level_of_class_stackframe)
            line = linecache.getline(frame.f_code.co_filename, frame.f_lineno).strip()
        except (ValueError, TypeError):
            return False
        return any(pattern.match(line) for pattern in patterns)

    return _inside_class


class _ShortLineWrapper(textwrap.TextWrapper):
    """``TextWrapper`` with a shortcut for what fits: a line of printable ASCII and spaces no
    wider than ``width`` wraps to itself less trailing spaces (or to nothing when blank)."""

    def wrap(self, text: str) -> list[str]:
        if len(text) <= self.width and text.isascii() and text.isprintable():
            kept = text.rstrip(" ")
            return [kept] if kept else []
        return super().wrap(text)


def _memoised_pos_info(build: Callable[[Any, Any], str]) -> Callable[[Any, Any], str]:
    """``get_pos_info(ctx, node)`` computed once per distinct position and source text."""
    texts: dict[tuple[Any, ...], str] = {}

    def get_pos_info(ctx: Any, node: Any) -> str:
        first, last = node.lineno, node.end_lineno
        body = getattr(node, "body", None)
        block_end = body[0].lineno if isinstance(body, list) and body else 0
        key = (
            ctx.file,
            ctx.lineno_offset,
            ctx.func.func.__name__,
            ctx.indent,
            type(node).__name__,
            first,
            last,
            node.col_offset,
            node.end_col_offset,
            block_end,
            tuple(ctx.src[first - 1 : max(last, block_end)]),
        )
        text = texts.get(key)
        if text is None:
            text = texts[key] = build(ctx, node)
        return text

    get_pos_info.memoised = True  # type: ignore[attr-defined]
    get_pos_info.__wrapped__ = build  # type: ignore[attr-defined]
    return get_pos_info


def _memoised_by_code(look_up: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """``look_up(fn)`` (a source lookup) computed once per code object of ``fn``."""
    found: dict[Any, Any] = {}

    def memoised(fn: Any) -> Any:
        code = getattr(fn, "__code__", None)
        if code is None:
            return look_up(fn)
        if code not in found:
            found[code] = look_up(fn)
        result = found[code]
        return (list(result[0]), result[1]) if isinstance(result, tuple) else result

    return memoised


def is_initialised() -> bool:
    """Whether Taichi has been initialised in this process (tests check imports stay lazy)."""
    return _ti is not None


def compile_kernel(fn: Callable[..., Any], kind: str) -> Any:
    """``ti.kernel`` (``kind="kernel"``) or ``ti.func`` (``"func"``) over ``fn``, its
    annotations rewritten into Taichi types (initialises Taichi if needed).

    The source keeps plain, mypy-checkable annotations: ``Annotated[NDArray, dtype, ndim]``
    becomes an ndarray argument, ``Annotated[int, dtype]`` / ``Annotated[float, dtype]`` a
    scalar of that Taichi dtype (e.g. ``"i64"``), ``int`` ``i32``, ``float`` ``f64``; anything
    else (``Any``, used for vectors in ``ti.func``) is dropped, which Taichi reads as a
    template argument. Call it inside a ``functools.cache`` factory, never at import time.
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
            if len(args) == 2:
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
    if kind == "func":
        return ti.func(fn)
    kernel = ti.kernel(fn)
    _made.append((f"{fn.__module__}.{fn.__name__}", kernel))
    return kernel


def compiled_kernels() -> list[str]:
    """The kernels (``module.function``) compiled or loaded from the cache in this process so
    far: Taichi compiles a kernel on its first call, so these are the kernels a run used."""
    return sorted({name for name, kernel in _made if kernel._primal.compiled_kernels})
