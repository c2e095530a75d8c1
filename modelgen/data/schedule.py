"""From a schedule's blocks to per-application set values and input profiles.

A :class:`Plan` holds, for every application of a generated procedure, its block, type,
set normal-force levels (N) and speed levels (m/s), its loaded length in samples and
the pause after it, as arrays of shape (n_applications,) (levels: (n, max levels)).
:func:`profiles` evaluates the noise-free normal force and speed of any set of
applications at any sample indices, so the generator never holds more than it needs.

Profiles inside one application of length ``T = n_samples * dt``:

* normal force: the force levels (one for drag, stop and velocity-steps blocks, the
  pressure levels for pressure-steps) held for ``T / m`` each, with a raised-cosine
  transition of ``transition`` s from the previous level; times the ramp-in shape
  ``f0 + (1 - f0) * (1 - cos(pi * t / ramp)) / 2`` over the first ``ramp`` s;
* speed: constant (drag, pressure-steps), falling linearly from the start speed to
  ``final_fraction`` of it at the last sample (stop), or the speed levels with
  transitions (velocity-steps).

All durations of the schedule (application lengths, ramp, transitions) are multiplied
by one time scale so that the mean loaded duration equals the requested ``duration``;
pauses are not scaled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UserError
from .procfile import BLOCK_TYPES, Rig, Schedule

#: fewest samples in the loaded phase of an application (the reader's minimum)
MIN_SAMPLES = 100
STOP = BLOCK_TYPES.index("stop")
PRESSURE_STEPS = BLOCK_TYPES.index("pressure-steps")
VELOCITY_STEPS = BLOCK_TYPES.index("velocity-steps")


@dataclass
class Plan:
    """Per-application layout of a procedure; arrays have shape (n,) unless noted."""

    rate: float                   # Hz
    scale: float                  # time scale applied to durations, ramp and transitions
    block: np.ndarray             # block index (int)
    block_names: tuple            # name of each block of the schedule
    kind: np.ndarray              # index into BLOCK_TYPES
    n_samples: np.ndarray         # loaded samples (int64)
    pause: np.ndarray             # s after the application
    t_start: np.ndarray           # procedure time of the first loaded sample, s
    pressure_mpa: np.ndarray      # first pressure level
    force_levels: np.ndarray      # (n, m_f) N, padded with the last level
    n_force: np.ndarray
    speed_levels: np.ndarray      # (n, m_v) m/s, padded with the last level
    n_speed: np.ndarray
    final_speed: np.ndarray       # stop: end speed, else NaN
    transition: np.ndarray        # s
    ramp: float                   # s
    ramp_start: float             # fraction of the set force

    @property
    def n(self) -> int:
        return len(self.block)

    @property
    def dt(self) -> float:
        return 1.0 / self.rate

    @property
    def offsets(self) -> np.ndarray:
        """Row offsets of the loaded samples of each application, (n + 1,)."""
        return np.concatenate([[0], np.cumsum(self.n_samples)])

    @property
    def set_normal_force(self) -> np.ndarray:
        return self.force_levels[:, 0]

    @property
    def set_velocity(self) -> np.ndarray:
        return self.speed_levels[:, 0]

    @property
    def final_velocity(self) -> np.ndarray:
        last = self.speed_levels[np.arange(self.n), self.n_speed - 1]
        return np.where(self.kind == STOP, self.final_speed, last)

    @property
    def set_power(self) -> np.ndarray:
        """F_n * v at the set values (start of the application), W."""
        return self.set_normal_force * self.set_velocity

    def type_names(self) -> np.ndarray:
        return np.asarray(BLOCK_TYPES, dtype=object)[self.kind]

    def block_name_per_application(self) -> np.ndarray:
        return np.asarray(self.block_names, dtype=object)[self.block]


def block_counts(schedule: Schedule, n_applications: int) -> list[int]:
    """Applications per block: the schedule's counts scaled to ``n_applications``.

    Largest-remainder rounding keeps the order and the total; a block may get none.
    """
    counts = np.array([b.count for b in schedule.blocks], dtype=float)
    if n_applications == schedule.applications:
        return [int(c) for c in counts]
    share = counts * n_applications / counts.sum()
    out = np.floor(share).astype(int)
    rest = n_applications - out.sum()
    order = np.argsort(-(share - out), kind="stable")
    out[order[:rest]] += 1
    return out.tolist()


def _level_index(j: int, count: int, n_levels: int, order: str = "groups") -> tuple[int, int]:
    """(level, pressure position) of application j of a block.

    ``groups``: consecutive groups of applications per level, the position counting inside
    the group; ``cycle``: the level changes every application, the position every round.
    """
    if order == "cycle":
        return j % n_levels, j // n_levels
    level = (j * n_levels) // count
    start = -(-level * count // n_levels)
    return level, j - start


def make_plan(schedule: Schedule, rig: Rig, n_applications: int, duration: float, rate: float,
              margin: float = 0.0) -> Plan:
    """Lay out ``n_applications`` of ``schedule`` with mean loaded duration ``duration`` s.

    ``margin``: procedure time before the first loaded sample (room for a lead-in).
    Raises UserError when an application would be shorter than :data:`MIN_SAMPLES`.
    """
    counts = block_counts(schedule, n_applications)
    rows = []
    for b, (block, count) in enumerate(zip(schedule.blocks, counts)):
        kind = BLOCK_TYPES.index(block.type)
        n_lev = len(block.speed or block.power) if kind != VELOCITY_STEPS else 1
        for j in range(count):
            level, pos = _level_index(j, count, n_lev, block.order)
            if kind == PRESSURE_STEPS:
                pressures = block.pressure
            else:
                pressures = (block.pressure[pos % len(block.pressure)],)
            forces = [p * 1e6 * rig.pin_area for p in pressures]
            if kind == VELOCITY_STEPS:
                speeds = list(block.speed)
            elif block.speed is not None:
                speeds = [block.speed[level]]
            else:
                speeds = [block.power[level] / forces[0]]
            final = speeds[0] * block.final_fraction if kind == STOP else np.nan
            rows.append((b, kind, block.duration, block.pause, pressures[0], forces, speeds, final,
                         block.transition))
    rel = np.array([r[2] for r in rows])
    scale = duration / rel.mean()
    n_samples = np.rint(rel * scale * rate).astype(np.int64)
    short = np.flatnonzero(n_samples < MIN_SAMPLES)
    if short.size:
        i = int(short[0])
        name = schedule.blocks[rows[i][0]].name
        raise UserError(f"applications of block {name!r} would have {int(n_samples[i])} samples "
                        f"({rel[i] * scale:.3g} s at {rate:g} Hz); need at least {MIN_SAMPLES}: "
                        f"raise --duration or --rate", source=str(schedule.path))

    def padded(index):
        width = max(len(r[index]) for r in rows)
        arr = np.array([list(r[index]) + [r[index][-1]] * (width - len(r[index])) for r in rows], dtype=float)
        return arr, np.array([len(r[index]) for r in rows], dtype=np.int64)

    force_levels, n_force = padded(5)
    speed_levels, n_speed = padded(6)
    pause = np.array([r[3] for r in rows])
    dt = 1.0 / rate
    t_start = margin + np.concatenate([[0.0], np.cumsum(n_samples * dt + pause)[:-1]])
    return Plan(rate=float(rate), scale=float(scale), block=np.array([r[0] for r in rows], dtype=np.int64),
                block_names=tuple(b.name for b in schedule.blocks),
                kind=np.array([r[1] for r in rows], dtype=np.int64), n_samples=n_samples, pause=pause,
                t_start=t_start, pressure_mpa=np.array([r[4] for r in rows]), force_levels=force_levels,
                n_force=n_force, speed_levels=speed_levels, n_speed=n_speed,
                final_speed=np.array([r[7] for r in rows]),
                transition=np.array([r[8] for r in rows]) * scale, ramp=rig.ramp * scale,
                ramp_start=rig.ramp_start_fraction)


def _smooth(x):
    """Raised-cosine step 0 -> 1 over x in [0, 1]."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0))


