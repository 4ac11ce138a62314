"""The ``ipp-opt`` command: a thin dispatcher over :mod:`ipp_opt.commands`.

Each subcommand lives in its own module under ``ipp_opt/commands/`` and exposes
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``.

Failures are one line on stderr, ``ipp-opt COMMAND: error: ...`` naming the option or
file and the value, and exit status 2 (docs/cli.md):

* errors a user can fix (bad options, malformed files, limits) are raised as
  :class:`UsageError`, ``ValueError`` or ``OSError`` and printed as they are;
* anything else is a bug: one line with the exception's type and message, and a hint to
  rerun with ``--debug``, which prints the traceback as well;
* SIGINT (Ctrl-C) exits 130, SIGTERM 143 and SIGHUP (the terminal closed) 129, with one
  line, no traceback, after the same cleanup (no temporary file or folder is left); a
  SIGHUP that was ignored when the command started (``nohup``) stays ignored.

Option values that look like numbers are values, also when they start with ``-``:
``--origin -33.87,151.21,40``, ``--heading -90``, ``--budget -1e3`` (refused by the
command, with its own message), in every subcommand (:data:`NUMBER_LIKE`). argparse
alone takes only ``-5`` and ``-0.5`` for numbers and ``-1e3`` or ``-33.8,151.2`` for an
unknown option. A real option is never taken for a value: a token is a number only when
no option of the parser matches it.

Global options (before or after the command name): ``-v``/``--verbose`` shows the
library's log records on stderr (once: INFO, one line per replan; twice: DEBUG),
``--quiet`` shows errors only and no progress bar, ``--version`` prints the version,
``--plugin FILE_OR_MODULE`` (repeatable) imports user code that registers parts and
formulations before the command runs (the installed ``ipp_opt.plugins`` entry points are
loaded first; see docs/formulations.md).
The handler is installed on the root logger for the call of :func:`main` only and
removed afterwards; other libraries' records stay at WARNING (ERROR with ``--quiet``).
"""

from __future__ import annotations

import argparse
import logging
import os
import re
import signal
import sys
import traceback
import warnings

from ipp_opt._signals import Received, Terminated, exception_of
from ipp_opt._version import version
from ipp_opt.commands import SUBCOMMANDS

EXIT_USAGE = 2  # every failure, as argparse does for its own errors
EXIT_SIGINT = 128 + signal.SIGINT  # 130, the shell's convention for a signal's death
EXIT_SIGTERM = 128 + signal.SIGTERM  # 143
EXIT_SIGHUP = 128 + signal.SIGHUP  # 129: the terminal was closed
ENDING_SIGNALS = (signal.SIGTERM, signal.SIGHUP)  # end the run like Ctrl-C, with cleanup
EXIT_SIGPIPE = 128 + signal.SIGPIPE  # 141: stdout closed early (e.g. piped into head)
MAX_MESSAGE_CHARS = 400  # an error line longer than this is cut (e.g. a huge bad value)
LIBRARY_LOGGER = "ipp_opt"  # every module of the library logs below this name
VERBOSITY_LEVELS = (logging.WARNING, logging.INFO, logging.DEBUG)  # no -v, -v, -vv


_NUMBER = r"(?:(?:\d+(?:\.\d*)?|\.\d+)(?:e[-+]?\d+)?|inf(?:inity)?|nan)"
NUMBER_LIKE = re.compile(rf"-{_NUMBER}(?:,\s*(?:[-+]?{_NUMBER})?)*", re.IGNORECASE)
"""A command-line token that is a value, not an option, although it starts with ``-``:
a number (``-5``, ``-.5``, ``-1e-3``, ``-inf``) or a comma list of numbers whose first
is negative (``-33.87,151.21,40``). Matched whole."""


class UsageError(Exception):
    """A problem with the command line or an input file, reported in one line."""


class _FullMatch:
    """``match`` that matches the whole string (argparse calls ``match``)."""

    def __init__(self, pattern: re.Pattern):
        self.pattern = pattern

    def match(self, text: str):
        return self.pattern.fullmatch(text)


