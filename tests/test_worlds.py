"""Generator worlds (simulate.dataset.worlds): pumps that are not exactly the twin's model."""

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from helpers import tiny_config

from pipelines import generate as cli
from pipelines.cli import run
from simulate import DOFS, POINTS, PumpParameters, assemble, steady_state, time_domain
from simulate.dataset import generate, load_config, read_dataset
from simulate.dataset.config import ConfigError
from simulate.dataset.plan import draw_unit
from simulate.dataset.synth import ChannelSynth, channel_rows
from simulate.dataset.worlds import WORLDS, world_config
from simulate.modal import state_eigenvalues
from simulate.parameters import element_wear
from simulate.points import resolve_point
from simulate.pressure import SHAPE_FIELDS
from simulate.printed import CORRECTED_ENTRIES, printed_matrices
from simulate.ripple import shaft_angle, sideband_response
from simulate.solve import harmonic_basis

DOCS = Path(__file__).resolve().parents[1] / "docs" / "dataset.md"
# A small dataset: 2 units x 2 operating points x (1 baseline + 4 grades), 0.2 s at 5 kHz,
# orders up to 91 (below fs/2 also with a ripple's sidebands at 160 rad/s).
TINY = tiny_config(
    baseline_recordings=1,
    harmonics=91,
    shard_size=3,
    operating_points={"count": 2},
    noise={"snr_db": [math.inf]},
)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "tiny.toml"
    path.write_text(TINY)
    return load_config(path)


def _make(cfg, directory, **kw):
    generate(cfg, directory, workers=kw.pop("workers", 1), **kw)
    return read_dataset(directory)


@pytest.fixture(scope="module")
def control(tiny, tmp_path_factory):
    """The tiny dataset in the default world (course per unit), noiseless."""
    return _make(tiny, tmp_path_factory.mktemp("control"))[0]


def _params(row):
    """The ``PumpParameters`` stored in a dataset row."""
    return PumpParameters.from_dict(
        {k: row[k] for k in PumpParameters().to_dict()} | {"n": int(row["n"])}
    )


def _signals(df, channel):
    return np.stack(df[channel].to_numpy()).astype(float)


# ----------------------------------------------------------------- course --
def test_course_is_drawn_once_per_unit_and_no_other_draw_changes(tiny, control, tmp_path):
    assert tiny.raw["course_draw"] == "unit"  # the default: no pump switches course
    assert control.groupby("unit_id").course.nunique().eq(1).all()
    rec = _make(world_config(tiny, {"course_draw": "recording"}), tmp_path / "rec")[0]
    # The per-recording stream still draws its course: every other draw is the same.
    for col in ("wear_factor", "start_angle", "snr_db", "K_Sw", "omega", "p1"):
        np.testing.assert_array_equal(rec[col], control[col])
    assert rec.groupby("unit_id").course.nunique().max() == 2  # it does switch per recording
    same = (rec.course == control.course).to_numpy()
    assert 0 < same.sum() < len(rec)
    np.testing.assert_array_equal(_signals(rec[same], "P7_z"), _signals(control[same], "P7_z"))
    assert not np.array_equal(_signals(rec[~same], "P7_z"), _signals(control[~same], "P7_z"))


def test_course_per_operating_point_is_recorded_in_the_manifest(tiny, tmp_path):
    cfg = world_config(tiny, {"course_draw": "operating_point", "units.count": 3})
    df, manifest = _make(cfg, tmp_path / "op")
    assert df.groupby(["unit_id", "operating_point"]).course.nunique().eq(1).all()
    assert df.groupby("unit_id").course.nunique().max() == 2  # 6 draws: both courses occur
    by_op = {(o["unit_id"], o["op_id"]): o["course"] for o in manifest["operating_points"]}
    for (u, o), grp in df.groupby(["unit_id", "operating_point"]):
        assert by_op[(u, o)] == grp.course.iloc[0]


# ------------------------------------------------------------ shape spread --
def test_shape_tolerance_spreads_only_the_course_shape(tiny):
    wide = world_config(tiny, {"units.shape_tolerance": 0.3})
    same = world_config(tiny, {"units.shape_tolerance": 0.02})  # = units.tolerance
    for u in range(2):
        a, b, c = (draw_unit(cfg, u).to_dict() for cfg in (tiny, wide, same))
        assert a == c  # "tolerance" is units.tolerance: the default units are unchanged
        nominal = tiny.pump.to_dict()
        for name in a:
            if name in SHAPE_FIELDS:  # the same U(-1, 1), 15 times the spread
                np.testing.assert_allclose(
                    b[name] / nominal[name] - 1, 15 * (a[name] / nominal[name] - 1)
                )
            elif not name.startswith("L_C"):
                assert a[name] == b[name], name


