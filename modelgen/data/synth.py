"""Synthetic tribometer procedures with known ground truth.

A procedure file (``modelgen/models/procedures/``, or the user's) names the truth — any
friction-law file with nominal parameters and log-normal scatter in tribometer units —
and a schedule of blocks (stop brakings, drag brakings, pressure steps, velocity steps,
pauses). The default is an AK-Master-type (SAE J2522) sequence with the Ostermeyer law.
The generator

1. lays out the applications (:mod:`.schedule`), draws the true parameters per
   application (aleatory variability),
2. integrates the disc thermal model (for a law without a temperature state) and the
   law's states over all applications at once, carrying the states across the pauses
   (:mod:`.truthlaw`), and evaluates the law's coefficient,
3. modulates the coefficient by a patch process the law does not contain (the model
   error, switchable), adds sensor noise and drift, and with ``artefacts="realistic"``
   the rig artefacts of :mod:`.artefacts`,
4. writes the measurement file and ``<stem>.truth.parquet`` in chunks of applications
   (memory does not grow with the procedure), both through temporary files that are
   moved into place at the end (:mod:`modelgen.runtime.atomic`).

Random streams (from ``seed``): parameters, model error, sensor noise, sensor drift and
artefacts are independent, so switching the model error or the artefacts off keeps
everything else identical.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UserError
from . import artefacts as _art
from .procfile import MAX_APPLICATIONS, ProcedureSpec, load_procedure
from .schedule import Plan, make_plan, profiles

GENERATOR_VERSION = "2"
#: integration of a law that is not linear in its states: ``"ode"`` (one adaptive stiff
#: integration per application, chained: :mod:`.truthode`) or ``"ere"`` (all applications at
#: once by exponential Rosenbrock sub-steps, :mod:`.truthlaw`; kept as the benchmark's reference)
NONLINEAR_METHOD = "ode"
COLUMNS = ("time", "application", "mu", "temperature", "normal_force", "velocity")
ARTEFACT_MODES = ("none", "realistic")
#: bounds of the arguments (also the CLI's option ranges)
MAX_TOTAL_SAMPLES = 50_000_000
RATE_RANGE = (1.0, 100_000.0)        # Hz
DURATION_RANGE = (0.01, 86_400.0)    # s, mean loaded duration of an application
MAX_SEED = 2**63 - 1
#: loaded samples per written chunk of applications
ROWS_PER_CHUNK = 1 << 18
#: memory a linear law may use to get its trajectories from one sweep instead of two
ONE_SWEEP_BYTES = 160 * 2**20
#: per-sample columns of the truth file (besides state_<name> columns)
TRUTH_SIGNALS = ("mu", "mu_law", "temperature", "normal_force", "velocity", "patch")


class Ragged:
    """Per-application arrays of different lengths: ``values`` flat, ``offsets`` (n + 1,).

    ``r[i]`` is application i's array (a view); ``r[a:b]`` a Ragged; ``r[:, k]`` the k-th
    sample of every application; ``mean/min/max(axis=1)`` per application; NumPy
    arithmetic between Raggeds of the same layout (or with scalars) gives a Ragged.
    """

    __array_priority__ = 100

    def __init__(self, values, offsets):
        self.values = np.asarray(values)
        self.offsets = np.asarray(offsets, dtype=np.int64)

    def __len__(self):
        return len(self.offsets) - 1

    @property
    def lengths(self) -> np.ndarray:
        return np.diff(self.offsets)

    @property
    def shape(self) -> tuple:
        return (len(self), int(self.lengths.max()) if len(self) else 0)

    def __getitem__(self, key):
        if isinstance(key, tuple):
            rows, k = key
            if not isinstance(rows, slice):
                return self[rows][k]
            sub = self[rows] if rows != slice(None) else self
            idx = np.where(np.asarray(k) < 0, sub.offsets[1:] + k, sub.offsets[:-1] + k)
            return sub.values[idx]
        if isinstance(key, slice):
            lo, hi, step = key.indices(len(self))
            if step != 1:
                raise IndexError("Ragged slices take step 1")
            return Ragged(self.values[self.offsets[lo]:self.offsets[max(hi, lo)]],
                          self.offsets[lo:max(hi, lo) + 1] - self.offsets[lo])
        i = int(key)
        if i < 0:
            i += len(self)
        return self.values[self.offsets[i]:self.offsets[i + 1]]

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    def ravel(self) -> np.ndarray:
        return self.values

    def as_2d(self) -> np.ndarray:
        """(n, length) view when every application has the same length (ValueError otherwise)."""
        lengths = self.lengths
        if len(lengths) and not np.all(lengths == lengths[0]):
            raise ValueError("applications have different lengths")
        return self.values.reshape(len(self), -1)

    def _reduce(self, ufunc, axis):
        if axis is None:
            return ufunc.reduce(self.values)
        if axis not in (1, -1):
            raise ValueError("Ragged reduces over axis None or 1")
        return ufunc.reduceat(self.values, self.offsets[:-1])

    def mean(self, axis=None):
        if axis is None:
            return float(self.values.mean())
        return self._reduce(np.add, axis) / self.lengths

    def min(self, axis=None):
        return self._reduce(np.minimum, axis)

    def max(self, axis=None):
        return self._reduce(np.maximum, axis)

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        if method != "__call__" or kwargs:
            return NotImplemented
        args = []
        for x in inputs:
            if isinstance(x, Ragged):
                if not np.array_equal(x.offsets, self.offsets):
                    raise ValueError("Ragged operands have different layouts")
                args.append(x.values)
            elif np.ndim(x) == 0:
                args.append(x)
            else:
                return NotImplemented
        return Ragged(ufunc(*args), self.offsets)

    def __add__(self, other):
        return np.add(self, other)

    def __radd__(self, other):
        return np.add(other, self)

    def __sub__(self, other):
        return np.subtract(self, other)

    def __rsub__(self, other):
        return np.subtract(other, self)

    def __mul__(self, other):
        return np.multiply(self, other)

    def __rmul__(self, other):
        return np.multiply(other, self)

    def __truediv__(self, other):
        return np.divide(self, other)

    def __neg__(self):
        return np.negative(self)

    def __abs__(self):
        return np.abs(self)


@dataclass
class Procedure:
    """A generated procedure in memory.

    ``measured`` / ``truth``: column -> :class:`Ragged` over the rows of each application
    (the rows of the measurement file); ``params``: true parameters (n,) per name;
    ``per_application``: set values, block, type, artefact counts (n,) per name;
    ``plan``: the schedule layout.
    """

    spec: ProcedureSpec
    plan: Plan
    params: dict
    per_application: dict
    measured: dict
    truth: dict
    model_error: bool
    artefacts: str
    metadata: dict

    @property
    def time(self) -> Ragged:
        return self.measured["time"]

    @property
    def n_applications(self) -> int:
        return self.plan.n


# --------------------------------------------------------------------------- arguments


def _check_arguments(n_applications, seed, duration, rate, artefacts):
    def number(name, value):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise UserError(f"{name} must be a number, got {value!r}")
        return float(value)

    if isinstance(n_applications, bool) or not isinstance(n_applications, (int, np.integer)) \
            or not 1 <= n_applications <= MAX_APPLICATIONS:
        raise UserError(f"applications must be an integer in [1, {MAX_APPLICATIONS}], got {n_applications!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= MAX_SEED:
        raise UserError(f"seed must be an integer in [0, 2**63 - 1], got {seed!r}")
    for name, value, (lo, hi) in (("duration", duration, DURATION_RANGE), ("rate", rate, RATE_RANGE)):
        x = number(name, value)
        if not (math.isfinite(x) and lo <= x <= hi):
            raise UserError(f"{name} must be finite and in [{lo:g}, {hi:g}], got {value!r}")
    if artefacts not in ARTEFACT_MODES:
        raise UserError(f"artefacts must be one of {', '.join(ARTEFACT_MODES)}, got {artefacts!r}")


def _spec(procedure, schedule, law, scatter) -> ProcedureSpec:
    if isinstance(procedure, ProcedureSpec):
        if schedule is not None or law is not None or scatter is not None:
            raise UserError("a ProcedureSpec already holds its schedule and law")
        return procedure
    return load_procedure(procedure, schedule=schedule, law=law, scatter=scatter)


# --------------------------------------------------------------------------- generation


class _Generator:
    """Draws and integrates everything once; :meth:`chunks` yields the rows to write."""

    def __init__(self, spec: ProcedureSpec, n_applications, seed, duration, rate, model_error, artefacts):
        from . import truthlaw

        n_applications = spec.schedule.applications if n_applications is None else n_applications
        duration = spec.schedule.duration if duration is None else duration
        _check_arguments(n_applications, seed, duration, rate, artefacts)
        self.spec, self.seed, self.model_error, self.artefacts = spec, int(seed), bool(model_error), artefacts
        realistic = artefacts == "realistic"
        settings = spec.artefacts
        margin = settings.lead_in_max   # in both modes, so the loaded samples keep their time stamps
        total = int(round(n_applications * duration * rate))
        if total > MAX_TOTAL_SAMPLES:
            raise UserError(f"{n_applications} applications x {duration:g} s x {rate:g} Hz = {total:,} samples; "
                            f"at most {MAX_TOTAL_SAMPLES:,}")
        plan = make_plan(spec.schedule, spec.rig, int(n_applications), float(duration), float(rate), margin)
        self.plan = plan
        if realistic:
            self._check_pauses(settings)
        n = plan.n
        streams = np.random.SeedSequence(self.seed).spawn(5)
        rng_par, self.rng_err, self.rng_noise, rng_drift, self.rng_art = (np.random.default_rng(s) for s in streams)
        self.params = {name: nom.nominal * np.exp(nom.scatter * rng_par.standard_normal(n))
                       for name, nom in spec.parameters.items()}
        self.offsets = plan.offsets
        self._art = (_art.draw_plan(self.rng_art, settings, plan.n_samples, plan.rate) if realistic
                     else _art.none_plan(n))
        self._draw_model_error(n)
        self.total_time = float(plan.t_start[-1] + plan.n_samples[-1] * plan.dt)
        walk = np.cumsum(rng_drift.standard_normal(n + 1))
        self.mu_walk = spec.noise.mu_drift * (walk - walk.mean()) / max(walk.std(), 1e-12)

        self.law = truthlaw.compiled(spec.law)
        self.disc = None
        # non-finite values are checked where they matter (one line naming law and application)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            if spec.temperature_state is None:
                rig = spec.rig
                thermal = truthlaw.thermal_model(rig.ambient, rig.thermal_rise, rig.thermal_time_constant)
                self.disc = self._integrate(thermal, {}, [rig.initial_temperature], 0,
                                            lambda apps, k: list(profiles(plan, apps, k)))[0]
            self.states = self._integrate_law() if self.law.states else []

    def _check_pauses(self, settings) -> None:
        need = settings.lead_in_max + settings.lead_out_max
        short = np.flatnonzero(self.plan.pause[:-1] < need)
        if short.size:
            name = self.plan.block_names[self.plan.block[short[0]]]
            raise UserError(f"block {name!r}: a pause of {self.plan.pause[short[0]]:g} s leaves no room for the "
                            f"unloaded lead-out and lead-in of --artefacts realistic (needs >= {need:g} s)",
                            source=str(self.spec.schedule.path))

    def _draw_model_error(self, n):
        me = self.spec.model_error
        rho = me.memory_correlation
        shocks = self.rng_err.standard_normal(n + 1) * me.memory_sigma * math.sqrt(1.0 - rho * rho)
        memory = np.empty(n + 1)
        memory[0] = me.memory_sigma * self.rng_err.standard_normal()
        for i in range(1, n + 1):
            memory[i] = rho * memory[i - 1] + shocks[i]
        self.memory = memory + self._level_memory(n, me)
        self.period = self.rng_err.uniform(me.cycle_period_min, me.cycle_period_max, n)
        self.phase = self.rng_err.uniform(0.0, 2.0 * np.pi, n)
        self.amplitude = me.cycle_amplitude * self.rng_err.uniform(0.5, 1.5, n)

    def _inputs(self, apps, k):
        """The law's inputs (list of (B, K)) at loaded samples k of applications apps."""
        force, speed = profiles(self.plan, apps, k)
        columns = {"normal_force": force, "velocity": speed}
        if self.disc is not None and "temperature" in self.spec.inputs.values():
            last = self.plan.n_samples[apps][:, None] - 1
            columns["temperature"] = self.disc[self.offsets[apps][:, None] + np.minimum(k, last)]
        return [columns[self.spec.inputs[name]] for name in self.law.inputs]

    def _integrate(self, law, params, first, temperature_index, inputs, evolving=()):
        from . import truthlaw

        plan = self.plan
        integ = truthlaw.Integrator(law, plan.n_samples, plan.dt, params, inputs)
        pause_map = truthlaw.PauseMap(integ, evolving, self._rest_inputs) if evolving else None
        total = int(self.offsets[-1])
        store = [np.empty(total) for _ in law.states]
        if not law.linear and NONLINEAR_METHOD == "ode" and law.source and Path(law.source).is_file():
            from . import truthode     # a nonlinear law: one stiff integration per application, chained

            truthode.carry_over(integ, first, plan.pause, temperature_index, self.spec.rig.ambient,
                                self.spec.rig.pause_cooling_rate, store=store, offsets=self.offsets,
                                pause_map=pause_map)
            return self._checked(law, store)
        one_sweep = not law.linear or len(law.states) * (len(law.states) + 1) * total * 8 <= ONE_SWEEP_BYTES
        starts = truthlaw.carry_over(integ, first, plan.pause, temperature_index, self.spec.rig.ambient,
                                     self.spec.rig.pause_cooling_rate, store=store if one_sweep else None,
                                     offsets=self.offsets, pause_map=pause_map)
        if not one_sweep:
            integ.sweep(np.arange(plan.n), [s[None, :] for s in starts],
                        store=[v[None, :] for v in store], offsets=self.offsets)
        return self._checked(law, store)

    def _checked(self, law, store):
        """``store`` after checking every state is finite (one line naming law and application)."""
        for name, values in zip(law.states, store):
            if not np.all(np.isfinite(values)):
                row = int(np.flatnonzero(~np.isfinite(values))[0])
                app = int(np.searchsorted(self.offsets, row, side="right"))
                raise UserError(f"law {law.name!r}: state {name!r} is not finite in application {app}",
                                source=law.source)
        return store

    def _integrate_law(self):
        from . import truthlaw

        spec, law = self.spec, self.law
        names = list(law.states)
        fixed = {names.index(k): v for k, v in spec.initial.items()}
        t_index = names.index(spec.temperature_state) if spec.temperature_state else None
        if t_index is not None and t_index not in fixed:
            fixed[t_index] = spec.rig.initial_temperature
        integ = truthlaw.Integrator(law, self.plan.n_samples, self.plan.dt, self.params, self._inputs)
        guess = [fixed.get(i, 1.0) for i in range(len(names))]
        first = integ.steady_state(0, fixed, guess) if len(fixed) < len(names) else np.array(guess)
        evolving = [i for i, state in enumerate(spec.law.states) if state.pause == "law" and i != t_index]
        return self._integrate(law, self.params, first, t_index, self._inputs, evolving)

    def _rest_inputs(self, i: int) -> list:
        """The law's inputs in the pause after application ``i`` (0-based): normal force and
        speed zero, any other input (the disc temperature) at its last loaded value."""
        last = self.plan.n_samples[i:i + 1] - 1
        values = self._inputs(np.array([i]), last)
        return [0.0 if self.spec.inputs[name] in ("normal_force", "velocity") else float(np.ravel(v)[0])
                for name, v in zip(self.law.inputs, values)]

    # ----------------------------------------------------------------- chunks

    def chunk_bounds(self):
        """(lo, hi) application ranges of about ROWS_PER_CHUNK loaded samples each."""
        cum = self.offsets
        lo = 0
        while lo < self.plan.n:
            hi = int(np.searchsorted(cum, cum[lo] + ROWS_PER_CHUNK, side="left"))
            hi = min(max(hi, lo + 1), self.plan.n)
            yield lo, hi
            lo = hi

    def _level_memory(self, n, me) -> np.ndarray:
        """Slow relative changes of the friction level at the n + 1 application boundaries: an
        AR(1) drift and alternating fade / recovery blocks (both zero by default; their own
        random stream, so the default procedure's numbers do not depend on them)."""
        out = np.zeros(n + 1)
        if me.level_sigma == 0.0 and me.regime_amplitude == 0.0:
            return out
        rng = np.random.default_rng(np.random.SeedSequence(self.seed).spawn(6)[5])
        if me.level_sigma > 0.0:
            rho = me.level_correlation
            shocks = rng.standard_normal(n + 1) * me.level_sigma * math.sqrt(1.0 - rho * rho)
            level = np.empty(n + 1)
            level[0] = me.level_sigma * rng.standard_normal()
            for i in range(1, n + 1):
                level[i] = rho * level[i - 1] + shocks[i]
            out += level
        if me.regime_amplitude > 0.0:
            fade = bool(rng.integers(2))
            i = -int(rng.integers(0, me.regime_max))       # the first block starts before the procedure
            while i < n + 1:
                length = int(rng.integers(me.regime_min, me.regime_max + 1))
                if fade:
                    out[max(i, 0): i + length] -= me.regime_amplitude
                fade, i = not fade, i + length
        return out

    def _loaded(self, lo, hi):
        """Noise-free truth and measured columns of the loaded samples of apps lo..hi-1."""
        plan, spec = self.plan, self.spec
        apps = np.arange(lo, hi)
        L = plan.n_samples[apps]
        r0, r1 = int(self.offsets[lo]), int(self.offsets[hi])
        app_of = np.repeat(np.arange(hi - lo), L)
        k = np.arange(r1 - r0) - np.repeat(self.offsets[lo:hi] - r0, L)
        force_2d, speed_2d = profiles(plan, apps, np.arange(int(L.max())))
        valid = np.arange(force_2d.shape[1])[None, :] < L[:, None]
        force, speed = force_2d[valid], speed_2d[valid]
        x = [s[r0:r1] for s in self.states]
        u_cols = {"normal_force": force, "velocity": speed}
        if self.disc is not None:
            u_cols["temperature"] = self.disc[r0:r1]
        u = [u_cols[spec.inputs[name]] for name in self.law.inputs]
        p = [np.repeat(np.asarray(self.params[name])[apps], L) for name in self.law.params]
        with np.errstate(all="ignore"):
            mu_law = np.broadcast_to(np.asarray(self.law.coefficient(x, u, p), dtype=float), force.shape).copy()
        if not np.all(np.isfinite(mu_law)):
            bad = int(np.flatnonzero(~np.isfinite(mu_law))[0])
            raise UserError(f"law {self.law.name!r}: the coefficient is not finite in application "
                            f"{lo + int(app_of[bad]) + 1} (sample {int(k[bad])})", source=self.law.source)
        power = np.abs(force * speed)
        mean_power = np.add.reduceat(power, self.offsets[lo:hi] - r0) / L
        patch = self._patch(apps, k, app_of, mean_power) if self.model_error else np.zeros_like(mu_law)
        mu = mu_law * (1.0 + patch)
        names = list(self.law.states)
        temperature = self.disc[r0:r1] if self.disc is not None else x[names.index(spec.temperature_state)]
        time = plan.t_start[apps][app_of] + k * plan.dt
        truth = {"mu": mu, "mu_law": mu_law, "temperature": temperature, "normal_force": force,
                 "velocity": speed, "patch": patch}
        coefficient_state = str(self.law_coefficient_state())
        for name, values in zip(names, x):
            if name not in (spec.temperature_state, coefficient_state):
                truth[f"state_{name}"] = values
        measured = self._measure(time, truth, {name: x[names.index(name)] for name in spec.extra_columns})
        return time, truth, measured, mean_power

    def law_coefficient_state(self):
        tree = self.spec.law.coefficient
        return tree[1] if tree[0] == "name" and tree[1] in self.law.states else None

    def _patch(self, apps, k, app_of, mean_power):
        me = self.spec.model_error
        frac = k / self.plan.n_samples[apps][app_of]
        m0, m1 = self.memory[apps][app_of], self.memory[apps + 1][app_of]
        amp = self.amplitude[apps] * (mean_power / me.patch_power) ** me.patch_power_exponent
        t = k * self.plan.dt
        cycle = amp[app_of] * np.sin(2.0 * np.pi * t / self.period[apps][app_of] + self.phase[apps][app_of])
        return m0 + (m1 - m0) * frac + cycle

    def _measure(self, time, truth, extra_states):
        noise, rng = self.spec.noise, self.rng_noise
        n = time.size
        grid = np.linspace(0.0, self.total_time, self.plan.n + 1)
        measured = {
            "time": time,
            "mu": truth["mu"] + np.interp(time, grid, self.mu_walk) + noise.mu * rng.standard_normal(n),
            "temperature": truth["temperature"] + self.temperature_drift(time)
            + noise.temperature * rng.standard_normal(n),
            "normal_force": truth["normal_force"] * (1.0 + noise.normal_force * rng.standard_normal(n)),
            "velocity": truth["velocity"] * (1.0 + noise.velocity * rng.standard_normal(n)),
        }
        for state, column in self.spec.extra_columns.items():
            sigma = self.spec.extra_noise.get(column, 0.0)
            measured[column] = extra_states[state] + sigma * rng.standard_normal(n)
        return measured

    def temperature_drift(self, time):
        return self.spec.noise.temperature_drift * time / self.total_time

    def chunk(self, lo, hi):
        """Rows of applications lo..hi-1: (measured, truth, per-application, row offsets)."""
        plan = self.plan
        time, truth, measured, mean_power = self._loaded(lo, hi)
        L = plan.n_samples[lo:hi]
        if self.artefacts == "realistic":
            measured, truth, offsets = _art.apply(self._art, lo, hi, measured, truth, L, plan.dt, self.rng_art,
                                                  self.spec.noise.velocity, self.spec.noise.temperature,
                                                  self.temperature_drift)
        else:
            offsets = np.concatenate([[0], np.cumsum(L)])
            truth = {"time": time, "phase": np.full(time.size, _art.LOADED, dtype=np.int8), **truth,
                     "dropout": np.zeros(time.size, dtype=np.int8), "spike": np.zeros(time.size, dtype=np.int8)}
        apps = np.arange(lo, hi)
        measured["application"] = np.repeat(apps + 1, np.diff(offsets)).astype(np.int64)
        truth["application"] = measured["application"]
        per_app = {name: np.asarray(values)[apps] for name, values in self.params.items()}
        d_sel, s_sel = _art.in_range(self._art, lo, hi)
        per_app.update({
            "block": plan.block[apps], "block_name": plan.block_name_per_application()[apps],
            "type": plan.type_names()[apps], "pressure_mpa": plan.pressure_mpa[apps],
            "set_normal_force": plan.set_normal_force[apps], "set_velocity": plan.set_velocity[apps],
            "final_velocity": plan.final_velocity[apps], "set_power": plan.set_power[apps],
            "mean_power": mean_power, "duration_s": L * plan.dt, "pause_s": plan.pause[apps],
            "t_start": plan.t_start[apps], "lead_in": self._art.lead_in[apps], "lead_out": self._art.lead_out[apps],
            "force_offset": np.full(len(apps), self._art.force_offset),
            "n_dropouts": np.bincount(self._art.dropout_app[d_sel] - lo, minlength=len(apps)),
            "n_spikes": np.bincount(self._art.spike_app[s_sel] - lo, minlength=len(apps)),
        })
        return measured, truth, per_app, offsets

    def metadata(self) -> dict:
        plan = self.plan
        return {
            "generator": "modelgen.data.synth", "generator_version": GENERATOR_VERSION,
            "n_applications": plan.n, "n_loaded_samples": int(self.offsets[-1]), "seed": self.seed,
            "duration_s": float(plan.n_samples.mean() * plan.dt), "rate_hz": plan.rate, "time_scale": plan.scale,
            "model_error": self.model_error, "artefacts": self.artefacts,
            "law_states": list(self.law.states), "law_linear": bool(self.law.linear),
            "temperature_from": self.spec.temperature_state or "disc thermal model",
            "artefact_channels": list(_art.CHANNELS),
            **self.spec.describe(),
        }


