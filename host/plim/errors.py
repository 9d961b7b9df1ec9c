"""The failures ``plim`` reports on one line of standard error.

``plim.cli.main`` prints every PlimError as ``plim COMMAND: error: MESSAGE``
and returns its ``status``: 1 for a failure while working (a file that cannot
be written, a device, a missing library or package), 2 for a bad request
found before any work (UsageError). The command modules raise subclasses of
these; nothing else needs to know how main() reports them.
"""

from __future__ import annotations

from typing import Iterable


class PlimError(Exception):
    """A failure while working: one line on standard error, exit status 1."""

    status = 1


class UsageError(PlimError, ValueError):
    """A bad option value, found before any work: one line, exit status 2."""

    status = 2


class MissingPackageError(PlimError):
    """An optional package the command needs is not installed (exit status 1)."""

    def __init__(self, modules: Iterable[str], extras: Iterable[str]):
        self.modules = list(modules)
        self.extras = sorted(set(extras))
        names = ", ".join(self.modules)
        what = "package" if len(self.modules) == 1 else "packages"
        super().__init__(f"this command needs the Python {what} {names}, not installed: "
                         f"pip install 'plim[{','.join(self.extras)}]'")


def write_error(path, e: OSError, what: str = "cannot write") -> PlimError:
    """``cannot write PATH: No such file or directory`` from an OSError."""
    if not e.strerror and str(e).startswith(what):
        return PlimError(str(e))
    return PlimError(f"{what} {path}: {e.strerror or e}")
