"""``simulate_law``: a bare friction-law file along given inputs (no mechanics needed).

See ``docs/model-files.md`` (section *Simulating a law on its own*) and ``modelgen simulate``.
"""

from __future__ import annotations

import os

import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import UserError
from . import hold as _hold
from .compiled import law_functions
from .integrate import ATOL, RTOL, IntegrationFailed, integrate
from .steady import NoSteadyState, steady_state

#: value of ``initial_state`` entries that ask for the steady state at the first input
STEADY = "steady"


def _law_path(law) -> Path:
    from ..errors import NOT_TEXT_NAME
    from ..paths import models_dir

    try:
        os.fspath(law).encode("utf-8")
    except UnicodeEncodeError:
        raise UserError(NOT_TEXT_NAME, source=os.fsencode(law).decode("utf-8", "backslashreplace")) from None
    path = Path(law)
    shipped = models_dir()
    if not path.exists() and path.parent == Path(".") and (shipped / path.name).is_file():
        return shipped / path.name     # a shipped law by its bare file name
    if not path.exists():
        laws = sorted(f.name for f in shipped.glob("*.toml") if "[law]" in f.read_text(encoding="utf-8"))
        raise UserError(f"no such law file (shipped laws: {', '.join(laws)})", source=str(path))
    return path


class Inputs(dict):
    """Columns of an inputs table: name -> (n,) float64 array; ``source`` names the file."""

    source: str = "inputs"
    decimal: str = "."


def _delimiter(header: str) -> str:
    return max((",", ";", "\t"), key=lambda d: len(header.split(d)))


_DECIMAL_COMMA = re.compile(r"^\s*\"?[-+]?\d+,\d+(?:[eE][-+]?\d+)?\"?\s*$")


def _decimal(delimiter: str, first: str) -> str:
    """``","`` when a semicolon- or tab-separated file writes its first data line with a
    decimal comma (``0,41``) and no decimal point, as a spreadsheet in a German or French
    locale does (the measurement reader's rule, docs/data.md); else ``"."``."""
    fields = first.split(delimiter)
    if delimiter != "," and any(_DECIMAL_COMMA.match(f) for f in fields) and not any("." in f for f in fields):
        return ","
    return "."


def read_inputs(path) -> Inputs:
    """A CSV (header row; comma, semicolon or tab) or Parquet file as :class:`Inputs`
    (one-line UserError naming the file if it cannot be read)."""
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise UserError("no such file" if not path.exists() else "not a regular file", source=str(path))
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".parquet", ".pq"):
        raise UserError(f"unknown file type {suffix!r} (expected .csv, .parquet or .pq)", source=str(path))
    try:
        if suffix == ".csv":
            with path.open("r", encoding="utf-8-sig") as fh:
                header = fh.readline()
                first = next((line for line in fh if line.strip()), "")
            delimiter = _delimiter(header)
            decimal = _decimal(delimiter, first)
            table = pcsv.read_csv(path, parse_options=pcsv.ParseOptions(delimiter=delimiter),
                                  convert_options=pcsv.ConvertOptions(decimal_point=decimal))
        else:
            table = pq.read_table(path)
    except Exception as exc:   # noqa: BLE001 - any reader failure is one line naming the file
        raise UserError(f"not a readable {suffix.lstrip('.')} file ({str(exc).splitlines()[0][:200]})",
                        source=str(path)) from None
    out = Inputs()
    out.decimal = decimal if suffix == ".csv" else "."
    for name in table.column_names:
        out[name] = table.column(name).to_numpy(zero_copy_only=False)
    out.source = str(path)
    return out


class LawSimulation:
    """The result of :func:`simulate_law`: ``columns`` name -> (T,) array in output order
    (``time``, inputs, states, coefficient, definitions) and ``attrs`` (see there)."""

    def __init__(self, columns: dict, attrs: dict):
        self.columns, self.attrs = columns, attrs

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    @property
    def names(self) -> list[str]:
        return list(self.columns)

    def write(self, path) -> None:
        """Write the columns to CSV (17 significant digits) or Parquet (by the suffix) atomically,
        with the settings as JSON in the Parquet metadata (key ``modelgen``)."""
        import json

        import pyarrow as pa
        import pyarrow.parquet as pq

        from ..runtime.atomic import write_bytes, write_text

        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".csv", ".parquet", ".pq"):
            raise UserError(f"--out: unknown file type {suffix!r} (expected .csv, .parquet or .pq)", source=str(path))
        if suffix == ".csv":
            write_text(path, self.csv())
        else:
            table = pa.table(self.columns)
            table = table.replace_schema_metadata({"modelgen": json.dumps(self.attrs, default=str)})
            sink = pa.BufferOutputStream()
            pq.write_table(table, sink)
            write_bytes(path, sink.getvalue().to_pybytes())

    def csv(self) -> str:
        """The columns as CSV text (header row; every value with 17 significant digits)."""
        lines = [",".join(self.columns)]
        lines += [",".join(repr(float(v)) for v in row) for row in zip(*self.columns.values())]
        return "\n".join(lines) + "\n"