def _generator(n_applications, seed, duration, rate, model_error, artefacts, procedure, schedule, law, scatter):
    spec = _spec(procedure, schedule, law, scatter)
    return _Generator(spec, n_applications, seed, duration, rate, model_error, artefacts)


def generate(n_applications=None, seed=0, duration=None, rate=100.0, model_error_on=True, *, procedure=None,
             schedule=None, law=None, scatter=None, artefacts="none") -> Procedure:
    """Generate a procedure in memory (arguments as :func:`synthesize`). Returns :class:`Procedure`."""
    gen = _generator(n_applications, seed, duration, rate, model_error_on, artefacts, procedure, schedule, law,
                     scatter)
    parts = [gen.chunk(lo, hi) for lo, hi in gen.chunk_bounds()]
    lengths = np.concatenate([np.diff(p[3]) for p in parts])
    offsets = np.concatenate([[0], np.cumsum(lengths)])

    def join(index):
        return {name: Ragged(np.concatenate([p[index][name] for p in parts]), offsets) for name in parts[0][index]}

    per_app = {name: np.concatenate([p[2][name] for p in parts]) for name in parts[0][2]}
    return Procedure(gen.spec, gen.plan, dict(gen.params), per_app, join(0), join(1), gen.model_error,
                     gen.artefacts, gen.metadata())


