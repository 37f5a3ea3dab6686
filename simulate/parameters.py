"""Parameters of the WPTO2-10 pump model: Table 1 of [1], SI units.

References
----------
.. [1] Łatas W., Stojek J.: Dynamic model of axial piston swash-plate pump for
   diagnostics of wear in elements. ``../shared/seed-paper.txt``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from .support import atomic_write_text, read_toml

# Units of every field, used for validation messages, TOML comments and docs.
UNITS: dict[str, str] = {}


def _f(default: float, unit: str, doc: str) -> Any:
    return dataclasses.field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class PumpParameters:
    """Physical parameters of the 13-DOF pump model, Table 1 of [1] (SI units).

    Field names are the paper's symbols without braces or primes (``I_Px`` for
    I_Px'). The defaults are Table 1 plus the values the text gives: ``n = 7``
    pistons, ``omega = 157`` rad/s, the no-wear shoe/plate coefficients
    ``C_Sw = 1.86e6`` N s/m and ``K_Sw = 4.3e7`` N/m (Sec. 4). The last four
    fields shape the cylinder pressure course, which the paper only draws
    (Fig. 4); see ``simulate.pressure``.

    Instances are immutable and validated on construction: a non-positive mass,
    inertia, stiffness, length or area, a negative damping, ``delta_0`` outside
    (0, pi/2) or ``n < 1`` raises ``ValueError`` naming the field.
    """

    # --- masses [kg] and moments of inertia [kg m^2] ---------------------------
    M_F: float = _f(12.863, "kg", "mass of the shell assembly")
    I_Fx: float = _f(614.710e-4, "kg m^2", "moment of inertia of the shell about x")
    I_Fy: float = _f(621.985e-4, "kg m^2", "moment of inertia of the shell about y")
    M_C: float = _f(2.837, "kg", "mass of the cylinder block and drive shaft")
    I_Cx: float = _f(106.007e-4, "kg m^2", "moment of inertia of the rotor about x")
    I_Cy: float = _f(105.998e-4, "kg m^2", "moment of inertia of the rotor about y")
    I_Cz: float = _f(24.950e-4, "kg m^2", "polar moment of inertia of the rotor")
    M_P: float = _f(0.082, "kg", "mass of the separator")
    I_Px: float = _f(0.246e-4, "kg m^2", "I_Px', separator about x'")
    I_Py: float = _f(0.246e-4, "kg m^2", "I_Py', separator about y'")
    I_Pz: float = _f(0.437e-4, "kg m^2", "I_Pz', separator about z' (polar)")
    m_S: float = _f(0.016, "kg", "mass of a piston shoe")
    m_T: float = _f(0.048, "kg", "mass of a piston")
    I_T: float = _f(0.127e-4, "kg m^2", "moment of inertia of a piston (transverse)")
    # --- interfaces: stiffness [N/m], damping [N s/m] -------------------------
    K_V: float = _f(9.80e9, "N/m", "cylinder block / valve plate stiffness")
    C_V: float = _f(3.60e7, "N s/m", "cylinder block / valve plate damping")
    K_Hz: float = _f(1.20e7, "N/m", "piston / cylinder stiffness")
    C_Hz: float = _f(3.40e4, "N s/m", "piston / cylinder damping")
    K_Sh1x: float = _f(1.60e9, "N/m", "bearing 1 stiffness, x")
    K_Sh1y: float = _f(1.60e9, "N/m", "bearing 1 stiffness, y")
    C_Sh1x: float = _f(1.00e7, "N s/m", "bearing 1 damping, x")
    C_Sh1y: float = _f(1.00e7, "N s/m", "bearing 1 damping, y")
    K_Sh2x: float = _f(3.42e7, "N/m", "bearing 2 stiffness, x")
    K_Sh2y: float = _f(3.42e7, "N/m", "bearing 2 stiffness, y")
    C_Sh2x: float = _f(1.00e5, "N s/m", "bearing 2 damping, x")
    C_Sh2y: float = _f(1.00e5, "N s/m", "bearing 2 damping, y")
    K_Sh3x: float = _f(4.32e7, "N/m", "bearing 3 stiffness, x")
    K_Sh3y: float = _f(4.32e7, "N/m", "bearing 3 stiffness, y")
    C_Sh3x: float = _f(2.00e5, "N s/m", "bearing 3 damping, x")
    C_Sh3y: float = _f(2.00e5, "N s/m", "bearing 3 damping, y")
    K_P: float = _f(4.67e4, "N/m", "separator compression spring stiffness")
    K_Box: float = _f(4.00e7, "N/m", "mounting bolt stiffness, x (each of 4)")
    K_Boy: float = _f(4.00e7, "N/m", "mounting bolt stiffness, y (each of 4)")
    K_Boz: float = _f(1.00e8, "N/m", "mounting bolt stiffness, z (each of 4)")
    # --- geometry [m] ----------------------------------------------------------
    L_CF: float = _f(3.5e-3, "m", "distance O_C - O_F")
    L_PF: float = _f(62.0e-3, "m", "distance O_P - O_F")
    L_F1: float = _f(55.5e-3, "m", "bearing 1 - O_F")
    L_F2: float = _f(60.5e-3, "m", "bearing 2 - O_F")
    L_F3: float = _f(86.7e-3, "m", "bearing 3 - O_F")
    L_F4: float = _f(120.0e-3, "m", "O_F - mounting plate")
    L_C1: float = _f(59.0e-3, "m", "bearing 1 - O_C")
    L_C2: float = _f(57.0e-3, "m", "bearing 2 - O_C")
    L_C3: float = _f(83.2e-3, "m", "bearing 3 - O_C")
    L_b: float = _f(42.5e-3, "m", "mounting bolt - shaft centreline")
    R: float = _f(22.5e-3, "m", "radius of the cylinder port circle")
    R_V: float = _f(22.5e-3, "m", "equivalent radius of the valve plate force circle")
    b: float = _f(30.0e-3, "m", "half length of a piston")
    A: float = _f(1.77e-4, "m^2", "piston cross-section area")
    delta_0: float = _f(0.3, "rad", "swash plate inclination angle")
    # --- operation -------------------------------------------------------------
    n: int = _f(7, "1", "number of pistons")
    omega: float = _f(157.0, "rad/s", "shaft angular velocity")
    p0: float = _f(0.11e6, "Pa", "suction port pressure")
    p1: float = _f(6.60e6, "Pa", "delivery (pumping) port pressure")
    dp: float = _f(0.60e6, "Pa", "pressure fluctuation amplitude")
    # --- swash plate / shoe interface (wear parameters) -----------------------
    C_Sw: float = _f(1.86e6, "N s/m", "shoe / swash plate damping (no wear: 1.86e6)")
    K_Sw: float = _f(4.3e7, "N/m", "shoe / swash plate stiffness (no wear: 4.3e7)")
    # --- pressure course shape (Fig. 4 is not printed; documented choices) ----
    ramp_width: float = _f(math.radians(10.0), "rad", "width of each dead-centre ramp")
    delivery_start: float = _f(-math.pi / 2, "rad", "piston angle where delivery begins")
    ring_decay: float = _f(math.radians(15.0), "rad", "decay angle of the pressure ringing")
    ring_period: float = _f(math.radians(20.0), "rad", "period angle of the pressure ringing")

    def __post_init__(self) -> None:
        validate(self)

    # ------------------------------------------------------------------ I/O --
    @classmethod
    def from_dict(cls, values: dict[str, Any], *, source: str = "parameters") -> PumpParameters:
        """Build from a mapping of field names to values (unknown keys raise)."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"{source}: unknown parameter(s) {', '.join(unknown)}")
        clean: dict[str, Any] = {}
        for key, value in values.items():
            if key == "n":
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise ValueError(f"{source}: n must be an integer, got {value!r}")
                if float(value) != int(value):
                    raise ValueError(f"{source}: n must be an integer, got {value!r}")
                clean[key] = int(value)
            else:
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise ValueError(f"{source}: {key} must be a number, got {value!r}")
                clean[key] = float(value)
        try:
            return cls(**clean)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None

    @classmethod
    def from_toml(cls, path: str | Path) -> PumpParameters:
        """Read parameters from a TOML file of ``name = value`` pairs.

        Keys may sit at the top level or in a ``[pump]`` table; absent keys take
        the Table 1 defaults. Unknown keys or invalid values raise ``ValueError``
        naming the file and the field.
        """
        path = Path(path)
        data = read_toml(path, "parameter")
        if "pump" in data and isinstance(data["pump"], dict):
            rest = {k: v for k, v in data.items() if k != "pump"}
            data = {**rest, **data["pump"]}
        return cls.from_dict(data, source=str(path))

    def to_dict(self) -> dict[str, float | int]:
        """All fields as a plain ``dict`` (SI units)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def to_toml_string(self) -> str:
        """TOML text of all fields, one per line, with the unit as a comment."""
        lines = ["# pumpwear PumpParameters (SI units; Table 1 of Latas & Stojek)"]
        for f in fields(self):
            value = getattr(self, f.name)
            text = str(value) if f.name == "n" else _toml_float(value)
            lines.append(f"{f.name} = {text}  # [{f.metadata['unit']}] {f.metadata['doc']}")
        return "\n".join(lines) + "\n"

    def to_toml(self, path: str | Path) -> None:
        """Write all fields to ``path`` (atomically); ``from_toml`` reads it back exactly."""
        atomic_write_text(path, self.to_toml_string())

    def replace(self, **changes: Any) -> PumpParameters:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)


def _toml_float(value: float) -> str:
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    text = repr(float(value))
    return text


for _fld in fields(PumpParameters):
    UNITS[_fld.name] = _fld.metadata["unit"]

#: Fields of one recording, never a unit's: the piston count and the operating point
#: (shaft speed ``omega`` [rad/s], delivery pressure ``p1`` and its overshoot ``dp`` [Pa]).
OPERATING: frozenset[str] = frozenset({"n", "omega", "p1", "dp"})
#: The bearing positions from the rotor, derived from ``L_F1..L_F3`` and ``L_CF``
#: (``consistent_geometry``): one bearing, one position.
DERIVED: frozenset[str] = frozenset({"L_C1", "L_C2", "L_C3"})
#: Unit fields a build tolerance does not cover: the suction pressure ``p0`` (the
#: circuit's), the swash plate's wear parameters ``C_Sw``, ``K_Sw`` (the wear factor's) and
#: the ``DERIVED`` bearing positions.
NOT_TOLERANCED: frozenset[str] = frozenset({"p0", "C_Sw", "K_Sw"}) | DERIVED
#: The toleranced fields: every other field, each built within ``x (1 +- tolerance)``
#: (the generator's units, the twin's calibrated parameters, the bound's nuisance; 50 of
#: Table 1). The generator's default ``units.fixed`` is ``OPERATING | NOT_TOLERANCED``.
TOLERANCED: frozenset[str] = frozenset(UNITS) - OPERATING - NOT_TOLERANCED


def toleranced_fields(params: PumpParameters | None = None) -> tuple[str, ...]:
    """The ``TOLERANCED`` fields that are not 0 in ``params`` (default Table 1), in field
    order: those a relative tolerance moves (50 for Table 1)."""
    p = params or PumpParameters()
    return tuple(f.name for f in fields(p) if f.name in TOLERANCED and getattr(p, f.name) != 0)


def fixed_fields() -> tuple[str, ...]:
    """``OPERATING | NOT_TOLERANCED`` in field order, the ``DERIVED`` ones last: the
    generator's default ``units.fixed`` as ``default.toml`` lists it."""
    names = [f.name for f in fields(PumpParameters) if f.name not in TOLERANCED]
    return tuple(sorted(names, key=lambda name: name in DERIVED))


