"""Procedure and schedule files (TOML) for the synthetic generator, read and checked.

Two kinds of file (see ``docs/data.md``, section *Procedure files*):

* a **schedule** (``[schedule]``): what the tribometer does — blocks of applications
  (``[[block]]``: drag brakings, stop brakings, pressure steps, velocity steps), optional
  rig, sensor-noise and artefact settings;
* a **procedure** (``[procedure]``): the truth — a friction-law file, the nominal value
  and log-normal scatter of each of its parameters in tribometer units, start values of
  states, the model-error process — and the schedule it runs (a shipped name, a path, or
  its own ``[[block]]`` tables).

Shipped files live in ``modelgen/models/procedures/``. Every mistake is one
:class:`~modelgen.errors.ModelFileError` naming the file and the key. Nothing here knows
a particular friction law: the law's parameter, state and input names come from its file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

from .. import paths
from ..errors import ModelFileError, UserError
from ..symbolic.spec import LawSpec, ModelFile, read_law, read_toml

#: block types and the profile of the speed / normal force inside one application
BLOCK_TYPES = ("drag", "stop", "pressure-steps", "velocity-steps")
#: measured columns a law input can be driven by
INPUT_COLUMNS = ("normal_force", "velocity", "temperature")
#: the shipped procedure the generator uses when none is named
DEFAULT_PROCEDURE = "ostermeyer_ak_master"
#: bounds that keep a file from asking for unbounded work
MAX_APPLICATIONS = 100_000
MAX_LEVELS = 64


def procedures_dir() -> Path:
    """Folder of the shipped procedure and schedule files."""
    return paths.models_dir() / "procedures"


def shipped(kind: str) -> list[str]:
    """Names of the shipped files of one kind (``"procedure"`` or ``"schedule"``)."""
    out = []
    for path in sorted(procedures_dir().glob("*.toml")):
        try:
            if kind in read_toml(path):
                out.append(path.stem)
        except ModelFileError:
            continue
    return out


# --------------------------------------------------------------------------- settings


def _setting(default, unit: str, lo: float, hi: float, description: str, integer: bool = False):
    return field(default=default, metadata={"unit": unit, "lo": lo, "hi": hi, "description": description,
                                            "integer": integer})


@dataclass(frozen=True)
class Rig:
    """The simulated pin-on-disc tribometer (table ``[rig]``)."""

    pin_area: float = _setting(2.0e-4, "m²", 1e-8, 1.0, "contact area of the pin; normal force = pressure * area")
    ambient: float = _setting(25.0, "°C", -100.0, 1000.0, "ambient temperature the disc cools towards")
    initial_temperature: float = _setting(25.0, "°C", -100.0, 2000.0,
                                          "disc temperature at the start of application 1")
    pause_cooling_rate: float = _setting(1.6e-3, "1/s", 0.0, 10.0,
                                         "rate at which the disc cools towards ambient in a pause")
    ramp: float = _setting(3.0, "s", 0.0, 3600.0, "normal-force ramp-in at the start of each application")
    ramp_start_fraction: float = _setting(0.1, "-", 0.0, 1.0, "normal force at the start of the ramp-in, "
                                                               "fraction of the set force")
    thermal_rise: float = _setting(0.05, "°C/W", 0.0, 100.0, "disc thermal model: steady temperature rise "
                                                              "per W of friction power")
    thermal_time_constant: float = _setting(30.0, "s", 1e-3, 1e6, "disc thermal model: time constant")


@dataclass(frozen=True)
class Noise:
    """Sensor noise and drift of the measured channels (table ``[noise]``)."""

    mu: float = _setting(0.0025, "-", 0.0, 1.0, "white noise of the COF channel (standard deviation)")
    temperature: float = _setting(0.3, "°C", 0.0, 100.0, "white noise of the temperature channel")
    normal_force: float = _setting(0.003, "-", 0.0, 1.0, "white noise of the normal force, relative to its value")
    velocity: float = _setting(0.002, "-", 0.0, 1.0, "white noise of the speed, relative to its value")
    temperature_drift: float = _setting(1.5, "°C", -100.0, 100.0,
                                        "temperature-sensor drift over the whole procedure")
    mu_drift: float = _setting(0.001, "-", 0.0, 1.0, "standard deviation of the slow random-walk offset of "
                                                      "the COF channel")


@dataclass(frozen=True)
class ModelError:
    """The patch process the truth law does not contain (table ``[model_error]``)."""

    memory_sigma: float = _setting(0.025, "-", 0.0, 1.0, "stationary standard deviation of the "
                                                          "application-to-application patch memory")
    memory_correlation: float = _setting(0.97, "-", 0.0, 0.999999, "lag-1 correlation of the memory")
    cycle_amplitude: float = _setting(0.008, "-", 0.0, 1.0, "relative amplitude of the patch "
                                                             "growth/destruction cycle at patch_power")
    cycle_period_min: float = _setting(15.0, "s", 1e-3, 1e6, "shortest cycle period")
    cycle_period_max: float = _setting(40.0, "s", 1e-3, 1e6, "longest cycle period")
    patch_power: float = _setting(700.0, "W", 1e-6, 1e9, "friction power at which the cycle has its "
                                                          "nominal amplitude")
    patch_power_exponent: float = _setting(1.0, "-", 0.0, 4.0, "amplitude grows as (mean power / "
                                                                "patch_power) ** exponent")
    level_sigma: float = _setting(0.0, "-", 0.0, 1.0, "stationary standard deviation of a slow relative "
                                                       "drift of the friction level from application to "
                                                       "application (AR(1); 0: none)")
    level_correlation: float = _setting(0.99, "-", 0.0, 0.999999, "lag-1 correlation of the level drift "
                                                                   "(memory -1/ln(rho) applications)")
    regime_amplitude: float = _setting(0.0, "-", 0.0, 0.9, "relative drop of the friction level in fade "
                                                            "blocks, alternating with recovery blocks (0: none)")
    regime_min: int = _setting(20, "applications", 1, 100_000, "shortest fade or recovery block", integer=True)
    regime_max: int = _setting(50, "applications", 1, 100_000, "longest fade or recovery block", integer=True)


@dataclass(frozen=True)
class Artefacts:
    """Rig artefacts of ``--artefacts realistic`` (table ``[artefacts]``)."""

    force_offset: float = _setting(-0.8, "N", -1e6, 1e6, "offset of the exported normal-force channel")
    lead_in_min: float = _setting(0.5, "s", 0.0, 60.0, "shortest unloaded lead-in before an application")
    lead_in_max: float = _setting(1.5, "s", 0.0, 60.0, "longest unloaded lead-in")
    lead_out_min: float = _setting(0.3, "s", 0.0, 60.0, "shortest unloaded lead-out after an application")
    lead_out_max: float = _setting(1.0, "s", 0.0, 60.0, "longest unloaded lead-out")
    unloaded_noise: float = _setting(0.25, "N", 0.0, 1e3, "noise (standard deviation) of the normal- and "
                                                          "tangential-force sensors when unloaded")
    dropouts: int = _setting(3, "-", 0, 1000, "NaN runs per application (inside the loaded phase)",
                             integer=True)
    dropout_min: int = _setting(1, "samples", 1, 100_000, "shortest dropout", integer=True)
    dropout_max: int = _setting(20, "samples", 1, 100_000, "longest dropout", integer=True)
    spike_rate: float = _setting(2.0e-5, "1/sample", 0.0, 0.1, "single-sample spikes per loaded sample "
                                                                "and channel")
    spike_min: float = _setting(0.2, "-", 0.0, 100.0, "smallest spike, relative to the value")
    spike_max: float = _setting(1.0, "-", 0.0, 100.0, "largest spike, relative to the value")


SETTINGS = {"rig": Rig, "noise": Noise, "model_error": ModelError, "artefacts": Artefacts}
_PAIRS = {"model_error": [("cycle_period_min", "cycle_period_max"), ("regime_min", "regime_max")],
          "artefacts": [("lead_in_min", "lead_in_max"), ("lead_out_min", "lead_out_max"),
                        ("dropout_min", "dropout_max"), ("spike_min", "spike_max")]}


def _settings(file: ModelFile, table: str, base):
    """``base`` with the keys of ``[table]`` applied (each checked against its range)."""
    given = file.table(table)
    cls = type(base)
    known = {f.name: f for f in fields(cls)}
    file.unknown_keys(given, set(known), table)
    values = {}
    for key, value in given.items():
        meta = known[key].metadata
        where = f"{table}.{key}"
        if meta["integer"]:
            if isinstance(value, bool) or not isinstance(value, int):
                raise file.fail(where, f"expected an integer, got {value!r}")
        number = file.number(value, where)
        if not meta["lo"] <= number <= meta["hi"]:
            raise file.fail(where, f"{number:g} is outside [{meta['lo']:g}, {meta['hi']:g}] {meta['unit']}")
        values[key] = int(value) if meta["integer"] else number
    out = replace(base, **values)
    for lo, hi in _PAIRS.get(table, []):
        if getattr(out, lo) > getattr(out, hi):
            raise file.fail(f"{table}.{lo}", f"{getattr(out, lo):g} is larger than {hi} = {getattr(out, hi):g}")
    return out


# --------------------------------------------------------------------------- schedule


@dataclass(frozen=True)
class Block:
    """One block of applications of a schedule (table ``[[block]]``).

    ``pressure`` MPa, ``speed`` m/s or ``power`` W (levels), ``duration`` s (relative
    length of one application), ``pause`` s after each application, ``transition`` s
    between levels, ``final_fraction`` the end speed of a stop as a fraction of its start,
    ``order``: the speed/power levels in consecutive groups of applications (``groups``,
    the pressures cycling inside a group) or changing from one application to the next
    (``cycle``, the pressures cycling once per round of levels).
    """

    name: str
    type: str
    count: int
    duration: float
    pause: float
    pressure: tuple[float, ...]
    speed: tuple[float, ...] | None = None
    power: tuple[float, ...] | None = None
    final_fraction: float | None = None
    transition: float = 1.0
    order: str = "groups"


@dataclass(frozen=True)
class Schedule:
    name: str
    title: str
    path: Path
    applications: int
    duration: float
    blocks: tuple[Block, ...]
    document: dict = field(repr=False, default_factory=dict)


_BLOCK_KEYS = {"name", "type", "count", "duration", "pause", "pressure", "speed", "power", "final_fraction",
               "transition", "order", "description"}
#: how the speed or power levels of a block follow each other over its applications
ORDERS = ("groups", "cycle")


def _positive_levels(file: ModelFile, value, where: str) -> tuple[float, ...]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value]
    if isinstance(value, dict):
        file.unknown_keys(value, {"from", "to", "levels"}, where)
        for key in ("from", "to", "levels"):
            if key not in value:
                raise file.fail(f"{where}.{key}", "missing (a geometric series: {from = ..., to = ..., levels = N})")
        lo, hi = file.number(value["from"], f"{where}.from"), file.number(value["to"], f"{where}.to")
        n = value["levels"]
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_LEVELS:
            raise file.fail(f"{where}.levels", f"expected an integer in [1, {MAX_LEVELS}], got {n!r}")
        if not (lo > 0 and hi > 0):
            raise file.fail(where, "from and to must be positive")
        value = [lo * (hi / lo) ** (k / max(n - 1, 1)) for k in range(n)]
    if not isinstance(value, list) or not value or len(value) > MAX_LEVELS:
        raise file.fail(where, f"expected a positive number or a list of 1 to {MAX_LEVELS} positive numbers")
    out = []
    for k, item in enumerate(value):
        number = file.number(item, f"{where}[{k}]")
        if not 0 < number < 1e9:
            raise file.fail(f"{where}[{k}]", f"expected a positive number below 1e9, got {number:g}")
        out.append(number)
    return tuple(out)


def _bounded(file: ModelFile, entry: dict, where: str, key: str, lo: float, hi: float, default=None,
             open_lo: bool = False) -> float:
    """A number of a block in [lo, hi] (or (lo, hi]); ``default`` when absent (None: required)."""
    if key not in entry:
        if default is None:
            raise file.fail(f"{where}.{key}", "missing")
        return default
    number = file.number(entry[key], f"{where}.{key}")
    if not (lo < number if open_lo else lo <= number) or number > hi:
        raise file.fail(f"{where}.{key}", f"{number:g} is outside {'(' if open_lo else '['}{lo:g}, {hi:g}]")
    return number


def _block(file: ModelFile, entry, index: int) -> Block:
    where = f"block[{index}]"
    if not isinstance(entry, dict):
        raise file.fail(where, "expected a table [[block]]")
    file.unknown_keys(entry, _BLOCK_KEYS, where)
    name = file.text(entry, "name", where, required=False, default=f"block{index + 1}")
    kind = file.text(entry, "type", where)
    if kind not in BLOCK_TYPES:
        raise file.fail(f"{where}.type", f"unknown block type {kind!r} (known: {', '.join(BLOCK_TYPES)})")
    count = entry.get("count")
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_APPLICATIONS:
        raise file.fail(f"{where}.count", f"expected an integer in [1, {MAX_APPLICATIONS}], got {count!r}")
    duration = _bounded(file, entry, where, "duration", 0.0, 86400.0, open_lo=True)
    pause = _bounded(file, entry, where, "pause", 0.0, 1e6)
    transition = _bounded(file, entry, where, "transition", 0.0, 3600.0, default=1.0)
    if "pressure" not in entry:
        raise file.fail(f"{where}.pressure", "missing (set pressure in MPa, or a list)")
    pressure = _positive_levels(file, entry["pressure"], f"{where}.pressure")
    speed, power = _speed_levels(file, entry, where, kind)
    final = None
    if kind == "stop" or "final_fraction" in entry:
        if kind != "stop":
            raise file.fail(f"{where}.final_fraction", f"only stop blocks have a final speed (type is {kind!r})")
        if "final_fraction" not in entry:
            raise file.fail(f"{where}.final_fraction", "missing (end speed of a stop as a fraction of its start)")
        final = _bounded(file, entry, where, "final_fraction", 0.0, 1.0, open_lo=True)
    order = file.text(entry, "order", where, required=False, default="groups")
    if order not in ORDERS:
        raise file.fail(f"{where}.order", f"unknown order {order!r} (known: {', '.join(ORDERS)})")
    return Block(name, kind, count, duration, pause, pressure, speed, power, final, transition, order)


def _speed_levels(file: ModelFile, entry: dict, where: str, kind: str):
    """(speed levels m/s or None, power levels W or None): exactly one is given."""
    speed = _positive_levels(file, entry["speed"], f"{where}.speed") if "speed" in entry else None
    power = _positive_levels(file, entry["power"], f"{where}.power") if "power" in entry else None
    if (speed is None) == (power is None):
        raise file.fail(where, "give exactly one of 'speed' (m/s) and 'power' (W)")
    if kind == "velocity-steps" and speed is None:
        raise file.fail(f"{where}.speed", "velocity-steps need the speed levels inside an application (m/s)")
    return speed, power


def _blocks(file: ModelFile) -> tuple[tuple[Block, ...], int, float]:
    """The ``[[block]]`` tables of a file: (blocks, total applications, mean duration s)."""
    entries = file.doc.get("block")
    if not isinstance(entries, list) or not entries:
        raise file.fail("block", "expected at least one [[block]] table")
    blocks = tuple(_block(file, entry, k) for k, entry in enumerate(entries))
    total = sum(b.count for b in blocks)
    if total > MAX_APPLICATIONS:
        raise file.fail("block", f"{total} applications in all, at most {MAX_APPLICATIONS}")
    return blocks, total, sum(b.count * b.duration for b in blocks) / total


def _require_head(file: ModelFile, head: str, other: str) -> None:
    """A schedule or procedure file has its head table ``[head]``; the message names the file's
    kind when it is the ``other`` one."""
    if head not in file.doc:
        kind = other if other in file.doc else "TOML"
        raise file.fail(head, f"this is a {kind} file, not a {head} (expected a [{head}] table)")


def read_schedule(path: Path) -> Schedule:
    """Read and check a schedule file (``[schedule]`` and ``[[block]]`` tables)."""
    path = Path(path)
    file = ModelFile(path, read_toml(path))
    _require_head(file, "schedule", other="procedure")
    file.unknown_keys(file.doc, {"schedule", "block", *SETTINGS}, "")
    head = file.table("schedule", required=True)
    file.unknown_keys(head, {"name", "title", "description", "applications", "duration"}, "schedule")
    name = file.text(head, "name", "schedule", required=False, default=path.stem)
    blocks, total, mean_duration = _blocks(file)
    applications = head.get("applications", total)
    if applications != total:
        raise file.fail("schedule.applications", f"{applications!r} but the blocks hold {total} applications")
    duration = file.number(head.get("duration", mean_duration), "schedule.duration")
    if not 0 < duration <= 86400:
        raise file.fail("schedule.duration", f"{duration:g} is outside (0, 86400] s")
    for table, cls in SETTINGS.items():
        _settings(file, table, cls())   # checked here, applied by the procedure
    return Schedule(name, file.text(head, "title", "schedule", False, name), path, total, duration, blocks,
                    file.doc)


# --------------------------------------------------------------------------- procedure


@dataclass(frozen=True)
class Nominal:
    """A law parameter of the truth: ``value = nominal * exp(scatter * z)``, z standard normal."""

    nominal: float
    scatter: float = 0.0
    unit: str = ""


@dataclass(frozen=True)
class ProcedureSpec:
    """Everything the generator needs, checked (see module docstring)."""

    name: str
    title: str
    path: Path | None
    law: LawSpec
    schedule: Schedule
    parameters: dict[str, Nominal]
    initial: dict[str, float]
    inputs: dict[str, str]
    temperature_state: str | None
    extra_columns: dict[str, str]          # state -> measured column other than mu / temperature
    rig: Rig
    noise: Noise
    model_error: ModelError
    artefacts: Artefacts
    extra_noise: dict[str, float] = field(default_factory=dict)

    def describe(self) -> dict:
        """JSON-able summary for the files' metadata."""
        def plain(obj):
            return {f.name: getattr(obj, f.name) for f in fields(obj)}

        return {
            "procedure": self.name, "procedure_file": str(self.path) if self.path else None,
            "law": self.law.name, "law_file": str(self.law.path), "schedule": self.schedule.name,
            "schedule_file": str(self.schedule.path),
            "nominal_parameters": {k: v.nominal for k, v in self.parameters.items()},
            "parameter_scatter": {k: v.scatter for k, v in self.parameters.items()},
            "initial": dict(self.initial), "inputs": dict(self.inputs),
            "temperature_state": self.temperature_state,
            "rig": plain(self.rig), "noise": plain(self.noise), "model_error": plain(self.model_error),
            "artefact_settings": plain(self.artefacts),
        }


