"""The ending signals of one command-line run (SIGINT, SIGTERM, SIGHUP): the exception
their handler raises, and the record a long computation checks between its steps.

A handler that raises can lose its exception: raised inside an extension module's import,
say, which a library then retries or falls back from. :class:`Received` keeps the signals
a run received, and :meth:`Received.check` (the mission loop calls it after every flown
piece) raises the signal's exception again (``KeyboardInterrupt`` for SIGINT,
:class:`Terminated` for the others), so a run that was told to end does end.
"""

from __future__ import annotations

import signal

__all__ = ["Received", "Terminated"]


class Terminated(BaseException):  # noqa: N818 - like KeyboardInterrupt, not an error
    """Raised in the main process by the SIGTERM and SIGHUP handler that
    :func:`ipp_opt.cli.main` installs; ``signum`` is the signal."""

    def __init__(self, signum: int = signal.SIGTERM):
        super().__init__(signum)
        self.signum = signum


class Received:
    """The ending signals one run has received, in order (empty: none)."""

    def __init__(self) -> None:
        self.signals: list[int] = []

    def __bool__(self) -> bool:
        return bool(self.signals)

    def record(self, signum: int) -> None:
        self.signals.append(signum)

    def exception(self) -> BaseException | None:
        """The exception of the first signal received (``KeyboardInterrupt`` for SIGINT,
        :class:`Terminated` for the others), or ``None``."""
        if not self.signals:
            return None
        first = self.signals[0]
        return KeyboardInterrupt() if first == signal.SIGINT else Terminated(first)

    def check(self) -> None:
        """Raise :meth:`exception` for the first signal received, if any."""
        if self.signals:
            raise self.exception()
