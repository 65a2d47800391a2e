"""Progress of a planning run on stderr (rich): initial planning k/N, then the LNS repair."""

from __future__ import annotations

from types import TracebackType

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn


class RichProgress:
    """A :class:`dtapp.solver.Progress` drawn with rich on stderr (nothing when ``quiet``)."""

    def __init__(self, total: int, *, quiet: bool = False) -> None:
        self.quiet = quiet
        self._bar = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=Console(stderr=True),
            transient=False,
            disable=quiet,
        )
        self._initial = self._bar.add_task("initial plan", total=total)
        self._repair = self._bar.add_task("repair", total=None, visible=False)

    def __enter__(self) -> RichProgress:
        self._bar.__enter__()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        self._bar.__exit__(kind, error, trace)

    def initial(self, planned: int, total: int) -> None:
        self._bar.update(self._initial, completed=planned, total=total)

    def iteration(self, iteration: int, conflicts: int, elapsed: float) -> None:
        self._bar.update(
            self._repair,
            visible=True,
            completed=iteration,
            description=f"repair: {conflicts} conflicting pairs",
        )
