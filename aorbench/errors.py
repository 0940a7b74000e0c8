"""User-facing errors: one line naming the problem, a non-zero exit, never a traceback.

Every piece of aorbench that rejects bad input (a malformed data set, an unknown method, an
out-of-range config value) raises a subclass of :class:`AorError`. Command-line entry points wrap
their ``main`` with :func:`cli_entry`, which turns such an error into ``error: <message>`` on
stderr and exit status 2.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable


class AorError(Exception):
    """A problem with the user's input or environment, reported as one line."""


class DataError(AorError):
    """A data set is missing, malformed or inconsistent."""


class ConfigError(AorError):
    """A configuration value, name or override is invalid."""


EXIT_USER_ERROR = 2


def cli_entry(main: Callable[..., int | None]) -> Callable[..., int]:
    """Wrap a CLI ``main``: an :class:`AorError` becomes one line on stderr and exit status 2."""

    @functools.wraps(main)
    def wrapped(*args, **kwargs) -> int:
        try:
            return main(*args, **kwargs) or 0
        except AorError as error:
            print(f"error: {error}", file=sys.stderr)
            return EXIT_USER_ERROR
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130

    return wrapped
