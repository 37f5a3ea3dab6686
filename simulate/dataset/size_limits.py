"""What one generated dataset may ask for: ``LIMITS``, checked from the counts before planning.

Everything is computed from the configured counts (Python integers and floats, nothing
allocated), so a config asking for 1e12 recordings or a 1e9 s recording is refused in a
millisecond, before anything is planned or written (``docs/bad-input.md``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .config import GenerateConfig

#: What one dataset may ask for, checked (``check_size``) before anything is planned or
#: written: recordings in all, samples per channel of one recording, stored signal bytes
#: of the dataset [B] (float32), the highest shaft order, pump units, operating points
#: per unit, and the memory one worker needs for a shard [B] (its signals and the cached
#: sample-time bases). Raise them here for a machine that can take more.
LIMITS: dict[str, float] = {
    "recordings": 1_000_000,
    "samples": 10_000_000,
    "bytes": 1e12,
    "harmonics": 100_000,
    "units": 20_000,
    "operating_points": 10_000,
    "worker_bytes": 4 * 2**30,
}
#: Grades that ``wear.grades = "auto"`` gives (``simulate.dataset.grades.GRADE_NAMES``).
_AUTO_GRADES = 4
#: Bytes per sample and channel of a shard in a worker: the float64 clean signals, their
#: float32 copy, the noise, the concatenated column, its Arrow array and the Parquet page.
_SHARD_BYTES_PER_SAMPLE = 32
#: Sample-time bases (N x 2 orders, float64) a worker caches (``synth._cos_sin``).
_CACHED_BASES = 4


def _count(value: float) -> str:
    return f"{value:,.0f}" if value < 1e15 else f"{value:.3g}"


def check_size(cfg: GenerateConfig) -> None:
    """``ConfigError`` when the dataset asks for more than ``LIMITS`` (run before planning).

    Everything is computed from the configured counts (in Python integers and floats,
    without allocating anything), so ``recordings_per_grade = 1e12`` or ``duration = 1e9``
    is refused in a millisecond instead of filling the memory or the disk.
    """
    from .config import ConfigError  # the config module imports this one
    from .history import recordings as history_recordings

    r, src = cfg.raw, cfg.source
    grades = r["wear"]["grades"]
    n_grades = _AUTO_GRADES if grades == "auto" else len(grades)
    units, ops = int(r["units"]["count"]), int(r["operating_points"]["count"])
    per_op = n_grades * int(r["recordings_per_grade"]) + int(r.get("baseline_recordings", 0))
    life = history_recordings(r)  # a unit's life instead of the graded design
    recordings = units * life if life else units * ops * per_op
    per_op = life or per_op
    samples = round(float(r["fs"]) * float(r["duration"]))
    channels = len(r["channels"])
    orders = int(r["harmonics"]) // int(cfg.pump.n) + 1
    shard = min(int(r["shard_size"]), per_op)
    worker = (
        shard * channels * samples * _SHARD_BYTES_PER_SAMPLE
        + _CACHED_BASES * samples * 2 * orders * 8
    )
    checks = [
        ("units", units, "'units.count'"),
        ("operating_points", ops, "'operating_points.count'"),
        ("harmonics", int(r["harmonics"]), "'harmonics'"),
        (
            "recordings",
            recordings,
            f"the dataset's recordings (units.count {units} x history recordings {life})"
            if life
            else f"the dataset's recordings (units.count {units} x operating_points.count {ops} "
            f"x ({n_grades} grades x recordings_per_grade {r['recordings_per_grade']} + "
            f"baseline_recordings {r.get('baseline_recordings', 0)}))",
        ),
        (
            "samples",
            samples,
            f"the samples per recording (fs {r['fs']} Hz x duration {r['duration']} s)",
        ),
        (
            "bytes",
            recordings * channels * samples * 4,
            f"the dataset's size in bytes ({channels} channels x float32 samples)",
        ),
        (
            "worker_bytes",
            worker,
            f"the memory of one worker in bytes (shard_size {shard}, "
            f"{samples} samples, {orders} shaft orders)",
        ),
    ]
    for key, value, what in checks:
        if value > LIMITS[key]:
            raise ConfigError(
                f"{src}: {what} = {_count(value)} exceeds the limit "
                f"{_count(LIMITS[key])} (simulate.dataset.size_limits.LIMITS"
                f"[{key!r}]); ask for less"
            )
