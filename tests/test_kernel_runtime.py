"""The kernel runtime: Taichi's start-up patches keep its messages, kernels compile on first use.

The patched source-position text is compared with Taichi's own for every AST node of every
kernel module; a kernel with a deliberate error must still name its file, line and source.
"""

# Kernel sources below are compiled by Taichi: no ``from __future__ import annotations``.

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path
from types import SimpleNamespace
from typing import Annotated, Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.typing import NDArray

from dtapp.kernels import runtime

KERNELS = Path(runtime.__file__).parent
F64_1 = Annotated[NDArray[np.float64], "f64", 1]


@pytest.fixture(scope="module")
def taichi_utils() -> Any:
    runtime.taichi()
    from taichi.lang.ast import ast_transformer_utils

    return ast_transformer_utils


def _functions(path: Path) -> list[tuple[list[str], int]]:
    """Each function of a module as Taichi reads it: its source lines and first line number."""
    lines = path.read_text().splitlines(keepends=True)
    found = []
    for node in ast.walk(ast.parse("".join(lines))):
        if isinstance(node, ast.FunctionDef):
            start = node.decorator_list[0].lineno if node.decorator_list else node.lineno
            assert node.end_lineno is not None
            found.append((lines[start - 1 : node.end_lineno], start))
    return found


def _contexts(taichi_utils: Any, sources: list[tuple[list[str], int]]) -> list[tuple[Any, Any]]:
    """(context, node) for every statement and expression of ``sources``, as Taichi's transform
    builds them (``kernel_impl._get_tree_and_ctx``)."""
    pairs = []
    for raw, start in sources:
        src = [textwrap.fill(line, tabsize=4, width=9999) for line in raw]
        tree = ast.parse(textwrap.dedent("\n".join(src)))
        name = tree.body[0].name  # type: ignore[attr-defined]
        ctx = taichi_utils.ASTTransformerContext(
            func=SimpleNamespace(func=SimpleNamespace(__name__=name)),
            src=src,
            start_lineno=start,
            file="/src/module.py",
            global_vars={},
        )
        pairs += [(ctx, n) for n in ast.walk(tree) if isinstance(n, ast.stmt | ast.expr)]
    return pairs


