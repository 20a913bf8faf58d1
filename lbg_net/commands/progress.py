"""Progress bars for the command line (tqdm, on stderr), handed to library code as plain
callbacks so training, studies and the demo know nothing of terminals.

    with bar(total=10, desc="trials", quiet=args.quiet) as progress:
        run_study(..., progress=progress.step)
"""

from __future__ import annotations

from contextlib import contextmanager


class Progress:
    """What a command passes down: ``step(n=1, note="")`` advances, ``to(done)`` sets the
    position, ``total(n)`` sets the length once known; all are no-ops when quiet."""

    def __init__(self, bar=None):
        self._bar = bar

    def step(self, n: int = 1, note: str = "") -> None:
        if self._bar is not None:
            if note:
                self._bar.set_postfix_str(note, refresh=False)
            self._bar.update(n)

    def to(self, done: int) -> None:
        if self._bar is not None:
            self._bar.update(done - self._bar.n)

    def report(self, done: int, total: int, note: str = "") -> None:
        """The ``progress(done, total, note)`` callback library code takes."""
        if self._bar is not None:
            if self._bar.total != total:
                self._bar.total = total
            if note:
                self._bar.set_postfix_str(note, refresh=False)
            self._bar.update(done - self._bar.n)

    def total(self, n: int) -> None:
        if self._bar is not None:
            self._bar.total = n
            self._bar.refresh()

    def write(self, text: str) -> None:
        """A line printed above the bar (nothing when quiet)."""
        if self._bar is not None:
            self._bar.write(text)


@contextmanager
def bar(*, total: int | None = None, desc: str = "", unit: str = "it", quiet: bool = False):
    """A tqdm bar on stderr (nothing when ``quiet``), closed on exit."""
    if quiet:
        yield Progress()
        return
    from tqdm import tqdm

    with tqdm(total=total, desc=desc, unit=unit, dynamic_ncols=True, leave=True) as t:
        yield Progress(t)