def _resolve(name_or_path, kind: str, relative_to: Path | None) -> Path:
    """A shipped name of ``kind`` or a path (relative to ``relative_to``'s folder)."""
    text = str(name_or_path)
    looks_like_path = isinstance(name_or_path, Path) or text.endswith(".toml") or "/" in text or "\\" in text
    if looks_like_path:
        path = Path(text).expanduser()
        if relative_to is not None and not path.is_absolute():
            path = relative_to.parent / path
        if not path.is_file():
            raise UserError(f"{kind} file not found", source=str(path))
        return path
    names = shipped(kind)
    if text not in names:
        raise UserError(f"unknown {kind} {text!r}; shipped: {', '.join(names) or 'none'} "
                        f"(or give the path of a .toml file)")
    return procedures_dir() / f"{text}.toml"


def _law(law_path: Path) -> LawSpec:
    try:
        spec = read_law(law_path)
    except ModelFileError:
        raise
    except OSError as exc:
        raise UserError(f"cannot read law file: {exc.strerror or exc}", source=str(law_path)) from None
    _check_names(spec)
    return spec


RESERVED = {"time", "application", "phase", "mu", "mu_law", "temperature", "normal_force", "velocity", "patch",
            "dropout", "spike", "block", "block_name", "type", "pressure_mpa", "set_normal_force",
            "set_velocity", "final_velocity", "set_power", "mean_power", "duration_s", "pause_s", "t_start",
            "lead_in", "lead_out", "force_offset", "metadata"}


