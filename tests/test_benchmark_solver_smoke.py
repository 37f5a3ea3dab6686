"""benchmarks.solver runs end to end on a tiny record (no timing assertions)."""

from __future__ import annotations

import simulate
from benchmarks import solver


def test_benchmark_runs_and_both_solvers_agree_on_a_short_record():
    # 10 ms at 20 kHz (200 samples): about 0.4 s of Radau integration.
    result = solver.run_benchmark(duration=0.01, fs=20000.0, harmonics=400, repeats=1)
    assert result["samples"] == 200
    assert result["steady_state_s"] > 0 and result["time_domain_s"] > 0
    assert set(result["displacement_error"]) == set(simulate.POINTS)
    # Started on the periodic orbit, the two solutions agree in displacement to the series'
    # truncation error at 400 harmonics (about 4e-4 at P6 over 1 s; the issue asks 1e-3).
    assert max(result["displacement_error"].values()) < 1e-3
    # The acceleration tail decays slowly with the order, so more harmonics must bring the
    # series closer to the integrator at every point.
    for name in simulate.POINTS:
        assert result["acceleration_error_reference"][name] < result["acceleration_error"][name], (
            name
        )
    text = solver.report(result)
    assert "speed-up" in text and "P7_z" in text