_POSITIVE_PREFIXES = ("M_", "I_", "m_", "K_")
_POSITIVE_EXTRA = {"A", "R", "R_V", "b", "omega", "ring_decay", "ring_period", "ramp_width"}
_LENGTHS = {"L_CF", "L_PF", "L_F1", "L_F2", "L_F3", "L_F4", "L_C1", "L_C2", "L_C3", "L_b"}


def validate(params: PumpParameters) -> None:
    """Raise ``ValueError`` naming the first invalid field of ``params``."""
    for f in fields(params):
        name = f.name
        value = getattr(params, name)
        if name == "n":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"n must be an integer, got {value!r}")
            if value < 1:
                raise ValueError(f"n must be >= 1, got {value}")
            continue
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value!r}")
        unit = f.metadata["unit"]
        if name.startswith(_POSITIVE_PREFIXES) or name in _POSITIVE_EXTRA:
            if value <= 0:
                raise ValueError(f"{name} must be > 0 [{unit}], got {value!r}")
        elif name.startswith("C_"):
            if value < 0:
                raise ValueError(f"{name} must be >= 0 [{unit}], got {value!r}")
        elif name in _LENGTHS:
            if value < 0 or (name != "L_CF" and value == 0):
                raise ValueError(f"{name} must be > 0 [{unit}], got {value!r}")
        elif name in ("p0", "p1", "dp"):
            if value < 0:
                raise ValueError(f"{name} must be >= 0 [{unit}], got {value!r}")
    if not 0.0 < params.delta_0 < math.pi / 2:
        raise ValueError(f"delta_0 must lie in (0, pi/2) [rad], got {params.delta_0!r}")
    if params.ramp_width >= math.pi:
        raise ValueError(f"ramp_width must be < pi [rad], got {params.ramp_width!r}")