# ------------------------------------------------------------ speed ripple --
P = PumpParameters()
ORDERS = np.arange(0, 201, P.n)


@pytest.mark.slow
def test_exact_ripple_response_is_the_time_domain_solution():
    """All sidebands solved = solve_ivp with the rippled shaft angle (started on the orbit)."""
    eps, kr, psi, fs, dur = 0.01, 1, 0.7, 20000.0, 0.02
    t = np.arange(int(fs * dur)) / fs

    def series(amplitude):
        f, X = sideband_response(P, np.arange(0, 401, P.n), amplitude, kr, psi)
        E = harmonic_basis(t, f, P.omega)
        return (E @ X).real, (E @ (X * (1j * f * P.omega)[:, None])).real

    q, qd = series(eps)
    q0, _ = series(0.0)
    td = time_domain(
        P, fs, dur, q0=q[0], qd0=qd[0], rtol=1e-7,
        shaft_angle=lambda tt: shaft_angle(tt, P.omega, eps, kr, psi),
    )  # fmt: skip

    def rel(a, b):
        a, b = a - a.mean(0), b - b.mean(0)
        return float(np.sqrt(((a - b) ** 2).sum() / (b**2).sum()))

    for p in POINTS:
        T = resolve_point(p).kinematics(P)
        # Measured 1e-4 at worst (P3, P6): the truncation at 400 orders, as without a ripple
        # (tests/test_simulate_solve.py); the ripple itself changes the motion by 4-8 %.
        assert rel(q @ T.T, td.q @ T.T) < 5e-4
        assert rel(q0 @ T.T, q @ T.T) > 0.03


def test_no_ripple_sideband_response_is_the_steady_state():
    f, X = sideband_response(P, ORDERS, 0.0, 1, 0.4, start_angle=0.3)
    np.testing.assert_array_equal(f, ORDERS)
    ss = steady_state(P, 1000.0 * P.omega / (2 * math.pi), 2 * math.pi / P.omega, t0=0.3 / P.omega)
    # The same solves, the phase factor applied before the LU solve instead of after: round-off
    # times the condition number of the dynamic stiffness (measured 4e-11 relative at worst).
    np.testing.assert_allclose(X, ss.amplitudes * np.exp(1j * ORDERS * 0.3)[:, None], rtol=1e-9)


def _acceleration(eps, kr, model, channels=("P1_x", "P4_y", "P7_z")):
    """Acceleration (C, N) of the nominal pump, 0.2 s at 20 kHz, start angle 0, psi 0.7."""
    synth = ChannelSynth(P.omega, 20000.0, 4000, ORDERS)
    T = channel_rows(P, channels)
    if model == "exact":
        f, X = sideband_response(P, ORDERS, eps, kr, 0.7)
        return synth.evaluate_frequencies((X @ T.T) * (-((f * P.omega) ** 2))[:, None], f)
    X = steady_state(P, 20000.0, 0.2).amplitudes
    A = synth.amplitudes(X, T, 0.0)
    return synth.evaluate_at_angle(A, shaft_angle(np.arange(4000) / 20000.0, P.omega, eps, kr, 0.7))


def test_angle_domain_model_is_the_steady_state_at_the_rippled_angle():
    a = _acceleration(0.003, 1, "angle")
    theta = shaft_angle(np.arange(4000) / 20000.0, P.omega, 0.003, 1, 0.7)
    ss = steady_state(P, 20000.0, 0.2)
    E = np.exp(1j * np.outer(theta, ORDERS))
    T = channel_rows(P, ("P1_x", "P4_y", "P7_z"))
    direct = (E @ (ss.amplitudes @ T.T * (-((ORDERS * P.omega) ** 2))[:, None])).real.T
    np.testing.assert_allclose(a, direct, atol=1e-9 * np.abs(direct).max())


