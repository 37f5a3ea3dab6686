"""Figures of docs/features.md from the model: python docs/figures/make_features_figures.py

Every curve is computed here from simulated *acceleration* (simulate.steady_state,
noiseless or with white noise, 1 s at 20 kHz) through the features package, as a
real accelerometer recording would be. Writes features_loops.png,
features_wear.png and features_integration.png beside this file and prints the
descriptor-vs-wear table used in the documentation.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import simulate as s  # noqa: E402
from features import phase_trajectory  # noqa: E402
from simulate.support import atomic_path  # noqa: E402

HERE = Path(__file__).resolve().parent
FS = 20000.0
POINTS = (("P1", "x"), ("P4", "y"), ("P7", "z"))
FACTORS = [2.0**j for j in range(14)]  # the limit sweep 1 ... 8192
SHOWN = ("area", "area_norm", "compactness", "eccentricity", "solidity", "fourier_1")


def save(fig, name: str) -> None:
    with atomic_path(HERE / name) as tmp:
        fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)


def trajectories(factor: float):
    p = s.swash_plate_wear(s.PumpParameters(), factor)
    rec = s.steady_state(p, FS, 1.0, t0=0.05)
    f0 = p.omega / (2 * math.pi)
    return {pt: phase_trajectory(rec.channel(pt, ax), FS, f0, max_order=200) for pt, ax in POINTS}


def loops_figure(sweep) -> None:
    fig, axes = plt.subplots(2, 3, figsize=(12, 7))
    for j, (pt, ax) in enumerate(POINTS):
        for factor, style in ((1.0, "-"), (8.0, "--"), (8192.0, ":")):
            tr = sweep[factor][pt]
            label = f"wear x{factor:g}"
            axes[0, j].plot(tr.displacement * 1e9, tr.velocity * 1e6, style, lw=1, label=label)
            axes[1, j].plot(tr.velocity * 1e6, tr.acceleration * 1e3, style, lw=1, label=label)
        axes[0, j].set(
            title=f"{pt}_{ax}: displacement-velocity", xlabel="x [nm]", ylabel="v [um/s]"
        )
        axes[1, j].set(
            title=f"{pt}_{ax}: velocity-acceleration", xlabel="v [um/s]", ylabel="a [mm/s^2]"
        )
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(
        "Phase trajectories integrated from 1 s of acceleration (one averaged "
        "revolution, 7 piston cycles)"
    )
    fig.tight_layout()
    save(fig, "features_loops.png")


def wear_table(sweep) -> dict[tuple[str, str, str], np.ndarray]:
    table = {}
    for pt, _ in POINTS:
        for plane in ("xv", "va"):
            rows = [sweep[f][pt].descriptors(plane) for f in FACTORS]
            for k in rows[0]:
                table[(pt, plane, k)] = np.array([r[k] for r in rows])
    return table


def wear_figure(table) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), sharey=True)
    for j, (pt, ax) in enumerate(POINTS):
        a = axes[j]
        for k in SHOWN:
            v = table[(pt, "xv", k)]
            a.semilogx(FACTORS, 100 * (v / v[0] - 1), "o-", ms=3, lw=1, label=k)
        v = table[(pt, "va", "area")]
        a.semilogx(FACTORS, 100 * (v / v[0] - 1), "s--", ms=3, lw=1, label="area (v-a)")
        a.axvline(8, color="k", lw=0.8, ls=":")
        a.text(8.5, 0.98, "limit 8", fontsize=8, va="top", transform=a.get_xaxis_transform())
        a.set(title=f"{pt}_{ax}", xlabel="swash-plate wear factor (C_Sw, K_Sw x factor)")
        a.grid(True, which="both", lw=0.3)
    axes[0].set_ylabel("change from factor 1 [%]")
    axes[-1].legend(fontsize=8, loc="lower right")
    fig.suptitle(
        "Loop descriptors against wear (displacement-velocity plane unless noted), "
        "from noiseless acceleration"
    )
    fig.tight_layout()
    save(fig, "features_wear.png")


def integration_figure() -> None:
    p = s.PumpParameters()
    rec = s.steady_state(p, FS, 1.0)
    f0 = p.omega / (2 * math.pi)
    rng = np.random.default_rng(1)
    acc = rec.channel("P7", "z")
    noisy = acc + rng.normal(size=acc.size) * acc.std() / 10 + 0.002  # 20 dB, sensor offset
    naive = np.cumsum(noisy - noisy[:200].mean()) / FS  # time-domain integration
    tr = phase_trajectory(noisy, FS, f0, max_order=200)
    exact = rec.channel("P7", "z", "velocity")
    t = rec.t
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8))
    axes[0].plot(t, naive * 1e6, lw=0.6, label="cumulative sum of a (drifts)")
    axes[0].plot(t, (exact - exact.mean()) * 1e6, lw=0.6, label="exact v (simulator)")
    axes[0].set(xlabel="t [s]", ylabel="v [um/s]", title="Time-domain integration of P7_z")
    axes[0].legend(fontsize=8)
    theta = np.arange(tr.samples_per_rev) / tr.samples_per_rev
    ex_rev = s.steady_state(p, tr.samples_per_rev * f0, 1 / f0, t0=0.0).channel(
        "P7", "z", "velocity"
    )
    axes[1].plot(theta, (ex_rev - ex_rev.mean()) * 1e6, lw=2, alpha=0.5, label="exact v")
    axes[1].plot(theta, tr.velocity * 1e6, lw=0.8, label="synchronous average, order domain")
    axes[1].set(
        xlabel="shaft angle [rev]",
        ylabel="v [um/s]",
        title="Order-domain integration (20 dB noise + offset)",
    )
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    save(fig, "features_integration.png")


def print_table(table) -> None:
    shown = [1.0, 2.0, 4.0, 8.0, 16.0, 64.0, 8192.0]
    idx = [FACTORS.index(f) for f in shown]
    print("| point | descriptor | " + " | ".join(f"x{f:g}" for f in shown) + " |")
    print("|---|---|" + "---|" * len(shown))
    for pt, ax in POINTS:
        for plane, k in [("xv", n) for n in SHOWN] + [("va", "area")]:
            v = table[(pt, plane, k)][idx]
            cells = [f"{x:.4g}" for x in v]
            print(
                f"| {pt}_{ax} | {k}{' (v-a)' if plane == 'va' else ''} | "
                + " | ".join(cells)
                + " |"
            )


def main() -> None:
    sweep = {f: trajectories(f) for f in FACTORS}
    loops_figure(sweep)
    table = wear_table(sweep)
    wear_figure(table)
    integration_figure()
    print_table(table)


if __name__ == "__main__":
    main()