# --------------------------------------------------------------------------- files


def truth_path(path: Path) -> Path:
    """Where the ground truth of a synthetic procedure file lives: ``<stem>.truth.parquet``."""
    path = Path(path)
    return path.with_name(path.name.rsplit(".", 1)[0] + ".truth.parquet")


def _suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in (".parquet", ".pq", ".csv"):
        raise UserError(f"unknown file type {path.suffix!r} (use .parquet, .pq or .csv)", source=str(path))
    return suffix


def _synthesised_parquet(path: Path) -> bool:
    """True when ``path`` is a Parquet file this generator wrote (its ``modelgen`` metadata)."""
    try:
        import pyarrow.parquet as pq

        meta = pq.read_schema(path).metadata or {}
        return "modelgen.data.synth" in meta.get(b"modelgen", b"").decode("utf-8", "replace")
    except Exception:  # noqa: BLE001 - any unreadable file is not ours
        return False


#: key of the truth file's metadata holding the SHA-256 of the CSV measurement file written with it
MEASURED_SHA256 = "modelgen.measured_sha256"


def _csv_written_with(path: Path, truth: Path) -> bool:
    """True when the CSV file ``path`` is, byte for byte, the one written with ``truth``
    (the SHA-256 the truth file records). A CSV carries no metadata of its own: its truth
    file beside it alone said "ours", so a CSV edited, or replaced by a lab export of the
    same name, was overwritten."""
    try:
        import pyarrow.parquet as pq

        recorded = (pq.read_metadata(truth).metadata or {}).get(MEASURED_SHA256.encode())
    except Exception:  # noqa: BLE001 - an unreadable truth file records nothing
        return False
    if not recorded:
        return False
    from ..runtime.provenance import sha256_file

    try:
        return sha256_file(path) == recorded.decode("ascii", "replace")
    except OSError:
        return False


