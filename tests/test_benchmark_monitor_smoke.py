"""benchmarks.monitor and benchmarks.change on made-up readings: what they compute is what
their docstrings say (no timing, no twin: the figures come from python -m benchmarks.*)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks import change, monitor


def _unit(rng, life, shape, sd=0.03):
    h = np.linspace(0, 1.2 * life, 30)
    f = np.exp(math.log(8) * (h / life) ** shape)
    est = f * np.exp(sd * rng.standard_normal(h.size))
    est[0] = 1.0
    half = 1.645 * math.hypot(sd, 0.01)
    rows = [
        {
            "hours": float(hh),
            "factor": float(e),
            "interval": [float(e * math.exp(-half)), float(e * math.exp(half))],
            "true_factor": float(ff),
            "life_hours": life,
        }
        for hh, e, ff in zip(h, est, f, strict=True)
    ]
    return {"unit": 0, "limit_factor": 8.0, "max_factor": 1e4, "readings": rows}


def test_the_evaluation_scores_the_forecast_and_the_naive_peer_against_the_truth():
    rng = np.random.default_rng(3)
    units = [_unit(rng, 1000 * math.exp(0.3 * rng.standard_normal()), rng.uniform(1, 2))]
    units += [_unit(rng, 2000.0, 1.5) for _ in range(5)]
    e = monitor.evaluate(units, 0.5, 8.0)
    assert e["units"] == 6 and e["forecasts"] + e["no_forecast"] == 6
    # Readings as the twin gives them at 20 dB (3 % in ln f): the power law recovers the
    # hours left to ~10 % (tests/test_monitor.py), the two-point line to ~30 %.
    assert e["median_error"] < 0.2 and e["naive_median_error"] > e["median_error"]
    timing = {"recordings": 30, "workers": 2, "monitor": 9.0, "score": 10.0}
    text = monitor.report([e], timing | {"monitor_cpu": 17.0, "score_cpu": 10.0})
    assert "| 0.5 | 6 |" in text and "ratio 0.90" in text and "17.0 s CPU" in text


def test_the_twin_life_is_where_the_true_factor_reaches_the_twins_limit():
    rng = np.random.default_rng(4)
    u = _unit(rng, 1000.0, 1.5)
    # At the dataset's limit (8) it is the life itself; a twin with limit 4 is earlier:
    # (ln 4 / ln 8)^(1/1.5) of it.
    assert monitor._twin_life(u["readings"], 8.0, 8.0) == pytest.approx(1000.0, rel=1e-9)
    assert monitor._twin_life(u["readings"], 4.0, 8.0) == pytest.approx(
        1000.0 * (math.log(4) / math.log(8)) ** (1 / 1.5), rel=1e-9
    )


def test_the_rms_rule_peer_reads_a_quarter_change_of_the_level():
    rng = np.random.default_rng(5)
    x = rng.standard_normal(4000)
    base = {"channels": {"a": x}, "fs": 1000.0}
    same, worst = change.rms_rule(base, {"channels": {"a": 1.1 * x}, "fs": 1000.0})
    assert not same and worst == pytest.approx(20 * math.log10(1.1))
    louder, _ = change.rms_rule(base, {"channels": {"a": 1.3 * x}, "fs": 1000.0})
    assert louder