def _column(frame, name: str, candidates, source: str) -> np.ndarray:
    for column in candidates:
        if column in frame:
            try:
                values = np.asarray(frame[column], dtype=np.float64)
            except (TypeError, ValueError):
                comma = getattr(frame, "decimal", ".") == ","
                def readable(v, comma=comma):
                    if comma:
                        return bool(_DECIMAL_COMMA.match(str(v))) or (_is_number(v) and "." not in str(v))
                    return _is_number(v)

                row = next((i for i, v in enumerate(frame[column]) if not readable(v)), 0)
                hint = (" (the file is read with a decimal comma, as its first data line; a decimal point is "
                        "not a number then)" if comma else "")
                raise UserError(f"column {column!r} is not numeric: row {row + 1} holds "
                                f"{str(frame[column][row])[:40]!r}{hint}", source=source) from None
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:
                raise UserError(f"column {column!r}: no value at row {int(bad[0]) + 1} ({bad.size} row(s) without a "
                                f"finite number); an input must be given at every sample", source=source)
            return values
    raise UserError(f"missing column {' or '.join(repr(c) for c in dict.fromkeys(candidates))} (for {name}); "
                    f"columns present: {', '.join(map(str, frame))}", source=source)


def _is_number(value) -> bool:
    try:
        float(value)
    except (TypeError, ValueError):
        return value is None
    return True


def _parameters(fns, params: Mapping | None, where: str) -> list[float]:
    values = dict(fns.defaults)
    for name, value in (params or {}).items():
        if name not in fns.defaults:
            raise UserError(f"{where}: unknown parameter {name!r} (parameters: {', '.join(fns.params)})",
                            source=fns.source)
        values[name] = float(value)
    return [values[n] for n in fns.params]


def simulate_law(law, inputs, *, params: Mapping | None = None, initial_state: Mapping | None = None,
                 input_hold: str = _hold.DEFAULT, columns: Mapping[str, str] | None = None,
                 rtol: float = RTOL, atol: float = ATOL):
    """Integrate the friction law of a law file along sampled inputs.

    ``law``: a law-file path (a shipped law by its bare file name, e.g. ``"ratestate.toml"``),
    a ``LawSpec`` or a ``FrictionLaw``. ``inputs``: a CSV/Parquet path or a mapping (name -> array) with
    a ``time`` column (s, strictly increasing, any spacing) and one column per law
    input — named as the input, as its ``[measured]`` column, or as ``columns[input]``. Inputs
    may be zero (a hold) wherever the law's rates are finite there.
    ``params``: name -> value overriding the law's defaults. ``initial_state``: state ->
    number (held) or ``"steady"``; every state not given starts at its steady state for the
    first input with the given ones held (:mod:`.steady`: Newton, pseudo-transient
    relaxation, continuation from a nearby steady state). ``input_hold``: ``"linear"`` or
    ``"zoh"`` (:mod:`.hold`). ``rtol``/``atol``: integration tolerances.

    Returns a :class:`LawSimulation` with the columns ``time``, the inputs, every state, the coefficient (under
    its state's or parameter's name, else ``coefficient``) and every definition, one row per
    sample; ``attrs`` holds ``law``, ``source``, ``input_hold``, ``parameters``,
    ``initial_state`` (values), ``start_method`` (state -> how it was found) and ``warnings``
    (non-finite outputs: where the law is not defined).
    """
    from ..symbolic.derive import FrictionLaw
    from ..symbolic.spec import LawSpec

    try:
        input_hold = _hold.check(input_hold)
    except ValueError as exc:
        raise UserError(f"input_hold: {exc}") from None
    if not (rtol > 0 and atol > 0):
        raise UserError(f"tolerances must be positive, got rtol={rtol!r}, atol={atol!r}")
    fns = law_functions(law if isinstance(law, LawSpec | FrictionLaw) else _law_path(law))
    frame = read_inputs(inputs) if isinstance(inputs, str | Path) else inputs
    source = str(getattr(frame, "source", "inputs"))
    columns = dict(columns or {})
    unknown = [k for k in columns if k not in (*fns.inputs, "time")]
    if unknown:
        raise UserError(f"columns: {unknown[0]!r} is not an input of law {fns.name!r} "
                        f"(inputs: {', '.join(fns.inputs) or 'none'})")
    time = _column(frame, "time", [columns.get("time", "time")], source)
    if time.size < 1:
        raise UserError("no data rows", source=source)
    steps = np.diff(time)
    if np.any(steps <= 0):
        row = int(np.flatnonzero(steps <= 0)[0]) + 2
        raise UserError(f"time does not increase at row {row} ({time[row - 2]:g} s -> {time[row - 1]:g} s)",
                        source=source)
    U = np.array([_column(frame, name, [columns.get(name, name), fns.measured.get(name, name)], source)
                  for name in fns.inputs]).reshape(len(fns.inputs), time.size)
    p = _parameters(fns, params, "parameter override")
    x0, methods = _start(fns, U[:, 0], p, initial_state or {})
    try:
        X = integrate(fns, time, U, p, x0, input_hold, rtol, atol)
    except IntegrationFailed as exc:
        raise UserError(f"law {fns.name!r}: {exc} (row {exc.row + 1} of the inputs; at "
                        f"{_describe(fns, U[:, exc.row])})", source=source) from None
    with np.errstate(all="ignore"):
        outputs = fns.outputs(X, U, p)
    out = {"time": time}
    out.update(zip(fns.inputs, U))
    out.update(zip(fns.states, X))
    for name, values in outputs.items():
        out.setdefault(name, values)
    warnings = []
    for name, values in out.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            warnings.append(f"{name} is not finite at {bad.size} sample(s), first at row {bad[0] + 1} "
                            f"(t = {time[bad[0]]:g} s, {_describe(fns, U[:, bad[0]])}): the law is not defined there")
    return LawSimulation(out, {"law": fns.name, "source": fns.source, "inputs": source, "input_hold": input_hold,
                         "parameters": dict(zip(fns.params, p)), "initial_state": dict(zip(fns.states, map(float, x0))),
                         "start_method": methods, "warnings": warnings, "rtol": rtol, "atol": atol})


