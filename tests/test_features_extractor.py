"""FeatureExtractor: scikit-learn conformance, inputs, variants and bad input."""

import math

import numpy as np
import pandas as pd
import pytest
import sklearn.utils.estimator_checks as checks
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.utils.estimator_checks import parametrize_with_checks

import simulate as s
from features import FeatureExtractor, extract, feature_info
from features.naming import parse_feature_name
from features.tables import recording_table

FS = 20000.0
CHANNELS = ("P1_x", "P4_y", "P7_z")

# Numeric 2-D arrays are read as one single-channel recording per row, at the fs and
# shaft_hz hyperparameters. scikit-learn's checks use rows of 2 to 10 samples, so they run
# on a pump with one "piston" and orders 0, 1 only: 3 samples per revolution, 1 revolution.
SMALL = FeatureExtractor(
    fs=3.0,
    shaft_hz=1.0,
    n_pistons=1,
    max_order=1,
    shaft_orders=1,
    piston_orders=1,
    sidebands=0,
    min_revolutions=1,
)

EXPECTED_FAILED = {
    "check_estimators_dtypes": "its integer arrays (values 0-2, rows of 5) hold constant rows, "
    "which transform rejects as a constant signal (bad input)",
    "check_transformer_preserve_dtypes": "transform returns a pandas DataFrame (float64 "
    "columns), which has no single .dtype",
    "check_fit_idempotent": "it transforms rows of 2 samples: less than one revolution at any "
    "speed whose first order lies below Nyquist",
}


@parametrize_with_checks([SMALL], expected_failed_checks=lambda est: EXPECTED_FAILED)
def test_sklearn_compatible(estimator, check):
    check(estimator)


@pytest.mark.parametrize(
    "name",
    [
        "check_transformer_get_feature_names_out",
        "check_transformer_get_feature_names_out_pandas",
        "check_set_output_transform",
        "check_set_output_transform_pandas",
        "check_global_output_transform_pandas",
        "check_dataframe_column_names_consistency",
        "check_get_feature_names_out_error",
    ],
)
@pytest.mark.filterwarnings("ignore::UserWarning")
def test_sklearn_feature_name_checks(name):
    # Checks that parametrize_with_checks does not yield (scikit-learn runs them itself).
    getattr(checks, name)("FeatureExtractor", SMALL)


def simulated_table(snr_db=np.inf, seed=0):
    """Rows for unit 0 at two operating points, healthy (grade 0) and worn (grade 1)."""
    rng = np.random.default_rng(seed)
    rows = []
    for op, omega in enumerate((150.0, 160.0)):
        for grade, factor in enumerate((1.0, 16.0)):
            p = s.swash_plate_wear(s.PumpParameters().replace(omega=omega), factor)
            rec = s.steady_state(p, FS, 1.0, t0=rng.uniform(0, 0.1))
            row = {
                "recording_id": f"u0-op{op}-g{grade}",
                "unit_id": 0,
                "operating_point": op,
                "grade_index": grade,
                "fs": FS,
                "omega": omega,
            }
            for ch in CHANNELS:
                a = rec.channel(*ch.split("_"))
                if np.isfinite(snr_db):
                    a = a + rng.normal(size=a.size) * a.std() * 10 ** (-snr_db / 20)
                row[ch] = a.astype(np.float32)  # as the dataset stores it
            rows.append(row)
    return pd.DataFrame(rows, index=pd.Index([10, 11, 12, 13], name="row"))


@pytest.fixture(scope="module")
def table():
    return simulated_table()


@pytest.fixture(scope="module")
def features(table):
    return FeatureExtractor().fit_transform(table)


