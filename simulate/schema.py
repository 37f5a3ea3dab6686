"""Shared facts of the toolkit, defined once and imported everywhere.

Degrees of freedom, measurement axes, channel names, units and the dataset
schema version live here, in the lowest layer, so that ``features``, ``models``
and ``pipelines`` agree with the simulator without importing each other.
"""

from __future__ import annotations

import re

#: Generalised coordinates in the order of eq. (14) in [1]: shell (F), rotor (C),
#: separator (P). Linear displacements in [m], angles in [rad].
DOFS: tuple[str, ...] = (
    "X_F", "Y_F", "Z_F", "phi_F", "theta_F",
    "X_C", "Y_C", "Z_C", "phi_C", "theta_C",
    "Z_P", "phi_P", "theta_P",
)  # fmt: skip

#: Index of each coordinate in ``DOFS``.
DOF_INDEX: dict[str, int] = {name: i for i, name in enumerate(DOFS)}

#: Measurement axes, in the order of the columns of ``Response.point``.
AXES: tuple[str, ...] = ("x", "y", "z")

#: The paper's seven readings (Sec. 4 of [1]): P1-P3 in X, P4-P6 in Y, P7 in Z.
DEFAULT_CHANNELS: tuple[str, ...] = ("P1_x", "P2_x", "P3_x", "P4_y", "P5_y", "P6_y", "P7_z")

#: Standard gravity [m/s^2], for conversions of recordings given in g.
STANDARD_GRAVITY = 9.80665

#: Version of the Parquet dataset layout written by ``pipelines.generate``
#: (2: the ``role`` column and as-commissioned baseline recordings).
DATASET_SCHEMA_VERSION = 2

#: Version of the model file layout written by ``models.save``.
MODEL_SCHEMA_VERSION = 1

#: Separator of feature column names ``<channel>__<group>__<name>``.
FEATURE_SEP = "__"

_CHANNEL_RE = re.compile(r"^(?P<point>[A-Za-z][A-Za-z0-9]*)_(?P<axis>[xyzXYZ])$")

#: Units of the dataset's scalar columns (also written into the Parquet metadata).
COLUMN_UNITS: dict[str, str] = {
    "wear_factor": "1",
    "C_Sw": "N s/m",
    "K_Sw": "N/m",
    "omega": "rad/s",
    "p1": "Pa",
    "dp": "Pa",
    "snr_db": "dB",
    "fs": "Hz",
    "start_angle": "rad",
    "duration": "s",
    "resonance_margin": "1",
    "clean_rms": "m/s^2",
    "noise_rms": "m/s^2",
}

#: Unit of every channel column (acceleration).
CHANNEL_UNIT = "m/s^2"


def channel_name(point: str, axis: str) -> str:
    """Name of the channel at measurement ``point`` along ``axis``: ``"P1_x"``."""
    axis = axis.lower()
    if axis not in AXES:
        raise ValueError(f"axis must be one of {AXES}, got {axis!r}")
    return f"{point}_{axis}"


def parse_channel(name: str) -> tuple[str, str]:
    """Split a channel name ``"<point>_<axis>"`` into ``(point, axis)``.

    Raises
    ------
    ValueError
        If ``name`` does not have the form ``P1_x``.
    """
    m = _CHANNEL_RE.match(name.strip())
    if m is None:
        raise ValueError(f"channel name {name!r} is not of the form '<point>_<axis>' (e.g. 'P1_x')")
    return m.group("point"), m.group("axis").lower()


def is_channel_name(name: str) -> bool:
    """True when ``name`` has the form ``<point>_<axis>``."""
    return _CHANNEL_RE.match(str(name).strip()) is not None
