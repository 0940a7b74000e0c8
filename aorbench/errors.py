"""User-facing errors: one line naming the problem, a non-zero exit, never a traceback.

Every piece of aorbench that rejects bad input (a malformed data set, an unknown method, an
out-of-range config value) raises a subclass of :class:`AorError`. Command-line entry points wrap
their ``main`` with :func:`cli_entry`, which turns such an error into ``error: <message>`` on
stderr and exit status 2. An ``OSError`` on a path the user gave (a results folder that is a file,
an unwritable folder, a full disk) becomes one ``error:`` line naming the path, exit status 2;
commands check their output folders first (:func:`check_output_folder`) so that this happens
before any work is spent where it can be. SIGTERM stops a command as Ctrl-C does: the stack
unwinds (locks are released, worker pools shut down) and the exit status is 143 (130 for Ctrl-C).
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import NoReturn


def one_line(error: BaseException) -> str:
    """``Type: first line of the message`` (``Type`` alone for an empty message): how a run that
    raised is recorded in a grid's or a study's failure list, its traceback kept beside it."""
    lines = str(error).strip().splitlines()
    return f"{type(error).__name__}: {lines[0].strip()}" if lines else type(error).__name__


class AorError(Exception):
    """A problem with the user's input or environment, reported as one line."""


class DataError(AorError):
    """A data set is missing, malformed or inconsistent."""


class ConfigError(AorError):
    """A configuration value, name or override is invalid."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C's KeyboardInterrupt (so every ``finally`` and
    ``except BaseException`` that cleans up after Ctrl-C cleans up after SIGTERM too)."""


class OneLineParser(argparse.ArgumentParser):
    """argparse whose usage errors are ConfigErrors: one line and exit status 2 via :func:`cli_entry`."""

    def error(self, message: str) -> NoReturn:
        raise ConfigError(f"{message} (see {self.prog} --help)")


EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


def os_error_line(error: OSError) -> str:
    """One line for an OSError: the path(s) it names, then the system's reason."""
    reason = error.strerror or str(error) or type(error).__name__
    paths = [str(name) for name in (error.filename, error.filename2) if name is not None]
    return f"{' -> '.join(paths)}: {reason}" if paths else reason


def check_output_folder(path: Path | str, option: str) -> None:
    """Refuse (AorError naming ``option`` and the path) an output folder that cannot be one: an
    existing file, or a folder (or its nearest existing parent) this process may not write into.
    Creates nothing."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise AorError(f"{option} {path} is a file, not a folder")
    existing = path
    while not existing.exists():
        parent = existing.parent
        if parent == existing:
            break
        existing = parent
    if existing.exists() and not existing.is_dir():
        raise AorError(f"{option} {path}: {existing} is a file, not a folder")
    if existing.exists() and not os.access(existing, os.W_OK | os.X_OK):
        raise AorError(f"{option} {path}: {existing} is not writable")


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated(f"signal {signum}")


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """While inside, SIGTERM raises :class:`Terminated` and SIGINT ``KeyboardInterrupt`` in the main
    thread (elsewhere: no change). SIGINT's handler is installed explicitly: a process started with
    SIGINT ignored (a child of a shell's background job, of ``nohup`` or of a test runner's worker)
    inherits SIG_IGN, and Python then never raises ``KeyboardInterrupt``, so Ctrl-C or ``kill -INT``
    would be silently ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)


def cli_entry(main: Callable[..., int | None]) -> Callable[..., int]:
    """Wrap a CLI ``main``: an :class:`AorError` or an ``OSError`` becomes one line on stderr and
    exit status 2; Ctrl-C and SIGTERM one line and 130 / 143."""

    @functools.wraps(main)
    def wrapped(*args, **kwargs) -> int:
        try:
            with sigterm_as_interrupt():
                return main(*args, **kwargs) or 0
        except AorError as error:
            print(f"error: {error}", file=sys.stderr)
            return EXIT_USER_ERROR
        except OSError as error:
            print(f"error: {os_error_line(error)}", file=sys.stderr)
            return EXIT_USER_ERROR
        except Terminated:
            print("terminated", file=sys.stderr)
            return EXIT_TERMINATED
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED

    return wrapped