class _Parser(argparse.ArgumentParser):
    """argparse, but its errors are one line (no usage block) and exit 2, and a token
    that is :data:`NUMBER_LIKE` is a value wherever argparse asks whether a token
    starting with ``-`` is a negative number (argparse asks only after no option of the
    parser matched the token)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _FullMatch(NUMBER_LIKE)

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def one_line(text) -> str:
    """``text`` on one line, at most :data:`MAX_MESSAGE_CHARS` characters."""
    s = " ".join(str(text).split())
    return s if len(s) <= MAX_MESSAGE_CHARS else s[: MAX_MESSAGE_CHARS - 3] + "..."


def _add_global_options(parser, suffix: str = "") -> None:
    """``--debug``, ``-v``/``--verbose``, ``--quiet`` and ``--plugin``. After the command
    name (``suffix``
    ``"_after"``) they are stored as ``NAME_after``, only when given, and :func:`main`
    merges them with the ones given before it."""
    unset = argparse.SUPPRESS if suffix else None
    for flags, action, default, text in (
        (("--debug",), "store_true", False, "on an unexpected error, print the traceback too"),
        (
            ("-v", "--verbose"),
            "count",
            0,
            "log progress on stderr: -v one line per replan, -vv debug records",
        ),
        (("--quiet",), "store_true", False, "errors only on stderr: no progress bar, no warnings"),
        (
            ("--plugin",),
            "append",
            None,
            "import FILE.py or MODULE first (repeatable): its parts and formulations become "
            "known to every command, sweep workers included",
        ),
    ):
        parser.add_argument(
            *flags,
            action=action,
            dest=flags[-1].lstrip("-") + suffix,
            default=unset or default,
            help=text,
            **({"metavar": "FILE_OR_MODULE"} if action == "append" else {}),
        )


def build_parser() -> argparse.ArgumentParser:
    after = argparse.ArgumentParser(add_help=False)
    _add_global_options(after, "_after")
    parser = _Parser(
        prog="ipp-opt",
        description="Online informative path planning for active classification on UAVs. "
        "Errors are one line on stderr and exit 2; Ctrl-C exits 130, SIGTERM 143, SIGHUP "
        "129 (see docs/cli.md).",
    )
    _add_global_options(parser)
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    real_add = sub.add_parser

    def add_parser(name, **kwargs):  # every subcommand also takes --debug
        kwargs["parents"] = [*kwargs.get("parents", ()), after]
        return real_add(name, **kwargs)

    sub.add_parser = add_parser
    for module in SUBCOMMANDS:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    prog = f"ipp-opt {args.command}"
    for name in ("debug", "verbose", "quiet", "plugin"):  # merge the ones after the command
        after = vars(args).pop(name + "_after", None)
        if after:
            merged = (getattr(args, name) or []) + after if name == "plugin" else True
            setattr(args, name, getattr(args, name) + after if name == "verbose" else merged)
    if args.quiet and args.verbose:
        parser.exit(EXIT_USAGE, f"{prog}: error: --quiet and --verbose exclude each other\n")
    if args.quiet and "progress" in vars(args):  # commands with a progress bar
        args.progress = False
    debug = args.debug
    main_pid = os.getpid()
    received = Received()  # the ending signals this call received; long commands check it
    args.received = received

    def on_signal(signum, frame):
        if os.getpid() != main_pid:  # a forked worker: die as it would have
            if signum == signal.SIGINT:
                signal.default_int_handler(signum, frame)  # KeyboardInterrupt, as before
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        received.record(signum)
        raise exception_of(signum)

    previous = {}
    for signum in (signal.SIGINT, *ENDING_SIGNALS):
        try:
            current = signal.getsignal(signum)
            if signum == signal.SIGINT and current is not signal.default_int_handler:
                continue  # SIGINT ignored (a background job) or the embedding program's own
            if signum == signal.SIGHUP and current == signal.SIG_IGN:
                continue  # started under nohup: keep running when the terminal closes
            previous[signum] = signal.signal(signum, on_signal)
        except ValueError:  # not the main thread (main() called from a thread): leave it
            break
    restore_logging = _configure_logging(prog, args.verbose, args.quiet)
    try:
        with warnings.catch_warnings():
            if not debug:  # numerical RuntimeWarnings are noise here: results are checked
                warnings.simplefilter("ignore", RuntimeWarning)
            load_plugins(args.plugin)
            return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return _fail(prog, "interrupted (SIGINT)", EXIT_SIGINT, debug)
    except Terminated as exc:
        return _terminated(prog, exc, debug)
    except BrokenPipeError:
        # stdout went away: nothing more can be shown; keep Python from complaining at exit
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_SIGPIPE
    except (UsageError, ValueError, OSError) as exc:
        return _fail(prog, f"error: {exc}", EXIT_USAGE, debug)
    except MemoryError:
        return _fail(prog, "error: out of memory (an input too large for this machine?)", 2, debug)
    except Exception as exc:  # a bug: one line, the traceback with --debug
        signalled = _signal_inside(exc)
        if signalled is None and received:
            # the signal's exception was lost on the way up: raised inside an extension
            # module's import, say, which a library then retried and failed differently
            signalled = received.exception()
        if signalled is not None:  # e.g. Ctrl-C inside a class body, wrapped by Python
            return (
                _fail(prog, "interrupted (SIGINT)", EXIT_SIGINT, debug)
                if isinstance(signalled, KeyboardInterrupt)
                else _terminated(prog, signalled, debug)
            )
        hint = "" if debug else " (rerun with --debug for the traceback)"
        message = f"internal error: {type(exc).__name__}: {exc}"
        return _fail(prog, one_line(message)[: MAX_MESSAGE_CHARS - len(hint)] + hint, 2, debug)
    finally:
        restore_logging()
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def load_plugins(specs) -> None:
    """Load the installed ``ipp_opt.plugins`` entry points, then each ``--plugin`` (a
    ``.py`` file or a module name), before the command runs; a failure is a
    ``ValueError`` naming the plugin."""
    from importlib import metadata

    if not specs and not metadata.entry_points(group="ipp_opt.plugins"):
        return  # nothing to load: the registry is not even imported
    import formulations

    formulations.load_entry_points()
    formulations.load_plugins(specs)


def _terminated(prog: str, exc: Terminated, debug: bool) -> int:
    """The line and exit status (128 + the signal) of a run ended by SIGTERM or SIGHUP."""
    name = signal.Signals(exc.signum).name
    return _fail(prog, f"terminated ({name})", 128 + exc.signum, debug)


def _signal_inside(exc: BaseException) -> BaseException | None:
    """The KeyboardInterrupt or Terminated an exception wraps (Python turns one raised
    while a class is being built, e.g. during an import, into a RuntimeError), or None."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, (KeyboardInterrupt, Terminated)):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