def consistent_geometry(params: PumpParameters) -> PumpParameters:
    """Derive the bearing positions from the rotor, ``L_Cj``, from ``L_Fj`` and ``L_CF``.

    Table 1 gives every bearing's position twice, from O_F (``L_Fj``) and from
    O_C (``L_Cj``). The equations place bearing 1 at z = -L_F1 from O_F and
    bearings 2, 3 at z = +L_F2, +L_F3, and O_C at z = +L_CF, so
    ``L_C1 = L_F1 + L_CF``, ``L_C2 = L_F2 - L_CF``, ``L_C3 = L_F3 - L_CF``
    (Table 1 satisfies these exactly). Use this after perturbing ``L_Fj`` or
    ``L_CF`` so that a bearing is not placed in two places.
    """
    return params.replace(
        L_C1=params.L_F1 + params.L_CF,
        L_C2=params.L_F2 - params.L_CF,
        L_C3=params.L_F3 - params.L_CF,
    )


def geometry_residual(params: PumpParameters) -> float:
    """Largest mismatch [m] between ``L_Cj`` and the positions implied by ``L_Fj``, ``L_CF``."""
    return max(
        abs(params.L_C1 - (params.L_F1 + params.L_CF)),
        abs(params.L_C2 - (params.L_F2 - params.L_CF)),
        abs(params.L_C3 - (params.L_F3 - params.L_CF)),
    )