def test_angle_domain_model_error_is_first_order_and_the_sidebands_resonance():
    """The angle model misses how each sideband's own response differs (simulate.ripple)."""

    def rms(x):
        return np.sqrt(np.mean(x**2, axis=1))

    steady = _acceleration(0.0, 1, "exact")
    err, effect = {}, {}
    for eps in (0.0015, 0.003):
        exact = _acceleration(eps, 1, "exact")
        err[eps] = rms(_acceleration(eps, 1, "angle") - exact)
        effect[eps] = rms(exact - steady)
    # Both are first order in eps: doubling eps doubles them, up to the second order (the
    # sidebands j = +-2, relative size ~ m eps / 4 at the top orders: measured 1.3 % at most).
    np.testing.assert_allclose(err[0.003] / err[0.0015], 2.0, rtol=0.025)
    np.testing.assert_allclose(effect[0.003] / effect[0.0015], 2.0, rtol=0.025)
    # At 157 rad/s the sideband 43 of piston order 42 lies 3.7 % below the lightly damped
    # 1115 Hz mode (the order itself 6 %): the angle model misses 10-40 % of the ripple's
    # effect (measured 0.27, 0.21, 0.28 at P1_x, P4_y, P7_z), a few percent of the signal.
    ratio = err[0.003] / effect[0.003]
    assert np.all((ratio > 0.1) & (ratio < 0.4)), ratio
    assert np.all(err[0.003] / rms(steady) < 0.05)


def test_sideband_signals_are_evaluated_at_integer_and_other_frequencies():
    """The dense cumulative-product path (integer orders) and the direct one agree with the sum."""
    synth = ChannelSynth(P.omega, 5000.0, 1000, ORDERS)
    t = np.arange(1000) / 5000.0
    rng = np.random.default_rng(0)
    A = rng.standard_normal((3, 2)) + 1j * rng.standard_normal((3, 2))
    for o in (np.array([0.0, 7.0, 9.0]), np.array([0.0, 1.5, 9.25])):
        direct = sum(np.outer(A[f], np.exp(1j * o[f] * P.omega * t)).real for f in range(3))
        # cumulative product over 10 orders: round-off ~1e-14 of the amplitudes
        np.testing.assert_allclose(synth.evaluate_frequencies(A, o), direct, atol=1e-12)


def test_rippled_dataset_rows_carry_the_ripple_and_are_reproducible(tiny, tmp_path):
    cfg = world_config(tiny, "speed_ripple_0.3pct_1x")
    df = _make(cfg, tmp_path / "ripple")[0]
    assert (df.speed_ripple == 0.003).all() and (df.speed_ripple_order == 1.0).all()
    assert df.speed_ripple_phase.between(
        0, 2 * math.pi
    ).all() and df.speed_ripple_phase.nunique() == len(df)
    for _, row in df.iloc[:3].iterrows():
        params = _params(row)
        orders = np.arange(0, 92, 7)
        f, X = sideband_response(
            params, orders, 0.003, 1, row.speed_ripple_phase, start_angle=row.start_angle,
            course=row.course,
        )  # fmt: skip
        T = channel_rows(params, ("P7_z",))
        t = np.arange(1000) / 5000.0
        a = (
            harmonic_basis(t, f, params.omega) @ ((X @ T.T) * (-((f * params.omega) ** 2))[:, None])
        ).real[:, 0]
        # float32 storage: relative round-off 6e-8 of the peak.
        np.testing.assert_allclose(row.P7_z, a, atol=1e-6 * np.abs(a).max())
    angle = _make(
        world_config(cfg, {"operating_points.speed_ripple_model": "angle"}), tmp_path / "a"
    )[0]
    np.testing.assert_array_equal(angle.speed_ripple_phase, df.speed_ripple_phase)  # own stream
    assert not np.array_equal(_signals(angle, "P7_z"), _signals(df, "P7_z"))


def test_zero_ripple_and_default_world_keys_leave_the_recordings_unchanged(tiny, control, tmp_path):
    explicit = world_config(
        tiny,
        {
            "operating_points.speed_ripple": 0.0,
            "operating_points.speed_ripple_model": "angle",
            "sensors.gain": {},
            "model.gyroscopic_sign": 1,
            "units.shape_tolerance": "tolerance",
        },
    )
    df = _make(explicit, tmp_path / "same")[0]
    assert list(df.columns) == list(control.columns)  # no world columns when nothing is on
    for ch in ("P1_x", "P4_y", "P7_z"):
        np.testing.assert_array_equal(_signals(df, ch), _signals(control, ch))


