"""Measurement points on the pump body (Fig. 6 of [1]) and rigid-body kinematics.

A point is fixed on one body, the shell (``"shell"``, coordinates X_F ... theta_F)
or the rotor (``"rotor"``, X_C ... theta_C), at a position given in the shell
frame: origin at the shell's mass centre O_F, z along the shaft, x and y as in
Fig. 3a. Small rotations phi (about x) and theta (about y) move a point at
``(x, y, z)`` from its body's mass centre by::

    u_x = X + theta z,    u_y = Y - phi z,    u_z = Z + phi y - theta x

which are the signs of the bearing brackets of eqs. (1)-(10) (bearing 1 at
z = -L_F1 reads ``X_F - theta_F L_F1``). For a rotor point, ``z`` is measured
from the rotor's mass centre O_C, which lies at z = +L_CF from O_F. A rotor point
is a point of the (non-rotating) shaft axis frame, as a proximity probe sees it;
the spin itself is not a coordinate of the model.

Default points (the paper's Fig. 6 is not printed; positions are documented
choices, in [m] from O_F):

====  ======  ===========================  =====  =================================
name  body    (x, y, z)                    reads  where
====  ======  ===========================  =====  =================================
P1    shell   (0.060, 0, -0.062)           X      casing beside the swash plate
P2    rotor   (0, 0, -0.080)               X      shaft axis, swash-plate end
P3    shell   (R_V, 0, 0.045)              X      valve port plate
P4    shell   (0, 0.060, -0.062)           Y      casing beside the swash plate
P5    rotor   (0, 0, -0.080)               Y      shaft axis, swash-plate end
P6    shell   (0, R_V, 0.045)              Y      valve port plate
P7    shell   (0.0424, 0.0424, -0.062)     Z      casing beside the swash plate
====  ======  ===========================  =====  =================================

(``z = -0.062`` is ``-L_PF`` of Table 1, the swash plate's plane; ``R_V`` = 0.0225.)

A channel ``<point>_<axis>`` reads one row of its point's kinematics (``channel_rows``);
the steady state's one-sided amplitudes ``X_k`` (13,) at shaft order ``k`` give the
channels' acceleration amplitudes ``A_k = -(k omega)^2 T X_k exp(i k phi)``
(``channel_acceleration``: the generator's synthesis, the twin's forward model and the
bound of ``benchmarks``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .parameters import PumpParameters
from .schema import AXES, DOF_INDEX, DOFS, parse_channel

BODIES = ("shell", "rotor")
_SUFFIX = {"shell": "F", "rotor": "C"}


@dataclass(frozen=True)
class MeasurementPoint:
    """A point on the shell or the rotor where vibration is read.

    Parameters
    ----------
    name : str
        Label (``"P1"``); channel names are ``<name>_<axis>``.
    body : {"shell", "rotor"}
    position : tuple of float
        ``(x, y, z)`` [m] in the shell frame (origin O_F).
    axis : {"x", "y", "z"}
        The direction the paper reads at this point (all three are available).
    """

    name: str
    body: str
    position: tuple[float, float, float]
    axis: str = "x"

    def __post_init__(self) -> None:
        if self.body not in BODIES:
            raise ValueError(f"point {self.name}: body must be one of {BODIES}, got {self.body!r}")
        if self.axis not in AXES:
            raise ValueError(f"point {self.name}: axis must be one of {AXES}, got {self.axis!r}")
        if len(self.position) != 3 or not all(math.isfinite(float(v)) for v in self.position):
            raise ValueError(f"point {self.name}: position must be three finite numbers [m]")

    def kinematics(self, params: PumpParameters) -> np.ndarray:
        """Matrix ``T`` (3 x 13): ``(u_x, u_y, u_z) = T @ q`` [m] for this point."""
        x, y, z = (float(v) for v in self.position)
        sfx = _SUFFIX[self.body]
        if self.body == "rotor":
            z = z - params.L_CF  # from O_C
        T = np.zeros((3, len(DOFS)))
        i = DOF_INDEX
        T[0, i[f"X_{sfx}"]] = 1.0
        T[0, i[f"theta_{sfx}"]] = z
        T[1, i[f"Y_{sfx}"]] = 1.0
        T[1, i[f"phi_{sfx}"]] = -z
        T[2, i[f"Z_{sfx}"]] = 1.0
        T[2, i[f"phi_{sfx}"]] = y
        T[2, i[f"theta_{sfx}"]] = -x
        return T


_R_V = PumpParameters().R_V
_Z_SWASH = -PumpParameters().L_PF
_D = 0.060

#: The paper's measurement points P1..P7 (Fig. 6 of [1]); see the module docstring.
POINTS: dict[str, MeasurementPoint] = {
    "P1": MeasurementPoint("P1", "shell", (_D, 0.0, _Z_SWASH), "x"),
    "P2": MeasurementPoint("P2", "rotor", (0.0, 0.0, -0.080), "x"),
    "P3": MeasurementPoint("P3", "shell", (_R_V, 0.0, 0.045), "x"),
    "P4": MeasurementPoint("P4", "shell", (0.0, _D, _Z_SWASH), "y"),
    "P5": MeasurementPoint("P5", "rotor", (0.0, 0.0, -0.080), "y"),
    "P6": MeasurementPoint("P6", "shell", (0.0, _R_V, 0.045), "y"),
    "P7": MeasurementPoint("P7", "shell", (_D / math.sqrt(2), _D / math.sqrt(2), _Z_SWASH), "z"),
}


def resolve_point(point: str | MeasurementPoint) -> MeasurementPoint:
    """A ``MeasurementPoint`` from itself or from the name of a default point."""
    if isinstance(point, MeasurementPoint):
        return point
    try:
        return POINTS[point]
    except KeyError:
        raise ValueError(
            f"unknown measurement point {point!r}; known: {', '.join(POINTS)} "
            "(or pass a simulate.MeasurementPoint)"
        ) from None


def axis_index(axis: str) -> int:
    """Column of ``axis`` (``"x"``, ``"y"``, ``"z"``) in a point's (N, 3) array."""
    a = axis.lower()
    if a not in AXES:
        raise ValueError(f"axis must be one of {AXES}, got {axis!r}")
    return AXES.index(a)


