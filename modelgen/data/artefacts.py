"""Rig artefacts of a synthetic procedure (``--artefacts realistic``).

What a real tribometer export contains besides the friction physics, all drawn from the
generator's own artefact random stream (so the same seed with and without artefacts has
the same truth, parameters and sensor noise):

* an **unloaded lead-in and lead-out** around every application: the disc turns, the pin
  is not loaded; the normal-force channel reads the sensor noise around zero (plus the
  offset), the rig's COF channel is the ratio of the tangential- and normal-force sensor
  noises (values far outside [0, 2]);
* a **force-sensor offset** of the exported normal-force channel on every row (the rig's
  COF channel is computed from its own tared forces and does not carry it);
* **dropouts**: runs of NaN in one or more channels inside the loaded phase;
* rare **single-sample spikes** (a value multiplied by ``1 ± s``) inside the loaded phase.

Every artefact is recorded in the ground-truth file (``phase``, ``dropout`` and ``spike``
columns per row; ``lead_in``, ``lead_out``, ``force_offset`` per application).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .procfile import Artefacts

#: measured channels artefacts act on; bit k of the dropout / spike masks is CHANNELS[k]
CHANNELS = ("mu", "temperature", "normal_force", "velocity")
#: phase of a row: unloaded lead-in, loaded, unloaded lead-out
LEAD_IN, LOADED, LEAD_OUT = 0, 1, 2


@dataclass
class ArtefactPlan:
    """Artefact positions of a whole procedure (drawn once).

    ``lead_in``, ``lead_out``: samples per application (n,). Dropouts and spikes: arrays
    of equal length with the application index, the first loaded sample (0-based inside
    the loaded phase), the run length, the channel mask (dropouts) or channel bit and
    factor (spikes).
    """

    settings: Artefacts
    lead_in: np.ndarray
    lead_out: np.ndarray
    dropout_app: np.ndarray
    dropout_start: np.ndarray
    dropout_length: np.ndarray
    dropout_mask: np.ndarray
    spike_app: np.ndarray
    spike_index: np.ndarray
    spike_bit: np.ndarray
    spike_factor: np.ndarray

    @property
    def force_offset(self) -> float:
        return self.settings.force_offset


def none_plan(n: int) -> ArtefactPlan:
    """No artefacts: no unloaded rows, offsets, dropouts or spikes."""
    empty_i, empty_f = np.zeros(0, dtype=np.int64), np.zeros(0)
    zero = Artefacts(**{k: 0 for k in ("force_offset", "lead_in_min", "lead_in_max", "lead_out_min",
                                       "lead_out_max", "unloaded_noise", "dropouts", "spike_rate",
                                       "spike_min", "spike_max")})
    return ArtefactPlan(zero, np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64), empty_i, empty_i,
                        empty_i, empty_i, empty_i, empty_i, empty_i, empty_f)


def draw_plan(rng: np.random.Generator, settings: Artefacts, n_samples: np.ndarray, rate: float) -> ArtefactPlan:
    """Draw every artefact position for applications of ``n_samples`` loaded samples."""
    n = len(n_samples)
    s = settings
    lead_in = np.rint(rng.uniform(s.lead_in_min, s.lead_in_max, n) * rate).astype(np.int64)
    lead_out = np.rint(rng.uniform(s.lead_out_min, s.lead_out_max, n) * rate).astype(np.int64)
    k = s.dropouts
    d_app = np.repeat(np.arange(n), k)
    d_len = np.minimum(rng.integers(s.dropout_min, s.dropout_max + 1, n * k), n_samples[d_app])
    d_start = np.floor(rng.random(n * k) * (n_samples[d_app] - d_len + 1)).astype(np.int64)
    d_mask = rng.integers(1, 1 << len(CHANNELS), n * k)
    counts = rng.poisson(s.spike_rate * n_samples * len(CHANNELS))
    s_app = np.repeat(np.arange(n), counts)
    s_index = np.floor(rng.random(s_app.size) * n_samples[s_app]).astype(np.int64)
    s_bit = rng.integers(0, len(CHANNELS), s_app.size)
    size = rng.uniform(s.spike_min, s.spike_max, s_app.size)
    s_factor = 1.0 + np.where(rng.random(s_app.size) < 0.5, -size, size)
    return ArtefactPlan(s, lead_in, lead_out, d_app, d_start, d_len, d_mask, s_app, s_index, s_bit, s_factor)


def layout(lead_in: np.ndarray, n_samples: np.ndarray, lead_out: np.ndarray):
    """Row layout of a run of applications.

    Returns (row offsets (B + 1,), positions of the loaded samples among the rows
    (sum n_samples,), phase of every row (int8)).
    """
    rows = lead_in + n_samples + lead_out
    offsets = np.concatenate([[0], np.cumsum(rows)])
    phase = np.repeat(np.tile(np.array([LEAD_IN, LOADED, LEAD_OUT], dtype=np.int8), len(rows)),
                      np.stack([lead_in, n_samples, lead_out], axis=1).ravel())
    loaded_pos = np.flatnonzero(phase == LOADED)
    return offsets, loaded_pos, phase


def apply(plan: ArtefactPlan, lo: int, hi: int, loaded: dict, truth: dict, n_samples: np.ndarray, dt: float,
          rng: np.random.Generator, velocity_noise: float, temperature_noise: float, temperature_drift):
    """Rows of applications lo..hi-1 with artefacts, from their loaded samples.

    ``loaded``: measured columns (flat over the loaded samples of these applications),
    ``truth``: noise-free columns likewise; ``temperature_drift(time)`` the sensor drift.
    Returns (measured rows, truth rows, row offsets (B + 1,)); truth rows gain ``phase``,
    ``dropout`` and ``spike`` (int8 channel masks).
    """
    lead_in, lead_out = plan.lead_in[lo:hi], plan.lead_out[lo:hi]
    offsets, loaded_pos, phase = layout(lead_in, n_samples, lead_out)
    n_rows = int(offsets[-1])
    first = np.concatenate([[0], np.cumsum(n_samples)[:-1]])
    last = first + n_samples - 1
    unloaded = np.flatnonzero(phase != LOADED)
    app_of_row = np.repeat(np.arange(hi - lo), offsets[1:] - offsets[:-1])
    u_app = app_of_row[unloaded]
    before = phase[unloaded] == LEAD_IN
    boundary = np.where(before, first[u_app], last[u_app])       # loaded sample each unloaded row copies
    # rows from the start of the application's rows: lead-in rows precede the first loaded sample
    k_row = unloaded - offsets[:-1][u_app]
    steps = np.where(before, k_row - lead_in[u_app], k_row - lead_in[u_app] - n_samples[u_app] + 1)

    def spread(values, fill):
        out = np.empty(n_rows, dtype=values.dtype)
        out[loaded_pos] = values
        out[unloaded] = fill
        return out

    time_u = loaded["time"][boundary] + steps * dt
    z_force, z_tangential, z_speed, z_temp = (rng.standard_normal(unloaded.size) for _ in range(4))
    noise = plan.settings.unloaded_noise
    with np.errstate(divide="ignore", invalid="ignore"):
        cof = (noise * z_tangential) / (noise * z_force)
    measured = {
        "time": spread(loaded["time"], time_u),
        "mu": spread(loaded["mu"], cof),
        "temperature": spread(loaded["temperature"], truth["temperature"][boundary] + temperature_drift(time_u)
                              + temperature_noise * z_temp),
        "normal_force": spread(loaded["normal_force"], noise * z_force),
        "velocity": spread(loaded["velocity"], truth["velocity"][boundary] * (1.0 + velocity_noise * z_speed)),
    }
    for name, values in loaded.items():
        if name not in measured:
            measured[name] = spread(values, values[boundary])
    rows = {"time": measured["time"], "phase": phase}
    for name, values in truth.items():
        if name in ("mu", "mu_law", "patch"):
            rows[name] = spread(values, np.nan)
        elif name == "normal_force":
            rows[name] = spread(values, 0.0)
        else:
            rows[name] = spread(values, values[boundary])
    dropout = np.zeros(n_rows, dtype=np.int8)
    spike = np.zeros(n_rows, dtype=np.int8)
    d_sel, s_sel = in_range(plan, lo, hi)
    starts = offsets[:-1] + lead_in
    for app, start, length, mask in zip(plan.dropout_app[d_sel] - lo, plan.dropout_start[d_sel],
                                        plan.dropout_length[d_sel], plan.dropout_mask[d_sel]):
        run = slice(starts[app] + start, starts[app] + start + length)
        dropout[run] |= mask
    for app, index, bit, factor in zip(plan.spike_app[s_sel] - lo, plan.spike_index[s_sel],
                                       plan.spike_bit[s_sel], plan.spike_factor[s_sel]):
        row = starts[app] + index
        measured[CHANNELS[bit]][row] *= factor
        spike[row] |= 1 << bit
    for bit, channel in enumerate(CHANNELS):
        hit = (dropout >> bit) & 1 == 1
        measured[channel][hit] = np.nan
    measured["normal_force"] += plan.force_offset
    rows["dropout"], rows["spike"] = dropout, spike
    return measured, rows, offsets


def in_range(plan: ArtefactPlan, lo: int, hi: int):
    """Dropout and spike selections of applications lo <= app < hi."""
    d = (plan.dropout_app >= lo) & (plan.dropout_app < hi)
    s = (plan.spike_app >= lo) & (plan.spike_app < hi)
    return d, s
