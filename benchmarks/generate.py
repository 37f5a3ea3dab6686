"""Benchmark of the dataset generator: recordings per second and peak memory.

    python -m benchmarks.generate [--workers 2] [--scale 10] [--keep DIR]

Generates the default dataset (7 channels, 1 s at 20 kHz, noise, Parquet) at 1x
and at ``--scale`` x the number of recordings (more recordings per grade), each
in a fresh subprocess so that its peak RSS (the process and its workers,
``getrusage``) is measured on its own. Then produces a few of the same
recordings with ``simulate.time_domain`` (Radau, the independent reference,
started on the periodic orbit) over a short stretch and extrapolates its cost
to the same 1 s recordings, as the peer of the comparison.

Targets (issues 3 and 12): at least 400 recordings/s at 10x on a 2-core machine, and
peak RSS flat within 30 % from 1x to 10x. On a shared machine the wall-clock rate
depends on the other load; the CPU time of the run (the process and its workers, user
and system, imports included) does much less, so each run also prints its recordings
per CPU-second and what that is on ``--workers`` idle cores.

``--profile`` first says where the time goes: the shards of ``--profile-ops`` operating
points at 10x computed and written in this process (CPU time per phase), split into the
per-recording physics (draws, parameters, matrices, harmonic amplitudes, modes), the
synthesis of the clean signals, the noise, the rows' scalar values, the rest of the table
(float32 layout, Arrow arrays), the Parquet encoding and the write (file and sha256).
"""

from __future__ import annotations

import argparse
import importlib
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_CHILD = r"""
import json, resource, sys, time
from simulate.dataset import generate, load_config
cfg = load_config().with_overrides(recordings_per_grade=int(sys.argv[2]))
t0 = time.perf_counter()
m = generate(cfg, sys.argv[1], workers=int(sys.argv[3]), overwrite=True)
dt = time.perf_counter() - t0
own = resource.getrusage(resource.RUSAGE_SELF)
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
cpu = own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime
print(json.dumps({"rows": m["rows"], "seconds": dt, "rss_self_mb": own.ru_maxrss / 1024,
                  "rss_children_mb": kids.ru_maxrss / 1024, "cpu_seconds": cpu,
                  "bytes": sum(f["bytes"] for f in m["files"])}))
"""


def run_generator(out: Path, recordings_per_grade: int, workers: int) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, str(out), str(recordings_per_grade), str(workers)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def time_domain_peer(n: int = 2, stretch: float = 0.05) -> dict:
    """Seconds per 1 s recording with ``simulate.time_domain`` (extrapolated from ``stretch``)."""
    from simulate import POINTS, steady_state, time_domain
    from simulate.dataset import load_config, make_plan

    cfg = load_config()
    plan = make_plan(cfg)
    per = []
    for i in range(n):
        op = plan.operating_points[i]
        params = plan.units[op.unit_id].params.replace(omega=op.omega, p1=op.p1, dp=op.dp)
        orbit = steady_state(params, cfg.fs, stretch, harmonics=cfg.harmonics)
        t0 = time.perf_counter()
        r = time_domain(params, cfg.fs, stretch, q0=orbit.q[0], qd0=orbit.qd[0])
        [r.point(p) for p in POINTS]
        per.append((time.perf_counter() - t0) / stretch * cfg.duration)
    return {"recordings": n, "stretch_s": stretch, "seconds_per_recording": sum(per) / n}


#: ``--profile`` phases: (label, the attribute of ``simulate.dataset.shard`` timed, dotted
#: through the modules it imports: ``parts._Sha256File.write``). The
#: encoding writes into the part file as it goes: its phase is less the sink's writes.
PHASES = (
    ("physics per recording", "_recording"),  # draws, parameters, matrices, amplitudes, modes
    ("synthesis (clean signals)", "_clean_signals"),
    ("noise (measure_into)", "measure_into"),
    ("rows (scalar columns)", "_row"),
    ("Parquet encoding", "pq.write_table"),
    ("write (file, sha256)", "parts._Sha256File.write"),
)


def profile_phases(scale: int = 10, ops: int = 2) -> tuple[int, float, list[tuple[str, float]]]:
    """Where one process's CPU time goes: recordings, total [s] and (phase, seconds).

    The shards of ``ops`` operating points computed and written here, each phase's
    function wrapped in a timer of this process's CPU time (``time.process_time``: the
    other load of a shared machine counts less than in wall-clock time; no profiler, whose
    cost would fall on the many small calls of the physics).
    """
    from simulate.dataset import load_config, make_plan
    from simulate.dataset import shard as shard_module
    from simulate.dataset.store import config_hash, plan_data

    cfg = load_config().with_overrides(recordings_per_grade=4 * scale)
    plan = make_plan(cfg)
    pdata = plan_data(cfg, plan, config_hash(cfg))
    groups: dict[tuple[int, int], list] = {}
    for sh in plan.shards:
        groups.setdefault((sh.unit_id, sh.op_id), []).append(sh)
    chosen = list(groups.values())[:ops]
    spent = dict.fromkeys([name for _, name in PHASES] + ["_shard_table"], 0.0)
    patched = []
    for name in spent:
        owner_name, _, attr = name.rpartition(".")
        owner = _owner(shard_module, owner_name)
        patched.append((owner, attr, getattr(owner, attr)))
        setattr(owner, attr, _timed(getattr(owner, attr), spent, name))
    try:
        with tempfile.TemporaryDirectory() as tmp:
            shard_module.write_shards(cfg.raw, pdata, chosen[0][:1], tmp)  # warm: caches
            spent.update(dict.fromkeys(spent, 0.0))
            t0 = time.process_time()
            for g in chosen:
                shard_module.write_shards(cfg.raw, pdata, g, tmp)
            total = time.process_time() - t0
    finally:
        for owner, attr, original in patched:
            setattr(owner, attr, original)
    phases = [(label, spent[name]) for label, name in PHASES]
    phases[-2] = (phases[-2][0], phases[-2][1] - phases[-1][1])
    inside = sum(t for _, t in phases[:4])
    phases.insert(4, ("rest of the table (float32, Arrow)", spent["_shard_table"] - inside))
    rows = sum(len(sh.items) for g in chosen for sh in g)
    return rows, total, phases