def _parameters(file: ModelFile, law: LawSpec, given: dict | None, scatter: float | None) -> dict[str, Nominal]:
    if given is None:   # --law without a procedure: the law file's defaults are the nominal values
        return {name: Nominal(p.default, scatter or 0.0, p.unit) for name, p in law.parameters.items()}
    file.unknown_keys(given, set(law.parameters), "parameters")
    out = {}
    for name in law.parameters:
        where = f"parameters.{name}"
        if name not in given:
            raise file.fail(where, f"missing: give the nominal value of every parameter of law {law.name!r} "
                                   f"({law.path.name}) in tribometer units")
        entry = given[name]
        if isinstance(entry, dict):
            file.unknown_keys(entry, {"nominal", "scatter", "unit", "description"}, where)
            if "nominal" not in entry:
                raise file.fail(f"{where}.nominal", "missing")
            nominal = file.number(entry["nominal"], f"{where}.nominal")
            spread = file.number(entry.get("scatter", 0.0), f"{where}.scatter")
            unit = file.text(entry, "unit", where, required=False)
        else:
            nominal, spread, unit = file.number(entry, where), 0.0, ""
        if not 0.0 <= spread <= 2.0:
            raise file.fail(f"{where}.scatter", f"{spread:g} is outside [0, 2] (standard deviation of ln)")
        if abs(nominal) > 1e15:
            raise file.fail(f"{where}.nominal", f"{nominal:g} is too large (|value| <= 1e15)")
        _check_physical(file, law, name, nominal, f"{where}.nominal" if isinstance(entry, dict) else where)
        out[name] = Nominal(nominal, spread, unit)
    return out


