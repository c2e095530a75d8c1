"""Shared command-line options: documented ranges, checked before any work starts.

Numeric options are click types with their ranges (a value outside is one line and exit
status 2 from click itself); list-valued options and addresses are parsed here with a
one-line :class:`~modelgen.errors.UserError` naming the option. The ranges are listed in
``docs/study.md`` and ``docs/identification.md``.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from pathlib import Path

import click

from ..errors import UserError

class FiniteFloat(click.FloatRange):
    """A float in a range; nan and inf are refused (click's ``FloatRange`` lets nan through,
    since every comparison with nan is false)."""

    def convert(self, value, param, ctx):
        number = click.FLOAT.convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number.", param, ctx)
        return super().convert(number, param, ctx)


#: seeds are non-negative 63-bit integers (numpy's SeedSequence takes any non-negative integer)
SEED = click.IntRange(0, 2**63 - 1)
#: bootstrap resamples
BOOTSTRAP = click.IntRange(1, 100_000)
#: Monte Carlo parameter sets per model (10^7 take about 15 s per model on one core)
MONTE_CARLO = click.IntRange(0, 10_000_000)
#: applications per bootstrap block when given (default: chosen from the data); a block longer
#: than the procedure is cut to its length
BLOCK_LENGTH = FiniteFloat(1.0, 1_000_000.0)
#: draws per application propagating the identification covariance to max Re (0 = off); the
#: draws of one model are evaluated in one batch, n_applications x draws parameter sets
IDENTIFICATION_DRAWS = click.IntRange(0, 10_000)
#: squeal frequency of the brake a minimal model stands for (Hz)
BRAKE_FREQUENCY = FiniteFloat(1.0, 1.0e6)
#: distinct fuzzy alpha-levels: a 2-D band is searched on (2 L - 1)^2 grid points per application
MAX_ALPHAS = 11
#: held-back full solves measuring a matrix model's reduced model in the study
FE_CHECKS = click.IntRange(0, 50)
#: points per axis of a matrix model's stability map in the study
FE_MAP = click.IntRange(0, 200)
#: ``cea``: eigenvalues per shift and the shift budget
CEA_PER_SHIFT = click.IntRange(1, 2000)
CEA_MAX_SHIFTS = click.IntRange(1, 1000)
#: the most shifts ``cea --batch`` places per round (given or defaulted from a cluster's workers)
CEA_MAX_BATCH = 64
#: waiting for a Dask scheduler to answer, s
SCHEDULER_TIMEOUT = FiniteFloat(0.1, 600.0)
#: fit: TVR weights, s^2 (default 0.003; see modelgen.identify.tvr)
TVR_WEIGHT = FiniteFloat(1e-12, 1e6)
#: fit/run --slow-misfit / --no-slow-misfit (modelgen.identify.slow_misfit)
SLOW_MISFIT_HELP = ("Standard errors of the least-squares fits (output error, algebraic least squares) count the "
                    "procedure's slow misfit, estimated from its own fits (docs/identification.md, Standard "
                    "errors); --no-slow-misfit: the sensor noise's alone.")
#: fit/run --average-step: block the data are averaged over, s (modelgen.identify.base.MAX_AVERAGE_STEP)
AVERAGE_STEP = FiniteFloat(0.0, 0.1, min_open=True)
AVERAGE_STEP_HELP = ("Data sampled faster are fitted on block means of this many seconds (default 0.01; a step at "
                     "or below the sampling step fits every sample; at most 0.1).")
#: fit --discover-consistency: |mean| / standard deviation of every coefficient
CONSISTENCY = FiniteFloat(0.0, 1e6)
_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
_ADDRESS = re.compile(r"(?:(?P<scheme>[a-z]+)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+)(?::(?P<port>\d{1,5}))?\Z")


def max_workers() -> int:
    """Upper bound of ``--workers`` / ``--jobs``: the usable CPUs, at least 2.

    The work is CPU-bound, so more processes than CPUs only add memory and start-up time.
    """
    from ..runtime.executor import usable_cpus

    return max(2, usable_cpus())


def workers_type(minimum: int = 1) -> click.IntRange:
    return click.IntRange(minimum, max_workers())


def parse_alphas(text: str, option: str = "--alphas") -> tuple[float, ...]:
    """Comma-separated fuzzy alpha-levels in [0, 1], at most :data:`MAX_ALPHAS` distinct ones."""
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise UserError(f"{option} expects comma-separated numbers in [0, 1], got {text!r}") from None
    if not values or any(not (math.isfinite(a) and 0.0 <= a <= 1.0) for a in values):
        raise UserError(f"{option} expects comma-separated numbers in [0, 1], got {text!r}")
    if len(set(values) | {0.0, 1.0}) > MAX_ALPHAS:
        raise UserError(f"{option}: at most {MAX_ALPHAS} distinct levels (0 and 1 included), "
                        f"got {len(set(values) | {0.0, 1.0})}")
    return values


def parse_models(text: str, option: str = "--models") -> tuple[str, ...]:
    """Comma-separated model names or paths: no empty entry, no entry twice."""
    entries = [entry.strip() for entry in text.split(",")]
    if not any(entries):
        raise UserError(f"{option} needs at least one model name")
    if any(not entry for entry in entries):
        raise UserError(f"{option}: empty entry in {text!r}")
    seen = set()
    for entry in entries:
        if entry in seen:
            raise UserError(f"{option}: {entry!r} is given twice")
        seen.add(entry)
    return tuple(entries)


def _number(text: str, option: str, name: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UserError(f"{option} {name}: {text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise UserError(f"{option} {name}: {text.strip()!r} is not a finite number")
    return value


def _name_and_value(item: str, option: str, form: str) -> tuple[str, str]:
    name, sep, value = item.partition("=")
    name = name.strip()
    if not sep or not name or not value.strip():
        raise UserError(f"{option} expects {form}, got {item!r}")
    return name, value


def parse_assignments(items, option: str = "--set") -> dict[str, float]:
    """Repeated ``NAME=VALUE`` options as name -> finite float; a name given twice is refused."""
    out: dict[str, float] = {}
    for item in items:
        name, value = _name_and_value(item, option, "NAME=VALUE")
        if name in out:
            raise UserError(f"{option} {name}: given twice")
        out[name] = _number(value, option, name)
    return out


def parse_ranges(items, option: str = "--range") -> dict[str, tuple[float, float]]:
    """Repeated ``NAME=LO:HI`` options as name -> (lo, hi), finite with lo < hi."""
    out: dict[str, tuple[float, float]] = {}
    for item in items:
        name, value = _name_and_value(item, option, "NAME=LO:HI")
        lo, sep, hi = value.partition(":")
        if not sep:
            raise UserError(f"{option} {name}: expected LO:HI, got {value.strip()!r}")
        bounds = (_number(lo, option, name), _number(hi, option, name))
        if not bounds[0] < bounds[1]:
            raise UserError(f"{option} {name}: LO must be below HI, got {value.strip()!r}")
        if name in out:
            raise UserError(f"{option} {name}: given twice")
        out[name] = bounds
    return out


def scheduler_address(address: str | None, option: str = "--scheduler") -> str | None:
    """A Dask scheduler address ``[scheme://]host[:port]`` (schemes tcp, tls, ws, wss, ucx)."""
    if address is None:
        return None
    match = _ADDRESS.match(address.strip())
    if not match:
        raise UserError(f"{option}: {address!r} is not a scheduler address (e.g. tcp://host:8786)")
    scheme, port = match["scheme"] or "tcp", match["port"]
    if scheme not in _SCHEMES:
        raise UserError(f"{option}: unknown protocol {scheme!r} in {address!r} (use one of {', '.join(_SCHEMES)})")
    if port is not None and not 1 <= int(port) <= 65535:
        raise UserError(f"{option}: port {port} is outside 1..65535 in {address!r}")
    return f"{scheme}://{match['host']}" + (f":{port}" if port else "")


def writable_folder(path: str | os.PathLike, option: str = "--out") -> Path:
    """Create ``path`` (and parents) and prove a file can be written there, before any work."""
    text = os.fspath(path)
    if not text.strip():
        raise UserError(f"{option}: empty folder name")
    folder = Path(text).expanduser()
    if folder.exists() and not folder.is_dir():
        raise UserError(f"{option}: {text!r} exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".modelgen-write-test-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UserError(f"{option}: cannot write into {text!r} ({exc.strerror})") from None
    return folder


def _set_verbosity(ctx, param, value):
    """``--quiet`` (warnings only) or ``-v`` (details) from where the option is given on."""
    from ..runtime import logs

    if param.name == "quiet" and value:
        logs.configure(-1)
    elif param.name == "verbose" and value:
        logs.configure(1)
    return value


#: ``-q`` / ``--quiet``: no progress output (warnings and errors only); exposed to the command
quiet_option = click.option("-q", "--quiet", is_flag=True, callback=_set_verbosity,
                            help="No progress output (warnings and errors only).")
#: ``-v`` / ``--verbose``: details of every stage (DEBUG log lines)
verbose_option = click.option("-v", "--verbose", count=True, expose_value=False, callback=_set_verbosity,
                              help="Details of every stage (debug lines).")


class Choices(click.Choice):
    """A choice whose values come from where they are registered, read when first needed
    (``--help`` of the group and the other commands never import them)."""

    def __init__(self, values, always=("auto",)):
        self._values = values
        self._always = tuple(always)
        super().__init__((), case_sensitive=True)

    def convert(self, value, param, ctx):
        # ``always``: values every registry lists (the default ``auto``), accepted without
        # importing the registry (``--fit-strategy``'s imports the identification code)
        if isinstance(value, str) and value in self._always:
            return value
        return super().convert(value, param, ctx)

    @property
    def choices(self):
        return tuple(self._values())

    @choices.setter
    def choices(self, value):
        pass


def evaluator_backends() -> list[str]:
    """``--backend``: auto, the generated backends that have an evaluator, reference."""
    from ..model import backends

    return list(backends())


def fit_strategies() -> list[str]:
    """``--strategy`` / ``--fit-strategy``: auto and the registered identification strategies."""
    from ..identify.fit import STRATEGIES

    return ["auto", *STRATEGIES]


def require_companion(name: str, companion: str, present: bool, why: str = "") -> None:
    """A ``--name`` given on the command line that takes effect only with ``companion`` (not
    ``present``) is one line: such a setting used to be ignored without a word. ``name``:
    the parameter's name in the command (``scheduler_timeout``)."""
    import click

    from ..errors import UserError

    if present:
        return
    if click.get_current_context().get_parameter_source(name) == click.core.ParameterSource.COMMANDLINE:
        option = "--" + name.replace("_", "-")
        raise UserError(f"{option} takes effect only with {companion}, which is not given{why}: "
                        f"add it or leave {option} out")


def load_distinct(given_models, what: str = "MODEL") -> list:
    """The models ``given_models`` name (shipped names or file paths), loaded in order; two
    entries that are the same model (a name twice, a name and its file, two files with one
    model name: they would write the same files) are refused in one line, as ``run --models``
    refuses them."""
    from ..model import load_model

    loaded, first = [], {}
    for given in given_models:
        if str(given) in first.values():
            raise UserError(f"{what}: {str(given)!r} is given twice")
        model = load_model(given)
        if model.name in first:
            raise UserError(f"{what}: {str(given)!r} and {first[model.name]!r} are both model {model.name!r}")
        first[model.name] = str(given)
        loaded.append(model)
    return loaded
