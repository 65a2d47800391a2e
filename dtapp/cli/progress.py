"""Progress of a planning run on stderr (rich): initial planning k/N, then the LNS repair."""

from __future__ import annotations

from types import TracebackType
from typing import Self

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TextColumn,
    TimeElapsedColumn,
)


class StderrBars:
    """A rich progress display on stderr (nothing when ``quiet``), used as a context."""

    def __init__(
        self, *columns: ProgressColumn, quiet: bool = False, transient: bool = False
    ) -> None:
        self.quiet = quiet
        self._bar = Progress(
            *columns, console=Console(stderr=True), disable=quiet, transient=transient
        )

    @property
    def bar(self) -> Progress:
        """The rich display, to add and update its tasks."""
        return self._bar

    def __enter__(self) -> Self:
        self._bar.__enter__()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        self._bar.__exit__(kind, error, trace)


class RichProgress(StderrBars):
    """A :class:`dtapp.solve.run.Progress` drawn with rich on stderr (nothing when ``quiet``)."""

    def __init__(self, total: int, *, quiet: bool = False) -> None:
        super().__init__(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            quiet=quiet,
        )
        self._initial = self._bar.add_task("initial plan", total=total)
        self._repair = self._bar.add_task("repair", total=None, visible=False)

    def initial(self, planned: int, total: int) -> None:
        self._bar.update(self._initial, completed=planned, total=total)

    def iteration(self, iteration: int, conflicts: int, elapsed: float) -> None:
        self._bar.update(
            self._repair,
            visible=True,
            completed=iteration,
            description=f"repair: {conflicts} conflicting pairs",
        )

    def improvement(self, iteration: int, flowtime: float, elapsed: float) -> None:
        self._bar.update(
            self._repair,
            visible=True,
            completed=iteration,
            description=f"improving: flowtime {flowtime:.1f} s",
        )