def _owner(shard_module, dotted: str):
    """What holds a phase's function: ``shard_module`` itself (``""``), an attribute of it
    (``"pq"``), or a sibling module of ``simulate.dataset`` (``"parts._Sha256File"``)."""
    if not dotted:
        return shard_module
    first, *rest = dotted.split(".")
    if hasattr(shard_module, first):
        owner = getattr(shard_module, first)
    else:
        owner = importlib.import_module(f"simulate.dataset.{first}")
    for name in rest:
        owner = getattr(owner, name)
    return owner


def _timed(func, spent: dict[str, float], key: str):
    """``func`` adding the CPU time of each call to ``spent[key]``."""

    def timed(*args, **kwargs):
        t0 = time.process_time()
        try:
            return func(*args, **kwargs)
        finally:
            spent[key] += time.process_time() - t0

    return timed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.generate",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scale", type=int, default=10, help="the larger run has this many x rows")
    ap.add_argument("--keep", type=Path, help="keep the datasets under this directory")
    ap.add_argument("--profile", action="store_true", help="first say where the time goes")
    ap.add_argument("--profile-ops", type=int, default=2, help="operating points profiled")
    args = ap.parse_args(argv)
    if args.profile:
        rows, total, phases = profile_phases(args.scale, args.profile_ops)
        print(
            f"profile: {rows} recordings ({args.profile_ops} operating points at "
            f"{args.scale}x) in {total:.2f} CPU-s in one process = "
            f"{total / rows * 1e3:.2f} ms per recording"
        )
        for label, t in phases:
            print(f"  {label:42s} {t / rows * 1e3:6.2f} ms/rec  {t / total:6.1%}")
    root = args.keep or Path(tempfile.mkdtemp(prefix="pumpwear-bench-"))
    results = {}
    try:
        for label, rpg in (("1x", 4), (f"{args.scale}x", 4 * args.scale)):
            r = run_generator(root / label, rpg, args.workers)
            r["rate"] = r["rows"] / r["seconds"]
            r["rss_peak_mb"] = max(r["rss_self_mb"], r["rss_children_mb"])
            r["rate_cpu"] = r["rows"] / r["cpu_seconds"]
            results[label] = r
            print(
                f"{label:>4}: {r['rows']:5d} recordings in {r['seconds']:6.1f} s = "
                f"{r['rate']:6.1f} rec/s with {args.workers} workers; "
                f"{r['bytes'] / 1e6:7.1f} MB; peak RSS main {r['rss_self_mb']:.0f} MB, "
                f"largest worker {r['rss_children_mb']:.0f} MB; CPU {r['cpu_seconds']:.1f} s = "
                f"{r['rate_cpu']:.1f} rec per CPU-s ({r['rate_cpu'] * args.workers:.0f} rec/s "
                f"on {args.workers} idle cores)"
            )
            if not args.keep:
                shutil.rmtree(root / label, ignore_errors=True)
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    big = results[f"{args.scale}x"]
    small = results["1x"]
    growth = big["rss_peak_mb"] / small["rss_peak_mb"] - 1
    print(f"peak RSS growth 1x -> {args.scale}x: {growth:+.1%} (target within +-30 %)")
    peer = time_domain_peer()
    rate_td = 1.0 / peer["seconds_per_recording"]
    print(
        f"peer simulate.time_domain: {peer['seconds_per_recording']:.1f} s per 1 s recording "
        f"(extrapolated from {peer['recordings']} x {peer['stretch_s']} s, one process) = "
        f"{rate_td:.4f} rec/s"
    )
    print(
        f"ratio generator ({args.workers} workers) / time_domain (1 process): "
        f"{small['rate'] / rate_td:,.0f}x; per process: "
        f"{small['rate'] / args.workers / rate_td:,.0f}x"
    )
    print(
        f"target >= 400 rec/s at {args.scale}x: {'met' if big['rate'] >= 400 else 'NOT met'} "
        f"({small['rate']:.0f} rec/s at 1x, {big['rate']:.0f} rec/s at {args.scale}x; "
        f"CPU-bound {big['rate_cpu'] * args.workers:.0f} rec/s at {args.scale}x)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
