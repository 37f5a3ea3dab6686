"""python -m pipelines.limit: prints the limit values, writes its figures, exits 2 on bad input."""

from __future__ import annotations

import json

import pytest

from pipelines.cli import run
from pipelines.limit import PROG, main

PNG = b"\x89PNG\r\n\x1a\n"


def test_cli_prints_limits_and_writes_figures(tmp_path, capsys):
    out = tmp_path / "limit"
    assert run(main, ["--points", "P4,P7", "--out", str(out)], PROG) == 0
    text = capsys.readouterr().out
    lines = {ln.split()[0]: ln.split() for ln in text.splitlines() if ln.strip()}
    # P4 settles at 4, P7 at 8 (simulate.limit.limit_factor per point); overall 8 with
    # C_Sw = 8 * 1.86e6 and K_Sw = 8 * 4.3e7.
    assert lines["P4"][2] == "4" and lines["P7"][2] == "8"
    assert lines["overall"][1:4] == ["8", "1.488e+07", "3.44e+08"]
    for name in ("limit_measure.png", "limit_trajectories.png"):
        assert (out / name).read_bytes()[:8] == PNG
    summary = json.loads((out / "limit.json").read_text())
    assert summary["limit_factor"] == 8.0 and summary["per_point"]["P4"]["factor"] == 4.0
    assert summary["bracket"] == [4.0, 16.0]


@pytest.mark.parametrize(
    "argv",
    [
        ["--points", "P1,P9"],
        ["--points", ""],
        ["--tol", "abc"],
        ["--tol", "0"],
        ["--tol", "-1"],
        ["--config", "missing.toml"],
        ["--trajectory-factors", "0.5"],
        ["--no-such-option"],
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, argv):
    assert run(main, [*argv, "--out", str(tmp_path / "o")], PROG) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(PROG) and "\n" not in err
    assert not (tmp_path / "o").exists()


def test_bad_config_content_names_the_file(tmp_path, capsys):
    cfg = tmp_path / "pump.toml"
    cfg.write_text("K_Sw = -1.0\n")
    assert run(main, ["--config", str(cfg), "--out", str(tmp_path / "o")], PROG) == 2
    err = capsys.readouterr().err
    assert "pump.toml" in err and "K_Sw" in err