def _levels(levels, n_levels, t, length, transition):
    """Level profile: levels (B, m), n_levels (B,), t (B, K) or (K,) s, length (B,) s -> (B, K)."""
    out = np.repeat(levels[:, :1], np.shape(t)[-1], axis=1)
    rows = np.flatnonzero(n_levels > 1)
    if rows.size == 0:
        return out
    t = np.broadcast_to(t, out.shape)[rows]
    m = n_levels[rows][:, None]
    seg = (length[rows] / n_levels[rows])[:, None]
    j = np.minimum(np.floor(t / seg).astype(np.int64), m - 1)
    cur = np.take_along_axis(levels[rows], j, axis=1)
    prev = np.take_along_axis(levels[rows], np.maximum(j - 1, 0), axis=1)
    tr = transition[rows][:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(tr > 0, _smooth((t - j * seg) / np.where(tr > 0, tr, 1.0)), 1.0)
    out[rows] = prev + (cur - prev) * frac
    return out


def profiles(plan: Plan, apps: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free normal force (N) and speed (m/s) of applications ``apps`` (B,) at loaded
    sample indices ``k`` ((K,) or (B, K); clipped to each application's last sample).
    Returns two (B, K) arrays."""
    apps = np.asarray(apps, dtype=np.int64)
    last = plan.n_samples[apps][:, None] - 1
    k = np.asarray(k, dtype=np.int64)
    dt = plan.dt
    clipped = k.ndim > 1 or (k.size and int(k.max()) > int(last.min()))
    t = (np.minimum(np.broadcast_to(k, (len(apps), k.shape[-1])), last) if clipped else k) * dt
    length = plan.n_samples[apps] * dt
    transition = plan.transition[apps]
    force = _levels(plan.force_levels[apps], plan.n_force[apps], t, length, transition)
    if plan.ramp > 0:
        force *= plan.ramp_start + (1.0 - plan.ramp_start) * _smooth(t / plan.ramp)
    speed = _levels(plan.speed_levels[apps], plan.n_speed[apps], t, length, transition)
    stop = np.flatnonzero(plan.kind[apps] == STOP)
    if stop.size:
        v0 = plan.speed_levels[apps[stop], 0][:, None]
        v1 = plan.final_speed[apps[stop]][:, None]
        ts = np.broadcast_to(t, speed.shape)[stop]
        speed[stop] = v0 + (v1 - v0) * ts / np.maximum(last[stop] * dt, dt)
    return force, speed
