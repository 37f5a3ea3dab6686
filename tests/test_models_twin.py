"""models.twin: the 13-DOF model calibrated to one pump, and the wear read off it.

Recordings are made with the generator's own synthesis (``simulate.dataset.synth``) at
10 kHz for 0.5 s with shaft orders up to 196 (the default band: 28 piston orders), which
keeps every calibration near a second on one core. The unit is drawn at the population
tolerance (2 %) as the generator draws it.
"""

import gzip
import io
import json
import math
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import CH3, CH7, FS, OP_A, OP_B, TOP, recording, unit_params

import simulate
from features.readers import as_recording
from models.twin import Twin, calibrate, load_twin
from models.twin.data import order_data
from models.twin.fit import phase_and_load
from models.twin.forward import Forward, UnitMap
from simulate.dataset import load_config
from simulate.dataset.config import ConfigError, build_config
from simulate.dataset.grades import resolve_grades
from simulate.dataset.plan import draw_unit, make_plan
from simulate.parameters import geometry_residual, toleranced_fields

REALDATA = Path(
    os.environ.get("PUMPWEAR_REALDATA")
    or Path(__file__).resolve().parents[2] / "shared" / "realdata"
)


@pytest.fixture(scope="module")
def truth():
    return unit_params(3)


@pytest.fixture(scope="module")
def twin7(truth):
    """Calibrated on one noiseless as-commissioned recording at OP_A (both courses tried)."""
    return calibrate(recording(truth, OP_A, 1.0, 2.0, math.inf))


@pytest.fixture(scope="module")
def twin3(truth):
    """Three channels, 30 dB, the real course only (faster)."""
    rec = recording(truth, OP_A, 1.0, 0.7, 30.0, channels=CH3, seed=1)
    return calibrate(rec, courses=("real",))


# ------------------------------------------------------------------ forward model --
def test_unit_map_keeps_bearing_positions_consistent():
    nominal = simulate.PumpParameters()
    unit = UnitMap(nominal, toleranced_fields(nominal))
    assert len(unit.names) == 50 and "K_Sw" not in unit.names and "L_C1" not in unit.names
    u = unit.u0 + np.random.default_rng(0).normal(0, 0.02, len(unit.names))
    p = unit.params(u)
    assert geometry_residual(p) < 1e-15  # L_Cj follow L_Fj and L_CF
    assert p.delivery_start < 0  # log|x|, the sign kept
    np.testing.assert_allclose(
        [getattr(p, n) for n in unit.names], [v for v in unit.values(u).values()], rtol=1e-15
    )
    with pytest.raises(ValueError, match="per recording"):
        UnitMap(nominal, ("p1",))
    with pytest.raises(ValueError, match="derived"):
        UnitMap(nominal, ("L_C2",))


def test_jacobian_matches_differences_of_the_whole_model(truth):
    nominal = simulate.PumpParameters()
    unit = UnitMap(nominal, toleranced_fields(nominal))
    orders = np.arange(7, TOP + 1, 7)
    fwd = Forward(unit, unit.u0, CH7, orders, ("real",))
    beta = np.array([1.0, 6.4e6, 0.55e6])
    J = fwd.jacobian(155.0, 3.0, "real", beta)

    def central(j, h):
        e = np.zeros(len(unit.names))
        e[j] = h
        hi = Forward(unit, unit.u0 + e, CH7, orders, ("real",)).basis(155.0, 3.0, "real")[0]
        lo = Forward(unit, unit.u0 - e, CH7, orders, ("real",)).basis(155.0, 3.0, "real")[0]
        return (hi - lo) @ beta / (2 * h)

    for name in (
        "M_F",
        "K_Hz",
        "delta_0",
        "L_CF",
        "L_F1",
        "A",
        "ramp_width",
        "delivery_start",
        "I_Cz",
    ):
        j = unit.names.index(name)
        # Richardson-extrapolated central differences of the whole model (steps 1e-4, 5e-5):
        # truncation ~(k x h)^4 (x h the step in radians for delivery_start, k <= 196:
        # ~1e-7 relative), round-off ~eps cond(Z) / h; 1e-5 of the derivative's scale leaves
        # a margin, while an error in any term of dZ, dB, dT or dQ is O(1).
        fd = (4 * central(j, 5e-5) - central(j, 1e-4)) / 3
        assert np.abs(fd - J[:, :, j]).max() <= 1e-5 * np.abs(fd).max(), name