def test_table_output(table, features):
    assert list(features.index) == list(table.index)
    # 3 channels x (6 time + 14 amp + 14 rel + 5 phases + centroid + 6 bands x 2 +
    # 2 x 18 loop descriptors + 2 ratios), less the reference's phase_7 and ratios.
    assert features.shape == (4, 3 * (6 + 14 + 14 + 5 + 1 + 12 + 36 + 2) - 3)
    assert np.all(np.isfinite(features.to_numpy()))
    groups = {parse_feature_name(c).group for c in features.columns}
    assert groups == {"time", "order", "band", "trajectory", "trajectory_va", "ratio"}
    # Only piston orders by default (identical pistons excite nothing else).
    orders = {
        int(parse_feature_name(c).name.split("_")[1])
        for c in features.columns
        if parse_feature_name(c).name.startswith(("amp_", "rel_", "phase_"))
    }
    assert orders == set(range(7, 99, 7))
    assert {parse_feature_name(c).channel for c in features.columns} == set(CHANNELS)
    assert "P7_z__trajectory__area" in features.columns
    assert "P1_x__order__phase_7" not in features.columns  # zero by definition
    assert "P4_y__order__phase_7" in features.columns
    assert not any(c.startswith("P1_x__ratio") for c in features.columns)
    assert feature_info("P7_z__trajectory__area").unit == "m^2/s"
    assert feature_info("P7_z__trajectory_va__area").unit == "m^2/s^3"
    # Matches the direct computation (same code path, but checks the wiring of names).
    from features import phase_trajectory

    tr = phase_trajectory(
        table["P7_z"].iloc[2].astype(float), FS, 150.0 / (2 * math.pi), max_order=200
    )
    assert features["P7_z__trajectory__area"].iloc[2] == pytest.approx(
        tr.descriptors()["area"], rel=1e-12
    )
    # The worn rows have the larger P7 loop (+6 % from factor 1 to 16).
    area = features["P7_z__trajectory__area"].to_numpy()
    assert area[1] > 1.02 * area[0] and area[3] > 1.02 * area[2]


def test_feature_names_do_not_depend_on_data(table):
    fe = FeatureExtractor().fit(table.iloc[:1])
    out = fe.transform(table.iloc[2:])
    assert list(out.columns) == list(fe.get_feature_names_out())
    for name in out.columns:
        assert "__".join(parse_feature_name(name)) == name
        feature_info(name)  # every produced name is described


def test_scale_free_is_dimensionless(table, features):
    fe = FeatureExtractor(scale_free=True).fit(table)
    sf = fe.transform(table)
    assert set(sf.columns) < set(features.columns)
    assert all(feature_info(c).scale_free for c in sf.columns)
    # Change the unit of every channel by 4 (a power of two: the arithmetic scales
    # exactly, so even features at rounding level must not move).
    scaled = table.copy()
    for ch in CHANNELS:
        scaled[ch] = [a * np.float32(4.0) for a in table[ch]]
    np.testing.assert_allclose(
        fe.transform(scaled).to_numpy(), sf.to_numpy(), rtol=1e-12, atol=1e-300
    )
    full = FeatureExtractor().fit(table).transform(scaled)
    np.testing.assert_allclose(
        full["P7_z__trajectory__area"], 16 * features["P7_z__trajectory__area"], rtol=1e-12
    )


def _ref(name):
    ch, group, short = parse_feature_name(name)
    return f"{ch}__{group}_ref__{short}"


