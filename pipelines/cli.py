"""Shared command-line plumbing: one-line errors with exit code 2 for user mistakes.

Public: the benchmarks and the tests drive the command lines through `run`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence


class UserError(Exception):
    """A mistake in the user's input (file, option, value): reported in one line, exit 2."""


#: Exceptions that the library raises for bad input; the CLI reports them without a traceback.
USER_ERRORS: tuple[type[BaseException], ...] = (
    UserError,
    ValueError,
    FileNotFoundError,
    IsADirectoryError,
    NotADirectoryError,
    PermissionError,
    FileExistsError,
)


#: Library argument names in messages -> the command lines' flags (the library names its
#: arguments; the CLIs say what the user typed). Applied to every error ``run`` reports.
FLAG_NAMES: tuple[tuple[str, str], ...] = (
    ("(max_samples=)", "(--max-samples)"),
    ("(max_bytes=)", "(--max-bytes)"),
    ("no fs= given", "no --fs given"),
    ("the given fs=", "--fs "),
    ("pass format=", "pass --format "),
    ("give shaft_hz= if", "give --rpm if"),
)


def flag_names(text: str, extra: Sequence[tuple[str, str]] = ()) -> str:
    """``text`` with the library's argument names replaced by the command lines' flags."""
    for lib, flag in (*FLAG_NAMES, *extra):
        text = text.replace(lib, flag)
    return text


def run(
    main: Callable[[Sequence[str] | None], int | None],
    argv: Sequence[str] | None = None,
    prog: str = "pumpwear",
) -> int:
    """Call ``main(argv)``; turn user errors into ``error: ...`` on stderr and exit code 2."""
    try:
        code = main(argv)
    except USER_ERRORS as exc:
        msg = flag_names(str(exc)) or exc.__class__.__name__
        if isinstance(exc, OSError) and exc.filename and str(exc.filename) not in msg:
            msg = f"{exc.filename}: {msg}"
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    return int(code or 0)


class OneLineErrors(argparse.ArgumentParser):
    """Usage errors raise ``UserError``, so that ``run`` reports them in one line (exit 2)."""

    def error(self, message: str):  # type: ignore[override]
        raise UserError(f"{message} (see --help)")


def parser(
    prog: str, description: str, epilog: str | None = None, *, one_line: bool = False
) -> argparse.ArgumentParser:
    """An ``ArgumentParser`` with the project's formatting (defaults shown, raw epilog).

    ``one_line``: usage errors become a one-line ``UserError`` (``OneLineErrors``)
    instead of argparse's usage text; both exit with code 2.
    """
    cls = OneLineErrors if one_line else argparse.ArgumentParser
    return cls(
        prog=prog,
        description=description,
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
