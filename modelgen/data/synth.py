"""Synthetic AUT-like tribometer procedure with known ground truth.

A pin of 2 cm² (2 cm along the sliding direction, 1 cm across) is pressed on a rotating
disc. Each application has a set pressure and sliding speed; the friction-power level
``F_n * v`` is raised in blocks over the procedure. Inside an application the normal
force ramps in from 10 % to its set value, which together with the disc-temperature
transient makes the Ostermeyer parameters identifiable.

Friction follows the Ostermeyer law (tribometer units: ``r = F_n * v`` in W, T in °C)::

    mu'  = -alpha * ((beta + |r|) * mu - gamma * T_p)
    T_p' = -delta * (T_p - T0 - epsilon * |r|)

with parameters drawn per application around a nominal set (aleatory variability). The
disc temperature and the friction state are carried over between applications; the disc
cools towards ambient in the pause, the friction state is frozen while not sliding.

On top of the law (switch off with ``model_error=False``) a slower patch process the law
does not contain modulates the coefficient of friction: a wear/patch memory that wanders
from application to application (continuous across application boundaries, so it drifts
inside each application) and a patch growth/destruction cycle of 15–40 s period. The
measured signals add white sensor noise and a small slow drift of the sensors.

The law is linear in (mu, T_p) for a given r(t); each sample step is integrated exactly
with r held at the interval's midpoint value, vectorised over all applications. The
carried-over state is found from the affine end-of-application maps (one pass with unit
initial states), so the procedure costs two vectorised sweeps, not one per application.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UserError

GENERATOR_VERSION = "1"

#: pin contact area, m² (2 cm x 1 cm)
PIN_AREA = 2.0e-4
#: set pressures of the schedule, MPa; normal force = pressure * PIN_AREA
PRESSURES_MPA = (0.5, 1.0, 1.5)
#: friction-power levels F_n * v of the blocks, W (geometric, lowest to highest)
POWER_LEVELS_W = (250.0, 2500.0)
#: number of power blocks for a full-length procedure
N_BLOCKS = 12
#: normal-force ramp-in: start fraction of the set force and ramp duration (s)
RAMP_START_FRACTION = 0.1
RAMP_SECONDS = 3.0
#: pause between applications (s), disc cooling rate in the pause (1/s), ambient (°C)
PAUSE_SECONDS = 60.0
PAUSE_COOLING_RATE = 1.6e-3
AMBIENT_C = 25.0
#: disc temperature at the start of application 1 (after bedding-in), °C
INITIAL_TEMPERATURE_C = 107.0

#: nominal Ostermeyer parameters, tribometer units (r in W, T in °C, t in s)
NOMINAL = {
    "alpha": 1.0e-4,     # 1/(W s)
    "beta": 3000.0,      # W
    "gamma": 10.7,       # W/°C
    "delta": 0.08,       # 1/s
    "epsilon": 0.04,     # °C/W
    "T0": 110.0,         # °C
}
#: per-application log-normal scatter of each parameter (standard deviation of ln)
SCATTER = {"alpha": 0.15, "beta": 0.06, "gamma": 0.04, "delta": 0.10, "epsilon": 0.08, "T0": 0.04}
PARAMETER_NAMES = tuple(NOMINAL)

#: model-error process (relative modulation of mu)
MEMORY_SIGMA = 0.025      # stationary std of the application-to-application patch memory
MEMORY_CORRELATION = 0.97  # lag-1 correlation of the memory between applications
CYCLE_AMPLITUDE = 0.008   # relative amplitude of the patch growth/destruction cycle
CYCLE_PERIOD_S = (15.0, 40.0)
#   wear, and with it the patch turnover, grows with friction power: the cycle amplitude
#   scales as (P / PATCH_POWER_W) ** PATCH_POWER_EXPONENT
PATCH_POWER_W = 700.0
PATCH_POWER_EXPONENT = 1.0

#: sensor noise (standard deviations) and drift
NOISE = {"mu": 0.0025, "temperature": 0.3, "normal_force": 0.003, "velocity": 0.002}
#   normal_force and velocity noise are relative to the set value
TEMPERATURE_DRIFT_C = 1.5   # temperature sensor drift over the whole procedure, °C
MU_DRIFT_SIGMA = 0.001      # std of the slow random-walk offset of the COF sensor

COLUMNS = ("time", "application", "mu", "temperature", "normal_force", "velocity")


@dataclass(frozen=True)
class Schedule:
    """Set values per application, arrays of shape (n_applications,)."""

    pressure_mpa: np.ndarray
    normal_force: np.ndarray   # N
    velocity: np.ndarray       # m/s
    block: np.ndarray          # block index, 0-based

    @property
    def power(self) -> np.ndarray:
        """Set friction-power level F_n * v, W."""
        return self.normal_force * self.velocity


def schedule(n_applications: int) -> Schedule:
    """The block schedule: power levels rise geometrically, pressures cycle inside a block.

    Each block holds one power level; inside it the applications cycle through
    :data:`PRESSURES_MPA` with the speed set so that ``F_n * v`` stays at the level.
    """
    n = n_applications
    n_blocks = min(N_BLOCKS, n)
    block = (np.arange(n) * n_blocks) // n
    lo, hi = POWER_LEVELS_W
    levels = lo * (hi / lo) ** (np.arange(n_blocks) / max(n_blocks - 1, 1))
    start_of_block = np.searchsorted(block, block)
    pressure = np.asarray(PRESSURES_MPA)[(np.arange(n) - start_of_block) % len(PRESSURES_MPA)]
    force = pressure * 1.0e6 * PIN_AREA
    velocity = levels[block] / force
    return Schedule(pressure, force, velocity, block)


def draw_parameters(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """Per-application true Ostermeyer parameters (log-normal around :data:`NOMINAL`)."""
    return {
        name: NOMINAL[name] * np.exp(SCATTER[name] * rng.standard_normal(n))
        for name in PARAMETER_NAMES
    }


def set_profiles(sched: Schedule, time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free normal force and speed, each (n_applications, n_samples).

    time: (n_samples,) seconds since the start of the application.
    """
    ramp = np.clip(time / RAMP_SECONDS, 0.0, 1.0)
    shape = RAMP_START_FRACTION + (1.0 - RAMP_START_FRACTION) * (0.5 - 0.5 * np.cos(np.pi * ramp))
    force = sched.normal_force[:, None] * shape[None, :]
    velocity = np.broadcast_to(sched.velocity[:, None], force.shape)
    return force, np.array(velocity)


