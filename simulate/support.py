"""What every layer shares: atomic file writes, TOML reading, progress bars, worker lifetime.

Public on purpose: `features`, `models` and `pipelines` import it, so it lives in the lowest layer
that needs it.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import tempfile
import threading
import time
import tomllib
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    Nothing is left half-written: on an exception the temporary file is removed
    and ``path`` keeps its previous content (or stays absent).
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    except OSError as exc:  # a read-only or full disk: name the file, not the temporary
        raise _about(exc, path) from None
    os.close(fd)
    tmp_path = Path(tmp)
    # mkstemp creates mode 0600; give the file the mode a plain open() would (0666 - umask).
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        if isinstance(exc, OSError) and exc.filename in (None, tmp, str(path)):
            raise _about(exc, path) from None  # ENOSPC while writing, EISDIR on the rename
        raise


def _about(exc: OSError, path: Path) -> OSError:
    """``exc`` (its errno and text) as an error of ``path``, not of a temporary name."""
    return OSError(exc.errno, exc.strerror or str(exc), str(path))


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def read_toml(
    path: str | os.PathLike, what: str, error: type[ValueError] = ValueError
) -> dict[str, Any]:
    """Parse a TOML file; a missing file, a directory or bad TOML raise ``error`` naming it.

    ``what`` names the kind of file in the message (``"no such config file"``).
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise error(f"{path}: no such {what} file") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, not a {what} file") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None


#: prctl option: the signal a process gets when its parent dies (linux/prctl.h).
_PR_SET_PDEATHSIG = 1


def exit_with_parent(parent_pid: int, poll: float = 0.5) -> None:
    """End this process when ``parent_pid``, its parent, dies: for a pool's initializer.

    A worker of a process pool whose parent is killed (``kill -9``) would otherwise go on
    computing, and then wait for work forever, as an orphan. On Linux the kernel sends
    SIGKILL when the parent dies (``prctl(PR_SET_PDEATHSIG)``, through ctypes); everywhere
    a daemon thread also checks every ``poll`` seconds [s] that the parent is still the
    same process, and ends this one with ``os._exit`` when it is not.

    Parameters
    ----------
    parent_pid : int
        ``os.getpid()`` of the process that starts the pool.
    poll : float
        Interval of the parent check [s].
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no libc prctl: the watchdog below still works
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(poll)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def progress(
    iterable: Iterable[T],
    *,
    total: int | None = None,
    desc: str = "",
    quiet: bool = False,
    unit: str = "it",
    **kwargs: Any,
) -> Iterable[T]:
    """A tqdm progress bar on stderr, silent with ``quiet`` or when stderr is not a terminal."""
    disable = quiet or not sys.stderr.isatty()
    if disable:
        return iterable
    from tqdm.auto import tqdm

    return tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr, **kwargs)


#: Environment variables that cap the threads of the BLAS and OpenMP libraries.
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def process_pool(workers: int, *, start_method: str | None = None, threads: int | None = 1) -> Any:
    """A ``concurrent.futures.ProcessPoolExecutor`` whose workers end with this process.

    The one way the project starts worker processes: each worker runs
    :func:`exit_with_parent` (no orphans when this process is killed) and, with
    ``threads``, caps the threads of its BLAS/OpenMP libraries (``workers`` processes of
    ``threads`` threads each, not ``workers`` times every core).

    Parameters
    ----------
    workers : int
        Worker processes.
    start_method : {"fork", "spawn", "forkserver"}, optional
        How workers start; default ``"fork"`` where it exists (workers inherit the
        imported modules), else ``"spawn"``.
    threads : int, optional
        Threads per worker for BLAS/OpenMP (``threadpoolctl`` and the ``*_NUM_THREADS``
        variables); None leaves them as they are.

    Returns
    -------
    concurrent.futures.ProcessPoolExecutor
        To be used as a context manager.
    """
    import concurrent.futures as cf
    import multiprocessing

    if start_method is None:
        start_method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    return cf.ProcessPoolExecutor(
        max_workers=int(workers),
        mp_context=multiprocessing.get_context(start_method),
        initializer=_start_worker,
        initargs=(os.getpid(), threads),
    )


def _start_worker(parent_pid: int, threads: int | None) -> None:
    """Initializer of :func:`process_pool`'s workers."""
    exit_with_parent(parent_pid)
    if threads is not None:
        for name in _THREAD_VARIABLES:  # libraries loaded later read these
            os.environ[name] = str(int(threads))
        from threadpoolctl import threadpool_limits

        threadpool_limits(int(threads))  # libraries already loaded: for the worker's life


def jsonable(obj: Any) -> Any:
    """``obj`` as plain JSON data: NumPy and pandas objects to lists/dicts, Paths to str.

    DataFrames become lists of row records, Series and mappings dicts (keys as ``str``),
    arrays, tuples and sets lists.

    Non-finite floats become the strings ``"inf"``, ``"-inf"`` and ``"nan"`` so that
    the output is standard JSON (``json.dumps(..., allow_nan=False)`` accepts it). Raises
    ``ValueError`` for anything else that JSON cannot hold.
    """
    import math
    from collections.abc import Mapping

    pd = sys.modules.get("pandas")  # a pandas object exists only once pandas is imported
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if pd is not None and isinstance(obj, pd.DataFrame):
        return [jsonable(r) for r in obj.to_dict(orient="records")]
    if pd is not None and isinstance(obj, pd.Series):
        return jsonable(obj.to_dict())
    if isinstance(obj, list | tuple | set | frozenset):
        return [jsonable(v) for v in obj]
    np = sys.modules.get("numpy")
    if np is not None and isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()]
    if np is not None and isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, bool) or obj is None or isinstance(obj, str | int):
        return obj
    if isinstance(obj, float):
        if math.isfinite(obj):
            return obj
        return "nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, Path):
        return str(obj)
    raise ValueError(f"value {obj!r} of type {type(obj).__name__} cannot be stored as JSON")


