"""Progress of a benchmark sweep on stderr (rich): runs done, solved, time left."""

from __future__ import annotations

from typing import Any

from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from dtapp.cli.progress import StderrBars


class BenchProgress(StderrBars):
    """Draws the sweep's bar; ``start`` and ``finished`` are the harness's callbacks."""

    def __init__(self, *, quiet: bool = False) -> None:
        super().__init__(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("solved {task.fields[solved]}"),
            TimeElapsedColumn(),
            TextColumn("left"),
            TimeRemainingColumn(),
            quiet=quiet,
        )
        self._task = self._bar.add_task("runs", total=None, solved=0)
        self._solved = 0

    def start(self, todo: int, done: int) -> None:
        self._bar.update(self._task, total=todo, description=f"runs ({done} already done)")

    def finished(self, row: dict[str, Any]) -> None:
        self._solved += row["solved"] == "true"
        self._bar.update(self._task, advance=1, solved=self._solved)