def _check_physical(file: ModelFile, law: LawSpec, name: str, nominal: float, where: str) -> None:
    """A truth's nominal value must keep the parameter's declared sign and lie in the law's
    ``[admissible]`` bounds (the scatter keeps the sign, so every drawn value does too): a
    Stribeck ``v_s = -2`` made a coefficient growing to 10 with the speed, generated without a word."""
    sign = law.parameters[name].sign
    if sign and nominal * sign <= 0:
        raise file.fail(where, f"{nominal:g} breaks the declared sign of {name!r} in law {law.name!r} "
                               f"({'positive' if sign > 0 else 'negative'})")
    lo, hi = law.admissible.bounds.get(name, (-math.inf, math.inf))
    if not lo <= nominal <= hi:
        raise file.fail(where, f"{nominal:g} is outside the admissible region of {name!r} in law {law.name!r} "
                               f"([{lo:g}, {hi:g}], its [admissible] bounds): the truth would be a law no "
                               f"material has")


def _wiring(file: ModelFile, law: LawSpec, inputs_table: dict):
    """(inputs, temperature_state, extra_columns): how the law meets the measured columns."""
    law_file = ModelFile(law.path, law.document)
    file.unknown_keys(inputs_table, set(law.inputs), "inputs")
    inputs = {name: _input_column(file, law_file, law, inputs_table, name) for name in law.inputs}
    temperature_state, extra = _state_columns(law_file, law)
    if temperature_state is not None and "temperature" in inputs.values():
        raise law_file.fail(f"measured.{temperature_state}", "the temperature column is both a state and an "
                                                             "input of the law")
    return inputs, temperature_state, extra


