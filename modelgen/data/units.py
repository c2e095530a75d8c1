"""Unit conversion of measured columns with ``pint`` (reading profiles, ``docs/data.md``).

A reading profile gives each column the unit it is recorded in (``"g"``, ``"mm/sec"``,
``"kN"``, ``"ms"``, ``"K"``, ``"µm"``, ...); :func:`convert` turns the values into the
reader's unit of the column (:data:`TARGET_UNITS`). pint parses the unit text, so
prefixes, products and powers need no table of ours. Two conventions of rig exports are
added on top:

* a **mass unit on a force column** (``g``, ``kg``, ``lb`` as some tribometers label
  their load cells) means the weight of that mass under standard gravity
  (9.80665 m/s², i.e. gram-force); the decision is recorded by :func:`describe`;
* ``-``, ``""``, ``1`` and ``%`` are dimensionless (``%`` divides by 100).

Offset units (``°C``, ``K``, ``°F``) are converted as temperatures, not differences.
"""

from __future__ import annotations

import functools
import re

import numpy as np

from ..errors import UserError

#: the reader's unit of each documented or derived column (what the analysis expects)
TARGET_UNITS = {"time": "s", "mu": "", "temperature": "degC", "normal_force": "N", "velocity": "m/s",
                "displacement": "m"}
#: how the reader's units are shown in messages
SHOWN = {"time": "s", "mu": "-", "temperature": "°C", "normal_force": "N", "velocity": "m/s",
         "displacement": "m"}
_DIMENSIONLESS = {"", "-", "1", "none", "dimensionless"}


@functools.lru_cache(maxsize=1)
def registry():
    """The process's pint unit registry (built once; pint's parsed definitions are cached
    in ``<cache>/pint``, which makes the next process's registry ten times faster)."""
    import pint

    from ..paths import cache_dir

    try:
        folder = cache_dir() / "pint"
        folder.mkdir(parents=True, exist_ok=True)
        return pint.UnitRegistry(cache_folder=folder)
    except OSError:        # a read-only cache: build the registry without one
        return pint.UnitRegistry()


def _normalise(text: str) -> str:
    """Unit text as pint reads it: brackets dropped, ``°C``/``deg C`` -> ``degC``, ``µ`` -> ``u``,
    a middle dot as a product and SI exponents written after the symbol (``m s-1``, ``mm2``)."""
    unit = re.sub(r"^[\[(]\s*|\s*[\])]$", "", str(text).strip())
    unit = unit.replace("µ", "u").replace("μ", "u")
    unit = re.sub(r"^(?:°|deg\s*|grad\s*|grd\.?\s*)([CFK])$", r"deg\1", unit, flags=re.IGNORECASE)
    unit = _german(unit)
    unit = re.sub(r"^degk$", "K", unit, flags=re.IGNORECASE)
    unit = unit.replace("·", "*").replace("⋅", "*")
    # SI exponent notation as exports write it: "m s-1", "N m-2", "mm2" -> "m s^-1", ...
    unit = re.sub(r"(?<=[A-Za-z])(-?\d+)(?![\w.])", r"^\1", unit)
    return unit


#: German spellings of rig exports pint does not read as meant: ``Sek.`` (seconds), ``kp``
#: (kilopond, the weight of a kilogram), ``km/std`` (Stunde), ``U/min`` (Umdrehungen: pint reads
#: ``U`` as an enzyme unit), ``Upm``
_GERMAN = ((r"^sek\.?$", "s"), (r"^kp$", "kgf"), (r"/\s*std\.?$", "/h"), (r"^u\s*/\s*(min|s)$", r"revolution/\1"),
           (r"^upm$", "rpm"))


def _german(unit: str) -> str:
    for pattern, replacement in _GERMAN:
        unit = re.sub(pattern, replacement, unit, flags=re.IGNORECASE)
    return unit


def parse(text: str, where: str):
    """The pint unit of ``text``; a :class:`UserError` naming ``where`` when pint cannot read it."""
    unit = _normalise(text)
    if unit.lower() in _DIMENSIONLESS:
        return registry().dimensionless
    try:
        return registry().parse_units(unit)
    except Exception as exc:  # pint raises several types (UndefinedUnitError, syntax errors)
        raise UserError(f"{where}: unknown unit {text!r} ({type(exc).__name__})") from None


