"""A pump's life: the forecast of the hours to the limit (models.forecast), the monitor of one
pump (models.monitor), a fleet (models.fleet) and the command python -m pipelines.monitor.

The pump is one unit drawn at the population tolerance (tests/helpers.py: 10 kHz for 0.5 s,
three channels), its twin calibrated on its hour-0 recording; its later recordings follow
ln f = ln 8 (h / L)^p with L = 8000 h, p = 1.3, at the calibration's operating point.
"""

from __future__ import annotations

import csv
import json
import math
import os

import numpy as np
import pytest
from helpers import CH3, OP_A, cli, recording, unit_params

from features.readers import read_recordings, write_recording
from models.fleet import discover_fleet, monitor_fleet
from models.forecast import forecast_limit, naive_forecast
from models.monitor import monitor
from models.monitor_tasks import read_hours
from models.twin import calibrate
from pipelines import monitor as cli_monitor
from pipelines import score as cli_score

LIFE, SHAPE, LIMIT = 8000.0, 1.3, 8.0
HOURS = (0.0, 1000.0, 2000.0, 3000.0, 4000.0, 5000.0)


def life_factor(h: float) -> float:
    return math.exp(math.log(LIMIT) * (h / LIFE) ** SHAPE)


@pytest.fixture(scope="module")
def pump(tmp_path_factory):
    root = tmp_path_factory.mktemp("pump")
    truth = unit_params(11)
    files = []
    for i, h in enumerate(HOURS):
        rec = recording(truth, OP_A, life_factor(h), 0.3 + i, 30.0, channels=CH3, seed=20 + i)
        files.append(write_recording(root / f"r{i}.csv", rec["channels"], fs=rec["fs"]))
    with (root / "hours.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "hours"])
        for f, h in zip(files, HOURS, strict=True):
            w.writerow([f.name, h])
    twin = calibrate(next(iter(read_recordings(files[0]))), courses=("real",))
    twin.save(root / "twin.zip")
    return {"root": root, "files": files, "twin": twin, "truth": truth}


# ------------------------------------------------------------------ forecast --
def _readings(rng, life, shape, n=12, sd=0.03):
    h = np.linspace(0, 0.5 * life, n)
    y = math.log(LIMIT) * (h / life) ** shape + sd * rng.standard_normal(n)
    y[0] = 0.0
    half = 1.6448536 * math.sqrt(sd**2 + 0.01**2)
    return h, np.exp(y), np.stack([np.exp(y - half), np.exp(y + half)], axis=1)


def test_the_forecast_recovers_the_hours_left_of_a_power_law_and_covers_them():
    rng = np.random.default_rng(0)
    errors, covered = [], []
    for _ in range(25):
        life, shape = 1000 * math.exp(0.3 * rng.standard_normal()), rng.uniform(1, 2)
        h, f, iv = _readings(rng, life, shape)
        fc = forecast_limit(h, f, iv, LIMIT, max_factor=1e4, grid=(60, 200))
        truth = life - h.max()
        errors.append(abs(fc.hours_to_limit - truth) / truth)
        covered.append(fc.interval[0] <= truth <= fc.interval[1])
        assert fc.at_hours == h.max() and fc.readings == len(h) - 1
    # 11 readings to half the life at 3 % noise in ln f: ~8 % median error (measured over
    # 300 lives); 25 lives put the median within +-4 % of it.
    assert np.median(errors) < 0.15
    # Binomial(25, 0.9): 18 or fewer covered has probability 0.03.
    assert sum(covered) >= 19


def test_readings_without_growth_give_no_number_and_say_why():
    rng = np.random.default_rng(1)
    h = np.linspace(0, 100, 10)
    f = np.exp(0.01 * rng.standard_normal(10))
    fc = forecast_limit(h, f, np.stack([f * 0.97, f * 1.03], axis=1), LIMIT)
    assert fc.hours_to_limit is None and fc.interval is None
    assert "too little wear growth" in fc.reason
    one = forecast_limit([0.0, 50.0], [1.0, 1.2], [(1.0, 1.01), (1.1, 1.3)], LIMIT)
    assert one.hours_to_limit is None and "fewer than 2 readings" in one.reason
    d = fc.to_dict()
    assert set(d) >= {"hours_to_limit", "interval", "at_hours", "method", "reason"}


def test_readings_beyond_the_limit_are_censored_and_the_limit_reads_reached():
    h = np.array([0, 100, 200, 300, 400, 500.0])
    f = np.array([1.0, 1.4, 2.0, 3.0, 9e3, 9e3])
    iv = np.array([(1, 1.01), (1.35, 1.45), (1.9, 2.1), (2.8, 3.2), (40, 1e4), (60, 1e4)])
    fc = forecast_limit(h, f, iv, LIMIT, max_factor=1e4)
    assert fc.hours_to_limit == 0.0 and fc.probability_reached > 0.95


def test_the_naive_forecast_is_the_line_through_the_last_two_readings():
    assert naive_forecast([100, 200], [2.0, 4.0], 8.0) == pytest.approx(100.0)
    assert naive_forecast([100, 200], [2.0, 2.0], 8.0) == math.inf
    assert naive_forecast([100, 200], [2.0, 9.0], 8.0) == 0.0


# ------------------------------------------------------------------- monitor --
def test_monitor_orders_by_the_sidecar_hours_reads_the_trend_and_forecasts(pump):
    files = list(reversed(pump["files"]))  # given out of order
    res = monitor(
        files, read_recordings, twin=pump["twin"], hours=read_hours(pump["root"] / "hours.csv")
    )
    assert [r.hours for r in res.readings] == list(HOURS)
    assert {r.hours_source for r in res.readings} == {"sidecar"}
    assert res.readings[0].role == "commissioning" and res.readings[0].change is None
    for r, h in zip(res.readings[1:], HOURS[1:], strict=True):
        assert r.error is None and r.scores["twin_consistent"]
        f, (lo, hi) = r.wear()
        # The twin at 30 dB: its 90 % interval holds the truth (a factor-of-1.1 margin for
        # the few percent of misses a 90 % interval allows).
        assert lo / 1.1 <= life_factor(h) <= hi * 1.1
    assert res.readings[-1].change.changed  # f = 3.2 at 5000 h: the vibration changed
    fc = res.forecast
    assert fc.hours_to_limit is not None
    # From five readings up to f = 3.2: the truth (3000 h) within the 90 % interval.
    assert fc.interval[0] <= LIFE - 5000 <= fc.interval[1]
    d = res.to_dict()
    assert set(d) == {"recordings", "forecast", "pump"}
    rec = d["recordings"][1]
    for key in ("file", "hours", "changed", "change_score", "change_p_value", "changed_most"):
        assert key in rec
    assert "wear_factor" in rec and "twin_consistent" in rec
    json.dumps(d, allow_nan=False)


def test_hours_from_the_file_timestamps_when_nothing_else_gives_them(pump, tmp_path):
    for i, f in enumerate(pump["files"][:3]):
        dst = tmp_path / f.name
        dst.write_bytes(f.read_bytes())
        os.utime(dst, (1e9 + 3600 * 10 * i, 1e9 + 3600 * 10 * i))
    files = sorted(tmp_path.glob("r*.csv"))
    base = next(iter(read_recordings(pump["files"][0])))
    res = monitor(files, read_recordings, baselines=[base])
    assert [r.hours for r in res.readings] == [0.0, 10.0, 20.0]
    assert {r.hours_source for r in res.readings} == {"timestamp"}
    # No twin, no severity model: no wear reading, hence no forecast, and why.
    assert res.forecast.hours_to_limit is None and "twin" in res.forecast.reason
    assert all(r.role == "later" and r.change is not None for r in res.readings)


def test_read_hours_refuses_a_bad_table(tmp_path):
    bad = tmp_path / "h.csv"
    bad.write_text("name,when\na,1\n")
    with pytest.raises(ValueError, match="file,hours"):
        read_hours(bad)
    bad.write_text("file,hours\na,-1\n")
    with pytest.raises(ValueError, match="line 2"):
        read_hours(bad)
    bad.write_text("file,hours\na,1\na,2\n")
    with pytest.raises(ValueError, match="listed twice"):
        read_hours(bad)


# --------------------------------------------------------------------- fleet --
def test_a_fleet_is_scored_in_parallel_and_sorted_by_the_hours_left(pump, tmp_path):
    fleet = tmp_path / "fleet"
    for name, keep in (("b-late", 4), ("a-early", 3)):
        d = fleet / name
        d.mkdir(parents=True)
        for f in pump["files"][:keep]:
            (d / f.name).write_bytes(f.read_bytes())
        (d / "hours.csv").write_bytes((pump["root"] / "hours.csv").read_bytes())
        (d / "twin.zip").write_bytes((pump["root"] / "twin.zip").read_bytes())
    (fleet / "c-no-twin").mkdir()
    (fleet / "c-no-twin" / "commissioning.csv").write_bytes(pump["files"][0].read_bytes())
    (fleet / "c-no-twin" / "later.csv").write_bytes(pump["files"][2].read_bytes())
    pumps = discover_fleet(fleet)
    assert [p.name for p in pumps] == ["a-early", "b-late", "c-no-twin"]
    assert pumps[2].baselines and pumps[2].twin is None
    seen = []
    lines = monitor_fleet(pumps, read_recordings, workers=2, on_pump=seen.append)
    assert len(seen) == 3
    assert [s["pump"] for s in lines][-1] == "c-no-twin"  # no forecast: last
    left = [s["hours_to_limit"] for s in lines[:2]]
    assert all(v is not None for v in left) and left == sorted(left)
    assert lines[0]["pump"] == "b-late"  # read up to 3000 h: fewer hours left


# ----------------------------------------------------------------------- CLI --
def test_the_command_prints_the_contract_json_and_writes_its_report(pump, tmp_path, capsys):
    out = tmp_path / "report"
    args = ["--twin", pump["root"] / "twin.zip", "--hours", pump["root"] / "hours.csv"]
    assert cli(cli_monitor, [*args, "--json", "--out", out, *pump["files"]]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) == {"recordings", "forecast", "pump"}
    assert set(data["forecast"]) >= {"hours_to_limit", "interval", "at_hours", "method"}
    assert [r["hours"] for r in data["recordings"]] == list(HOURS)
    assert sorted(p.name for p in out.iterdir()) == sorted(cli_monitor.OUTPUTS)
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "http" not in html.split("<body>")[0]
    assert (out / "trend.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    saved = json.loads((out / "monitor.json").read_text())
    assert saved["format"] == cli_monitor.FORMAT and saved["forecast"] == data["forecast"]
    rows = list(csv.DictReader((out / "monitor.csv").open()))
    assert len(rows) == len(HOURS) and "change_p_value" in rows[0]


@pytest.mark.parametrize(
    "extra, message",
    [
        ([], "give the pump's --twin"),
        (["--twin", "missing.zip"], "missing.zip"),
        (["--baseline", "nothing.csv"], "nothing.csv"),
        (["--hours", "bad.csv", "--baseline", "r0"], "file,hours"),
        (["--workers", "0", "--baseline", "r0"], "--workers"),
    ],
)
def test_bad_input_exits_2_with_one_line(pump, tmp_path, capsys, extra, message):
    (tmp_path / "bad.csv").write_text("x\n1\n")
    extra = [
        str(pump["files"][0]) if a == "r0" else (str(tmp_path / a) if a.endswith("csv") else a)
        for a in extra
    ]
    code = cli(cli_monitor, [*extra, *pump["files"][1:3]])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err


def test_out_replaces_its_own_report_and_never_a_file_it_did_not_write(pump, tmp_path, capsys):
    args = ["--baseline", pump["files"][0], pump["files"][1], pump["files"][2]]
    out = tmp_path / "ours"
    assert cli(cli_monitor, [*args, "--out", out]) == 0
    assert cli(cli_monitor, [*args, "--out", out]) == 0  # its own: replaced
    assert "forecast: none" in capsys.readouterr().out  # no twin: no forecast, and why
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "report.html").write_text("my own notes")
    assert cli(cli_monitor, [*args, "--out", mine]) == 2
    assert "not written by pipelines.monitor" in capsys.readouterr().err
    assert (mine / "report.html").read_text() == "my own notes"


def test_score_with_a_baseline_adds_the_change_since_commissioning(pump, capsys):
    files = pump["files"]
    assert cli(cli_score, ["--baseline", files[0], "--json", files[1], files[5]]) == 0
    results = json.loads(capsys.readouterr().out)
    for r in results:
        assert {"changed", "change_score", "change_p_value"} <= set(r)
    assert results[1]["changed"] and results[1]["change_p_value"] < 0.01
    assert cli(cli_score, ["--baseline", files[0], files[5]]) == 0
    assert "change since commissioning" in capsys.readouterr().out