def _input_column(file: ModelFile, law_file: ModelFile, law: LawSpec, inputs_table: dict, name: str) -> str:
    """The input column that drives law input ``name``: the procedure's [inputs] entry, else
    the law's [measured] one; it must be one of :data:`INPUT_COLUMNS`."""
    if name in inputs_table:
        column = file.text(inputs_table, name, "inputs")
        where, src = f"inputs.{name}", file
    else:
        column = law.measured.get(name)
        where, src = f"measured.{name}", law_file
        if column is None:
            raise file.fail(f"inputs.{name}", f"law input {name!r} has no column: map it in the law's "
                                              f"[measured] table or here ({', '.join(INPUT_COLUMNS)})")
    if column not in INPUT_COLUMNS:
        raise src.fail(where, f"law input {name!r} is the column {column!r}; the generator drives inputs "
                              f"from {', '.join(INPUT_COLUMNS)} (map it in the procedure's [inputs] table)")
    return column


def _state_columns(law_file: ModelFile, law: LawSpec):
    """(temperature_state, extra_columns): the law's measured states (the mu column must be
    the coefficient; input, time and application columns cannot be states)."""
    state_names = [s.name for s in law.states]
    temperature_state, extra = None, {}
    for symbol, column in law.measured.items():
        if symbol not in state_names:
            continue
        if column == "temperature":
            temperature_state = symbol
        elif column == "mu":
            coefficient = law.coefficient
            if not (coefficient[0] == "name" and coefficient[1] == symbol):
                raise law_file.fail(f"measured.{symbol}", "the mu column holds the law's coefficient; "
                                                          f"state {symbol!r} is not the coefficient")
        elif column in INPUT_COLUMNS or column in ("time", "application"):
            raise law_file.fail(f"measured.{symbol}", f"state {symbol!r} cannot be the {column!r} column")
        else:
            extra[symbol] = column
    return temperature_state, extra