# ---------------------------------------------------------------- sensors --
def test_sensor_changes_since_commissioning_apply_to_test_recordings_only(tiny, control, tmp_path):
    cfg = world_config(tiny, {"sensors.gain": {"P1_x": 1.1}, "sensors.sign": {"P4_y": -1}})
    df = _make(cfg, tmp_path / "s")[0]
    test, base = df.role == "test", df.role == "baseline"
    # float32 storage of both: relative round-off 1.2e-7 of the peak.
    tol = 2e-7 * np.abs(_signals(control, "P1_x")).max()
    np.testing.assert_allclose(
        _signals(df[test], "P1_x"), 1.1 * _signals(control[test], "P1_x"), atol=tol
    )
    np.testing.assert_array_equal(_signals(df[test], "P4_y"), -_signals(control[test], "P4_y"))
    for ch in ("P1_x", "P4_y", "P7_z"):
        np.testing.assert_array_equal(_signals(df[base], ch), _signals(control[base], ch))
    assert (df[test].P1_x_gain == 1.1).all() and (df[test].P4_y_gain == -1.0).all()
    assert (df[base].P1_x_gain == 1.0).all() and (df.P7_z_gain == 1.0).all()
    np.testing.assert_allclose(
        df[test].P1_x_clean_rms, 1.1 * control[test].P1_x_clean_rms, rtol=1e-12
    )
    everywhere = _make(world_config(cfg, {"sensors.changes_apply_to": "all"}), tmp_path / "all")[0]
    assert (everywhere.P1_x_gain == 1.1).all() and (everywhere.P4_y_gain == -1.0).all()


def test_gain_drift_is_drawn_per_recording_from_its_own_stream(tiny, control, tmp_path):
    cfg = world_config(tiny, {"sensors.drift_common_sd": 0.1})
    df = _make(cfg, tmp_path / "drift")[0]
    g = df[[f"{c}_gain" for c in tiny.channels]].to_numpy()
    assert np.all(g == g[:, :1])  # no per-channel part: one common gain per recording
    assert np.unique(g[:, 0]).size == len(df)  # baselines drift too: per recording
    assert 0.02 < np.std(np.log(g[:, 0])) < 0.3  # log-normal, SD 0.1 (20 draws)
    tol = 2e-7 * np.abs(_signals(control, "P7_z")).max() * g.max()
    np.testing.assert_allclose(_signals(df, "P7_z"), g[:, :1] * _signals(control, "P7_z"), atol=tol)
    np.testing.assert_array_equal(df.start_angle, control.start_angle)
    per_channel = _make(world_config(cfg, {"sensors.drift_channel_sd": 0.05}), tmp_path / "ch")[0]
    g2 = per_channel[[f"{c}_gain" for c in tiny.channels]].to_numpy()
    # The common part is the same draw z0 with or without the channel part, so
    # log(g2 / g) / 0.05 are the channels' own N(0, 1) draws: 140 of them, SD within 25 %.
    z = np.log(g2 / g) / 0.05
    assert np.all(np.ptp(z, axis=1) > 0) and 0.75 < np.std(z) < 1.25


def test_axis_error_reads_the_other_axis_of_the_same_point(tiny, control, tmp_path):
    along = world_config(tiny, {"sensors.axis": {"P1_x": "y"}})
    rot = world_config(tiny, {"sensors.axis": {"P1_x": {"toward": "z", "angle": 0.3}}})
    a = _make(along, tmp_path / "y")[0]
    b = _make(rot, tmp_path / "rot")[0]
    row = a[a.role == "test"].iloc[0]
    params = _params(row)
    ss = steady_state(
        params, 5000.0, 0.2, course=row.course, harmonics=91, t0=row.start_angle / row.omega
    )
    P1 = ss.point("P1")
    np.testing.assert_allclose(row.P1_x, P1[:, 1], atol=1e-6 * np.abs(P1[:, 1]).max())
    rrow = b[b.recording_id == row.recording_id].iloc[0]
    mixed = math.cos(0.3) * P1[:, 0] + math.sin(0.3) * P1[:, 2]
    np.testing.assert_allclose(rrow.P1_x, mixed, atol=1e-6 * np.abs(mixed).max())
    base = a.role == "baseline"  # the baselines read x as commissioned
    np.testing.assert_array_equal(_signals(a[base], "P1_x"), _signals(control[base], "P1_x"))


