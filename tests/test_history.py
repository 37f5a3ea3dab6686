"""Histories in the generator ([history], simulate.dataset.history): off by default and then
changing nothing; on, each unit's life over operating hours, reproducible and resumable."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from pipelines import generate as cli
from pipelines.cli import run
from simulate.dataset import build_config, generate, load_config, make_plan, read_dataset
from simulate.dataset.history import wear_factor
from simulate.dataset.store import config_hash

LIFE = """
fs = 5000.0
duration = 0.2
harmonics = 98
shard_size = 3
[units]
count = 2
[operating_points]
count = 2
[noise]
snr_db = [20.0]
[history]
recordings = 6
life_hours = 1000.0
life_spread = 0.4
shape = [1.0, 2.5]
span = 1.5
operating_point = "draw"
"""


@pytest.fixture
def life_config(tmp_path):
    path = tmp_path / "life.toml"
    path.write_text(LIFE)
    return path


def _files(manifest):
    return {f["name"]: f["sha256"] for f in manifest["files"]}


def test_a_disabled_history_changes_neither_the_config_hash_nor_the_plan():
    cfg = load_config()
    assert cfg.raw["history"]["recordings"] == 0 and cfg.raw["history"]["hours"] == []
    without = build_config({k: v for k, v in cfg.raw.items() if k != "history"})
    # The hash is what the part files carry: equal hashes and plans are equal files.
    assert config_hash(cfg) == config_hash(without)
    small = cfg.with_overrides(recordings_per_grade=1)
    small_without = without.with_overrides(recordings_per_grade=1)
    assert make_plan(small).shards == make_plan(small_without).shards
    assert "[history]" in cfg.to_toml() and "[history]" not in cfg.to_toml(identity=True)


def test_print_config_shows_the_history_keys_and_feeds_back(life_config, tmp_path, capsys):
    assert cli.main(["--print-config"]) == 0
    printed = tomllib.loads(capsys.readouterr().out)
    assert set(printed["history"]) == {
        "recordings",
        "life_hours",
        "life_spread",
        "shape",
        "span",
        "spacing",
        "hours",
        "operating_point",
    }
    assert cli.main(["--config", str(life_config), "--print-config"]) == 0
    again = tmp_path / "again.toml"
    again.write_text(capsys.readouterr().out)
    assert config_hash(load_config(again)) == config_hash(load_config(life_config))


def test_each_life_follows_its_law_from_commissioning_to_beyond_the_limit(life_config, tmp_path):
    man = generate(load_config(life_config), tmp_path / "d", workers=1)
    table, _ = read_dataset(tmp_path / "d")
    limit = man["limit_factor"]
    assert len(table) == 12 and man["roles"] == {"baseline": 2, "test": 10}
    for _, unit in table.groupby("unit_id"):
        unit = unit.sort_values("hours")
        first = unit.iloc[0]
        assert first.hours == 0 and first.role == "baseline" and first.wear_factor == 1.0
        assert first.operating_point == 0
        life = unit.life_hours.iloc[0]
        assert (unit.life_hours == life).all()
        # even spacing over [0, span L]
        assert np.allclose(unit.hours, np.linspace(0, 1.5 * life, 6))
        f = unit.wear_factor.to_numpy()
        assert np.all(np.diff(f) > 0)  # wear grows
        # ln f / ln f_lim = (h / L)^p with one p per unit, within [1, 2.5]
        later = unit.iloc[1:]
        p = np.log(np.log(later.wear_factor) / math.log(limit)) / np.log(later.hours / life)
        assert np.allclose(p, p.iloc[0], rtol=1e-9) and 1.0 <= p.iloc[0] <= 2.5
        assert (unit.beyond_limit == (unit.wear_factor >= limit)).all()
        for _, row in unit.iterrows():
            g = next(g for g in man["grades"] if g["name"] == row.grade)
            assert g["low"] <= row.wear_factor < g["high"]
    assert {"hours", "life_hours"} <= set(table.columns)


def test_a_life_is_the_same_serial_parallel_and_resumed(life_config, tmp_path):
    cfg = load_config(life_config)
    ref = generate(cfg, tmp_path / "serial", workers=1)
    par = generate(cfg, tmp_path / "parallel", workers=2)
    assert _files(ref) == _files(par) and ref["identity"] == par["identity"]
    calls = []

    def die(shard, rows):
        calls.append(shard.name)
        if len(calls) == 2:
            raise KeyboardInterrupt  # as if killed after two shards were written

    with pytest.raises(KeyboardInterrupt):
        generate(cfg, tmp_path / "run", workers=1, on_shard=die)
    out = generate(cfg, tmp_path / "run", workers=1)
    assert out["identity"] == ref["identity"]


def test_given_hours_are_used_for_every_unit(tmp_path):
    text = LIFE.replace("recordings = 6", "hours = [0.0, 100.0, 5000.0]")
    (tmp_path / "h.toml").write_text(text)
    cfg = load_config(tmp_path / "h.toml")
    plan = make_plan(cfg)
    assert plan.n_recordings == 6
    hours = sorted({it.hours for s in plan.shards for it in s.items})
    assert hours == [0.0, 100.0, 5000.0]


def test_wear_factor_law():
    assert wear_factor(0.0, 1000.0, 1.5, 8.0, 1e4) == 1.0
    assert wear_factor(1000.0, 1000.0, 1.5, 8.0, 1e4) == pytest.approx(8.0, rel=1e-12)
    assert wear_factor(500.0, 1000.0, 1.0, 8.0, 1e4) == pytest.approx(math.sqrt(8.0))
    capped = wear_factor(1e9, 1000.0, 1.0, 8.0, 1e4)  # capped inside the top grade [8, 1e4)
    assert capped < 1e4 and capped == pytest.approx(1e4, rel=1e-15)


@pytest.mark.parametrize(
    "text, message",
    [
        ("[history]\nrecordings = -1\n", "history.recordings"),
        ("[history]\nrecordings = 1\n", "at least 2 recordings"),
        ("[history]\nrecordings = 3\nlife_hours = 0.0\n", "history.life_hours"),
        ("[history]\nrecordings = 3\nshape = [2.0, 1.0]\n", "history.shape"),
        ("[history]\nhours = [5.0, 10.0]\n", "history.hours"),
        ("[history]\nrecordings = 3\nspacing = 'log'\n", "history.spacing"),
        ("[history]\nrecordings = 3\noperating_point = 'all'\n", "history.operating_point"),
        ("[history]\nlife = 3\n", "history.life"),
    ],
)
def test_bad_history_keys_exit_2_naming_the_key(tmp_path, capsys, text, message):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    assert run(cli.main, ["--config", str(cfg), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not out.exists()