#: Elements that ``element_wear`` can degrade, and the (damping, stiffness) fields of each.
WEAR_ELEMENTS: dict[str, tuple[str, ...]] = {
    "swash_plate": ("C_Sw", "K_Sw"),
    "bearing1": ("C_Sh1x", "C_Sh1y", "K_Sh1x", "K_Sh1y"),
    "bearing2": ("C_Sh2x", "C_Sh2y", "K_Sh2x", "K_Sh2y"),
    "bearing3": ("C_Sh3x", "C_Sh3y", "K_Sh3x", "K_Sh3y"),
    "valve_plate": ("C_V", "K_V"),
    "piston_cylinder": ("C_Hz", "K_Hz"),
    "separator_spring": ("K_P",),
}


def element_wear(params: PumpParameters, element: str, factor: float) -> PumpParameters:
    """Scale the damping and stiffness of one interface by ``factor``.

    Parameters
    ----------
    params : PumpParameters
        The pump before wear.
    element : str
        One of ``"swash_plate"`` (``C_Sw``, ``K_Sw``), ``"bearing1"``,
        ``"bearing2"``, ``"bearing3"`` (``C_Shj*``, ``K_Shj*``), ``"valve_plate"``
        (``C_V``, ``K_V``), ``"piston_cylinder"`` (``C_Hz``, ``K_Hz``),
        ``"separator_spring"`` (``K_P``; the spring has no damping in [1]).
    factor : float
        Multiplier [1], finite and ``> 0``. Sec. 4 of [1] models loss of the shoes'
        hydrostatic propping as a rise of both coefficients (``factor > 1``); a factor
        below 1 is an element that lost stiffness and damping (a bearing or the valve
        plate worn loose, a tired separator spring). The model is only checked to be
        a valid parameter set; whether a softened pump is stable or far from resonance
        is the caller's to check (``simulate.modes``).

    Returns
    -------
    PumpParameters
    """
    return params.replace(**wear_changes(params, element, factor))


def wear_changes(
    params: PumpParameters, element: str, factor: float, changes: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The fields that ``element_wear`` changes, as ``{name: value}`` (not validated as a set).

    ``changes``: fields already changed (read instead of ``params``'), updated and returned,
    so that several elements are worn in one ``params.replace(**changes)``.
    """
    if element not in WEAR_ELEMENTS:
        raise ValueError(f"element must be one of {sorted(WEAR_ELEMENTS)}, got {element!r}")
    factor = float(factor)
    if not math.isfinite(factor) or factor <= 0.0:
        raise ValueError(f"wear factor must be finite and > 0, got {factor!r}")
    out = {} if changes is None else changes
    for k in WEAR_ELEMENTS[element]:
        out[k] = (out[k] if k in out else getattr(params, k)) * factor
    return out


def swash_plate_wear(params: PumpParameters, factor: float) -> PumpParameters:
    """Swash-plate wear: ``C_Sw`` and ``K_Sw`` multiplied by ``factor`` (finite, ``> 0``).

    Sec. 4 of [1]: when the hydrostatic propping of the shoes disappears, both
    the damping and the stiffness of the shoe/plate interface rise, so wear is
    ``factor >= 1``; ``element_wear``'s rule (any ``factor > 0``) applies.
    """
    return element_wear(params, "swash_plate", factor)