@pytest.mark.parametrize("course", ["real", "theoretical"])
def test_forward_model_reproduces_the_generator(truth, course):
    rec = recording(truth, OP_B, 2.5, 1.234, math.inf, course=course)
    data = order_data(as_recording(rec), CH7, 7, TOP, shaft_hz=OP_B[0] / (2 * math.pi))
    names = toleranced_fields(truth)
    unit = UnitMap(truth, names)
    fwd = Forward(unit, unit.u0, CH7, data.orders, (course,))
    A = fwd.basis(OP_B[0], 2.5, course)[0]
    beta = np.array([1.0, OP_B[1], OP_B[2] if course == "real" else 0.0])
    m = (A @ beta) * np.exp(1j * data.orders * 1.234)[:, None]
    # float32 samples: ~1e-7 relative
    assert np.abs(m.T - data.y).max() <= 1e-6 * np.abs(data.y).max()


def test_start_angle_and_load_by_projection(truth):
    unit = UnitMap(truth, ("M_F",))
    orders = np.arange(7, TOP + 1, 7)
    fwd = Forward(unit, unit.u0, CH7, orders, ("real",))
    P = fwd.basis(150.0, 1.7, "real")[0]
    phi, beta = 0.61, np.array([1.0, 5.9e6, 0.45e6])
    Y = ((P @ beta) * np.exp(1j * orders * phi)[:, None]).T
    pl = phase_and_load(P, Y, orders, 7, np.array([0.0, 0.0, truth.p0]))
    assert abs(pl.phi - phi % (2 * math.pi / 7)) < 1e-9
    # normal equations square the conditioning of the p1 and dp bases (~1e4): ~1e-8
    np.testing.assert_allclose(pl.beta, beta, rtol=1e-6)
    assert pl.cost < 1e-12 * np.sum(np.abs(Y) ** 2)
    # shifted by one piston pitch the piston orders are unchanged: the angle is modulo 2 pi/7
    Y2 = ((P @ beta) * np.exp(1j * orders * (phi + 2 * math.pi / 7))[:, None]).T
    assert abs(phase_and_load(P, Y2, orders, 7, np.array([0, 0, truth.p0])).phi - pl.phi) < 1e-9


# ---------------------------------------------------------------------- calibration --
def test_calibrated_unit_predicts_a_held_out_operating_point(truth, twin7):
    """Noiseless: the twin's prediction at OP_B is far closer than the wear effect f 1 -> 2."""

    def coefficients(params, f):
        data = order_data(
            as_recording(recording(params, OP_B, f, 0.9, math.inf)),
            CH7,
            7,
            TOP,
            shaft_hz=OP_B[0] / (2 * math.pi),
        )
        return data

    measured = coefficients(truth, 1.0)
    worn = coefficients(truth, 2.0)
    wear = np.linalg.norm(worn.y - measured.y)

    def misfit(params, log_gains):
        unit = UnitMap(params, ("M_F",))
        fwd = Forward(unit, unit.u0, CH7, measured.orders, ("real",))
        P = fwd.basis(OP_B[0], 1.0, "real")[0] * np.exp(log_gains)[None, :, None]
        pl = phase_and_load(P, measured.y, measured.orders, 7, np.array([0, 0, params.p0]))
        return math.sqrt(pl.cost)  # start angle, p1 and dp refitted, unwhitened

    calibrated = misfit(twin7.params, twin7.log_gains)
    nominal = misfit(simulate.PumpParameters(), np.zeros(7))
    # The +-2 % spread of units moves the coefficients more than the wear does (nominal >
    # wear), and calibration brings the held-out prediction well within it (the measured
    # ratio is ~0.05; 0.2 would still let f = 2 be told from f = 1 at five times the error).
    assert nominal > wear
    assert calibrated < 0.2 * wear
    # noiseless: the residual is far below the model-error floor, chi2/dof << 1
    assert max(twin7.chi2.values()) < 0.5 and not twin7.info["warnings"]
    op = twin7.operating_points[0]
    assert op["course"] == "real" and abs(op["p1"] / OP_A[1] - 1) < 0.05
    assert abs(op["shaft_hz"] * 2 * math.pi / OP_A[0] - 1) < 1e-7  # estimated, not given


