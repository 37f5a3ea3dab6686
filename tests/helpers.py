"""What the models tests share (not a test module): a tiny recording table, and
recordings of one pump unit as the generator makes them.

``tiny_table`` (pytest puts this folder on ``sys.path``: ``from helpers import ...``)
follows the dataset format of the generator:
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
from simulate.dataset import load_config
from simulate.dataset.config import build_config
from simulate.dataset.plan import draw_unit
from simulate.dataset.synth import ChannelSynth, channel_rows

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


# ------------------------------------------------- one pump unit, as the generator --
# 10 kHz for 0.5 s with shaft orders up to 196 (the default band: 28 piston orders), which
# keeps every twin calibration near a second on one core (tests/test_models_twin.py).
CH7 = simulate.DEFAULT_CHANNELS
CH3 = ("P1_x", "P4_y", "P7_z")
FS, DUR, TOP = 10000.0, 0.5, 196
OP_A = (152.0, 6.2e6, 0.5e6)  # calibration: omega [rad/s], p1 [Pa], dp [Pa]
OP_B = (157.3, 7.1e6, 0.7e6)  # held out


def unit_params(seed: int, tolerance: float = 0.02) -> simulate.PumpParameters:
    cfg = load_config().with_overrides(seed=seed)
    raw = dict(cfg.raw)
    raw["units"] = dict(raw["units"], tolerance=tolerance)
    return draw_unit(build_config(raw), 0)


def recording(params, op, f, phi, snr, *, course="real", channels=CH7, seed=0, fs=FS, duration=DUR):
    """Acceleration [m/s^2] of ``params`` at ``op`` with wear ``f``, as the generator makes it."""
    omega, p1, dp = op
    p = simulate.swash_plate_wear(params.replace(omega=omega, p1=p1, dp=dp), f)
    orders = np.arange(0, TOP + 1, p.n)
    X = simulate.harmonic_amplitudes(p, orders, course=course)
    synth = ChannelSynth(omega, fs, int(round(fs * duration)), orders)
    A = synth.amplitudes(X, channel_rows(p, channels), phi)
    x = synth.evaluate(A).astype(np.float32)
    if math.isfinite(snr):
        rms = np.sqrt(0.5 * np.sum(np.abs(A[1:]) ** 2, axis=0))
        noise = np.random.default_rng(seed).standard_normal(x.shape)
        x = x + (noise * rms * 10 ** (-snr / 20)).astype(np.float32)
    return {"channels": {c: x[:, i] for i, c in enumerate(channels)}, "fs": fs, "name": f"f={f:g}"}


#: The tiny generator design of the tests: 2 units x 1 operating point x 1 recording per grade,
#: 0.2 s at 5 kHz with shaft orders up to 98 (the top below fs/2 at every drawn speed), which
#: generates in about a second on one core. ``tiny_config`` changes what a test needs.
TINY_CONFIG: dict = {
    "recordings_per_grade": 1,
    "fs": 5000.0,
    "duration": 0.2,
    "harmonics": 98,
    "units": {"count": 2},
    "operating_points": {"count": 1},
}


def tiny_config(path=None, **changes) -> str:
    """The TOML of ``TINY_CONFIG`` with ``changes`` (a table's keys merged into it, ``None``
    removes a key); written to ``path`` too if given."""
    import tomli_w

    raw = {k: dict(v) if isinstance(v, dict) else v for k, v in TINY_CONFIG.items()}
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(raw.get(key), dict):
            raw[key] |= value
        elif value is None:
            raw.pop(key, None)
        else:
            raw[key] = value
    text = tomli_w.dumps(raw)
    if path is not None:
        path.write_text(text)
    return text


def cli(module, args) -> int:
    """Run a ``pipelines`` command as the console does (``pipelines.cli.run``): its exit code,
    user errors as one line on stderr; arguments may be paths or numbers."""
    from pipelines.cli import run

    return run(module.main, [str(a) for a in args], prog=module.__name__)
