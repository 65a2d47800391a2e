"""The one place that imports and initialises Taichi.

Importing dtapp must stay cheap and must not print anything, so Taichi is imported only
when the first kernel is needed, with its banner silenced (``ENABLE_TAICHI_HEADER_PRINT=0``
before the import, stdout redirected around ``ti.init``, which prints unconditionally).
Times and positions are 64-bit floats without fast-math: the format's tolerances are 1e-6 s,
far below what f32 arithmetic keeps over a few hundred summed move times.

Side effect worth knowing: ``ti.init`` switches the calling thread's CPU to flush subnormal
floats to zero, so afterwards even Python's own ``float("5e-324")`` gives ``0.0``. Nothing in
dtapp depends on numbers below 2.2e-308, and tests must not generate them.

Start-up patches (Taichi 1.7, written against 1.7.4; any other version runs unpatched).
Taichi turns every kernel's Python source into its IR again in every process, even when the
offline cache holds the compiled code: the cache key is a hash of that IR, so the transform
cannot be skipped, and the cached LLVM IR is optimised and JIT-compiled again on each first
launch (neither can be changed from Python). Three parts of the transform redo work whose
result never changes within a process; :func:`_patch_taichi` replaces them with exact,
memoised versions when Taichi is first imported:

- the source-position text of every AST node (``ASTTransformerContext.get_pos_info``: file,
  line, the source lines with a caret line under the node, each wrapped to 80 columns by
  ``textwrap``). It is built for every node, about 30,000 per MCS run, handed to the C++ IR
  as debug info and shown only in compile error messages; building it took half of the
  transform. It is now built once per distinct node position (a ``ti.func`` is transformed
  again at every call site); lines of at most 80 ASCII columns skip ``textwrap``, which
  leaves them as they are, and longer ones are wrapped once. The text itself is unchanged,
  so error messages and cache keys are too (``tests/test_kernel_runtime.py`` compares it
  with Taichi's own for every node of the kernels). It cannot be made lazy: Taichi converts
  it to a C++ string as each expression is built.
- the source text of every kernel and ``ti.func`` call (``kernel_impl._get_tree_and_ctx``:
  looked up through ``inspect``, which scans ``sys.modules``, then each line normalised by
  ``textwrap`` and the whole dedented), now prepared once per code object and only parsed
  per call;
- the check whether a kernel or ``ti.func`` is being defined in a class body
  (``kernel_impl._inside_class``, through ``inspect.getframeinfo``, which also scans
  ``sys.modules``): it reads the caller's line from ``linecache``, as ``getframeinfo`` does.
  Taichi runs it for each of its own ``ti.func`` definitions too, so it is replaced while
  ``import taichi`` runs, right after ``kernel_impl`` (:class:`_ClassCheckOnImport`).

Together they take a warm MCS-100 start from about 2.2 s to 1.0-1.4 s of transform and
``import taichi`` from about 0.35 s to 0.1 s (``benchmarks/results/startup.md``).
"""

from __future__ import annotations

import ast
import contextlib
import importlib.abc
import importlib.machinery
import io
import linecache
import os
import sys
import textwrap
import threading
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Annotated, Any, ClassVar, get_args, get_origin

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
            finder = _ClassCheckOnImport()
            sys.meta_path.insert(0, finder)
            try:
                # Imported outside the redirect: Taichi takes a redirected stdout at import
                # time for a graphical shell and logs that it wraps it.
                import taichi as ti
            finally:
                with contextlib.suppress(ValueError):
                    sys.meta_path.remove(finder)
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
    kernel_impl._get_tree_and_ctx = _tree_and_context_of(kernel_impl, context)
    if not hasattr(kernel_impl._inside_class, "__wrapped__"):
        kernel_impl._inside_class = _inside_class_of(kernel_impl)
    return True


class _ClassCheckOnImport(importlib.abc.MetaPathFinder):
    """Replaces ``kernel_impl._inside_class`` as soon as that module has run, so that the
    ``ti.func`` definitions of Taichi's own modules, later in ``import taichi``, use it too.

    Finds no module itself: it hands on the path finder's spec of ``kernel_impl`` with the
    loader's ``exec_module`` wrapped, once, and only on Taichi 1.7."""

    def find_spec(self, fullname: str, path: Any, target: Any = None) -> Any:
        if fullname != "taichi.lang.kernel_impl":
            return None
        sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        loader = spec.loader if spec is not None else None
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        run = loader.exec_module

        def exec_module(module: ModuleType) -> None:
            run(module)
            core = module._ti_core
            if (core.get_version_major(), core.get_version_minor()) == PATCHED_TAICHI:
                module._inside_class = _inside_class_of(module)  # type: ignore[attr-defined]

        loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