def test_position_text_is_taichis_own_for_every_kernel_node(
    taichi_utils: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    patched = taichi_utils.ASTTransformerContext.get_pos_info
    if not getattr(patched, "memoised", False):
        pytest.skip("Taichi version not patched")
    sources = [f for path in sorted(KERNELS.glob("*.py")) for f in _functions(path)]
    odd = [
        "def odd(x):\n",
        "    y = x + 1  # a comment that runs on and on, well past the eightieth column"
        " of the line\n",
        "    z = 'caf\u00e9' + \\\n",
        "        'au lait'\n",
        "    for i in range(3):  \n",
        "        y += i\n",
        "    return y\n",
    ]
    pairs = _contexts(taichi_utils, [*sources, (odd, 7)])
    assert len(pairs) > 10_000
    fast = [patched(ctx, node) for ctx, node in pairs]
    again = [patched(ctx, node) for ctx, node in pairs]
    monkeypatch.setattr(taichi_utils, "TextWrapper", textwrap.TextWrapper)
    slow = [patched.__wrapped__(ctx, node) for ctx, node in pairs]
    assert fast == slow
    assert again == slow


@given(st.text(st.sampled_from(" \t\u00a0\u3000x^(),.-a:"), max_size=90), st.sampled_from([8, 80]))
def test_short_line_wrapper_wraps_as_textwrap(text: str, width: int) -> None:
    expected = textwrap.TextWrapper(width=width).wrap(text)
    assert runtime._ShortLineWrapper(width=width).wrap(text) == expected
    assert runtime._ShortLineWrapper(width=width).wrap(text) == expected


def _patched(module: Any, name: str) -> Any:
    patched = getattr(module, name)
    if not hasattr(patched, "__wrapped__"):
        pytest.skip("Taichi version not patched")
    return patched


def test_class_check_reads_the_same_line(taichi_utils: Any, tmp_path: Path) -> None:
    from taichi.lang import kernel_impl

    fast = _patched(kernel_impl, "_inside_class")
    probe = tmp_path / "probe.py"
    probe.write_text(
        "class P: pair = (fast(1), slow(1))\n"
        "def f():\n"
        "    return (fast(1), slow(1))\n"
        "plain = f()\n"
        "@data_oriented\n"
        "class Q:\n"
        "    deep = (fast(1), slow(1))\n"
    )
    names: dict[str, Any] = {"fast": fast, "slow": fast.__wrapped__, "data_oriented": lambda c: c}
    exec(compile(probe.read_text(), str(probe), "exec"), names)
    assert names["P"].pair == (True, True)
    assert names["plain"] == (False, False)
    assert names["Q"].deep == (False, False)
    names = {"fast": fast, "slow": fast.__wrapped__}
    exec(compile("pair = (fast(1), slow(1))", "<string>", "exec"), names)
    assert names["pair"] == (False, False)


def _inlined(x: float) -> Any:
    return x + 1.0


def test_tree_and_context_are_taichis_own(taichi_utils: Any) -> None:
    from taichi.lang import kernel_impl

    fast = _patched(kernel_impl, "_get_tree_and_ctx")
    func = kernel_impl.Func(_inlined, _classfunc=False, _pyfunc=True)
    for _ in range(2):
        tree, ctx = fast(func, is_kernel=False)
        tree0, ctx0 = fast.__wrapped__(func, is_kernel=False)
        assert ast.dump(tree, include_attributes=True) == ast.dump(tree0, include_attributes=True)
        for attr in ("file", "src", "lineno_offset", "indent", "global_vars", "is_kernel"):
            assert getattr(ctx, attr) == getattr(ctx0, attr)


def _broken_name(out: F64_1) -> None:
    for i in range(1):
        out[i] = undefined_total + 1.0  # type: ignore[name-defined] # noqa: F821


def _shift(x: float) -> Any:
    return x << 2  # type: ignore[operator]


def _broken_type(out: F64_1) -> None:
    for i in range(1):
        out[i] = shift_f(out[i])  # type: ignore[name-defined] # noqa: F821


def _message(fn: Any) -> str:
    kernel = runtime.compile_kernel(fn, "kernel")
    with pytest.raises(Exception) as raised:
        kernel(np.zeros(1))
    return str(raised.value)


def test_compile_errors_name_the_file_line_and_source() -> None:
    message = _message(_broken_name)
    line = _broken_name.__code__.co_firstlineno + 2
    assert f'File "{__file__}", line {line}, in _broken_name' in message
    assert "out[i] = undefined_total + 1.0" in message
    assert "^^^^" in message
    assert 'Name "undefined_total" is not defined' in message


def test_compile_errors_inside_a_func_name_its_line() -> None:
    globals()["shift_f"] = runtime.compile_kernel(_shift, "func")
    message = _message(_broken_type)
    line = _shift.__code__.co_firstlineno + 1
    assert f'File "{__file__}", line {line}, in _shift' in message
    assert "return x << 2" in message


def test_kernels_compile_on_first_use(tmp_path: Path) -> None:
    code = (
        "import json, numpy as np\n"
        "from dtapp.cli import main\n"
        "from dtapp.kernels.runtime import compiled_kernels\n"
        "main(['plan', '--example', 'mcs-10', '--landmarks', 'off', '-o', {out!r}, '--quiet'])\n"
        "planned = compiled_kernels()\n"
        "from dtapp.kernels.distance_field import FieldBuilder\n"
        "FieldBuilder(np.ones((3, 3, 2), bool), False).full((0, 0, 0))\n"
        "print(json.dumps([planned, compiled_kernels()]))\n"
    )
    out = str(tmp_path / "plan.json")
    done = subprocess.run(
        [sys.executable, "-c", code.format(out=out)], capture_output=True, text=True, check=True
    )
    planned, after = json.loads(done.stdout.splitlines()[-1])
    assert "dtapp.kernels.sfipp_kernel.search_traffic" in planned
    assert not [k for k in planned if k.startswith("dtapp.kernels.distance_field.")]
    assert set(after) - set(planned) == {
        "dtapp.kernels.distance_field.astar",
        "dtapp.kernels.distance_field.fill",
    }