def check_output(path) -> Path:
    """Refuse an output path that cannot become a regular file, before any work; and one
    that would overwrite a file this generator did not write (an existing measurement file
    is replaced only when it carries the generator's metadata (Parquet) or is byte for byte
    the CSV its truth file records; an existing truth file only when it carries the
    generator's metadata)."""
    from ..runtime import atomic

    path = Path(path)
    atomic.check_target(path)
    suffix = _suffix(path)
    truth = truth_path(path)
    atomic.check_target(truth)
    ours_truth = truth.exists() and _synthesised_parquet(truth)
    if truth.exists() and not ours_truth:
        raise UserError(f"the ground truth would overwrite {str(truth)!r}, which modelgen did not write; give "
                        "another --out name", source=str(path))
    if path.exists() and not (_synthesised_parquet(path) if suffix != ".csv"
                              else ours_truth and _csv_written_with(path, truth)):
        raise UserError("exists and was not written by `modelgen data synth`; modelgen never overwrites a "
                        "file of yours, so give a new file name", source=str(path))
    return path


def _table(columns: dict, names, types, metadata):
    import pyarrow as pa

    arrays = []
    for name in names:
        values = columns[name]
        if isinstance(values, pa.Array):
            arrays.append(values)
            continue
        arrays.append(_arrow(values, types.get(name)))
    fields = [pa.field(n, a.type) for n, a in zip(names, arrays)]
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=metadata))