def unjsonable(obj: Any) -> Any:
    """``jsonable``'s inverse for what it changes in values: the strings ``"inf"``, ``"-inf"``
    and ``"nan"`` back to floats, in mappings and lists at any depth."""
    if isinstance(obj, dict):
        return {k: unjsonable(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [unjsonable(v) for v in obj]
    if isinstance(obj, str) and obj in ("inf", "-inf", "nan"):
        return float(obj)
    return obj


#: Largest JSON document read from a file [B] (``load_json``): a manifest, a model's or a
#: twin's metadata are kilobytes to a few megabytes.
MAX_JSON_BYTES = 64 << 20
#: Deepest nesting of arrays and objects in a JSON document read from a file (ours nest
#: below 10; Python's parser recurses once per level).
MAX_JSON_DEPTH = 64


def _json_depth(data: bytes) -> int:
    """The deepest nesting of ``[`` and ``{`` in a JSON text (its strings left out).

    The escapes go first (a backslash pair, then an escaped quote: neither is a bracket or
    a string's end), then every byte but quotes and brackets; a bracket counts when an
    even number of quotes precedes it. Vectorised: ~0.03 s for a forest's 7 MB schema.
    """
    import numpy as np

    text = data.replace(b"\\\\", b"").replace(b'\\"', b"").translate(None, _NOT_BRACKETS)
    c = np.frombuffer(text, dtype=np.uint8)
    quote = c == 34
    c = c[~quote & ((np.cumsum(quote) - quote) % 2 == 0)]
    level = np.cumsum(np.where((c == 91) | (c == 123), 1, -1))  # [ { up, ] } down
    return int(level.max()) if level.size else 0


_NOT_BRACKETS = bytes(b for b in range(256) if b not in b'"[]{}')


def load_json(
    data: bytes | str,
    where: str,
    *,
    max_bytes: int = MAX_JSON_BYTES,
    max_depth: int = MAX_JSON_DEPTH,
    **kwargs: Any,
) -> Any:
    """Parse JSON read from a file, within size and depth limits; ``ValueError`` naming ``where``.

    A document of more than ``max_bytes`` bytes or nested deeper than ``max_depth`` is
    refused before it is parsed (the parser recurses per level: 100,000 levels were a
    ``RecursionError``); invalid JSON is a ``ValueError`` too. ``kwargs`` go to
    ``json.loads`` (``parse_constant``, ...).
    """
    import json

    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    if len(raw) > max_bytes:
        raise ValueError(
            f"{where}: {len(raw):,} bytes of JSON, more than the limit {max_bytes:,}; "
            "refusing to parse it"
        )
    depth = _json_depth(raw)
    if depth > max_depth:
        raise ValueError(
            f"{where}: JSON nested {depth} levels deep, more than the limit {max_depth}; "
            "refusing to parse it"
        )
    try:
        return json.loads(raw, **kwargs)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, UnicodeDecodeError
        raise ValueError(f"{where}: not valid JSON ({exc})") from None


def lazy_package(package: str, init_file: str) -> tuple[Any, Any, list[str]]:
    """``(__getattr__, __dir__, __all__)`` of a package whose public names load on first use.

    The public names are the imports of the package's own ``if TYPE_CHECKING:`` block
    (``from .module import name``): the one list, read by type checkers and IDEs as plain
    imports and here, from the source, as the map of each name to its module (SPEC 1's
    idea, with the block in ``__init__.py`` instead of a stub file). The first
    ``package.name`` imports that module and caches the value in the package (PEP 562);
    a submodule not imported yet is imported when first named, as an eager package would
    have it. Used by ``simulate``, ``features`` and ``models``, so that importing them costs
    nothing and a command line pays only for what it runs.
    """
    import ast
    import importlib
    import importlib.util

    homes: dict[str, str] = {}
    tree = ast.parse(Path(init_file).read_text(encoding="utf-8"))
    for node in tree.body:
        if not (
            isinstance(node, ast.If)
            and isinstance(node.test, ast.Name)
            and node.test.id == "TYPE_CHECKING"
        ):
            continue
        for imp in node.body:
            if not (isinstance(imp, ast.ImportFrom) and imp.level == 1 and imp.module):
                raise ImportError(
                    f"{init_file}: the TYPE_CHECKING block holds only 'from .module import name'"
                )
            for alias in imp.names:
                homes[alias.asname or alias.name] = imp.module

    def module_getattr(name: str) -> Any:
        home = homes.get(name)
        if home is None:
            # a submodule not imported yet (``simulate.limit`` after ``import simulate``)
            if not name.startswith("__") and importlib.util.find_spec(f"{package}.{name}"):
                return importlib.import_module(f".{name}", package)
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{home}", package), name)
        setattr(sys.modules[package], name, value)
        return value

    def module_dir() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(homes))

    return module_getattr, module_dir, sorted(homes)