def _initial(file: ModelFile, law: LawSpec, table: dict) -> dict[str, float]:
    file.unknown_keys(table, {s.name for s in law.states}, "initial")
    return {name: file.number(value, f"initial.{name}") for name, value in table.items()}


def _check_names(law: LawSpec) -> None:
    law_file = ModelFile(law.path, law.document)
    for name in law.parameters:
        if name in RESERVED or name.startswith("state_"):
            raise law_file.fail(f"parameters.{name}", f"parameter name {name!r} clashes with a column of the "
                                                      "synthetic ground-truth file; rename it for the generator")


def load_procedure(procedure=None, *, schedule=None, law=None, scatter: float | None = None) -> ProcedureSpec:
    """Read a procedure (shipped name or path; default :data:`DEFAULT_PROCEDURE`).

    ``schedule``: a shipped schedule name or path replacing the procedure's schedule.
    ``law``: a law file instead of a procedure: its defaults are the nominal parameters
    (tribometer units), ``scatter`` (σ of ln, default 0) applies to every parameter, the
    schedule defaults to the default procedure's.
    """
    if law is not None and procedure is not None:
        raise UserError("give either a procedure or a law, not both")
    if scatter is not None and law is None:
        raise UserError("scatter applies to a law given without a procedure (--law)")
    if scatter is not None and not (math.isfinite(scatter) and 0.0 <= scatter <= 2.0):
        raise UserError(f"scatter must be in [0, 2] (standard deviation of ln), got {scatter}")
    if law is not None:
        return _from_law(Path(law).expanduser(), schedule, scatter)
    path = _resolve(DEFAULT_PROCEDURE if procedure is None else procedure, "procedure", None)
    file = ModelFile(path, read_toml(path))
    _require_head(file, "procedure", other="schedule")
    file.unknown_keys(file.doc, {"procedure", "parameters", "initial", "inputs", "block", "extra_noise",
                                 *SETTINGS}, "")
    head = file.table("procedure", required=True)
    file.unknown_keys(head, {"name", "title", "description", "law", "schedule"}, "procedure")
    name = file.text(head, "name", "procedure", required=False, default=path.stem)
    law_path = (path.parent / file.text(head, "law", "procedure")).resolve()
    if not law_path.is_file():
        raise file.fail("procedure.law", f"law file {head['law']!r} not found beside the procedure ({law_path})")
    law_spec = _law(law_path)
    sched = _schedule_of(file, head, name, schedule)
    inputs, temperature_state, extra = _wiring(file, law_spec, file.table("inputs"))
    sched_file = ModelFile(sched.path, sched.document)
    settings = {key: _settings(file, key, _settings(sched_file, key, cls())) for key, cls in SETTINGS.items()}
    extra_noise = {}
    for column, value in file.table("extra_noise").items():
        if column not in extra.values():
            raise file.fail(f"extra_noise.{column}", f"no extra column {column!r} (the law's [measured] maps "
                                                     f"states to: {', '.join(extra.values()) or 'none'})")
        extra_noise[column] = file.number(value, f"extra_noise.{column}")
    return ProcedureSpec(name, file.text(head, "title", "procedure", False, name), path, law_spec, sched,
                         _parameters(file, law_spec, file.table("parameters"), None),
                         _initial(file, law_spec, file.table("initial")), inputs, temperature_state, extra,
                         **settings, extra_noise=extra_noise)