def test_baseline_true_keeps_absolute_features_beside_the_referenced(table, features):
    out = FeatureExtractor(baseline=True).fit_transform(table)
    # The absolute features first, unchanged, then each referenced (group <group>_ref).
    np.testing.assert_array_equal(out[list(features.columns)].to_numpy(), features.to_numpy())
    ref = out[[_ref(c) for c in features.columns]]
    assert list(out.columns) == list(features.columns) + list(ref.columns)
    assert all(feature_info(c).scale_free or feature_info(c).kind != "ratio" for c in ref.columns)
    healthy = table["grade_index"].to_numpy() == 0
    ratio = [c for c in ref.columns if feature_info(c).kind == "ratio"]
    other = [c for c in ref.columns if feature_info(c).kind != "ratio"]
    # Without as-commissioned rows: one healthy recording per unit and operating point,
    # which is its own baseline.
    np.testing.assert_allclose(ref.loc[healthy, ratio].to_numpy(), 1.0, rtol=1e-12)
    np.testing.assert_allclose(ref.loc[healthy, other].to_numpy(), 0.0, atol=1e-12)
    # A worn row is divided by the healthy row of its own operating point (row 10 for 11).
    c = "P7_z__trajectory__area"
    assert ref[_ref(c)].iloc[1] == pytest.approx(
        features[c].iloc[1] / features[c].iloc[0], rel=1e-12
    )
    assert ref[_ref(c)].iloc[3] == pytest.approx(
        features[c].iloc[3] / features[c].iloc[2], rel=1e-12
    )
    p = "P7_z__order__phase_14"
    d = features[p].iloc[3] - features[p].iloc[2]
    assert ref[_ref(p)].iloc[3] == pytest.approx(math.remainder(d, 2 * math.pi), abs=1e-12)
    with pytest.raises(ValueError, match="unit_id"):
        FeatureExtractor(baseline=True).fit(table).transform(table.drop(columns=["unit_id"]))


def test_baseline_true_uses_the_as_commissioned_rows(table, features):
    """With role == "baseline" rows, each row is referenced to one of its own unit."""
    t = table.copy()
    t["role"] = ["baseline", "test", "baseline", "test"]  # the healthy rows: as commissioned
    c = "P7_z__trajectory__area"
    a = features[c].to_numpy()
    same = FeatureExtractor(baseline=True).fit(t).transform(t)[_ref(c)].to_numpy()
    np.testing.assert_allclose(same, [1.0, a[1] / a[0], 1.0, a[3] / a[2]], rtol=1e-12)
    # At another operating point: op 0 rows to op 1's baseline and vice versa.
    other = FeatureExtractor(baseline=True, baseline_match="other_op").fit(t).transform(t)
    np.testing.assert_allclose(
        other[_ref(c)].to_numpy(), [1.0, a[1] / a[2], 1.0, a[3] / a[0]], rtol=1e-12
    )
    t1 = t[t.operating_point == 0]
    with pytest.raises(ValueError, match="other than"):
        FeatureExtractor(baseline=True, baseline_match="other_op").fit(t1).transform(t1)
    t2 = t.assign(unit_id=[0, 0, 1, 1], role=["baseline", "test", "test", "test"])
    with pytest.raises(ValueError, match="unit 1 has no baseline"):
        FeatureExtractor(baseline=True).fit(t2).transform(t2)


def test_variants_derive_from_one_absolute_computation(table, features):
    """scale_free and baseline outputs are derived from the same absolute features."""
    t = table.assign(role=["baseline", "test", "baseline", "test"])
    plain = FeatureExtractor().fit(t)
    absolute, _, meta = plain.absolute_features(t)
    for params in (
        {"scale_free": True},
        {"baseline": True},
        {"baseline": True, "baseline_match": "other_op"},
    ):
        ext = FeatureExtractor(**params).fit(t)
        np.testing.assert_array_equal(
            ext.from_absolute(absolute, meta).to_numpy(), ext.transform(t).to_numpy()
        )
    # A superset of columns (more groups) is fine; a missing feature is not.
    sub = FeatureExtractor(groups=("order",)).fit(t)
    np.testing.assert_array_equal(
        sub.from_absolute(absolute, meta).to_numpy(), sub.transform(t).to_numpy()
    )
    with pytest.raises(ValueError, match="layout"):
        plain.from_absolute(sub.absolute_features(t)[0], meta)


def test_groups_select_what_is_computed(table, features):
    out = FeatureExtractor(groups=("order", "trajectory")).fit_transform(table)
    assert {parse_feature_name(c).group for c in out.columns} == {"order", "trajectory"}
    np.testing.assert_array_equal(out.to_numpy(), features[out.columns].to_numpy())
    with pytest.raises(ValueError, match="groups"):
        FeatureExtractor(groups=("spectrum",)).fit(table)