# --------------------------------------------------------------- elements --
def test_another_element_changed_after_commissioning_or_swept_below_one(tiny, tmp_path):
    cfg = world_config(
        tiny,
        {
            "wear.sweep": [
                {"element": "bearing2", "range": [1.3, 1.3]},
                {"element": "valve_plate", "range": [0.7, 0.9]},
                {"element": "separator_spring", "range": [0.8, 0.8]},
            ]
        },
    )
    df, manifest = _make(cfg, tmp_path / "el")
    units = {u["unit_id"]: u["params"] for u in manifest["units"]}
    for _, row in df.iterrows():
        u = units[row.unit_id]
        test = row.role == "test"
        assert row.wear_bearing2 == (1.3 if test else 1.0)
        assert row.K_Sh2x == pytest.approx(u["K_Sh2x"] * row.wear_bearing2, rel=1e-15)
        assert (0.7 <= row.wear_valve_plate <= 0.9) if test else row.wear_valve_plate == 1.0
        assert row.C_V == pytest.approx(u["C_V"] * row.wear_valve_plate, rel=1e-15)
        assert row.K_P == pytest.approx(u["K_P"] * (0.8 if test else 1.0), rel=1e-15)


# ------------------------------------------------------------ model structure --
@pytest.mark.parametrize("factor", [1.0, 8.0, 1e4])
def test_model_variants_are_what_they_say_and_stay_stable(factor):
    p = element_wear(PumpParameters(), "swash_plate", factor)
    S = assemble(p)
    flipped = assemble(p, gyroscopic_sign=-1)
    np.testing.assert_array_equal(flipped.G, -S.G)
    np.testing.assert_array_equal(flipped.K, S.K)
    printed = assemble(p, equations="printed")
    idx = {n: i for i, n in enumerate(DOFS)}
    changed = {(DOFS[i], DOFS[j]) for i, j in zip(*np.nonzero(printed.K != S.K), strict=True)}
    assert changed == set(CORRECTED_ENTRIES)  # only eq. (10)'s bracket
    for r, c in CORRECTED_ENTRIES:
        assert printed.K[idx[r], idx[c]] == printed_matrices(p)["K"][idx[r], idx[c]]
        assert printed.C[idx[r], idx[c]] == printed_matrices(p)["C"][idx[r], idx[c]]
    assert not np.allclose(printed.K, printed.K.T)
    # Stable as printed and flipped (largest real part -0.080 rad/s, as the model's).
    for system in (flipped, printed, assemble(p, gyroscopic_sign=-1, equations="printed")):
        assert state_eigenvalues(system).real.max() < -0.07


def test_model_worlds_change_the_recordings_where_the_structure_acts(tiny, control, tmp_path):
    gyro = _make(world_config(tiny, "gyroscopic_sign_flipped"), tmp_path / "g")[0]
    printed, manifest = _make(world_config(tiny, "eq10_as_printed"), tmp_path / "p")

    def rel(df, ch):
        d = _signals(df, ch) - _signals(control, ch)
        return np.sqrt(np.mean(d**2)) / np.sqrt(np.mean(_signals(control, ch) ** 2))

    assert rel(gyro, "P4_y") > 0.1 and rel(gyro, "P1_x") < 0.05  # G acts in y (docs/model.md)
    assert rel(printed, "P1_x") > 0.5
    assert manifest["limit_factor"] == 32.0  # measured on the printed structure
    assert [g["low"] for g in manifest["grades"]] == [1.0, 2.0, 4.0, 8.0]  # the base's grades


def test_ported_course_world_is_reproducible_from_its_rows(tiny, tmp_path):
    df = _make(world_config(tiny, "ported_course"), tmp_path / "port")[0]
    assert (df.course == "ported").all()
    row = df.iloc[0]
    params = _params(row)
    ss = steady_state(
        params, 5000.0, 0.2, course="ported", harmonics=91, t0=row.start_angle / row.omega
    )
    clean = ss.channel("P7", "z")
    np.testing.assert_allclose(row.P7_z, clean, atol=1e-6 * np.abs(clean).max())


