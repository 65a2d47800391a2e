"""Progress of a benchmark sweep on stderr (rich): runs done, solved, time left."""

from __future__ import annotations

from types import TracebackType
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


class BenchProgress:
    """Draws the sweep's bar; ``start`` and ``finished`` are the harness's callbacks."""

    def __init__(self, *, quiet: bool = False) -> None:
        self._bar = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("solved {task.fields[solved]}"),
            TimeElapsedColumn(),
            TextColumn("left"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            disable=quiet,
        )
        self._task = self._bar.add_task("runs", total=None, solved=0)
        self._solved = 0

    def __enter__(self) -> BenchProgress:
        self._bar.__enter__()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        self._bar.__exit__(kind, error, trace)

    def start(self, todo: int, done: int) -> None:
        self._bar.update(self._task, total=todo, description=f"runs ({done} already done)")

    def finished(self, row: dict[str, Any]) -> None:
        self._solved += row["solved"] == "true"
        self._bar.update(self._task, advance=1, solved=self._solved)