class _Formatter(logging.Formatter):
    """``ipp-opt COMMAND: info: message``, like the command's error lines."""

    def __init__(self, prog: str):
        super().__init__()
        self.prog = prog

    def format(self, record: logging.LogRecord) -> str:
        return f"{self.prog}: {record.levelname.lower()}: {record.getMessage()}"


def _configure_logging(prog: str, verbose: int, quiet: bool):
    """Send log records to stderr for one call of :func:`main`: the library's from
    WARNING, INFO (``-v``) or DEBUG (``-vv``), or ERROR with ``--quiet``; other
    libraries' from WARNING (ERROR with ``--quiet``). Returns the function that undoes it."""
    root, library = logging.getLogger(), logging.getLogger(LIBRARY_LOGGER)
    saved = root.level, library.level
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_Formatter(prog))
    if quiet:
        root.setLevel(logging.ERROR)
        library.setLevel(logging.ERROR)
    else:
        root.setLevel(logging.WARNING)
        library.setLevel(VERBOSITY_LEVELS[min(verbose, len(VERBOSITY_LEVELS) - 1)])
    root.addHandler(handler)

    def restore():
        root.removeHandler(handler)
        root.setLevel(saved[0])
        library.setLevel(saved[1])

    return restore


def _fail(prog: str, message: str, code: int, debug: bool) -> int:
    """Print ``message`` as one line on stderr (and the traceback with ``debug``) and
    return ``code``; a stderr that is gone (a closed terminal after SIGHUP) is skipped."""
    try:
        if debug:
            traceback.print_exc()
        print(f"{prog}: {one_line(message)}", file=sys.stderr)
        sys.stderr.flush()
    except (OSError, ValueError):  # EIO from a hung-up terminal, or stderr closed
        pass
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
