"""Text tables (CSV, TSV, whitespace-separated; ``.csv .tsv .txt .dat``), parsed as a stream.

Delimiter sniffed (tab, ``;``, ``,``, whitespace; with ``;`` or tab a decimal comma is
accepted); lines starting with ``%`` or ``#`` are comments (``units`` and ``fs``
comments are understood); the header, optional, is the last line (comment or not)
before the first numeric row. Rows are parsed in chunks, never held whole as text.
"""

from __future__ import annotations

import contextlib
import io
import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from simulate.arguments import MARK, ArgumentText

from .base import (
    _TIME_RE,
    _TIME_SCALE,
    _check_samples,
    _clean,
    _Failed,
    _is_unit,
    _named,
    _Raw,
    _time,
)
from .source import _is_text, _magic_format, _Source

# comment lines such as "# pumpwear recording, units m/s^2" or "% fs = 6400"
_UNITS_COMMENT_RE = re.compile(r"\bunits?\s*[:=]?\s*(m/s\^?2|m/s²|mm/s\^?2|mm/s²|g)(?![\w/])", re.I)


_FS_COMMENT_RE = re.compile(r"\b(?:fs|sampl\w*\s*rate)\s*[:=]\s*([0-9.eE+-]+)", re.I)


def _split(line: str, delim: str | None) -> list[str]:
    fields = [f.strip() for f in (line.split() if delim is None else line.split(delim))]
    fields = [f[1:-1].strip() if len(f) > 1 and f[0] == f[-1] == '"' else f for f in fields]
    while fields and not fields[-1] and delim is not None:
        fields.pop()  # a trailing delimiter, as in the TDMS-to-ASCII exports
    return fields


#: Text-table lines (not comments or blank) read before the layout is decided.
_CSV_SAMPLE_LINES = 200


#: Data lines parsed at a time (np.loadtxt on a list of lines).
_CSV_CHUNK_LINES = 1 << 16


#: Comment lines kept after the first data row (for units and fs comments).
_CSV_MAX_COMMENTS = 1000


def _text_lines(src: _Source) -> Iterator[str]:
    """The lines of a text table, decoded as a stream (``_Failed`` for binary data)."""
    head = src.head
    utf16 = head[:2] in (b"\xff\xfe", b"\xfe\xff")
    probe = head.decode("utf-16", errors="replace").encode("utf-8") if utf16 else head
    if not _is_text(probe):
        hint = _magic_format(head)
        if hint and hint != "csv":
            raise _Failed(
                ArgumentText(
                    f"binary data, not a text table (it looks like {hint}; pass {MARK})",
                    "format",
                    hint,
                )
            )
        raise _Failed("binary data, not a text table")
    with (
        src.stream() as raw,
        io.TextIOWrapper(
            raw, encoding="utf-16" if utf16 else "utf-8-sig", errors="replace", newline=None
        ) as text,
    ):
        yield from text


def _read_csv_stream(src: _Source) -> _Raw:
    """A text table, parsed as a stream: its layout from the first lines, then in chunks.

    The delimiter, decimal comma, header and first data row are decided from the first
    :data:`_CSV_SAMPLE_LINES` lines that are not comments (:func:`_layout`); the rows are
    then parsed by ``np.loadtxt`` :data:`_CSV_CHUNK_LINES` at a time and kept as float64
    columns (:class:`_Columns`), so memory stays near the size of the numbers (never the
    text). A chunk that does not parse is read again line by line to say which line and
    column is the problem.
    """
    lines = _text_lines(src)
    content, comments, read, last = _first_lines(lines)
    lay = _layout(content, comments)
    cols = _Columns(lay)
    chunk = [lay.clean(ln) for _, ln in content[lay.first :]]
    numbers = [n for n, _ in content[lay.first :]]
    for number, line in enumerate(lines, start=read + 1):
        last = line
        stripped = line.strip()
        if not stripped:
            continue
        if stripped[0] in "%#":
            if len(comments) < _CSV_MAX_COMMENTS + lay.header_lines:
                comments.append((number, stripped.lstrip("%#").strip()))
            continue
        chunk.append(lay.clean(line.rstrip("\r\n")))
        numbers.append(number)
        if len(chunk) >= _CSV_CHUNK_LINES:
            cols.parse(chunk, numbers, False)
            chunk, numbers = [], []
    if chunk:
        cols.parse(chunk, numbers, True)
    raw = _Raw(columns=_named(lay.names, cols.columns()), warnings=list(lay.warnings))
    if lay.units_row is not None:
        raw.column_units = {
            _clean(n): u
            for n, u in zip(lay.names, lay.units_row, strict=False)
            if u and not _TIME_RE.match(_clean(n))
        }
    if not last.endswith(("\n", "\r")):  # a cut between rows is otherwise invisible
        raw.warnings.append("the last line has no line end: the file may be truncated")
    for _, txt in comments:
        if m := _UNITS_COMMENT_RE.search(txt):
            raw.units = m.group(1)
        if m := _FS_COMMENT_RE.search(txt):
            with contextlib.suppress(ValueError):
                raw.fs = float(m.group(1))
    return raw


