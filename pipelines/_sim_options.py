"""The option types of ``pipelines.simulate``, its signal options and the pump they describe.

Each type turns one option's text into its value or a one-line error; imported before
parsing, so it imports no solver (``simulate`` loads its modules on first use).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import simulate
from pipelines.cli import UserError

#: Largest number of speeds a sweep may have.
MAX_SWEEP_POINTS = 100_000


def points(text: str) -> list[str]:
    names = [s.strip().upper() for s in text.split(",") if s.strip()]
    if not names:
        raise argparse.ArgumentTypeError("expected a comma-separated list such as P1,P4,P7")
    bad = [s for s in names if s not in simulate.POINTS]
    if bad:
        raise argparse.ArgumentTypeError(
            f"unknown point(s) {', '.join(bad)}; known: {', '.join(simulate.POINTS)}"
        )
    return list(dict.fromkeys(names))


def wear_factors(text: str) -> list[float]:
    try:
        factors = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma-separated list of numbers such as 1,2,5,10,100"
        ) from None
    bad = [f for f in factors if not (math.isfinite(f) and f >= 1.0)]
    if not factors or bad:
        raise argparse.ArgumentTypeError(f"wear factors must be finite numbers >= 1, got {text!r}")
    return sorted(set(factors))


def sweep_speeds(text: str) -> np.ndarray:
    parts = text.split(":")
    try:
        lo, hi, step = (float(s) for s in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected LO:HI:STEP in rpm (e.g. 500:3000:5), got {text!r}"
        ) from None
    if not all(math.isfinite(v) for v in (lo, hi, step)) or lo <= 0 or hi < lo or step <= 0:
        raise argparse.ArgumentTypeError(f"need 0 < LO <= HI and STEP > 0 [rpm], got {text!r}")
    count = int(math.floor((hi - lo) / step + 1e-9)) + 1
    if count > MAX_SWEEP_POINTS:
        raise argparse.ArgumentTypeError(
            f"{count} speeds is too many (at most {MAX_SWEEP_POINTS}); raise STEP"
        )
    return lo + step * np.arange(count)


def _assignment(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise UserError(f"--set expects NAME=VALUE (e.g. K_Sw=8.6e7), got {text!r}")
    return name.strip(), value.strip()


def load_parameters(config: Path | None, sets: Sequence[str]) -> simulate.PumpParameters:
    """``PumpParameters`` from an optional TOML file and ``NAME=VALUE`` overrides.

    Parameters
    ----------
    config : Path or None
        TOML file of ``PumpParameters`` fields (SI units); ``None``: Table 1.
    sets : sequence of str
        ``"NAME=VALUE"`` overrides, applied after ``config``; VALUE in the
        field's SI unit.

    Returns
    -------
    PumpParameters

    Raises
    ------
    UserError, ValueError
        One line naming the field, on a bad key, a value that is not a number or
        an invalid value.
    """
    base = simulate.PumpParameters.from_toml(config) if config else simulate.PumpParameters()
    if not sets:
        return base
    changes: dict[str, float] = {}
    for text in sets:
        name, value = _assignment(text)
        try:
            changes[name] = float(value)
        except ValueError:
            raise UserError(f"--set {name}: {value!r} is not a number") from None
    return simulate.PumpParameters.from_dict({**base.to_dict(), **changes}, source="--set")


def add_signal_options(ap: argparse.ArgumentParser) -> None:
    """--fs, --duration and --harmonics: the sampled signals and the kept orders."""
    ap.add_argument(
        "--fs",
        type=float,
        default=20000.0,
        metavar="HZ",
        help="sampling rate of signals.csv and Fig. 7 [Hz] (default: 20000)",
    )
    ap.add_argument(
        "--duration",
        type=float,
        default=1.0,
        metavar="S",
        help="length of signals.csv [s] (default: 1.0)",
    )
    ap.add_argument(
        "--harmonics",
        type=int,
        default=200,
        metavar="N",
        help="highest shaft order kept [1]; only multiples of n are non-zero; "
        "N omega / 2 pi must stay below fs / 2 (default: 200)",
    )
