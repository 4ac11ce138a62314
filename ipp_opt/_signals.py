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

__all__ = ["Received", "Terminated", "exception_of"]


class Terminated(BaseException):  # noqa: N818 - like KeyboardInterrupt, not an error
    """Raised in the main process by the SIGTERM and SIGHUP handler that
    :func:`ipp_opt.cli.main` installs; ``signum`` is the signal."""

    def __init__(self, signum: int = signal.SIGTERM):
        super().__init__(signum)
        self.signum = signum


def exception_of(signum: int) -> BaseException:
    """The exception that ends a run on ``signum``: ``KeyboardInterrupt`` for SIGINT,
    :class:`Terminated` for the others."""
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


class Received:
    """The ending signals one run has received, in order (empty: none)."""

    def __init__(self) -> None:
        self.signals: list[int] = []

    def __bool__(self) -> bool:
        return bool(self.signals)

    def record(self, signum: int) -> None:
        self.signals.append(signum)

    def exception(self) -> BaseException | None:
        """:func:`exception_of` the first signal received, or ``None``."""
        return exception_of(self.signals[0]) if self.signals else None

    def check(self) -> None:
        """Raise :meth:`exception` for the first signal received, if any."""
        if self.signals:
            raise self.exception()