def _arrow(values, typ=None):
    """A NumPy column as an Arrow array of type ``typ`` (None: the array's own) over the same
    buffer. For numbers this is what ``pa.array`` makes, without its check for pandas objects,
    which imports pandas (0.17 s of making the built-in procedure)."""
    import pyarrow as pa

    values = np.ascontiguousarray(values)
    if typ is not None:
        values = values.astype(typ.to_pandas_dtype(), copy=False)
    if values.ndim != 1 or values.dtype.kind not in "iuf":
        return pa.array(values, type=typ)
    return pa.Array.from_buffers(pa.from_numpy_dtype(values.dtype), len(values), [None, pa.py_buffer(values)])


def _strings(labels) -> object:
    """Text labels as an Arrow string array, built from its buffers (see :func:`_arrow`)."""
    import pyarrow as pa

    encoded = [str(label).encode() for label in labels]
    ends = np.zeros(len(encoded) + 1, dtype=np.int32)
    ends[1:] = np.cumsum([len(b) for b in encoded])
    return pa.Array.from_buffers(pa.string(), len(encoded), [None, pa.py_buffer(ends), pa.py_buffer(b"".join(encoded))])


def _first_rows(values: np.ndarray, offsets: np.ndarray, validity):
    """A per-application column: its value on the first row of each application, null elsewhere.

    ``validity``: the shared Arrow validity bitmap of those rows. Nulls cost Parquet a run
    length, so the column is as cheap as the per-application table it holds.
    """
    import pyarrow as pa

    n_rows, first = int(offsets[-1]), offsets[:-1]
    null_count = n_rows - len(first)
    if values.dtype == object:
        labels, codes = np.unique(values.astype(str), return_inverse=True)
        indices = np.zeros(n_rows, dtype=np.int32)
        indices[first] = codes
        index_array = pa.Array.from_buffers(pa.int32(), n_rows, [validity, pa.py_buffer(indices)], null_count)
        return pa.DictionaryArray.from_arrays(index_array, _strings(labels))
    dtype = np.int64 if values.dtype.kind in "iub" else np.float64
    full = np.zeros(n_rows, dtype=dtype)
    full[first] = values
    typ = pa.int64() if dtype == np.int64 else pa.float64()
    return pa.Array.from_buffers(typ, n_rows, [validity, pa.py_buffer(full)], null_count)