def _step(mu, T, r, dt, p):
    """Exact step of the Ostermeyer law over dt with |r| held constant (arrays broadcast)."""
    a = p["alpha"] * (p["beta"] + r)
    d = p["delta"]
    T_inf = p["T0"] + p["epsilon"] * r
    ea = np.exp(-a * dt)
    ed = np.exp(-d * dt)
    diff = a - d
    small = np.abs(diff * dt) < 1e-8
    # (ed - ea) / (a - d), with its limit dt*ea where a == d
    mix = np.where(small, dt * ea, (ed - ea) / np.where(small, 1.0, diff))
    b = p["alpha"] * p["gamma"]
    mu_next = mu * ea + b * (T_inf * (1.0 - ea) / a + (T - T_inf) * mix)
    T_next = T_inf + (T - T_inf) * ed
    return mu_next, T_next


def integrate_law(params, power, dt, mu0, T0_state, store=True):
    """Integrate the Ostermeyer law over each application.

    params: name -> (n_apps,) or scalar; power: |r| = |F_n v|, (n_apps, n_samples) W;
    mu0, T0_state: start states (n_apps,) or broadcastable (k, n_apps).
    Returns (mu, T) of shape (..., n_apps, n_samples) if store, else the end states.
    """
    mu = np.asarray(mu0, dtype=float)
    T = np.asarray(T0_state, dtype=float)
    n_samples = power.shape[-1]
    mid = 0.5 * (power[:, 1:] + power[:, :-1])
    if store:
        mu_out = np.empty(np.broadcast_shapes(mu.shape, T.shape) + (n_samples,))
        T_out = np.empty_like(mu_out)
        mu_out[..., 0] = mu
        T_out[..., 0] = T
    for k in range(n_samples - 1):
        mu, T = _step(mu, T, mid[:, k], dt, params)
        if store:
            mu_out[..., k + 1] = mu
            T_out[..., k + 1] = T
    return (mu_out, T_out) if store else (mu, T)