def _inside_class_of(kernel_impl: ModuleType) -> Callable[[int], bool]:
    """Taichi's ``_inside_class(level)``: whether the caller ``level`` frames up is at a line
    matching one of its patterns (``class ...``, ``@data_oriented``)."""
    patterns = kernel_impl._KERNEL_CLASS_STACKFRAME_STMT_RES

    def _inside_class(level_of_class_stackframe: int) -> bool:
        try:
            frame = sys._getframe(level_of_class_stackframe)
            line = linecache.getline(frame.f_code.co_filename, frame.f_lineno).strip()
        except (ValueError, TypeError):
            return False
        return any(pattern.match(line) for pattern in patterns)

    _inside_class.__wrapped__ = kernel_impl._inside_class  # type: ignore[attr-defined]
    return _inside_class


class _ShortLineWrapper(textwrap.TextWrapper):
    """``TextWrapper`` with a shortcut for what fits: a line of printable ASCII and spaces no
    wider than ``width`` wraps to itself less trailing spaces (or to nothing when blank).
    Longer lines are wrapped once per text and options (Taichi wraps each source line again
    for every node on it)."""

    wrapped: ClassVar[dict[tuple[Any, str], list[str]]] = {}

    def wrap(self, text: str) -> list[str]:
        if len(text) <= self.width and text.isascii() and text.isprintable():
            kept = text.rstrip(" ")
            return [kept] if kept else []
        key = (tuple(vars(self).items()), text)
        lines = self.wrapped.get(key)
        if lines is None:
            lines = self.wrapped[key] = super().wrap(text)
        return list(lines)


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


def _tree_and_context_of(kernel_impl: Any, context: type) -> Callable[..., tuple[Any, Any]]:
    """Taichi's ``_get_tree_and_ctx``, with each function's source prepared once."""
    sources: dict[Any, tuple[str, list[str], int, str]] = {}

    def _get_tree_and_ctx(
        self: Any,
        excluded_parameters: Any = (),
        is_kernel: bool = True,
        arg_features: Any = None,
        args: Any = None,
        ast_builder: Any = None,
        is_real_function: bool = False,
    ) -> tuple[Any, Any]:
        code = self.func.__code__
        if code not in sources:
            file = kernel_impl.getsourcefile(self.func)
            raw, start_lineno = kernel_impl.getsourcelines(self.func)
            src = [textwrap.fill(line, tabsize=4, width=9999) for line in raw]
            sources[code] = (file, src, start_lineno, textwrap.dedent("\n".join(src)))
        file, src, start_lineno, text = sources[code]
        tree = ast.parse(text)
        tree.body[0].decorator_list = []  # type: ignore[attr-defined]
        global_vars = kernel_impl._get_global_vars(self.func)
        if is_kernel or is_real_function:
            for i in self.template_slot_locations:
                global_vars[self.arguments[i].name] = args[i]
        return tree, context(
            excluded_parameters=excluded_parameters,
            is_kernel=is_kernel,
            func=self,
            arg_features=arg_features,
            global_vars=global_vars,
            argument_data=args,
            src=src,
            start_lineno=start_lineno,
            file=file,
            ast_builder=ast_builder,
            is_real_function=is_real_function,
        )

    _get_tree_and_ctx.__wrapped__ = kernel_impl._get_tree_and_ctx  # type: ignore[attr-defined]
    return _get_tree_and_ctx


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
    if kind == "func":
        return ti.func(fn)
    kernel = ti.kernel(fn)
    _made.append((f"{fn.__module__}.{fn.__name__}", kernel))
    return kernel


def compiled_kernels() -> list[str]:
    """The kernels (``module.function``) compiled or loaded from the cache in this process so
    far: Taichi compiles a kernel on its first call, so these are the kernels a run used."""
    return sorted({name for name, kernel in _made if kernel._primal.compiled_kernels})