def test_baseline_recording_at_scoring_time(table, features):
    healthy = table.iloc[[0]]
    ref = FeatureExtractor(baseline=healthy).fit(table).transform(table)
    c = "P7_z__trajectory__area"
    np.testing.assert_allclose(ref[_ref(c)], features[c] / features[c].iloc[0], rtol=1e-12)
    np.testing.assert_array_equal(ref[c], features[c])
    # The same baseline given as a mapping of channels, with fs as a hyperparameter.
    mapping = {ch: healthy[ch].iloc[0] for ch in CHANNELS}
    ref2 = (
        FeatureExtractor(baseline=mapping, fs=FS, shaft_hz=150.0 / (2 * math.pi))
        .fit(table)
        .transform(table)
    )
    np.testing.assert_allclose(ref2.to_numpy(), ref.to_numpy(), rtol=1e-12, atol=1e-12)


def test_mapping_and_extract_match_the_table(table, features):
    row = table.iloc[1]
    channels = {ch: np.asarray(row[ch], dtype=float) for ch in CHANNELS}
    f0 = row["omega"] / (2 * math.pi)
    one = extract(channels, FS, f0)
    np.testing.assert_allclose(
        one.to_numpy()[0], features.iloc[1].to_numpy(), rtol=1e-12, atol=1e-300
    )
    fe = FeatureExtractor(fs=FS, shaft_hz=f0).fit(channels)
    np.testing.assert_allclose(
        fe.transform(channels).to_numpy(), one.to_numpy(), rtol=1e-12, atol=1e-300
    )
    t = recording_table(channels, FS)
    assert math.isnan(t["omega"].iloc[0]) and t["recording_id"].iloc[0] == "recording"


def test_estimated_speed_is_reported(table, features):
    fe = FeatureExtractor().fit(table)
    est, info = fe.transform_with_info(table.drop(columns=["omega"]))
    assert info["shaft_hz_estimated"].all() and (info["speed_score"] > 0.9).all()
    np.testing.assert_allclose(info["shaft_hz"], table["omega"] / (2 * math.pi), rtol=1e-5)
    assert (info["revolutions"] >= 23).all()
    traj = [c for c in features.columns if "__trajectory" in c]
    # The estimated speed (<1e-6 relative after the phase-slope stage) leaves the loop
    # descriptors within 1e-3 (relative or absolute).
    for c in traj:
        kind = feature_info(c).kind
        a, b = est[c].to_numpy(), features[c].to_numpy()
        err = np.abs(a / b - 1) if kind == "ratio" else np.abs(a - b)
        assert np.all(err < 1e-3), c
    _, given = fe.transform_with_info(table)
    assert not given["shaft_hz_estimated"].any() and given["speed_score"].isna().all()


def test_in_a_pipeline(table):
    pipe = make_pipeline(FeatureExtractor(scale_free=True), StandardScaler())
    out = pipe.fit_transform(table)
    assert out.shape[0] == 4 and np.all(np.isfinite(out))


def _with(table, row, ch, value):
    bad = table.copy()
    bad[ch] = list(bad[ch])
    bad.at[bad.index[row], ch] = value
    return bad