def channel_rows(params: PumpParameters, channels: Sequence[str]) -> np.ndarray:
    """Kinematic rows ``T`` (C, 13) of the channels ``<point>_<axis>`` (``"P1_x"``) [m per m
    or rad]: channel ``c`` reads ``T[c] @ q``."""
    rows = []
    for ch in channels:
        point, axis = parse_channel(ch)
        rows.append(resolve_point(point).kinematics(params)[axis_index(axis)])
    return np.array(rows)


def channel_acceleration(
    X: np.ndarray,
    T: np.ndarray,
    orders: np.ndarray,
    omega: float,
    start_angle: float | None = None,
    sensor: np.ndarray | None = None,
) -> np.ndarray:
    """One-sided complex acceleration amplitudes [m/s^2] at channels of displacement amplitudes.

    ``A_k = -(k omega)^2 T X_k exp(i k phi) s_k``, one row per order.

    Parameters
    ----------
    X : ndarray, shape (..., H, 13)
        One-sided complex amplitudes of the coordinates at the orders [m or rad]
        (``simulate.harmonic_amplitudes``; leading axes: several solutions at once).
    T : ndarray, shape (C, 13)
        The channels' kinematic rows (``channel_rows``).
    orders : ndarray, shape (H,)
        Shaft orders ``k`` [1] (any real multiples of ``omega``).
    omega : float
        Shaft speed [rad/s].
    start_angle : float, optional
        Shaft angle ``phi`` of piston 1 at ``t = 0`` [rad]; None: no phase factor.
    sensor : ndarray, shape (H,), optional
        A complex response ``s_k`` per order [1] (a sensor's band limit).

    Returns
    -------
    numpy.ndarray
        Complex, shape (..., H, C) [m/s^2].
    """
    k = np.asarray(orders)
    A = (X @ T.T) * (-((k * omega) ** 2))[:, None]
    if start_angle is not None:
        A = A * np.exp(1j * k * start_angle)[:, None]  # piston 1 at start_angle
    if sensor is not None:
        A = A * sensor[:, None]
    return A