def _first_lines(
    lines: Iterator[str],
) -> tuple[list[tuple[int, str]], list[tuple[int, str]], int, str]:
    """The first :data:`_CSV_SAMPLE_LINES` non-comment lines and the comments among them,
    as (line number, text), the number of the last line read and that line."""
    content: list[tuple[int, str]] = []
    comments: list[tuple[int, str]] = []
    number, last = 0, ""
    for number, line in enumerate(lines, start=1):  # noqa: B007 - numbering goes on after
        last = line
        stripped = line.strip()
        if not stripped:
            continue
        if stripped[0] in "%#":
            comments.append((number, stripped.lstrip("%#").strip()))
            continue
        content.append((number, line.rstrip("\r\n")))
        if len(content) >= _CSV_SAMPLE_LINES:
            break
    if not content:
        raise _Failed("no data rows (only comments or blank lines)")
    return content, comments, number, last


def _is_number(field: str, decimal_comma: bool) -> bool:
    try:
        float(field.replace(",", ".") if decimal_comma else field)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class _Layout:
    """How a text table's rows read, decided from its first lines (:func:`_layout`)."""

    delim: str | None  # None: whitespace
    ncols: int
    decimal_comma: bool
    first: int  # index of the first numeric row among the first lines
    names: list[str]
    units_row: list[str] | None
    header_lines: int  # lines (plain or comment) before the first numeric row
    trailing: bool  # rows end with a delimiter (the TDMS-to-ASCII exports)
    warnings: tuple[str, ...]

    def clean(self, line: str) -> str:
        """A data line as ``np.loadtxt`` reads it."""
        if self.trailing and self.delim is not None:  # one trailing delimiter: the
            line = line.rstrip()  # empty cells of a gap before it stay cells
            if line.endswith(self.delim):
                line = line[: -len(self.delim)]
        return line.replace(",", ".") if self.decimal_comma else line


def _layout(content: list[tuple[int, str]], comments: list[tuple[int, str]]) -> _Layout:
    """The delimiter, decimal comma, first numeric row and header of a text table."""
    delim, ncols = _sniff(line for _, line in content[-50:])
    comma = delim != "," and "," in content[-1][1]
    rows = [_split(ln, delim) for _, ln in content]
    first = next(
        (i for i, f in enumerate(rows) if len(f) == ncols and all(_is_number(x, comma) for x in f)),
        None,
    )
    if first is None:  # no numeric row among the first lines: say which cell is the problem
        full = [(n, f) for (n, _), f in zip(content, rows, strict=True) if len(f) == ncols]
        header = full[0][1] if full else []
        for n, fields in full[1:2]:
            for j, f in enumerate(fields):
                if not _is_number(f, comma):
                    raise _Failed(f"column {header[j]!r} is not numeric (line {n}: {f!r})")
        raise _Failed("no numeric data rows")
    # the header is the last line (plain or comment) before the first numeric row
    start_line = content[first][0]
    before = sorted(content[:first] + [c for c in comments if c[0] < start_line])
    names: list[str] = [f"ch{j}" for j in range(ncols)]
    warn = []
    units_row: list[str] | None = None
    if len(before) > 1 and _is_units_row(_split(before[-1][1], delim), ncols):
        # a units row under the header (``time,P1_x`` then ``s,m/s^2``): the header is above
        units_row = _split(before[-1][1], delim)
        before = before[:-1]
    if before:
        fields = _split(before[-1][1], delim)
        if len(fields) == ncols:
            names = fields if units_row is None else _with_units(fields, units_row)
        elif first > 0 and before[-1] == content[first - 1]:
            warn.append(
                f"line {before[-1][0]} has {len(fields)} names for {ncols} columns; "
                "columns named ch0, ch1, ..."
            )
    trailing = delim is not None and content[first][1].rstrip().endswith(delim)
    return _Layout(delim, ncols, comma, first, names, units_row, len(before), trailing, tuple(warn))


