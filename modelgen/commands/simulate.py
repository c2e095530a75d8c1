"""``modelgen simulate``: a bare friction-law file along given inputs (no mechanics)."""

from __future__ import annotations

import click

from ..lawsim import hold as _hold
from .options import FiniteFloat
from ..runtime.wording import count


def _pairs(items, option: str) -> dict[str, str]:
    """``("p=v", ...)`` -> {p: v}; one-line UserError naming the option otherwise."""
    from ..errors import UserError

    out = {}
    for item in items:
        if not item.strip(" ,"):   # an unset shell variable: not the same as leaving the option out
            raise UserError(f"{option}: expected NAME=VALUE, got {item!r}")
        for part in item.split(","):
            if not part.strip():
                continue
            if "=" not in part:
                raise UserError(f"{option}: expected NAME=VALUE, got {part.strip()!r}")
            key, value = (s.strip() for s in part.split("=", 1))
            if not key or not value:
                raise UserError(f"{option}: expected NAME=VALUE, got {part.strip()!r}")
            if key in out:
                raise UserError(f"{option}: {key!r} given twice")
            out[key] = value
    return out


def _numbers(pairs: dict[str, str], option: str) -> dict[str, float]:
    import math

    from ..errors import UserError

    out = {}
    for key, value in pairs.items():
        try:
            out[key] = float(value)
        except ValueError:
            raise UserError(f"{option}: {key}={value!r} is not a number") from None
        if not math.isfinite(out[key]):
            raise UserError(f"{option}: {key}={value!r} is not finite")
    return out


def _written_by_simulate(path, header: list[str] | None) -> bool:
    """Whether the existing file ``path`` is a trace ``modelgen simulate`` wrote: a Parquet file
    with its settings (metadata ``modelgen`` naming the law and the input hold), or a CSV file
    whose header row is the one this simulation writes (time, inputs, states, coefficient,
    definitions of the same law). ``header`` None: not known yet (judged after the run)."""
    import json

    if path.suffix.lower() in (".parquet", ".pq"):
        try:
            import pyarrow.parquet as pq

            meta = json.loads((pq.read_schema(path).metadata or {}).get(b"modelgen", b"{}"))
        except Exception:   # noqa: BLE001 - not a readable Parquet file: not ours
            return False
        return isinstance(meta, dict) and "law" in meta and "input_hold" in meta
    if header is None:
        return True
    try:
        with path.open("r", encoding="utf-8") as fh:
            first = fh.readline().rstrip("\r\n")
    except (OSError, UnicodeDecodeError):
        return False
    return first == ",".join(header)


def _check_out(out, inputs, law, header: list[str] | None = None) -> None:
    """``--out`` before the simulation (suffix, a folder, the inputs or law file itself, a file
    that is not a trace) and again before writing (``header``: the CSV header to be written):
    a file of yours is never replaced."""
    from pathlib import Path

    from ..errors import UserError

    path = Path(out)
    if path.suffix.lower() not in (".csv", ".parquet", ".pq"):
        raise UserError(f"--out: unknown file type {path.suffix.lower()!r} (expected .csv, .parquet or .pq)",
                        source=str(path))
    if not path.exists():
        import os

        folder = path.parent.absolute()
        while not folder.exists() and folder != folder.parent:
            folder = folder.parent
        if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
            raise UserError(f"--out: cannot write a file under {str(folder)!r} (not a writable folder)",
                            source=str(path))
        return
    if not path.is_file():
        raise UserError("--out: exists and is not a regular file; give a new file name", source=str(path))
    for what, other in (("inputs", inputs), ("law", law)):
        try:
            same = Path(other).exists() and path.samefile(other)
        except OSError:
            same = False
        if same:
            raise UserError(f"--out: is the {what} file; give another file name", source=str(path))
    if not _written_by_simulate(path, header):
        raise UserError("--out: exists and is not a trace written by `modelgen simulate` of this law; modelgen "
                        "never overwrites a file of yours, so give a new file name", source=str(path))


