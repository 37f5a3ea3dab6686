"""Wear grades: their type, the one rule they obey, and the default ladder from the limit.

A grade is a named range ``[low, high)`` of the wear factor [1] of the graded element.
The generator (``wear.grades`` of a config, or ``"auto"``) and the twin
(``models.twin``, its stored grades) use the same rule, ``validate_grades``: at least one
grade, each with ``1 <= low < high`` (finite), each ``low`` continuing the previous
grade's ``high`` (contiguous: no gap, no overlap, to 1e-9 relative) and distinct names.
Every wear factor from the first ``low`` to the last ``high`` then has exactly one grade,
which is what labels (``grade``, ``grade_index``) and the twin's reading of a factor as a
grade both assume.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .config import GenerateConfig

#: Names of the default (``"auto"``) grades, least worn first.
GRADE_NAMES = ("healthy", "mild", "moderate", "limit")

#: Relative tolerance [1] of "each low continues the previous high".
CONTIGUOUS_RTOL = 1e-9


@dataclass(frozen=True)
class Grade:
    """A named wear grade: the wear factor drawn log-uniformly from ``[low, high)`` [1]."""

    name: str
    low: float
    high: float


def as_grade(g: Grade | Mapping[str, Any] | tuple[str, float, float]) -> Grade:
    """A ``Grade`` from a ``Grade``, a ``{"name", "low", "high"}`` mapping or a 3-tuple."""
    if isinstance(g, Grade):
        return g
    if isinstance(g, Mapping):
        return Grade(str(g["name"]), float(g["low"]), float(g["high"]))
    name, low, high = g
    return Grade(str(name), float(low), float(high))


def validate_grades(grades: Iterable[Any]) -> tuple[Grade, ...]:
    """The grades as ``Grade`` (``as_grade``), checked by the one rule of the module.

    Parameters
    ----------
    grades : iterable of Grade, mapping or (name, low, high)
        Least worn first; ``low``, ``high`` wear factors [1].

    Returns
    -------
    tuple of Grade

    Raises
    ------
    ValueError
        Naming the first grade that breaks the rule (``grades[i]: ...``).
    """
    out: list[Grade] = []
    for i, g in enumerate(grades):
        out.append(as_grade(g))
        lo, hi = out[-1].low, out[-1].high
        if not (np.isfinite(lo) and np.isfinite(hi) and 1.0 <= lo < hi):
            why = "is inverted or empty" if hi <= lo else "is outside the wear factors"
            raise ValueError(f"grades[{i}]: {why} (need 1 <= low < high, got [{lo}, {hi}))")
        prev = out[-2].high if i else lo
        if abs(lo - prev) > CONTIGUOUS_RTOL * hi:
            how = "overlaps it" if lo < prev else "leaves a gap"
            raise ValueError(
                f"grades[{i}]: low {lo} does not continue the previous grade's high {prev} ({how})"
            )
    if not out:
        raise ValueError("grades: at least one grade is needed")
    if len({g.name for g in out}) != len(out):
        raise ValueError("grades: a grade name is used twice")
    return tuple(out)


def default_grades(limit: float, top: float) -> tuple[Grade, ...]:
    """The ``"auto"`` ladder: three log-even grades from 1 to ``limit``, a fourth to ``top``.

    ``limit`` is the limit factor [1] (the limit trajectory), ``top`` the top of the last
    grade (``wear.max_factor``) [1]; ``1 < limit < top``.
    """
    edges = np.geomspace(1.0, limit, 4)
    grades = [Grade(GRADE_NAMES[i], float(edges[i]), float(edges[i + 1])) for i in range(3)]
    grades.append(Grade(GRADE_NAMES[3], float(limit), top))
    return tuple(grades)


def resolve_grades(cfg: GenerateConfig, limit: float | None) -> tuple[Grade, ...]:
    """The configured grades, or the default ladder (``default_grades``) from ``limit``.

    ``limit`` is the measured limit factor [1] (``None``: the loop areas did not
    converge); ``ConfigError`` when ``"auto"`` grades cannot be built from it.
    """
    from .config import ConfigError

    explicit = cfg.explicit_grades()
    if explicit is not None:
        return tuple(explicit)
    top = cfg.wear.max_factor
    if limit is None:
        raise ConfigError(
            f"{cfg.source}: the loop areas do not converge within the sweep, so "
            'wear.grades cannot be "auto"; give [[wear.grades]] explicitly'
        )
    if limit <= 1.0 or limit >= top:
        raise ConfigError(
            f"{cfg.source}: limit_factor {limit} leaves no room for the default grades below "
            f"wear.max_factor = {top}; give [[wear.grades]] explicitly"
        )
    return default_grades(limit, top)
