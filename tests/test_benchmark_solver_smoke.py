"""benchmarks.solver on a tiny record: the two solvers it times agree (no timing assertions)."""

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
    # truncation error at 400 harmonics: measured 3.6e-4 at P6 (the worst point; 1e-5 ..
    # 1e-4 elsewhere), so 1e-3 leaves a factor ~3 for the integrator's rtol. The bound can
    # fail: a series truncated at 200 harmonics misses it (2.2e-3 at P6), and so would a
    # wrong sign or term in either solver.
    assert max(result["displacement_error"].values()) < 1e-3
    # The acceleration tail decays slowly with the order, so more harmonics must bring the
    # series closer to the integrator at every point.
    for name in simulate.POINTS:
        assert result["acceleration_error_reference"][name] < result["acceleration_error"][name], (
            name
        )
    # The synthesis peers: the two former syntheses give the same 39 signals to round-off
    # (measured 4e-16 .. 8e-16 of their RMS; a wrong sign, phase or derivative factor in
    # the half-block synthesis would be O(1)), and each peer is timed.
    assert result["basis_agreement"] < 1e-12 and result["block_agreement"] < 1e-12
    for peer in ("irfft_s", "irfft_columns_s", "basis_synthesis_s", "block_synthesis_s"):
        assert result[peer] > 0, peer
    text = solver.report(result)
    assert "speed-up" in text and "P7_z" in text
    for printed in (
        "numpy irfft of its output",
        "steady_state / irfft = ",
        "former basis synthesis",
        "former block synthesis",
    ):
        assert printed in text, printed