def _from_law(law_path: Path, schedule, scatter) -> ProcedureSpec:
    """A procedure around a bare law file (``--law``): its defaults are the nominal values."""
    if not law_path.is_file():
        raise UserError("law file not found", source=str(law_path))
    law_spec = _law(law_path)
    if schedule is None:
        sched = load_procedure(None).schedule
    else:
        sched = read_schedule(_resolve(schedule, "schedule", None))
    file = ModelFile(law_path, {})
    inputs, temperature_state, extra = _wiring(file, law_spec, {})
    sched_file = ModelFile(sched.path, sched.document)
    settings = {key: _settings(sched_file, key, cls()) for key, cls in SETTINGS.items()}
    return ProcedureSpec(law_spec.name, law_spec.title, None, law_spec, sched,
                         _parameters(file, law_spec, None, scatter), {}, inputs, temperature_state, extra,
                         **settings, extra_noise={})


def _schedule_of(file: ModelFile, head: dict, name: str, override) -> Schedule:
    """The schedule a procedure runs: the override, its ``schedule`` key or its own blocks."""
    if override is not None:
        return read_schedule(_resolve(override, "schedule", None))
    if "schedule" in head:
        if "block" in file.doc:
            raise file.fail("procedure.schedule", "give either a schedule or [[block]] tables, not both")
        return read_schedule(_resolve(file.text(head, "schedule", "procedure"), "schedule", file.path))
    if "block" in file.doc:
        blocks, total, mean_duration = _blocks(file)
        return Schedule(name, name, file.path, total, mean_duration, blocks, {})
    raise file.fail("procedure.schedule", "missing: name a schedule or give [[block]] tables")