def carried_over_starts(params, power, dt, n_apps):
    """Start states (mu, T_p) of every application, carrying the state across pauses.

    One vectorised sweep with unit start states gives each application's affine map
    end = Phi @ start + c; the carry-over is then a cheap loop over applications.
    """
    mu_s = np.array([0.0, 1.0, 0.0])[:, None]
    T_s = np.array([0.0, 0.0, 1.0])[:, None]
    mu_e, T_e = integrate_law(params, power, dt, mu_s, T_s, store=False)
    c_mu, c_T = mu_e[0], T_e[0]
    phi_mm, phi_mT = mu_e[1] - c_mu, mu_e[2] - c_mu
    phi_TT = T_e[2] - c_T
    cool = math.exp(-PAUSE_COOLING_RATE * PAUSE_SECONDS)
    mu_start = np.empty(n_apps)
    T_start = np.empty(n_apps)
    T = INITIAL_TEMPERATURE_C
    r0 = power[0, 0]
    mu = params["gamma"][0] * T / (params["beta"][0] + r0)  # quasi-steady start
    for i in range(n_apps):
        mu_start[i], T_start[i] = mu, T
        mu, T = phi_mm[i] * mu + phi_mT[i] * T + c_mu[i], phi_TT[i] * T + c_T[i]
        T = AMBIENT_C + (T - AMBIENT_C) * cool
    return mu_start, T_start


def model_error(rng: np.random.Generator, n_apps: int, time: np.ndarray, duration: float,
                power: np.ndarray):
    """Relative modulation of mu by the patch process, (n_apps, n_samples).

    Memory: an AR(1) sequence over application boundaries, linearly interpolated over
    each application (so it drifts within one). Cycle: a sinusoid of random period and
    phase per application.
    """
    rho = MEMORY_CORRELATION
    shocks = rng.standard_normal(n_apps + 1) * MEMORY_SIGMA * math.sqrt(1.0 - rho * rho)
    memory = np.empty(n_apps + 1)
    memory[0] = MEMORY_SIGMA * rng.standard_normal()
    for i in range(1, n_apps + 1):
        memory[i] = rho * memory[i - 1] + shocks[i]
    frac = time / duration
    drift = memory[:-1, None] + (memory[1:] - memory[:-1])[:, None] * frac[None, :]
    period = rng.uniform(*CYCLE_PERIOD_S, n_apps)
    phase = rng.uniform(0.0, 2.0 * np.pi, n_apps)
    amp = CYCLE_AMPLITUDE * rng.uniform(0.5, 1.5, n_apps)
    amp = amp * (power / PATCH_POWER_W) ** PATCH_POWER_EXPONENT
    cycle = amp[:, None] * np.sin(2.0 * np.pi * time[None, :] / period[:, None] + phase[:, None])
    return drift + cycle


@dataclass
class Procedure:
    """A generated procedure in memory: noise-free truth and measured signals.

    Signal arrays are (n_applications, n_samples); parameter arrays (n_applications,).
    """

    time: np.ndarray            # (n_apps, n_samples) procedure time, s
    params: dict
    schedule: Schedule
    truth: dict                 # noise-free: mu, mu_law, temperature, normal_force, velocity, patch
    measured: dict              # time-aligned measured columns
    model_error: bool


def generate(n_applications=461, seed=0, duration=50.0, rate=100.0, model_error_on=True):
    """Generate the procedure in memory (see module docstring). Returns :class:`Procedure`."""
    n_apps = int(n_applications)
    n_samples = int(round(duration * rate))
    if n_apps < 1:
        raise UserError(f"--applications must be >= 1 (got {n_applications})")
    if n_samples < 100:
        raise UserError(f"duration * rate must give >= 100 samples (got {n_samples})")
    dt = 1.0 / rate
    seq = np.random.SeedSequence(seed)
    rng_par, rng_err, rng_noise, rng_drift = (np.random.default_rng(s) for s in seq.spawn(4))

    sched = schedule(n_apps)
    params = draw_parameters(rng_par, n_apps)
    t_local = np.arange(n_samples) * dt
    force, velocity = set_profiles(sched, t_local)
    power = np.abs(force * velocity)
    mu_start, T_start = carried_over_starts(params, power, dt, n_apps)
    mu_law, temp = integrate_law(params, power, dt, mu_start, T_start)
    patch = (model_error(rng_err, n_apps, t_local, duration, sched.power) if model_error_on
             else np.zeros_like(mu_law))
    mu_true = mu_law * (1.0 + patch)

    time = (np.arange(n_apps) * (n_samples * dt))[:, None] + t_local[None, :]
    total = time[-1, -1] if time.size else 1.0
    t_drift = TEMPERATURE_DRIFT_C * time / total
    walk = np.cumsum(rng_drift.standard_normal(n_apps + 1))
    walk = MU_DRIFT_SIGMA * (walk - walk.mean()) / max(walk.std(), 1e-12)
    mu_drift = np.interp(time.ravel(), np.linspace(0.0, total, n_apps + 1), walk).reshape(time.shape)
    shape = mu_true.shape
    measured = {
        "time": time,
        "application": np.broadcast_to(np.arange(1, n_apps + 1)[:, None], shape),
        "mu": mu_true + mu_drift + NOISE["mu"] * rng_noise.standard_normal(shape),
        "temperature": temp + t_drift + NOISE["temperature"] * rng_noise.standard_normal(shape),
        "normal_force": force * (1.0 + NOISE["normal_force"] * rng_noise.standard_normal(shape)),
        "velocity": velocity * (1.0 + NOISE["velocity"] * rng_noise.standard_normal(shape)),
    }
    truth = {"mu": mu_true, "mu_law": mu_law, "temperature": temp, "normal_force": force,
             "velocity": velocity, "patch": patch}
    return Procedure(time, params, sched, truth, measured, model_error_on)


