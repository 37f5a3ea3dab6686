"""The detectability design, simulated in memory part by part: what each recording holds.

The generator's own shards (``simulate.dataset.store.build_shard``) are built in worker
processes and reduced at once to what the benchmark needs, so that memory stays small
(1 s x 20 kHz x 7 channels is 560 kB a recording; the benchmark keeps ~10 kB):

- ``meta``: the scalar columns of each recording (labels, unit, operating point, role);
- ``absolute``: every absolute feature of ``features.FeatureExtractor`` (all groups, its
  default orders), from which each model's variant is derived;
- ``legacy``: the absolute features of the extractor's former defaults (shaft orders
  1 ... 4, sidebands +-2, piston orders 7 ... 56 with their phases): why they lost;
- ``revolutions``: the exact synchronous average of each channel at 256 samples per
  revolution (orders up to 127), the CNN's input;
- ``raw``: optionally the signals decimated by ``decimate`` (for MiniRocket).
"""

from __future__ import annotations

import copy
import io
import math
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from simulate.support import process_pool

#: Samples per revolution of the CNN's synchronous averages.
REV_SAMPLES = 256
#: The extractor's defaults before issue 9 (for the "why did 1068 features lose" rows).
LEGACY = {"shaft_orders": 4, "sidebands": 2, "piston_orders": 8, "phase_orders": 8}


@dataclass
class Design:
    meta: pd.DataFrame
    absolute: pd.DataFrame
    legacy: pd.DataFrame | None
    revolutions: np.ndarray
    raw: np.ndarray | None
    raw_fs: float | None
    seconds: float
    max_order: int  # highest shaft order of the features (the config's harmonics)
    extract_seconds: float  # the models' feature stage (order group), summed over recordings


def design_config(
    snr_db: float,
    *,
    units: int = 20,
    recordings: int = 5,
    seed: int = 20261216,
    tolerance: float = 0.02,
    operating_points: int = 3,
    fs: float = 20000.0,
    duration: float = 1.0,
    harmonics: int = 200,
):
    """The benchmark's generator config: real course, one baseline per (unit, op)."""
    from simulate.dataset import build_config, load_config

    raw = copy.deepcopy(load_config().raw)
    raw.update(
        seed=int(seed),
        recordings_per_grade=int(recordings),
        baseline_recordings=1,
        courses=["real"],
        fs=float(fs),
        duration=float(duration),
        harmonics=int(harmonics),
    )
    raw["units"] = dict(raw["units"], count=int(units), tolerance=float(tolerance))
    raw["operating_points"] = dict(raw["operating_points"], count=int(operating_points))
    raw["noise"] = dict(raw["noise"], snr_db=[float(snr_db)])
    return build_config(raw, source=f"benchmark design (SNR {snr_db} dB)")


def _shard(args):
    raw_cfg, pdata, shard, legacy, decimate = args
    from threadpoolctl import threadpool_limits

    from features import FeatureExtractor, synchronous_fit
    from features.integrate import synthesize_revolution
    from simulate.dataset.store import build_shard

    with threadpool_limits(1):
        t = pq.read_table(io.BytesIO(build_shard(raw_cfg, pdata, shard))).to_pandas()
        chans = [c for c in pdata["channels"]]
        K = int(pdata["max_order"])
        # The models' own feature stage (the order group) is what the timing counts.
        t0 = time.perf_counter()
        FeatureExtractor(groups=("order",), max_order=K).fit(t).absolute_features(t)
        dt = time.perf_counter() - t0
        absolute, _, _ = FeatureExtractor(max_order=K).fit(t).absolute_features(t)
        leg = None
        if legacy:
            leg = FeatureExtractor(max_order=K, **LEGACY).fit(t).absolute_features(t)[0]
        revs, raws = [], []
        for _, row in t.iterrows():
            x = np.stack([np.asarray(row[c], dtype=float) for c in chans])
            f = row["omega"] / (2 * math.pi)
            K = min(REV_SAMPLES // 2 - 1, int(row["fs"] / (2 * f)) - 1)
            c = synchronous_fit(x, row["fs"], f, K).coefficients
            revs.append(synthesize_revolution(c, REV_SAMPLES).astype(np.float32))
            if decimate == 1:
                raws.append(x.astype(np.float32))
            elif decimate:
                import scipy.signal

                raws.append(
                    scipy.signal.decimate(
                        x, decimate, ftype="fir", axis=-1, zero_phase=True
                    ).astype(np.float32)
                )
    meta = t[[c for c in t.columns if c not in chans]].reset_index(drop=True)
    return (
        meta,
        absolute.reset_index(drop=True),
        None if leg is None else leg.reset_index(drop=True),
        np.stack(revs),
        np.stack(raws) if raws else None,
        dt,
    )


def simulate_design(
    cfg, *, workers: int = 2, legacy: bool = False, decimate: int = 0, say=print
) -> Design:
    """Generate the design of ``cfg`` in memory and reduce each recording (module docstring)."""
    from simulate.dataset import make_plan
    from simulate.dataset.store import config_hash, plan_data

    t0 = time.perf_counter()
    plan = make_plan(cfg)
    pdata = plan_data(cfg, plan, config_hash(cfg)) | {
        "channels": list(cfg.channels),
        "max_order": cfg.harmonics,
    }
    tasks = [(cfg.raw, pdata, s, legacy, decimate) for s in plan.shards]
    if workers > 1:
        with process_pool(workers, threads=None) as ex:  # fork where it exists
            parts = list(ex.map(_shard, tasks))
    else:
        parts = [_shard(t) for t in tasks]
    meta = pd.concat([p[0] for p in parts], ignore_index=True)
    order = np.argsort(meta["recording_id"].to_numpy(), kind="stable")
    meta = meta.iloc[order].reset_index(drop=True)
    absolute = pd.concat([p[1] for p in parts], ignore_index=True).iloc[order]
    leg = pd.concat([p[2] for p in parts], ignore_index=True).iloc[order] if legacy else None
    revs = np.concatenate([p[3] for p in parts])[order]
    raw = np.concatenate([p[4] for p in parts])[order] if decimate else None
    extract = float(sum(p[5] for p in parts))
    say(
        f"  simulated {len(meta)} recordings ({plan.n_recordings} planned) in "
        f"{time.perf_counter() - t0:.1f} s; features {1e3 * extract / len(meta):.1f} ms per "
        "recording"
    )
    return Design(
        meta,
        absolute.reset_index(drop=True),
        None if leg is None else leg.reset_index(drop=True),
        revs,
        raw,
        cfg.fs / decimate if decimate else None,
        time.perf_counter() - t0,
        int(cfg.harmonics),
        extract,
    )