def test_singular_values_say_what_the_data_determine(twin7):
    s = twin7.singular_values
    assert np.all(np.diff(s) <= 0) and s[0] > 1
    V = twin7.directions
    np.testing.assert_allclose(V.T @ V, np.eye(V.shape[1]), atol=1e-10)
    ident = twin7.identified()
    assert 0 < len(ident) < s.size  # some directions by the data, others by the prior
    assert set(twin7.sensitivity) == set(toleranced_fields(simulate.PumpParameters()))
    # the posterior is never wider than the prior (data only add information)
    J = len(twin7.free)
    assert np.all(np.sqrt(np.diag(twin7.covariance))[:J] <= twin7.prior_sd * (1 + 1e-6))


def test_default_grades_and_limit_are_the_generators(twin7):
    cfg = load_config()
    assert twin7.grades == resolve_grades(cfg, 8.0)
    assert [g.name for g in twin7.grades] == ["healthy", "mild", "moderate", "limit"]
    assert twin7.max_factor == 1e4 and twin7.limit_factor == 8.0


# ------------------------------------------------------------------- identification --
def test_noiseless_identification_at_another_operating_point(truth, twin7):
    import dataclasses

    # The inversion itself: the twin given the unit's true parameters reads f within 2 %
    # (the model alone: the commissioning reference was fitted with the calibrated ones).
    exact = dataclasses.replace(
        twin7,
        mean=np.log(np.abs([getattr(truth, n) for n in twin7.free])),
        log_gains=np.zeros(len(twin7.channels)),
    )
    for f in (1.0, 1.5, 3.0, 6.0):
        rec = recording(truth, OP_B, f, 2.9, math.inf, course="theoretical")
        est = exact.identify(rec, relative=False)
        assert abs(math.log(est.factor / f)) < 0.02, f
    # End to end, calibrated on one healthy recording at another operating point:
    for f in (1.0, 1.5, 3.0, 6.0):
        est = twin7.identify(recording(truth, OP_B, f, 2.9, math.inf, course="theoretical"))
        assert est.consistent and est.course == "theoretical"
        assert est.interval[0] <= f <= est.interval[1]
        if f <= 3.0:
            assert abs(math.log(est.factor / f)) < 0.02, f
        else:
            # At f = 6 the error is set by unit-parameter combinations that healthy
            # recordings cannot determine (they matter only once the plate is worn): 1-4 %
            # for +-2 % units; the interval holds it (docs/twin.md, "what it cannot do").
            assert abs(math.log(est.factor / f)) < 0.05, f
    assert est.grade == "moderate" and est.beyond_limit_probability < 0.05


def test_far_above_the_limit_the_interval_reaches_max_factor(truth, twin7):
    est = twin7.identify(recording(truth, OP_B, 1000.0, 0.3, 20.0, seed=4))
    assert est.consistent
    assert est.interval[1] == pytest.approx(twin7.max_factor)
    assert est.beyond_limit and est.beyond_limit_probability > 0.99
    assert est.grade == "limit"
    d = est.to_dict()
    json.dumps(d)  # plain data
    assert d["interval"][1] == pytest.approx(1e4)