class _Columns:
    """The float64 columns of a text table, parsed chunk by chunk with ``np.loadtxt``."""

    def __init__(self, layout: _Layout) -> None:
        self.lay = layout
        self.pieces: list[list[np.ndarray]] = [[] for _ in range(layout.ncols)]
        self.rows = 0
        # samples per row, not counting a time column
        self.per_row = max(1, sum(not _TIME_RE.match(_clean(n)) for n in layout.names))

    def parse(self, chunk: list[str], numbers: list[int], final: bool) -> None:
        """Parse ``chunk`` (lines ``numbers``; ``final``: the file's last) into the columns."""
        ncols = self.lay.ncols
        try:
            table = np.loadtxt(
                chunk,
                delimiter=self.lay.delim,
                dtype=np.float64,
                ndmin=2,
                comments=None,
                quotechar='"',
            )
        except ValueError:
            table = None
        if table is None or table.shape != (len(chunk), ncols):
            self._diagnose(chunk, numbers, final)
            raise _Failed(f"lines {numbers[0]}-{numbers[-1]} do not parse as {ncols} numbers each")
        self.rows += len(chunk)
        _check_samples(self.rows * self.per_row, f"the table (at line {numbers[-1]})")
        for j in range(ncols):
            self.pieces[j].append(np.ascontiguousarray(table[:, j]))

    def _diagnose(self, chunk: list[str], numbers: list[int], final: bool) -> None:
        delim, ncols, names = self.lay.delim, self.lay.ncols, self.lay.names
        for k, (line, n) in enumerate(zip(chunk, numbers, strict=True)):
            fields = _split(line, delim)
            cells = fields if delim is None else [f.strip() for f in line.split(delim)]
            if len(cells) == ncols and not all(cells):  # ",," : a gap, not a short row
                empty = [names[j] for j, c in enumerate(cells) if not c]
                more = f" and {len(empty) - 3} more" if len(empty) > 3 else ""
                raise _Failed(
                    f"line {n} has no value in column(s) "
                    f"{', '.join(map(repr, empty[:3]))}{more}: a gap in the recording "
                    "(missing samples, as a NaN is written by some tools); fill or cut it"
                )
            if len(fields) != ncols:
                cut = final and k == len(chunk) - 1
                raise _Failed(
                    f"line {n} has {len(fields)} fields, expected {ncols}"
                    + (" (truncated file?)" if cut else "")
                )
            for j, f in enumerate(fields):
                try:
                    float(f)
                except ValueError:
                    raise _Failed(f"column {names[j]!r} is not numeric (line {n}: {f!r})") from None

    def columns(self) -> list[np.ndarray]:
        """The columns, one at a time (the pieces of a column go as it is made)."""
        columns = []
        for j in range(self.lay.ncols):
            parts, self.pieces[j] = self.pieces[j], []
            columns.append(parts[0] if len(parts) == 1 else np.concatenate(parts))
            del parts
        return columns


def _is_units_row(fields: list[str], ncols: int) -> bool:
    """Whether a line under the header is a row of units (``s``, ``m/s^2``, ``g``, ``V``)."""
    if len(fields) != ncols or not any(fields):
        return False
    for f in fields:
        label = f.strip().strip("[]()")
        if label and not (_is_unit(label) or label.lower() in _TIME_SCALE):
            return False
    return True


def _with_units(names: list[str], units: list[str]) -> list[str]:
    """Header names with a time column's unit from the units row (``time`` + ``ms``)."""
    out = []
    for name, unit in zip(names, units, strict=True):
        label = unit.strip().strip("[]()")
        key = _clean(name)
        m = _TIME_RE.match(key)
        if m is not None and m.group("unit") is None and label:
            if label.lower() not in _TIME_SCALE:
                raise _Failed(f"time column {name!r} is in {unit!r}, not a unit of time")
            name = f"{key}[{label.lower()}]"
        out.append(name)
    return out


def _sniff(lines: Iterable[str]) -> tuple[str | None, int]:
    """Delimiter (None = whitespace) and column count, from sample data lines."""
    sample = list(lines)
    for delim in ("\t", ";", ","):
        counts = [len(_split(ln, delim)) for ln in sample]
        mode = max(set(counts), key=counts.count)
        if mode > 1 and counts.count(mode) > 0.5 * len(counts):
            return delim, mode
    counts = [len(ln.split()) for ln in sample]
    return None, max(set(counts), key=counts.count)


def _write_csv(chans: dict[str, np.ndarray], fs: float, offset: float) -> bytes:
    buf = io.StringIO()
    table = np.column_stack([_time(chans, fs, offset), *chans.values()])
    header = "pumpwear recording, units m/s^2\ntime," + ",".join(chans)
    np.savetxt(buf, table, fmt="%.17g", delimiter=",", header=header, comments="# ")
    return buf.getvalue().replace("# time,", "time,", 1).encode("utf-8")