def steady_state(params: dict, power) -> tuple:
    """Steady state (mu, T_p) of the generator's Ostermeyer law at |r| = ``power`` (same units as params)."""
    power = np.abs(np.asarray(power, dtype=float))
    T = params["T0"] + params["epsilon"] * power
    return params["gamma"] * T / (params["beta"] + power), T


def truth_path(path: Path) -> Path:
    """Where the ground truth of a synthetic procedure file lives: ``<stem>.truth.parquet``."""
    path = Path(path)
    return path.with_name(path.name.rsplit(".", 1)[0] + ".truth.parquet")


def _metadata(proc: Procedure, seed, duration, rate) -> dict:
    return {
        "generator": "modelgen.data.synth",
        "generator_version": GENERATOR_VERSION,
        "n_applications": int(proc.time.shape[0]),
        "seed": seed,
        "duration_s": duration,
        "rate_hz": rate,
        "model_error": proc.model_error,
        "pin_area_m2": PIN_AREA,
        "nominal_parameters": NOMINAL,
        "parameter_scatter": SCATTER,
    }


def _chunks(n_apps: int, n_samples: int, rows_per_group: int = 1 << 18):
    step = max(1, rows_per_group // max(n_samples, 1))
    for lo in range(0, n_apps, step):
        yield slice(lo, min(lo + step, n_apps))


def _write_measured(proc: Procedure, path: Path, meta: dict, suffix: str) -> None:
    import pyarrow as pa

    n_apps, n_samples = proc.time.shape
    schema = pa.schema([(c, pa.int64() if c == "application" else pa.float64()) for c in COLUMNS],
                       metadata={"modelgen": json.dumps(meta)})

    def table(sl):
        cols = [np.ascontiguousarray(proc.measured[c][sl]).ravel() for c in COLUMNS]
        return pa.Table.from_arrays([pa.array(a) for a in cols], schema=schema)

    if suffix in (".parquet", ".pq"):
        import pyarrow.parquet as pq

        # dictionary encoding only where values repeat: 5x faster, smaller
        with pq.ParquetWriter(path, schema, use_dictionary=["application"]) as writer:
            for sl in _chunks(n_apps, n_samples):
                writer.write_table(table(sl))
    elif suffix == ".csv":
        import pyarrow.csv as pcsv

        with pcsv.CSVWriter(path, schema) as writer:
            for sl in _chunks(n_apps, n_samples):
                writer.write_table(table(sl))
    else:
        raise UserError(f"unknown file type {suffix!r} (use .parquet, .pq or .csv)", source=str(path))


def _write_truth(proc: Procedure, path: Path, meta: dict) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    n_apps, n_samples = proc.time.shape
    signal_cols = ("mu", "mu_law", "temperature", "normal_force", "velocity", "patch")
    per_app = dict(proc.params)
    per_app.update({
        "pressure_mpa": proc.schedule.pressure_mpa,
        "set_normal_force": proc.schedule.normal_force,
        "set_velocity": proc.schedule.velocity,
        "set_power": proc.schedule.power,
        "block": proc.schedule.block.astype(np.int64),
        "mean_power": np.abs(proc.truth["normal_force"] * proc.truth["velocity"]).mean(axis=1),
    })
    names = ["time", "application", *signal_cols, *per_app]
    types = {"application": pa.int64(), "block": pa.int64()}
    schema = pa.schema([(n, types.get(n, pa.float64())) for n in names],
                       metadata={"modelgen": json.dumps(meta)})
    with pq.ParquetWriter(path, schema, use_dictionary=["application", *per_app]) as writer:
        for sl in _chunks(n_apps, n_samples):
            cols = [proc.time[sl].ravel(), proc.measured["application"][sl].ravel()]
            cols += [proc.truth[c][sl].ravel() for c in signal_cols]
            cols += [np.repeat(per_app[n][sl], n_samples) for n in per_app]
            writer.write_table(pa.Table.from_arrays([pa.array(a) for a in cols], schema=schema))


def synthesize(path, n_applications: int = 461, seed: int = 0, duration: float = 50.0,
               rate: float = 100.0, model_error: bool = True) -> Path:
    """Write a synthetic procedure to ``path`` (Parquet or CSV by suffix).

    Beside it, ``<stem>.truth.parquet`` holds the ground truth: one row per sample with
    the noise-free signals (``mu`` incl. the patch process, ``mu_law`` from the law
    alone, ``temperature``, ``normal_force``, ``velocity``, ``patch`` = relative
    modulation) and, repeated on every row of an application, its true parameters
    (tribometer units) and set values. Returns the ground-truth path. Both files are
    written to temporary names and moved into place, never left half-written.
    Deterministic for a seed; the same seed with ``model_error=False`` keeps the same
    parameters and noise, only without the patch process.
    """
    path = Path(path)
    if path.suffix.lower() not in (".parquet", ".pq", ".csv"):
        raise UserError(f"unknown file type {path.suffix!r} (use .parquet, .pq or .csv)",
                        source=str(path))
    proc = generate(n_applications, seed, duration, rate, model_error)
    meta = _metadata(proc, seed, duration, rate)
    truth = truth_path(path)
    tag = f".tmp-{os.getpid()}"
    tmp, tmp_truth = path.with_name(path.name + tag), truth.with_name(truth.name + tag)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _write_measured(proc, tmp, meta, path.suffix.lower())
        _write_truth(proc, tmp_truth, meta)
        os.replace(tmp_truth, truth)   # truth first: a measured file implies its truth
        os.replace(tmp, path)
    except OSError as exc:
        raise UserError(f"cannot write: {exc.strerror or exc}", source=str(path)) from None
    finally:
        for leftover in (tmp, tmp_truth):
            if leftover.exists():
                leftover.unlink()
    return truth


def read_truth(path) -> dict:
    """Per-application ground truth of a synthetic procedure.

    path: the truth file, or the measurement file beside it.
    Returns {"application": (n,) int, <parameter or set value>: (n,) float, "metadata": dict}.
    """
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.name.endswith(".truth.parquet"):
        path = truth_path(path)
    pf = pq.ParquetFile(path)
    skip = {"time", "mu", "mu_law", "temperature", "normal_force", "velocity", "patch"}
    names = [n for n in pf.schema_arrow.names if n not in skip]
    table = pf.read(columns=names)
    app = table.column("application").to_numpy()
    first = np.flatnonzero(np.r_[True, app[1:] != app[:-1]])
    out = {n: table.column(n).to_numpy()[first] for n in names}
    out["metadata"] = json.loads(pf.schema_arrow.metadata[b"modelgen"])
    return out


DEFAULT_ARGS = {"n_applications": 461, "seed": 0, "duration": 50.0, "rate": 100.0,
                "model_error": True}


def default_procedure() -> Path:
    """The built-in synthetic procedure (461 applications, seed 0), generated once.

    Lives in ``paths.cache_dir()/data/``, named by a hash of the generator's own source
    code and arguments, so an edited generator never serves a stale procedure.
    :func:`synthesize` writes to temporary names and moves the files into
    place (the ground truth first), so a concurrent or interrupted run never sees a
    half-written file.
    """
    import hashlib

    from .. import paths

    source = Path(__file__).read_bytes()
    key = hashlib.sha256(json.dumps({"version": GENERATOR_VERSION, **DEFAULT_ARGS},
                                    sort_keys=True).encode() + source).hexdigest()[:16]
    folder = paths.cache_dir() / "data"
    folder.mkdir(parents=True, exist_ok=True)
    final = folder / f"synthetic-{key}.parquet"
    if not (final.is_file() and truth_path(final).is_file()):
        synthesize(final, **DEFAULT_ARGS)
    return final