def factor_or_none(unit, target) -> tuple[float, float] | None:
    """(scale, offset) with value_target = scale * value + offset, or None (incompatible)."""
    ureg = registry()
    try:
        lo = ureg.Quantity(0.0, unit).to(target).magnitude
        hi = ureg.Quantity(1.0, unit).to(target).magnitude
    except Exception:
        return None
    return float(hi - lo), float(lo)


def conversion(text: str, column: str, where: str, scale=1.0) -> tuple[float, float, str]:
    """``(factor, offset, note)`` converting values recorded in ``text`` and multiplied by
    ``scale`` to the reader's unit of ``column`` (:data:`TARGET_UNITS`): value_read =
    factor * value_in_file + offset. ``scale`` is a number (a sign or a calibration
    factor) or a quantity text such as ``"25 cm^2"`` (a stress times the contact area is a
    force); ``note`` says what was assumed ("" for nothing).

    Raises a one-line :class:`UserError` naming ``where`` when a unit is unknown or not of
    the column's kind (e.g. ``"mm"`` for a velocity)."""
    ureg = registry()
    unit = parse(text, where)
    if isinstance(scale, str):
        try:
            q = ureg.Quantity(_normalise(scale))
        except Exception as exc:
            raise UserError(f"{where}: key 'scale': cannot read {scale!r} as a number with a unit "
                            f"({type(exc).__name__})") from None
        _refuse_bare_frequency(unit, text, scale, where)
        unit, number = unit * q.units, float(q.magnitude)
    else:
        number = float(scale)
    target = ureg.dimensionless if TARGET_UNITS[column] == "" else ureg.parse_units(TARGET_UNITS[column])
    found = factor_or_none(unit, target)
    note = ""
    if found is None and column == "normal_force":
        found = factor_or_none(unit * ureg.standard_gravity, target)
        note = f"{text} read as the weight of a mass under standard gravity ({text}-force)"
    if found is None:
        shown = f"{text!r}" + (f" x {scale!r}" if isinstance(scale, str) else "")
        raise UserError(f"{where}: unit {shown} cannot be converted to {SHOWN[column]} (the unit of {column})")
    factor, offset = found
    if offset and number != 1.0:
        raise UserError(f"{where}: a scale with an offset unit ({text!r}) is ambiguous; give the unit only")
    return factor * number, offset, note


def _refuse_bare_frequency(unit, text: str, scale: str, where: str) -> None:
    """A rotational speed times a radius is a sliding speed ``v = omega r``; with a unit that
    names no angle (``1/min``, ``min-1`` as DIN writes a Drehzahl, ``Hz``) pint reads
    ``n r`` and the speed would be 2 pi times too small (revolutions, not radians). Refused in
    one line: ``rpm`` (revolutions per minute) or ``rad/s`` says which is meant."""
    ureg = registry()
    if ureg.Quantity(1.0, unit).dimensionality != ureg.Quantity(1.0, "1/s").dimensionality:
        return
    if "radian" in ureg.Quantity(1.0, unit).to_root_units().units._units:
        return
    raise UserError(f"{where}: unit {text!r} x {scale!r}: a rotational speed in a unit that names no angle is "
                    f"ambiguous (v = 2 pi n r for revolutions, v = omega r for radians); give the unit 'rpm' "
                    f"(revolutions per minute, as a Drehzahl in 1/min is) or 'rad/s'")


def same_unit(a: str, b: str) -> bool:
    """True when the unit texts ``a`` and ``b`` are the same unit (``mm/sec`` and ``mm/s``;
    ``-`` and ``""``); False when they differ or either is not a unit pint reads."""
    if _normalise(a).lower() == _normalise(b).lower():
        return True
    try:
        found = factor_or_none(parse(a, ""), parse(b, ""))
    except UserError:
        return False
    return found is not None and abs(found[0] - 1.0) < 1e-12 and found[1] == 0.0


def convert(values: np.ndarray, factor: float, offset: float) -> np.ndarray:
    """``factor * values + offset`` as float64 (n,) (NaN stays NaN)."""
    out = np.asarray(values, dtype=np.float64) * factor
    if offset:
        out = out + offset
    return out