def test_another_pump_is_inconsistent(twin7):
    rng = np.random.default_rng(7)
    other = simulate.PumpParameters().to_dict()
    for name in toleranced_fields(simulate.PumpParameters()):
        other[name] *= 1 + 0.10 * rng.uniform(-1, 1)
    pump = simulate.consistent_geometry(simulate.PumpParameters.from_dict(other))
    est = twin7.identify(recording(pump, OP_B, 1.0, 1.0, 20.0, seed=5))
    assert not est.consistent and est.chi2_total > 3
    assert any("does not explain" in w for w in est.warnings)


@pytest.mark.realdata
def test_real_recordings_of_other_machines_are_inconsistent(twin3):
    from features import read_recording

    recs = []
    for path in sorted((REALDATA / "centrifugal_pump_cavitation").glob("*.gz")):
        recs.append(read_recording(path, channel_map={"P1_x": "ch0", "P4_y": "ch1", "P7_z": "ch2"}))
    for path in sorted((REALDATA / "cwru_bearing_npz").glob("*DE12*.gz")):
        z = np.load(io.BytesIO(gzip.decompress(path.read_bytes())))
        g = 9.80665
        recs.append(
            {
                "channels": {"P1_x": z["DE"] * g, "P4_y": z["FE"] * g, "P7_z": z["DE"] * g},
                "fs": 12000.0,
                "name": path.name,
            }
        )
    assert len(recs) >= 10
    for rec in recs:
        est = twin3.identify(rec)
        assert not est.consistent, est.name
        assert est.warnings


# ---------------------------------------------------------------------------- errors --
def test_clear_errors(truth, twin3):
    noise = np.random.default_rng(0).standard_normal((3, 5000))
    white = {"channels": dict(zip(CH3, noise, strict=True)), "fs": FS, "name": "white.csv"}
    with pytest.raises(ValueError, match="white.csv: no shaft-synchronous content"):
        twin3.identify(white)
    with pytest.raises(ValueError, match="no shaft-synchronous content"):
        calibrate(white, courses=("real",))
    two = recording(truth, OP_B, 1.0, 0.0, 30.0, channels=("P1_x", "P4_y"))
    with pytest.raises(ValueError, match="fewer channels than the twin: missing P7_z"):
        twin3.identify(two)
    with pytest.raises(ValueError, match="missing channel.*P7_z"):
        calibrate(two, channels=CH3)
    bad_names = {"channels": {"ch0": noise[0]}, "fs": FS, "name": "raw.csv"}
    with pytest.raises(ValueError, match="raw.csv: no measurement channels"):
        calibrate(bad_names)
    with pytest.raises(ValueError, match="tolerance"):
        calibrate(two, tolerance=0.7)
    with pytest.raises(ValueError, match="free parameter 'K_Sww'"):
        calibrate(two, free=["K_Sww"])
    import pandas as pd

    with pytest.raises(ValueError, match="no rows with role == 'baseline'"):
        calibrate(pd.DataFrame({"role": ["test"], "fs": [FS]}))


# ----------------------------------------------------------------------- persistence --
def test_save_load_round_trip_and_tampered_files(truth, twin3, tmp_path):
    path = twin3.save(tmp_path / "twin.zip")
    back = load_twin(path)
    assert isinstance(back, Twin)
    for name in ("mean", "prior_sd", "log_gains", "covariance", "singular_values", "directions"):
        np.testing.assert_array_equal(getattr(back, name), getattr(twin3, name))
    assert back.params == twin3.params and back.grades == twin3.grades
    assert back.free == twin3.free and back.chi2 == twin3.chi2
    rec = recording(truth, OP_B, 2.5, 1.1, 30.0, channels=CH3, seed=9)
    a, b = twin3.identify(rec), back.identify(rec)
    assert a.factor == b.factor and a.interval == b.interval  # same numbers
    # a tampered payload is refused
    with zipfile.ZipFile(path) as zf:
        files = {n: zf.read(n) for n in zf.namelist()}
    body = json.loads(files["twin.json"])
    body["params"]["K_Hz"] *= 1.5
    files["twin.json"] = json.dumps(body).encode()
    bad = tmp_path / "tampered.zip"
    with zipfile.ZipFile(bad, "w") as zf:
        for n, d in files.items():
            zf.writestr(n, d)
    with pytest.raises(ValueError, match="tampered.zip: twin.json fails its sha256 check"):
        load_twin(bad)

    # a newer schema, an older one (no commissioning references: refused with the remedy),
    # garbage and a missing file are refused too
    def with_schema(version: int, name: str) -> Path:
        meta = json.loads(files["metadata.json"])
        meta["schema_version"] = version
        out = tmp_path / name
        with zipfile.ZipFile(out, "w") as zf:
            for n, d in (files | {"metadata.json": json.dumps(meta).encode()}).items():
                zf.writestr(n, d)
        return out

    with pytest.raises(ValueError, match="newer"):
        load_twin(with_schema(99, "newer.zip"))
    with pytest.raises(ValueError, match="older.zip: a twin of schema 1 .* calibrate it again"):
        load_twin(with_schema(1, "older.zip"))
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="junk.zip: not a pumpwear twin file"):
        load_twin(tmp_path / "junk.zip")
    with pytest.raises(ValueError, match="no such twin file"):
        load_twin(tmp_path / "absent.zip")