class _Writers:
    """Measurement and truth writers on temporary files; rows appended chunk by chunk."""

    def __init__(self, handles, suffix: str, metadata: dict):
        self.handles, self.suffix = handles, suffix
        self.meta = {"modelgen": json.dumps(metadata)}
        self.measured = self.truth = None

    def write(self, measured, truth, per_app, offsets):
        import pyarrow as pa
        import pyarrow.csv as pcsv
        import pyarrow.parquet as pq

        names = list(COLUMNS) + [c for c in measured if c not in COLUMNS]
        m = _table(measured, names, {"application": pa.int64()}, self.meta)
        rows = dict(truth)
        valid = np.zeros(int(offsets[-1]), dtype=bool)
        valid[offsets[:-1]] = True
        validity = pa.py_buffer(np.packbits(valid, bitorder="little"))
        for name, values in per_app.items():
            rows[name] = _first_rows(np.asarray(values), offsets, validity)
        truth_names = (["time", "application", "phase", *TRUTH_SIGNALS]
                       + sorted(c for c in truth if c.startswith("state_")) + ["dropout", "spike", *per_app])
        types = {"application": pa.int64(), "phase": pa.int8(), "dropout": pa.int8(), "spike": pa.int8(),
                 "block": pa.int64(), "lead_in": pa.int64(), "lead_out": pa.int64(), "n_dropouts": pa.int64(),
                 "n_spikes": pa.int64()}
        t = _table(rows, truth_names, types, self.meta)
        if self.measured is None:
            if self.suffix == ".csv":
                self.measured = pcsv.CSVWriter(self.handles[0], m.schema)
            else:
                self.measured = pq.ParquetWriter(self.handles[0], m.schema, use_dictionary=["application"])
            self.truth = pq.ParquetWriter(self.handles[1], t.schema,
                                          use_dictionary=["application", "phase", "dropout", "spike", "block_name",
                                                          "type"])
        self.measured.write_table(m)
        self.truth.write_table(t)

    def close(self):
        if self.measured is not None:
            self.measured.close()
        if self.truth is None:
            return
        if self.suffix == ".csv":   # the truth file records which CSV is its own (check_output)
            from ..runtime.provenance import sha256_file

            self.truth.add_key_value_metadata({MEASURED_SHA256: sha256_file(Path(self.handles[0]))})
        self.truth.close()


