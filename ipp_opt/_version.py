"""The package's version: the installed distribution's, or ``__version__`` from a source
tree. A module of its own so that the command line and the files it writes can ask for it
without importing the library (or each other)."""

from __future__ import annotations

__version__ = "0.1.0"


def version() -> str:
    """The installed distribution's version, or :data:`__version__` when it is not
    installed (run from a source tree)."""
    from importlib import metadata

    try:
        return metadata.version("ipp-opt")
    except metadata.PackageNotFoundError:
        return __version__
