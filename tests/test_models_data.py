"""A tiny simulated recording table in the generator's format, shared by the models tests.

Other ``test_models_*`` modules import ``tiny_table`` from here (pytest puts this
folder on ``sys.path``). The table follows the dataset format of the generator:
one row per recording, channel columns of float32 acceleration [m/s^2], ``fs``,
``omega``, labels and groups. Signals come from ``simulate.steady_state`` (0.2 s at
5 kHz, orders up to 98), so a table of a few dozen recordings takes well under a
second.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pandas as pd

import simulate
from simulate.limit import limit_factor

CHANNELS = ("P1_x", "P4_y", "P7_z")
#: Wear factors of the tiny grades (the limit factor 8 lies between the last two).
FACTORS = (1.0, 2.0, 4.0, 64.0)
GRADES = ("healthy", "mild", "moderate", "beyond")


@functools.lru_cache(maxsize=8)
def clean_signals(
    unit: int, omega: float, factor: float, fs: float, duration: float, t0: float
) -> np.ndarray:
    """Noiseless acceleration (3, N) [m/s^2] of a unit at ``omega`` [rad/s] and wear ``factor``.

    Cached: callers must not modify the returned array in place.
    """
    base = simulate.PumpParameters()
    # A unit's own realisation: +-2 % on the shell mass and the bolt stiffness.
    rng = np.random.default_rng(unit)
    p = base.replace(
        M_F=base.M_F * (1 + 0.02 * rng.standard_normal()),
        K_Box=base.K_Box * (1 + 0.02 * rng.standard_normal()),
        omega=omega,
    )
    r = simulate.steady_state(
        simulate.swash_plate_wear(p, factor), fs, duration, harmonics=98, t0=t0
    )
    return np.stack([r.channel(c.split("_")[0], c.split("_")[1]) for c in CHANNELS])


def tiny_table(
    units: int = 2,
    omegas: tuple[float, ...] = (150.0, 157.0),
    factors: tuple[float, ...] = FACTORS,
    snrs: tuple[float, ...] = (math.inf,),
    fs: float = 5000.0,
    duration: float = 0.2,
    seed: int = 0,
    baseline: bool = False,
) -> pd.DataFrame:
    """Recordings for every (unit, operating point, factor, snr), generator columns.

    ``baseline=True`` adds one as-commissioned recording (role "baseline", factor 1) per
    (unit, operating point), like the generator's ``baseline_recordings = 1``; every
    other row then has role "test".
    """
    rng = np.random.default_rng(seed)
    rows = []
    for u in range(units):
        for op, omega in enumerate(omegas):
            cells = [(g, f, s, "test") for g, f in enumerate(factors) for s in snrs]
            if baseline:
                cells.insert(0, (0, 1.0, snrs[0], "baseline"))
            for g, factor, snr, role in cells:
                t0 = round(float(rng.uniform(0, 2 * math.pi / omega)), 4)
                x = clean_signals(u, omega, factor, fs, duration, t0).copy()
                if math.isfinite(snr):
                    rms = np.sqrt(np.mean(x**2, axis=1, keepdims=True))
                    x = x + rng.standard_normal(x.shape) * rms * 10 ** (-snr / 20)
                tag = "base" if role == "baseline" else f"g{g}-s{snr}"
                row = {
                    "recording_id": f"u{u}-op{op}-{tag}",
                    "unit_id": u,
                    "operating_point": op,
                    "grade": GRADES[g % len(GRADES)],
                    "grade_index": g,
                    "beyond_limit": factor >= 8.0,
                    "wear_factor": factor,
                    "omega": omega,
                    "p1": 6.6e6,
                    "dp": 0.6e6,
                    "course": "real",
                    "snr_db": float(snr),
                    "fs": fs,
                    "seed": u,
                    "start_angle": omega * t0,
                    "duration": duration,
                }
                if baseline:
                    row["role"] = role
                row |= {c: x[j].astype(np.float32) for j, c in enumerate(CHANNELS)}
                rows.append(row)
    return pd.DataFrame(rows)


def test_tiny_table_has_the_dataset_columns_and_labels():
    t = tiny_table(units=1, omegas=(157.0,))
    assert set(CHANNELS) <= set(t.columns)
    assert len(t) == len(FACTORS)
    # 0.2 s at 5 kHz = 1000 samples per channel, stored as float32.
    assert all(v.dtype == np.float32 and v.size == 1000 for v in t["P7_z"])
    # beyond_limit follows the generator's rule: wear_factor >= the physics' limit factor.
    assert limit_factor()["limit_factor"] == 8.0
    assert t["beyond_limit"].tolist() == [f >= 8.0 for f in FACTORS]