def _describe(fns, u) -> str:
    return ", ".join(f"{n} = {float(v):g}" for n, v in zip(fns.inputs, u)) or "no inputs"


def _start(fns, u0, p, initial: Mapping) -> tuple[np.ndarray, dict]:
    """Start states (n,) and how each was found."""
    fixed, methods = _given_states(fns, initial)
    guess = np.array([fixed.get(i, 1.0) for i in range(len(fns.states))])
    if len(fixed) == len(fns.states):
        return guess, methods
    _require_steady_state(fns, guess, u0, p, fixed)
    try:
        x0, how = steady_state(lambda x: fns.rates(x, u0, p), lambda x: fns.jacobian(x, u0, p), guess, fixed)
    except NoSteadyState as exc:
        free = [s for i, s in enumerate(fns.states) if i not in fixed]
        raise UserError(f"law {fns.name!r}: no steady state of {', '.join(free)} at the first input "
                        f"({_describe(fns, u0)}; {exc}); give start values with initial_state "
                        f"(--initial-state NAME=VALUE)", source=fns.source) from None
    methods.update({s: how for i, s in enumerate(fns.states) if i not in fixed})
    return x0, methods


def _given_states(fns, initial: Mapping) -> tuple[dict[int, float], dict[str, str]]:
    """The start values given as numbers (state index -> value) and their method ``given``;
    states given as ``steady`` are left to the steady-state search."""
    fixed, methods = {}, {}
    for name, value in initial.items():
        if name not in fns.states:
            raise UserError(f"initial_state: {name!r} is not a state of law {fns.name!r} "
                            f"(states: {', '.join(fns.states) or 'none'})", source=fns.source)
        if isinstance(value, str) and value == STEADY:
            continue
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise UserError(f"initial_state: {name} = {value!r} is neither a number nor {STEADY!r}") from None
        if not np.isfinite(number):
            raise UserError(f"initial_state: {name} = {value!r} is not finite")
        fixed[fns.states.index(name)] = number
        methods[name] = "given"
    return fixed, methods


def _require_steady_state(fns, guess, u0, p, fixed) -> None:
    """A free state whose rate does not depend on the free states and is nonzero has no
    steady state: one line asking for its start value."""
    for i, name in enumerate(fns.states):
        if i in fixed:
            continue
        with np.errstate(all="ignore"):
            row, rate = fns.jacobian(guess, u0, p)[i], fns.rates(guess, u0, p)[i]
        if not np.any(row[[j for j in range(len(guess)) if j not in fixed]]) and rate != 0:
            raise UserError(f"law {fns.name!r}: no steady state of {name}: its rate does not depend on the states "
                            f"and is {rate:g} at the first input ({_describe(fns, u0)}); give its start value "
                            f"with initial_state (--initial-state {name}=VALUE)", source=fns.source)