def synthesize(path, n_applications: int | None = None, seed: int = 0, duration: float | None = None,
               rate: float = 100.0, model_error: bool = True, *, procedure=None, schedule=None, law=None,
               scatter: float | None = None, artefacts: str = "none", report: dict | None = None) -> Path:
    """Write a synthetic procedure to ``path`` (Parquet or CSV by suffix); returns the truth path.

    ``procedure``: a shipped procedure name, a procedure file or a :class:`ProcedureSpec`
    (default: the AK-Master-type procedure with the Ostermeyer law); ``schedule`` replaces
    its schedule (a shipped name or file); ``law`` a law file as the truth instead (its
    defaults are the nominal tribometer-unit parameters, ``scatter`` the σ of ln of every
    parameter). ``n_applications`` (default: the schedule's) scales the blocks;
    ``duration`` (s, default the schedule's) is the mean loaded duration of an application;
    ``rate`` Hz. ``model_error=False`` leaves out the patch process; ``artefacts``
    ``"none"`` or ``"realistic"`` (rig artefacts, see :mod:`.artefacts`). ``report``: a
    dict that receives the file's metadata and its row count.

    Beside the file, ``<stem>.truth.parquet`` holds one row per row of the measurement
    file with the noise-free signals, the phase and artefact masks, and, repeated per
    application, its true parameters and set values. Both are written to temporary
    files and moved into place, the truth first; an interrupted call leaves neither a
    half-written file nor a temporary one. Deterministic for a seed.
    """
    from ..runtime import atomic

    path = check_output(path)
    gen = _generator(n_applications, seed, duration, rate, model_error, artefacts, procedure, schedule, law,
                     scatter)
    truth = truth_path(path)
    with atomic.replacing(truth, path) as (truth_file, measured_file):
        writers = _Writers((measured_file.path, truth_file.path), path.suffix.lower(), gen.metadata())
        rows = 0
        try:
            for lo, hi in gen.chunk_bounds():
                part = gen.chunk(lo, hi)
                rows += int(part[3][-1])
                writers.write(*part)
        finally:
            writers.close()
    if report is not None:
        report.update(gen.metadata(), n_rows=rows)
    return truth


# --------------------------------------------------------------------------- reading the truth


def _truth_file(path) -> Path:
    path = Path(path)
    return path if path.name.endswith(".truth.parquet") else truth_path(path)


def _per_sample(name: str) -> bool:
    return name in ("time", "phase", "dropout", "spike", *TRUTH_SIGNALS) or name.startswith("state_")