def test_calibration_is_reproducible(truth, twin3):
    rec = recording(truth, OP_A, 1.0, 0.7, 30.0, channels=CH3, seed=1)
    again = calibrate(rec, courses=("real",))
    np.testing.assert_array_equal(again.mean, twin3.mean)
    np.testing.assert_array_equal(again.covariance, twin3.covariance)


# ------------------------------------------------------------------------- generator --
def test_generator_config_draws_units_from_the_posterior(twin3):
    cfg = load_config().with_overrides(recordings_per_grade=1)
    raw = dict(cfg.raw)
    raw["units"] = dict(raw["units"], count=40)
    gen = twin3.generator_config(build_config(raw))
    assert gen.channels == CH3 and gen.pump == twin3.params
    assert [g.name for g in gen.explicit_grades()] == [g.name for g in twin3.grades]
    J = len(twin3.free)
    logs = np.array(
        [[math.log(abs(getattr(draw_unit(gen, u), n))) for n in twin3.free] for u in range(40)]
    )
    sd = np.sqrt(np.diag(twin3.covariance)[:J])
    z = (logs.mean(axis=0) - twin3.mean) / (sd / math.sqrt(40))
    assert np.abs(z).max() < 5  # the draws centre on the twin (5 SE of 40 draws)
    # spread: the twin's posterior, not the tolerance (a determined parameter is tighter)
    i = int(np.argmin(sd / twin3.prior_sd))
    assert logs[:, i].std() < 0.5 * twin3.prior_sd[i]
    plan = make_plan(gen)
    assert plan.limit["limit_factor"] == twin3.limit_factor
    # with no posterior the draws are those of before (the tolerance): bit-identical
    assert draw_unit(cfg, 0) == draw_unit(load_config().with_overrides(recordings_per_grade=1), 0)


def test_posterior_key_is_validated():
    raw = dict(load_config().raw)
    bad = [
        ({"names": ["M_F"], "mean": [1.0], "covariance": [[-1.0]]}, "semi-definite"),
        ({"names": ["M_F"], "mean": [1.0, 2.0], "covariance": [[1.0]]}, "mean needs 1"),
        ({"names": ["C_Sw"], "mean": [1.0], "covariance": [[1.0]]}, "units.fixed"),
        ({"names": ["nope"], "mean": [1.0], "covariance": [[1.0]]}, "not a PumpParameters"),
    ]
    for post, msg in bad:
        raw["units"] = dict(load_config().raw["units"], posterior=post)
        with pytest.raises(ConfigError, match=msg):
            build_config(raw)
    raw["units"] = dict(
        load_config().raw["units"],
        posterior={"names": ["M_F"], "mean": [math.log(13.0)], "covariance": [[0.0]]},
    )
    assert draw_unit(build_config(raw), 0).M_F == pytest.approx(13.0, rel=1e-12)
