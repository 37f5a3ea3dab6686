"""``python -m benchmarks.change``: the change detector on the real recordings of issue 17.

    python -m benchmarks.change [--realdata DIR] [--channels accelerometers|all]

The cases (``tests/test_realdata_change.py`` asserts the same verdicts): the centrifugal
pump of ``centrifugal_pump_cavitation`` (6400 Hz, ch0-ch3 accelerometers, ch4 a microphone)
with healthy run 1 as the commissioning recording at each set point (1000 rpm: run 2
healthy, six cavitation recordings; 700 and 1200 rpm: full cavitation); the CWRU bearing
rig (1797 rpm) with the first half of the normal recording (48 kHz) as commissioning, its
second half and the eight seeded faults (12 and 48 kHz). The set point is the starting
value of the speed.

Beside ``models.change.ChangeDetector`` (1 % false alarms), the peer: the overall RMS of each
channel against the commissioning recording's, "changed" when some channel moves by more
than 25 % (2 dB; a change of a quarter of the level is the usual significant change of
vibration monitoring, e.g. ISO 20816-1). Each file's verdict, score, p-value and seconds.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipelines.cli import UserError, run

PROG = "python -m benchmarks.change"
ROOT = Path(__file__).resolve().parents[2] / "shared" / "realdata"
PUMP_CASES = (
    (1000, "06_1_s1000_healthy", "06_2_s1000_healthy", False),
    *(
        (1000, "06_1_s1000_healthy", n, True)
        for n in (
            "07_1_s1000_cavitation25",
            "08_1_s1000_cavitation50",
            "08_2_s1000_cavitation50",
            "09_1_s1000_cavitation75",
            "10_1_s1000_cavitation100",
            "10_2_s1000_cavitation100",
        )
    ),
    (700, "01_1_s700_healthy", "05_1_s700_cavitation100", True),
    (1200, "11_1_s1200_healthy", "15_1_s1200_cavitation100", True),
)
FAULTS = (
    "1797_B_7_DE12",
    "1797_B_7_DE48",
    "1797_IR_7_DE12",
    "1797_IR_7_DE48",
    "1797_IR_14_DE12",
    "1797_IR_21_DE12",
    "1797_ORat6_7_DE12",
    "1797_ORat6_7_DE48",
)


def rms_rule(base: dict, later: dict, threshold_db: float = 2.0) -> tuple[bool, float]:
    """The peer: the largest change of a channel's overall RMS [dB], changed above 2 dB."""
    worst = 0.0
    for c, x in base["channels"].items():
        if c in later["channels"]:
            a = float(np.std(x))
            b = float(np.std(later["channels"][c]))
            worst = max(worst, abs(20 * math.log10(b / a)))
    return worst > threshold_db, worst


def cases(root: Path, channels: str):
    """(name, commissioning, later, speed [Hz], expected changed) of every case."""
    from features.readers import read_recording

    pick = ("ch0", "ch1", "ch2", "ch3") if channels == "accelerometers" else None

    def pump(name):
        rec = read_recording(root / "centrifugal_pump_cavitation" / f"{name}.dat.gz")
        chans = {c: v for c, v in rec.channels.items() if pick is None or c in pick}
        return {"channels": chans, "fs": rec.fs, "name": name}

    for rpm, base, later, expected in PUMP_CASES:
        yield f"{later} (vs {base})", pump(base), pump(later), rpm / 60, expected
    cw = root / "cwru_bearing_npz"

    def bearing(name):
        fs = 12000.0 if name.endswith("DE12") else 48000.0  # the normal file is 48 kHz
        rec = read_recording(cw / f"{name}.npz.gz", fs=fs)
        return {"channels": {c: rec.channels[c] for c in ("DE", "FE")}, "fs": fs, "name": name}

    normal = bearing("1797_Normal")
    n = next(iter(normal["channels"].values())).size // 2
    first = {"channels": {c: v[:n] for c, v in normal["channels"].items()}, "fs": 48000.0}
    second = {"channels": {c: v[n:] for c, v in normal["channels"].items()}, "fs": 48000.0}
    yield "1797_Normal, second half (vs first half)", first, second, 1797 / 60, False
    for name in FAULTS:
        yield f"{name} (vs normal, first half)", first, bearing(name), 1797 / 60, True


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--realdata", type=Path, default=ROOT)
    p.add_argument("--channels", choices=("accelerometers", "all"), default="accelerometers")
    args = p.parse_args(argv)
    if not (args.realdata / "centrifugal_pump_cavitation").is_dir():
        raise UserError(f"--realdata {args.realdata}: the real recordings are not there")
    from models import ChangeDetector

    print("| recording | truth | detector | score | p-value | changed most | s | RMS rule (2 dB) |")
    print("|---|---|---|---|---|---|---|---|")
    fitted: dict[int, ChangeDetector] = {}
    right = peer_right = n = 0
    t_det = t_peer = 0.0
    for name, base, later, hz, expected in cases(args.realdata, args.channels):
        key = id(base)
        if key not in fitted:
            fitted[key] = ChangeDetector().fit(base, shaft_hz=hz)
        t0 = time.perf_counter()
        res = fitted[key].score(later, shaft_hz=hz)
        dt = time.perf_counter() - t0
        t_det += dt
        t0 = time.perf_counter()
        peer, worst = rms_rule(base, later)
        t_peer += time.perf_counter() - t0
        top = res.changed_most[0]
        n += 1
        right += res.changed == expected
        peer_right += peer == expected
        print(
            f"| {name} | {'change' if expected else 'no change'} | "
            f"{'changed' if res.changed else 'no change'} | {res.change_score:.3g} | "
            f"{res.change_p_value:.2g} | {top.channel} {top.label} {top.change_db:+.1f} dB | "
            f"{dt:.2f} | {'changed' if peer else 'no change'} "
            f"({worst:.1f} dB) |"
        )
    print(
        f"\n{PROG} ({args.channels}): the detector right on {right} of {n}, the RMS rule on "
        f"{peer_right} of {n}; {t_det:.1f} s scoring against {t_peer:.2f} s for the RMS rule"
    )
    return 0


if __name__ == "__main__":
    sys.exit(run(main, prog=PROG))
