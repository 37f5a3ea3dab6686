"""Shared command-line plumbing: one-line errors with exit code 2, outputs checked first.

``run`` calls a command's ``main``: a user mistake (``USER_ERRORS``) or an error of the
disk (any ``OSError``: a read-only or full file system) is one line on stderr and exit
code 2, never a traceback; SIGTERM and Ctrl-C end the command through Python, so that
the temporary file of an unfinished write is removed (exit codes 143 and 130).
``check_output`` refuses, before any work, an output that would replace one of the
inputs or cannot be written.

Public: the benchmarks and the tests drive the command lines through `run`.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path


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


#: The library's argument names -> the command lines' flags. A library message that names
#: the argument fixing it carries the name as data (``simulate.arguments.ArgumentText``);
#: ``spell`` shows it with the flag the user types, the sentence otherwise unchanged.
FLAGS: dict[str, str] = {
    "fs": "--fs",
    "format": "--format",
    "max_samples": "--max-samples",
    "max_bytes": "--max-bytes",
    "shaft_hz": "--rpm",
    "channel_map": "--channel POINT_AXIS=COLUMN",
}


def spell(obj: BaseException | str) -> str:
    """The message of an error or warning, its arguments spelt as the command lines' flags."""
    from simulate.arguments import spelled

    return spelled(obj, FLAGS)


class Terminated(BaseException):  # noqa: N818 - a signal, like KeyboardInterrupt
    """SIGTERM, raised in the main thread so that ``with`` blocks (temporary files) end."""


def _terminate(signum, frame) -> None:
    raise Terminated()


def _os_error_text(exc: OSError) -> str:
    """One line for an error of the file system: ``FILE: No space left on device``."""
    text = exc.strerror or str(exc)
    where = exc.filename if exc.filename is not None else None
    if where is not None and exc.filename2 is not None:
        where = f"{where} -> {exc.filename2}"
    return f"{where}: {text}" if where is not None and str(where) not in text else text


def run(
    main: Callable[[Sequence[str] | None], int | None],
    argv: Sequence[str] | None = None,
    prog: str = "pumpwear",
) -> int:
    """Call ``main(argv)``; turn user and disk errors into ``error: ...`` and exit code 2.

    SIGTERM (in the main thread) raises ``Terminated`` while ``main`` runs: what it was
    writing is removed as for an error, and the exit code is 143 (128 + SIGTERM).
    """
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        code = main(argv)
    except USER_ERRORS as exc:
        msg = spell(exc) or exc.__class__.__name__
        if isinstance(exc, OSError) and exc.filename and str(exc.filename) not in msg:
            msg = f"{exc.filename}: {msg}"
        print(f"{prog}: error: {' '.join(msg.split())}", file=sys.stderr)
        return 2
    except OSError as exc:  # the disk, not the input (EROFS, ENOSPC, EIO): still one line
        print(f"{prog}: error: {' '.join(_os_error_text(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print(f"{prog}: terminated", file=sys.stderr)
        return 143
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return int(code or 0)


def _same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file (also through links and bind mounts)."""
    if a.resolve() == b.resolve():
        return True
    with contextlib.suppress(OSError):
        return a.exists() and b.exists() and os.path.samefile(a, b)
    return False


def _probe(folder: Path, what: str) -> None:
    """``UserError`` unless a file can be created in ``folder`` (created and removed)."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".pumpwear-probe.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise UserError(
            f"{what}: cannot write in the folder {folder} ({exc.strerror or exc})"
        ) from None
    os.close(fd)
    os.unlink(tmp)


def check_output(
    out: Path,
    inputs: Iterable[Path] = (),
    *,
    flag: str = "--out",
    folder: bool = False,
) -> None:
    """Refuse, before any work, an output that cannot be written or would replace an input.

    Parameters
    ----------
    out : Path
        The file (or, with ``folder``, the folder) the command will write.
    inputs : iterable of Path
        Files the command reads: ``out`` may be none of them.
    flag : str
        The option that named ``out``, for the messages.
    folder : bool
        ``out`` is a folder the command creates or writes into.

    Raises
    ------
    UserError
        ``out`` is one of the inputs, a folder where a file is written (or a file where
        a folder is), in a folder that does not exist, or where nothing can be written
        (read-only file system, no permission: a file is created there and removed).
    """
    out = Path(out)
    what = f"{flag} {out}"
    for p in inputs:
        if _same_file(out, Path(p)):
            raise UserError(
                f"{what}: is one of the inputs ({p}); it would be overwritten: choose another "
                + ("folder" if folder else "file")
            )
    if folder:
        if out.exists() and not out.is_dir():
            raise UserError(f"{what}: exists and is not a directory")
        near = out
        while not near.exists() and near != near.parent:
            near = near.parent  # the folder it will be created in
        if not near.is_dir():
            raise UserError(f"{what}: {near} is not a directory")
        _probe(near, what)
        return
    if out.is_dir():
        raise UserError(f"{what}: is a directory; give a file name")
    parent = out.parent
    if not parent.is_dir():
        raise UserError(f"{what}: the folder {parent} does not exist")
    _probe(parent, what)


def dataset_inputs(directory: Path) -> list[Path]:
    """The files of a dataset folder that a command reads (manifest and part files)."""
    directory = Path(directory)
    return [directory / "_manifest.json", *sorted(directory.glob("part-*.parquet"))]


class OneLineErrors(argparse.ArgumentParser):
    """Usage errors raise ``UserError``, so that ``run`` reports them in one line (exit 2)."""

    def error(self, message: str):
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