def _spike(t, row, ch, value):
    return _with(t, row, ch, np.where(np.arange(20000) == 7, value, t[ch].iloc[row]))


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda t: _spike(t, 1, "P4_y", np.nan), "'u0-op0-g1', channel P4_y: 1 NaN"),
        (lambda t: _spike(t, 2, "P7_z", np.inf), "'u0-op1-g0', channel P7_z.*inf"),
        (
            lambda t: _with(t, 0, "P1_x", np.full(20000, 0.25)),
            "'u0-op0-g0', channel P1_x: .*constant",
        ),
        (
            lambda t: _with(t, 3, "P1_x", t["P1_x"].iloc[3][:100]),
            "'u0-op1-g1', channels of different lengths \\(P1_x: 100,",
        ),
        (
            lambda t: t.assign(**{c: [a[:1000] for a in t[c]] for c in CHANNELS}),
            "'u0-op0-g0', channel.*P1_x.*complete revolutions",
        ),
        (
            lambda t: t.assign(**{c: [a[::8] for a in t[c]] for c in CHANNELS}, fs=FS / 8),
            "'u0-op0-g0', channel.*P1_x.*too low for shaft order 200",
        ),
        (
            lambda t: t.assign(**{c: [a[::80] for a in t[c]] for c in CHANNELS}, fs=FS / 80),
            "'u0-op0-g0', channel.*too low for the first piston order 7",
        ),
        (lambda t: t.drop(columns=["P4_y"]), "P4_y missing"),
        (lambda t: t.assign(fs=-1.0), "'u0-op0-g0': fs must be"),
    ],
)
def test_bad_input_names_recording_and_channel(table, make, match):
    fe = FeatureExtractor().fit(table)
    with pytest.raises(ValueError, match=match):
        fe.transform(make(table))


def test_bad_input_without_recording_id(table):
    bad = _with(table, 1, "P4_y", np.full(20000, np.nan)).drop(columns=["recording_id"])
    with pytest.raises(ValueError, match="row 11, channel P4_y"):
        FeatureExtractor().fit(table).transform(bad)


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"n_pistons": 0}, "n_pistons"),
        ({"max_order": 5}, "max_order"),
        ({"channels": ["P1_x", "P1_x"]}, "distinct"),
        ({"channels": ["P9_q"]}, "P9_q"),
        ({"reference_channel": "P2_x"}, "reference_channel"),
        ({"baseline": 3}, "baseline"),
        ({"samples_per_rev": 100}, "samples_per_rev"),
        ({"shaft_hz_range": (10.0, 5.0)}, "shaft_hz_range"),
    ],
)
def test_bad_hyperparameters(table, params, match):
    with pytest.raises(ValueError, match=match):
        FeatureExtractor(**params).fit(table)


def test_mapping_needs_fs():
    with pytest.raises(ValueError, match="fs="):
        FeatureExtractor().fit({"P1_x": np.ones(10)}).transform({"P1_x": np.ones(10)})


def test_parse_feature_name():
    assert parse_feature_name("P7_z__trajectory__area") == ("P7_z", "trajectory", "area")
    for bad in ("P7_z__area", "P7_z____area", "a__b__c__d"):
        with pytest.raises(ValueError, match="not of the form"):
            parse_feature_name(bad)
    with pytest.raises(ValueError, match="unknown"):
        feature_info("P7_z__spectrum__area")


def test_reference_to_baseline_uses_one_other_healthy_recording():
    """Training rows are referenced like a scoring-time baseline: to one other recording."""
    from features import reference_to_baseline

    cols = ["P7_z__trajectory__area", "P7_z__order__phase_14"]
    feats = pd.DataFrame([[2.0, 0.1], [4.0, 0.3], [8.0, 0.2], [6.0, 0.0]], columns=cols)
    meta = pd.DataFrame(
        {"unit_id": [0, 0, 0, 0], "operating_point": [0, 0, 0, 0], "grade_index": [0, 0, 1, 1]}
    )
    ref = reference_to_baseline(feats, meta)
    # No as-commissioned rows: healthy rows 0 and 1 refer to each other, worn rows to the
    # first healthy row (0).
    np.testing.assert_allclose(ref[cols[0]], [2.0 / 4.0, 4.0 / 2.0, 8.0 / 2.0, 6.0 / 2.0])
    np.testing.assert_allclose(
        ref[cols[1]], [0.1 - 0.3, 0.3 - 0.1, 0.2 - 0.1, 0.0 - 0.1], atol=1e-12
    )