# --------------------------------------------------------- reproducibility --
def test_serial_parallel_and_resumed_runs_are_identical_with_worlds_on(tiny, tmp_path):
    cfg = world_config(
        tiny,
        {
            "course_draw": "operating_point",
            "units.shape_tolerance": 0.1,
            "operating_points.speed_ripple": 0.002,
            "operating_points.speed_ripple_order": 2,
            "sensors.drift_common_sd": 0.05,
            "sensors.drift_channel_sd": 0.02,
            "sensors.gain": {"P7_z": 0.9},
            "model.gyroscopic_sign": -1,
            "wear.sweep": [{"element": "bearing3", "range": [0.9, 1.1]}],
            "noise.snr_db": [30.0],
        },
    )
    a = generate(cfg, tmp_path / "a", workers=1)
    b = generate(cfg, tmp_path / "b", workers=2)
    assert a["identity"] == b["identity"]
    (tmp_path / "b" / a["files"][1]["name"]).unlink()
    assert generate(cfg, tmp_path / "b", workers=1)["identity"] == a["identity"]
    printed = tmp_path / "world.toml"
    printed.write_text(cfg.to_toml())
    assert generate(load_config(printed), tmp_path / "c", workers=1)["identity"] == a["identity"]


# ------------------------------------------------------------ world configs --
def test_every_named_world_builds_and_the_docs_list_its_toml(tmp_path):
    blocks = re.findall(r"```toml\n# world: (\S+)\n(.*?)```", DOCS.read_text(), flags=re.S)
    documented = dict(blocks)
    assert set(documented) == set(WORLDS)
    for name, text in documented.items():
        path = tmp_path / f"{name}.toml"
        path.write_text(text)
        assert load_config(path).raw == world_config(None, name, keep_grades=False).raw, name


def test_world_config_refuses_unknown_keys_and_names_bad_values(tiny):
    with pytest.raises(ConfigError, match="unknown config key 'sensors.colour'"):
        world_config(tiny, {"sensors.colour": 1})
    with pytest.raises(ConfigError, match="unknown world"):
        world_config(tiny, "a pump made of cheese")


BAD = [
    ('course_draw = "shift"\n', "'course_draw' must be one of"),
    ("[units]\nshape_tolerance = 1.5\n", "'units.shape_tolerance'"),
    ("[operating_points]\nspeed_ripple = -0.1\n", "'operating_points.speed_ripple'"),
    ("[operating_points]\nspeed_ripple_order = 0\n", "'operating_points.speed_ripple_order'"),
    ('[operating_points]\nspeed_ripple_model = "fm"\n', "speed_ripple_model"),
    ("[sensors]\ndrift_common_sd = -1.0\n", "'sensors.drift_common_sd'"),
    ("[sensors]\ngain_common = 0.0\n", "'sensors.gain_common'"),
    ("[sensors]\ngain = {P9_x = 1.1}\n", "'sensors.gain.P9_x'"),
    ("[sensors]\ngain = {P1_x = -1.1}\n", "'sensors.gain.P1_x'"),
    ("[sensors]\nsign = {P4_y = 2}\n", "'sensors.sign.P4_y' must be 1 or -1"),
    ('[sensors]\naxis = {P1_x = "x"}\n', "'sensors.axis.P1_x': the axis must be one of"),
    ('[sensors]\naxis = {P1_x = {toward = "y"}}\n', "'sensors.axis.P1_x' must be an axis"),
    ('[sensors]\nchanges_apply_to = "some"\n', "'sensors.changes_apply_to'"),
    ("[model]\ngyroscopic_sign = 0\n", "'model.gyroscopic_sign' must be one of [1, -1]"),
    ('[model]\nequations = "typeset"\n', "'model.equations'"),
    ('courses = ["ported", "wavy"]\n', "courses: 'wavy' is not one of"),
    (
        '[[wear.sweep]]\nelement = "bearing2"\nrange = [0.0, 1.0]\n',
        "'wear.sweep[0].range' must be > 0",
    ),
]


@pytest.mark.parametrize("text, message", BAD)
def test_bad_world_keys_exit_2_naming_the_key(tmp_path, capsys, text, message):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    assert (
        run(
            cli.main,
            ["--config", str(cfg), "--out", str(out), "--quiet"],
            prog="pipelines.generate",
        )
        == 2
    )
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1
    assert not out.exists()


def test_shape_tolerance_and_ripple_defaults_are_documented_in_the_default_config():
    text = (
        Path(__file__).resolve().parents[1] / "simulate" / "dataset" / "default.toml"
    ).read_text()
    raw = tomllib.loads(text)
    from simulate.dataset.worlds import DEFAULTS, setting

    cfg = load_config()
    for key, value in DEFAULTS.items():
        assert setting(cfg, key) == value, key
        assert re.search(rf"^{key.split('.')[-1]}\s*=", text, flags=re.M), key
    assert raw["course_draw"] == "unit"