def read_truth(path) -> dict:
    """Per-application ground truth of a synthetic procedure.

    path: the truth file, or the measurement file beside it. Returns
    {"application": (n,) int, <parameter or set value>: (n,), "metadata": dict}; text
    columns (``block_name``, ``type``) as object arrays. Reads one row group at a time.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    source = _truth_file(path)
    try:
        pf = pq.ParquetFile(source)
        names = [n for n in pf.schema_arrow.names if not _per_sample(n)]
    except (OSError, pa.ArrowException) as exc:
        raise UserError(f"not a readable ground-truth file ({str(exc).splitlines()[0]})",
                        source=str(source)) from None
    parts: dict[str, list] = {n: [] for n in names}
    last = None
    for group in range(pf.num_row_groups):
        table = pf.read_row_group(group, columns=names)
        app = table.column("application").to_numpy()
        first = np.flatnonzero(np.r_[app[:1] != last, app[1:] != app[:-1]])
        if app.size:
            last = app[-1]
        for n in names:
            column = table.column(n).take(pa.array(first))
            if pa.types.is_dictionary(column.type):
                column = column.cast(column.type.value_type)
            parts[n].append(column.to_numpy(zero_copy_only=False))
    out = {n: np.concatenate(v) if v else np.zeros(0) for n, v in parts.items()}
    out["metadata"] = json.loads(pf.schema_arrow.metadata[b"modelgen"])
    return out


def read_artefacts(path) -> dict:
    """Every artefact of a synthetic procedure, from its truth file.

    Returns {"force_offset": N, "lead_in", "lead_out": (n,) samples per application,
    "dropouts": {"application", "channel", "start", "length"},
    "spikes": {"application", "channel", "start"}}; ``start`` counts the rows of the
    application from 0 (its lead-in rows first), channels are names of
    :data:`modelgen.data.artefacts.CHANNELS`.
    """
    import pyarrow.parquet as pq

    table = pq.read_table(_truth_file(path), columns=["application", "dropout", "spike"])
    app = table.column("application").to_numpy()
    per_app = read_truth(path)
    first_row = np.flatnonzero(np.r_[True, app[1:] != app[:-1]])
    out = {"force_offset": float(per_app["force_offset"][0]) if len(app) else 0.0,
           "lead_in": per_app["lead_in"], "lead_out": per_app["lead_out"]}
    app_index = np.searchsorted(per_app["application"], app)
    for kind in ("dropout", "spike"):
        mask = table.column(kind).to_numpy()
        runs = {"application": [], "channel": [], "start": [], "length": []}
        for bit, channel in enumerate(_art.CHANNELS):
            hit = ((mask >> bit) & 1).astype(np.int8)
            edges = np.diff(np.r_[0, hit, 0])
            # a run never crosses applications: split at application starts
            starts = np.flatnonzero(edges == 1)
            ends = np.flatnonzero(edges == -1)
            for s, e in zip(starts, ends):
                inner = first_row[np.searchsorted(first_row, s, "right"):np.searchsorted(first_row, e, "left")]
                cuts = [s, *inner, e]
                for a, b in zip(cuts[:-1], cuts[1:]):
                    runs["application"].append(int(app[a]))
                    runs["channel"].append(channel)
                    runs["start"].append(int(a - first_row[app_index[a]]))
                    runs["length"].append(int(b - a))
        if kind == "spike":
            runs.pop("length")
        out[f"{kind}s"] = {k: np.asarray(v, dtype=object if k == "channel" else np.int64)
                           for k, v in runs.items()}
    return out


# --------------------------------------------------------------------------- the default


#: arguments of the built-in procedure; artefacts stay "none" until the reader takes them
DEFAULT_ARGS = {"n_applications": None, "seed": 0, "duration": None, "rate": 100.0, "model_error": True,
                "procedure": None, "artefacts": "none"}


def default_procedure() -> Path:
    """The built-in synthetic procedure (the default procedure file, seed 0), generated once.

    Lives in ``paths.cache_dir()/data/``, named by a hash of the generator's sources,
    the procedure, schedule and law files it reads, and the arguments, so an edited
    generator or procedure never serves a stale file. :func:`synthesize` writes through
    temporary files and moves them into place (the ground truth first), so a concurrent
    or interrupted run never sees a half-written file. Where :func:`prefetch_default_procedure`
    started generating it in a worker process, that is waited for instead.
    """
    final = _default_path()
    if not _ready(final):
        while _PENDING:
            with contextlib.suppress(Exception):  # a failed worker: generated here instead
                _PENDING.pop().result()
    if not _ready(final):
        synthesize(final, **DEFAULT_ARGS)
    return final


#: futures of :func:`default_procedure` running in worker processes (:func:`prefetch_default_procedure`)
_PENDING: list = []


def prefetch_default_procedure(submit, options=None) -> None:
    """Start generating the default procedure when the cache does not hold it, so it is made
    while this process derives and compiles the models: through ``submit(fn) -> future |
    None`` (a worker process, e.g. :meth:`~modelgen.runtime.executor.Executor.submit`), or,
    where that has no worker to spare (None: the study runs in this process, or on a
    cluster), in one process of its own that exits when done. The worker also validates
    the new file and caches its index for the read ``options`` the study opens it with
    (:class:`~modelgen.data.options.ReadOptions`, None: the defaults), so that reading is
    not repeated here either."""
    if _ready(_default_path()):
        return
    job = functools.partial(_made_and_indexed, options)
    future = submit(job)
    if future is None:
        future = _own_worker(job)
    if future is not None:
        _PENDING.append(future)


def _made_and_indexed(options=None) -> Path:
    """:func:`default_procedure`, then its validated index in the cache (what the study's
    :func:`~modelgen.data.read.open_procedure` then reads instead of validating again)."""
    path = default_procedure()
    with contextlib.suppress(Exception):   # the study's own reading reports any problem
        from .read import open_procedure

        open_procedure(path, None, options)
    return path


def _own_worker(fn):
    """``fn()`` started in a new spawned process (a future), or None where none starts; the
    process exits when ``fn`` returns, or when this process is gone."""
    import concurrent.futures
    import multiprocessing

    from ..runtime.orphans import exit_with_parent

    try:
        pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=1, mp_context=multiprocessing.get_context("spawn"), initializer=exit_with_parent)
        future = pool.submit(fn)
        pool.shutdown(wait=False)
    except (OSError, RuntimeError):
        return None
    return future


def _ready(final: Path) -> bool:
    return final.is_file() and truth_path(final).is_file()


def _default_path() -> Path:
    from .. import paths, staleness

    spec = load_procedure(DEFAULT_ARGS["procedure"])
    here, package = Path(__file__).parent, Path(__file__).parent.parent
    sources = [here / f"{name}.py" for name in ("synth", "procfile", "schedule", "truthlaw", "artefacts")]
    sources += [package / "symbolic" / f"{name}.py" for name in ("derive", "expressions", "spec")]
    sources += [package / "lawsim" / f"{name}.py" for name in ("unit", "exponential", "expm", "stiff", "hold",
                                                                 "steady")]
    sources += [spec.path, spec.schedule.path, spec.law.path]
    arguments = json.dumps({"version": GENERATOR_VERSION, **DEFAULT_ARGS}, sort_keys=True)
    digest = staleness.inputs_hash([(p.name, p) for p in sources], extra=arguments.encode())
    folder = paths.cache_dir() / "data"
    folder.mkdir(parents=True, exist_ok=True)
    return folder / f"synthetic-{digest[:16]}.parquet"