def _refuse_outside(law, params: dict) -> None:
    """``--set`` values that break a parameter's declared sign or the law's ``[admissible]``
    region are one line (as for ``cea`` and ``run``): a trace of a law no material has
    (rate-and-state with ``D_c = -1``: theta running to -1000) is not written."""
    from ..errors import UserError
    from ..identify.admissible import outside
    from ..lawsim.api import _law_path
    from ..symbolic.derive import friction_law
    from ..symbolic.spec import read_law

    if not params:
        return
    spec = read_law(_law_path(law))
    for name, value in params.items():
        declared = spec.parameters.get(name)
        if declared is not None and declared.sign and value * declared.sign <= 0:
            raise UserError(f"--set {name}={value:g}: breaks the declared sign of {name!r} "
                            f"({'positive' if declared.sign > 0 else 'negative'})", source=str(spec.path))
    if not spec.admissible.declared:
        return
    why = outside(friction_law(spec)[0], {k: v for k, v in params.items() if k in spec.parameters})[0]
    if why:
        raise UserError(f"--set: outside the admissible region of law {spec.name!r} ({why}); the law file's "
                        f"[admissible] declares where it is physical", source=str(spec.path))


@click.command("simulate")
@click.argument("law", type=click.Path(dir_okay=False))
@click.option("--inputs", "inputs", type=click.Path(dir_okay=False), required=True,
              help="CSV or Parquet file: a 'time' column (s, increasing) and one column per law input "
                   "(named as the input or as its [measured] column).")
@click.option("--out", "out", type=click.Path(dir_okay=False), default=None,
              help="Output file (.csv or .parquet): time, inputs, states, coefficient, definitions. "
                   "Default: CSV on standard output.")
@click.option("--set", "settings", multiple=True, metavar="NAME=VALUE",
              help="Override a law parameter's default (repeatable, or comma-separated).")
@click.option("--initial-state", "initial", multiple=True, metavar="STATE=VALUE|steady",
              help="Start value of a state (repeatable); states not given start at their steady state "
                   "for the first input.")
@click.option("--input-hold", "input_hold", type=click.Choice(_hold.HOLDS), default=_hold.DEFAULT,
              show_default=True,
              help="Inputs between samples: linear interpolation (the fits' and generator's convention) "
                   "or zero-order hold (a commanded schedule: each value holds until the next sample).")
@click.option("--columns", "columns", default=None, metavar="INPUT=COLUMN,...",
              help="Map law inputs (or time) to columns of the inputs file, e.g. v_lp=V.")
@click.option("--rtol", type=FiniteFloat(1e-14, 1e-2), default=1e-10, show_default=True,
              help="Relative tolerance of the integration.")
@click.option("--atol", type=FiniteFloat(1e-300, 1.0), default=1e-12, show_default=True,
              help="Absolute tolerance of the integration (per state).")
def command(law, inputs, out, settings, initial, input_hold, columns, rtol, atol):
    """Simulate the friction law of the law file LAW along the inputs of --inputs.

    Integrates the law's states (adaptive, to --rtol/--atol) from their start states and
    writes one row per input sample. Inputs may be zero (the holds of slide-hold-slide
    tests) wherever the law's rates are defined there; an output that is not finite is
    reported on standard error with its first row. A bare file name that is not a file is
    the shipped law of that name (ratestate.toml, ...).
    """
    from ..lawsim.api import simulate_law

    params = _numbers(_pairs(settings, "--set"), "--set")
    _refuse_outside(law, params)
    if out is not None:
        _check_out(out, inputs, law)
    start = _pairs(initial, "--initial-state")
    mapping = _pairs([columns] if columns is not None else [], "--columns")
    result = simulate_law(law, inputs, params=params, initial_state=start, input_hold=input_hold,
                          columns=mapping, rtol=rtol, atol=atol)
    for line in result.attrs["warnings"]:
        click.echo(f"modelgen: warning: {line}", err=True)
    if out is None:
        click.echo(result.csv(), nl=False)
        return
    _check_out(out, inputs, law, header=result.names)
    try:
        result.write(out)
    except OSError as exc:
        from ..errors import UserError

        raise UserError(f"--out: cannot write ({exc.strerror or exc})", source=str(out)) from None
    starts = ", ".join(f"{k} = {v:.6g} ({result.attrs['start_method'][k]})"
                       for k, v in result.attrs["initial_state"].items())
    click.echo(f"{out}: {count(len(result['time']), 'sample')} of law {result.attrs['law']!r} "
               f"(inputs {input_hold}); start: {starts or 'no states'}")
