"""Make docs/figures/monitor_trend.png: one simulated life, monitored to 60 % of it.

    python docs/figures/make_monitor_figure.py [OUT.png]

A one-unit dataset of histories (the benchmark's settings: 30 recordings over 1.2 of the
life, 20 dB, three operating points; seed 17), the twin calibrated on the hour-0 recording,
``models.monitor.monitor`` on the recordings up to 60 % of the life, the figure of
``pipelines.monitor`` with the true wear factor of every recording (also the later ones)
drawn over it. About a minute on 2 cores.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from benchmarks.monitor import life_config, unit_files
from features.readers import read_recordings
from models.monitor import monitor
from models.twin import calibrate
from pipelines._figures import save
from pipelines._monitor_plots import trend_figure
from simulate.dataset import generate
from simulate.support import jsonable

OUT = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).with_name("monitor_trend.png")

with tempfile.TemporaryDirectory() as tmp:
    data = Path(tmp) / "life"
    generate(life_config(1, 30, 20.0, 17), data, workers=2)
    files = unit_files(data, 0)
    recs = sorted((r for f in files for r in read_recordings(f)), key=lambda r: r.metadata["hours"])
    life = recs[0].metadata["life_hours"]
    twin = calibrate([recs[0]])
    hours = {r.metadata["recording_id"]: r.metadata["hours"] for r in recs}
    early = {k: h for k, h in hours.items() if h <= 0.6 * life}

    def read_early(path):
        return (r for r in read_recordings(path) if r.metadata["recording_id"] in early)

    res = monitor(
        files, read_early, twin=twin, workers=2, name="a simulated unit, to 60 % of its life"
    )
    fig = trend_figure(jsonable(res.to_dict()), res.forecast.curve)
    ax = fig.axes[0]
    ax.plot(
        [r.metadata["hours"] for r in recs],
        [r.metadata["wear_factor"] for r in recs],
        "x",
        color="0.45",
        ms=5,
        label=f"true wear factor (life {life:.0f} h)",
    )
    ax.legend(fontsize=7, loc="lower right")
    save(fig, OUT)
    print(f"wrote {OUT}; forecast {res.forecast.to_dict()}")
