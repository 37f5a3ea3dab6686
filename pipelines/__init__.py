"""Command-line front doors: ``python -m pipelines.<command> --help``.

The modules here parse arguments, call the library (``simulate``, ``features``,
``models``) and report; they hold no physics or learning logic of their own.
"""

import os as _os
import sys as _sys


def _drop_working_directory() -> None:
    """Take the working directory off ``sys.path`` under ``python -m pipelines.<command>``.

    ``python -m`` puts the working directory first on ``sys.path``, so a ``features.py``,
    ``models.py`` or ``features/__init__.py`` there would be imported (run) instead of the
    packages. While ``python -m`` imports this package, ``sys.argv[0]`` is ``"-m"``; the
    entry is dropped then, unless the packages themselves live there (the repository
    root). A ``pipelines.py`` in the working directory is imported before this runs: the
    console scripts (``pumpwear-score``, ...) or ``python -P -m`` avoid even that.
    """
    if _sys.argv[:1] != ["-m"] or not _sys.path:
        return
    try:
        cwd = _os.getcwd()
    except OSError:
        return
    first = _sys.path[0]
    home = _os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))
    if first in ("", cwd) and _os.path.realpath(first or cwd) != _os.path.realpath(home):
        del _sys.path[0]


_drop_working_directory()
