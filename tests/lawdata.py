"""Small synthetic procedures for any law file, with per-application truth (tests, benchmarks).

The law is simulated with its own casadi graph (:mod:`modelgen.identify.casadi_law`,
every state starting at its steady state for the first input) along one of two input
profiles, and sensor noise is added like the built-in generator's:

* ``"stop"`` — stop brakings: constant normal force, speed falling linearly from a start
  speed to a low end speed (the friction power and the speed sweep through their range);
* ``"steps"`` — velocity steps (0.3 s ramps) between levels at constant normal force.

Per-application true parameters scatter log-normally around the nominal values.
"""

from __future__ import annotations

import numpy as np

from modelgen import load_model
from modelgen.data import Application
from modelgen.identify.casadi_law import compiled

NOISE = {"mu": 0.0025, "temperature": 0.3, "normal_force": 0.003, "velocity": 0.002}
COLUMNS = ("time", "application", "mu", "temperature", "normal_force", "velocity")


def _profiles(kind, n_apps, n, dt, rng, speeds):
    t = np.arange(n) * dt
    force = rng.uniform(100.0, 300.0, n_apps)[:, None] * np.ones(n)
    if kind == "stop":
        v0 = rng.uniform(*speeds, n_apps)[:, None]
        v_end = 0.02
        velocity = v_end + (v0 - v_end) * (1.0 - t / t[-1])[None, :]
    elif kind == "steps":
        levels = np.array(speeds)
        velocity = np.empty((n_apps, n))
        for i in range(n_apps):
            seq = rng.permutation(levels)
            seq = np.concatenate([[levels[len(levels) // 2]], seq])
            edges = np.linspace(0.0, t[-1], len(seq) + 1)[1:-1]
            v = np.full(n, seq[0])
            for k, edge in enumerate(edges):
                ramp = np.clip((t - edge) / 0.3, 0.0, 1.0)
                v = v + (seq[k + 1] - seq[k]) * ramp
            velocity[i] = v
    else:
        raise ValueError(kind)
    return force, velocity


def law_procedure(model: str, kind: str, n_apps: int = 8, seed: int = 0, duration: float = 20.0,
                  rate: float = 100.0, nominal: dict | None = None, scatter: float = 0.08,
                  speeds=(2.0, 4.0), noise_scale: float = 1.0, fixed=(), start_scale: float = 1.0):
    """Applications and per-application truth for the friction law of ``model``.

    Returns ``(applications, truth)``: a list of :class:`~modelgen.data.Application` and
    a dict parameter -> (n_apps,) of true values (law units). ``fixed`` parameters keep
    their nominal value. ``start_scale``: the states start at their steady state for the
    first input times this factor (< 1: e.g. a cooler disc after a pause, a transient at the
    start of the application).
    """
    law = load_model(model).law
    names = [p.name for p in law.params]
    nominal = {**law.defaults, **(nominal or {})}
    rng = np.random.default_rng(seed)
    truth = {k: nominal[k] * (np.ones(n_apps) if k in fixed else np.exp(scatter * rng.standard_normal(n_apps)))
             for k in names}
    n = int(round(duration * rate))
    dt = 1.0 / rate
    force, velocity = _profiles(kind, n_apps, n, dt, rng, speeds)
    inputs = {"F_n": force, "v_r": velocity}
    law_inputs = [s.name for s in law.inputs]
    casadi_law = compiled(law)
    simulate = casadi_law.simulate_function(n)
    outputs = list(law.outputs)
    apps = []
    for i in range(n_apps):
        p = np.array([truth[k][i] for k in names])
        U = np.array([inputs[k][i] for k in law_inputs]) if law_inputs else np.zeros((0, n))
        if start_scale != 1.0 and law_inputs:
            U = np.concatenate([U[:, :1] * start_scale, U], axis=1)
            _, H = casadi_law.simulate_function(n + 1)(p, [], [], U, dt)
            H = np.asarray(H)[:, 1:]
        else:
            _, H = simulate(p, [], [], U, dt)
        H = np.asarray(H)
        columns = {"temperature": 25.0 + np.zeros(n), "normal_force": force[i], "velocity": velocity[i]}
        for name, row in zip(outputs, H):
            columns[law.outputs[name][0]] = row
        noisy = {}
        for column, value in columns.items():
            sigma = NOISE.get(column, 0.0) * noise_scale
            relative = column in ("normal_force", "velocity")
            scale = np.abs(value) if relative else 1.0
            noisy[column] = value + sigma * scale * rng.standard_normal(n)
        time = i * duration + np.arange(n) * dt
        apps.append(Application(id=i + 1, time=time, mu=noisy["mu"], temperature=noisy["temperature"],
                                 normal_force=noisy["normal_force"], velocity=noisy["velocity"], rate_hz=rate))
    return apps, truth


def write_columns(path, columns):
    """Write ``columns`` (name -> 1-D array, all one length) as a measurement file: CSV for
    a ``.csv`` path, else Parquet. Returns ``path``."""
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    table = pa.table(columns)
    if path.suffix == ".csv":
        pcsv.write_csv(table, path)
    else:
        pq.write_table(table, path)
    return path


def write_procedure(apps, path) -> None:
    """Write applications as a measurement file (the documented columns; CSV for a ``.csv``
    path, else Parquet)."""
    data = {c: np.concatenate([np.asarray(getattr(a, c) if c != "application" else np.full(a.time.size, a.id),
                                          dtype=np.float64 if c != "application" else np.int64) for a in apps])
            for c in COLUMNS}
    write_columns(path, data)


def relative_errors(fits, truth, names) -> np.ndarray:
    """(n_apps, n_names) relative errors fit/true - 1 (NaN where not estimated)."""
    return np.array([[f.params[k] / truth[k][i] - 1.0 for k in names] for i, f in enumerate(fits)])