def test_log_angle_transformer_puts_features_on_additive_scales():
    from features.transform import LogAngleTransformer

    cols = ["P7_z__order__amp_7", "P7_z__order__phase_14", "P7_z__time__skewness"]
    X = pd.DataFrame([[1e-3, 3.0, 0.1], [4e-3, -3.0, -0.2], [0.0, 0.5, 0.0]], columns=cols)
    tr = LogAngleTransformer().fit(X)
    out = tr.transform(X)
    assert list(tr.get_feature_names_out()) == [
        "log:P7_z__order__amp_7",
        "cos:P7_z__order__phase_14",
        "sin:P7_z__order__phase_14",
        "P7_z__time__skewness",
    ]
    np.testing.assert_allclose(out[:2, 0], np.log([1e-3, 4e-3]), rtol=1e-14)
    # A zero amplitude is floored at 1e-12 of the column's median absolute value (1e-3).
    assert out[2, 0] == pytest.approx(math.log(1e-15), rel=1e-12)
    np.testing.assert_allclose(out[:, 1], np.cos(X.iloc[:, 1]), rtol=1e-14)
    np.testing.assert_allclose(out[:, 2], np.sin(X.iloc[:, 1]), rtol=1e-14)
    np.testing.assert_array_equal(out[:, 3], X.iloc[:, 2])
    # Angles wrapping at +-pi stay close: phases 3.0 and -3.0 are 0.28 rad apart.
    assert np.hypot(out[0, 1] - out[1, 1], out[0, 2] - out[1, 2]) < 0.3


@parametrize_with_checks([__import__("features.transform").transform.LogAngleTransformer()])
def test_log_angle_transformer_is_a_scikit_learn_transformer(estimator, check):
    check(estimator)


@pytest.mark.parametrize(
    ("samples", "problem"),
    [
        (np.array([]), "no samples"),
        (
            np.r_[np.sin(np.arange(4000.0)), np.nan, np.inf],
            "2 NaN or infinite sample(s), the first at index 4000",
        ),
        (np.full(4001, 3.0) + 1e-13 * (np.arange(4001) % 2), "the signal is constant"),
    ],
)
def test_a_bad_channel_gets_the_same_words_from_every_entry_point(samples, problem):
    # a span of 1e-13 on an offset of 3 is below CONSTANT_REL (1e-12) of the magnitude
    import re

    from features import check_signal, phase_trajectory

    with pytest.raises(ValueError, match="^" + re.escape(f"signal: {problem}")):
        check_signal(samples)
    with pytest.raises(ValueError, match="^" + re.escape(f"acceleration: {problem}")):
        phase_trajectory(samples, FS, shaft_hz=25.0)
    table = recording_table({"P1_x": samples}, FS, 25.0, recording_id="r1")
    with pytest.raises(
        ValueError, match="^" + re.escape(f"recording 'r1', channel P1_x: {problem}")
    ):
        FeatureExtractor(max_order=20).fit(table).transform(table)


def test_channels_are_the_array_columns_of_a_table_and_the_list_columns_of_its_schema():
    import pyarrow as pa

    from features.tables import channel_columns

    table = pd.DataFrame(
        {
            "recording_id": ["a"],
            "fs": [FS],
            "P1_x": [np.zeros(4)],
            "acc": [[0.0, 1.0]],
            "P2_y": [1.0],
        }
    )
    assert channel_columns(table) == ["P1_x", "acc"]  # by content, not by name
    schema = pa.Table.from_pandas(table, preserve_index=False).schema
    assert channel_columns(schema) == ["P1_x", "acc"]
    fixed = pa.schema([("fs", pa.float64()), ("P3_z", pa.list_(pa.float32(), 4))])
    assert channel_columns(fixed) == ["P3_z"]
    with pytest.raises(TypeError, match="DataFrame or a pyarrow.Schema"):
        channel_columns({"P1_x": np.zeros(4)})
