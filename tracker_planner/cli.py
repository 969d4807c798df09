"""Shared command-line plumbing: bad input is one line on stderr and exit code 2."""

from __future__ import annotations

import argparse
import functools
from pathlib import Path
import sys
from typing import Callable, Optional, Sequence

from tracker_planner.errors import InputError

EXIT_BAD_INPUT = 2


class ArgumentParser(argparse.ArgumentParser):
    """argparse with one-line errors (``prog: error: ...``) and exit code 2."""

    def error(self, message: str) -> None:  # noqa: D102
        sys.stderr.write(f'{self.prog}: error: {message} (see --help)\n')
        raise SystemExit(EXIT_BAD_INPUT)


def command(func: Callable[[Optional[Sequence[str]]], int]) -> Callable:
    """
    Wrap a command's main so InputError gives one line and exit code 2.

    The wrapped main takes ``argv`` (None means ``sys.argv[1:]``) and returns
    the exit code.
    """
    @functools.wraps(func)
    def main(argv: Optional[Sequence[str]] = None) -> int:
        prog = func.__module__.rsplit('.', 1)[-1]
        if prog == '__main__':  # python -m tracker_planner.commands.<name>: the file's name
            prog = Path(sys.argv[0]).stem
        try:
            return int(func(argv) or 0)
        except InputError as exc:
            # One line whatever the message holds (library errors quote YAML, paths...).
            text = ' '.join(part.strip() for part in str(exc).splitlines() if part.strip())
            sys.stderr.write(f'{prog}: error: {text}\n')
            return EXIT_BAD_INPUT
        except MemoryError:
            sys.stderr.write(f'{prog}: error: out of memory (ask for a smaller problem, '
                             'e.g. a coarser resolution)\n')
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            sys.stderr.write(f'{prog}: interrupted\n')
            return 130
    return main


def positive_float(text: str) -> float:
    """Parse a finite number > 0 (an argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not (value > 0 and value < float('inf')):
        raise argparse.ArgumentTypeError(f'must be a finite number > 0, got {text!r}')
    return value


def positive_int(text: str) -> int:
    """Parse an integer >= 1 (an argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {text!r}')
    return value
