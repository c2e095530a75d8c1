"""Preparing one application: loaded phase, time grid, offset, missing samples, checks.

:func:`prepare_application` decides, for one application's rows, what is analysed and
records every decision in a :class:`Preparation`; :func:`apply_preparation` turns the
rows into the analysed arrays. The order (documented in ``docs/data.md``):

0. rows that repeat the row before them exactly (the same stamp and values: a row the
   logger wrote twice) are dropped, counted and noted (:func:`duplicate_rows`);
1. fewer than :data:`MIN_SAMPLES` rows: failed;
2. the loaded phase from the normal force (:mod:`.contact`); rows before and after it
   are trimmed and counted, and so are rows with a non-finite value at its two ends
   (nothing is extrapolated);
3. the normal-force offset is estimated from the unloaded rows and, if asked, subtracted;
4. the time axis (:mod:`.timegrid`): order, uniform grid, missing rows inserted as
   missing samples, missing time stamps taken from the grid;
5. per signal: NaN/inf values are missing; non-physical values (F_n < 0, mu outside
   [0, 2], temperature below absolute zero) in runs of at most ``max_excursion``
   samples are missing, longer runs fail the application; spikes (:mod:`.spikes`) are
   missing;
6. a run of missing rows longer than ``max_gap`` seconds fails the application; shorter
   runs are bridged by the analysis (zero fidelity weight, excluded from regressions,
   means and bands) and counted.

A problem found here never raises: the application is marked ``failed`` with a reason
naming the column, the file row and the time, and it stays in every output table.
File-level problems (columns, types, application ids) are checked in :mod:`.read`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .contact import Phase, force_offset, loaded_phase
from .options import ReadOptions
from .spikes import spikes
from .timegrid import (GAP_FACTOR, GRID_TOLERANCE, ON_STAMP, FileLines, TimeFrame, interpolate, interpolation,
                       row_numbers, sampling_step, time_frame, where)

__all__ = ["MIN_SAMPLES", "GAP_FACTOR", "GRID_TOLERANCE", "MU_RANGE", "ABSOLUTE_ZERO_C",
           "Preparation", "prepare_application", "apply_preparation", "READER_COLUMNS"]

#: fewer samples than this (rows, and samples in the loaded phase) and an application
#: cannot be fitted
MIN_SAMPLES = 100
#: physically possible coefficient of friction
MU_RANGE = (0.0, 2.0)
#: absolute zero, °C
ABSOLUTE_ZERO_C = -273.15

SIGNALS = ("time", "mu", "temperature", "normal_force", "velocity")
VALUES = ("mu", "temperature", "normal_force", "velocity")
_PHYSICAL = {
    "normal_force": (lambda v: v < 0, "negative normal force"),
    "mu": (lambda v: (v < MU_RANGE[0]) | (v > MU_RANGE[1]), f"mu outside [{MU_RANGE[0]:g}, {MU_RANGE[1]:g}]"),
    "temperature": (lambda v: v < ABSOLUTE_ZERO_C, "temperature below absolute zero"),
}

#: per-application columns of every output table (applications.csv, parameters.csv, data info)
READER_COLUMNS = ("n_rows", "n_analysed", "trimmed_before", "trimmed_after", "n_bridged",
                  "n_nonfinite", "n_spikes", "n_excursions", "n_rows_inserted", "n_time_filled",
                  "n_resampled", "contact_threshold_n", "force_plateau_n", "force_offset_n",
                  "force_offset_applied_n", "reader_notes", "source")


#: no rows inserted: one shared read-only empty array, so that an index of 200 000 failed
#: applications pickles (its cache) and unpickles one array, not 400 000 (21 s to load)
NO_ROWS = np.zeros(0, dtype=np.int64)
NO_ROWS.flags.writeable = False


@dataclass
class Preparation:
    """Every decision the reader made about one application (no sample arrays).

    Rows ``[start, stop)`` (0-based within the application) are the analysed phase;
    ``inserted_at``/``inserted_count`` missing rows inserted (phase-row positions);
    ``grid`` (t0, h) in s; ``flagged``: signal -> indices (analysed frame) set missing
    (spikes, short non-physical excursions). Counts are samples (values of one signal)
    except ``n_bridged`` (analysed rows with any missing value), ``n_rows_inserted`` and
    ``n_time_filled``. Forces in N.
    """

    n_rows: int
    status: str = "ok"
    reason: str = ""
    rate_hz: float = float("nan")
    start: int = 0
    stop: int = 0
    plateau_n: float = float("nan")
    threshold_n: float = float("nan")
    force_offset_n: float = float("nan")
    force_offset_applied_n: float = 0.0
    grid: tuple | None = None
    inserted_at: np.ndarray = field(default_factory=lambda: NO_ROWS)
    inserted_count: np.ndarray = field(default_factory=lambda: NO_ROWS)
    flagged: dict = field(default_factory=dict)
    n_nonfinite: int = 0
    n_spikes: int = 0
    n_excursions: int = 0
    n_time_filled: int = 0
    n_bridged: int = 0
    notes: list = field(default_factory=list)
    resample: tuple | None = None      # (t0, h, m): irregular stamps resampled onto t0 + k h, k < m
    n_resampled: int = 0               # grid samples interpolated between two stamps
    absent: tuple = ()                 # signals the source does not hold (not checked, all NaN)
    n_negative_velocity: int = 0       # analysed samples with a negative velocity: analysed as the speed |v|
    duplicates: np.ndarray = field(default_factory=lambda: NO_ROWS)   # rows dropped as exact repeats (row positions)

    @property
    def n_duplicates(self) -> int:
        """Rows dropped as exact duplicates of the row before them (:func:`duplicate_rows`)."""
        return int(self.duplicates.size)

    def not_analysed_rows(self) -> list[tuple[int, int]]:
        """The spans ``[a, b)`` of the application's rows outside its analysed phase, as
        positions among the rows of the file (the rows dropped as exact duplicates counted):
        ``start``/``stop`` count the rows without them. A dropped copy lies in the span of the
        row it repeats (a copy of the last analysed row in neither), so that in time the spans
        are those of the file without the copies."""
        kept = np.delete(np.arange(self.n_rows, dtype=np.int64), self.duplicates)
        first = int(kept[self.start]) if self.start < kept.size else self.n_rows
        after = int(kept[self.stop]) if self.stop < kept.size else self.n_rows
        after = max(after, first)
        return [(a, b) for a, b in ((0, first), (after, self.n_rows)) if b > a]

    @property
    def n_rows_inserted(self) -> int:
        return int(self.inserted_count.sum()) if self.inserted_count.size else 0

    @property
    def n_analysed(self) -> int:
        if self.resample is not None:
            return self.resample[2]
        return self.stop - self.start + self.n_rows_inserted

    def fail(self, problems: list[str], rate: float = float("nan")) -> Preparation:
        self.status, self.reason = "failed", "; ".join(problems)
        if not np.isfinite(self.rate_hz):
            self.rate_hz = rate
        self.inserted_at = self.inserted_count = NO_ROWS
        self.flagged = {}
        self.resample = None
        self.n_resampled = 0
        self.n_bridged = 0   # a failed application is not analysed: nothing is bridged
        return self

    def record(self) -> dict:
        """The :data:`READER_COLUMNS` of this application."""
        values = {"n_rows": self.n_rows, "n_analysed": self.n_analysed, "trimmed_before": self.start,
                  "trimmed_after": self.n_rows - self.n_duplicates - self.stop, "n_bridged": self.n_bridged,
                  "n_nonfinite": self.n_nonfinite, "n_spikes": self.n_spikes,
                  "n_excursions": self.n_excursions, "n_rows_inserted": self.n_rows_inserted,
                  "n_time_filled": self.n_time_filled, "n_resampled": self.n_resampled,
                  "contact_threshold_n": self.threshold_n,
                  "force_plateau_n": self.plateau_n, "force_offset_n": self.force_offset_n,
                  "force_offset_applied_n": self.force_offset_applied_n,
                  "reader_notes": "; ".join(self.notes)}
        return {k: values.get(k, "") for k in READER_COLUMNS}


def _rate(h: float) -> float:
    return 1.0 / h if h > 0 else float("nan")


def _trim_missing_ends(arrays: dict, start: int, stop: int, absent=()) -> tuple[int, int]:
    """Shrink ``[start, stop)`` past rows holding a non-finite value in any signal (of those present)."""
    ok = np.ones(stop - start, dtype=bool)
    for name in SIGNALS:
        if name not in absent:
            ok &= np.isfinite(arrays[name][start:stop])
    good = np.flatnonzero(ok)
    if not good.size:
        return start, start
    return start + int(good[0]), start + int(good[-1]) + 1


def _short_phase(arrays: dict, phase: Phase, m: int, n: int, absent=()) -> str:
    """The reason of a loaded phase shorter than :data:`MIN_SAMPLES` after its ends with a
    missing value were trimmed: a signal without a single value in it (a channel that
    recorded nothing: "loaded phase of 0 sample(s)" hid which one), else the length and
    what the trimming took."""
    rows = phase.stop - phase.start
    empty = [name for name in SIGNALS if name not in absent
             and not np.isfinite(arrays[name][phase.start:phase.stop]).any()]
    if empty:
        names = ", ".join(empty)
        return (f"no {names} value in the loaded phase: all {rows} row(s) empty, NaN or inf in "
                f"{'that column' if len(empty) == 1 else 'those columns'}")
    trimmed = rows - m
    cut = f"; {trimmed} row(s) at its ends with a missing value trimmed" if trimmed else ""
    return f"too short: loaded phase of {m} sample(s) (of {n} rows{cut}), need at least {MIN_SAMPLES}"


def _offset(prep: Preparation, force: np.ndarray, phase: Phase, opts: ReadOptions) -> None:
    unloaded = np.concatenate([force[:phase.start], force[phase.stop:]])
    prep.force_offset_n = force_offset(unloaded)
    if opts.force_offset == "auto":
        if np.isfinite(prep.force_offset_n):
            prep.force_offset_applied_n = prep.force_offset_n
            prep.notes.append("normal-force offset subtracted (auto: the application's own estimate, "
                              "force_offset_applied_n)")
        else:
            prep.notes.append("normal-force offset not estimated (fewer than 10 unloaded samples): "
                              "nothing subtracted")
    elif opts.force_offset != "none":
        prep.force_offset_applied_n = float(opts.force_offset)
        prep.notes.append(f"normal-force offset subtracted (given: {prep.force_offset_applied_n:.6g} N)")


def apply_preparation(arrays: dict, prep: Preparation) -> dict:
    """The analysed arrays: column -> float64 (m,) (owned copies), missing samples NaN; the
    rows dropped as exact duplicates (:attr:`Preparation.duplicates`) are left out first."""
    arrays = _without_duplicates(arrays, prep.duplicates)
    out = {k: np.array(arrays[k][prep.start:prep.stop], dtype=np.float64) for k in SIGNALS}
    if prep.resample is not None:
        out = _resampled(out, prep.resample)
    if prep.inserted_count.size:
        at = np.repeat(prep.inserted_at, prep.inserted_count)
        out = {k: np.insert(v, at, np.nan) for k, v in out.items()}
    if prep.grid is not None and not np.isfinite(out["time"]).all():
        t0, h = prep.grid
        grid = t0 + h * np.arange(out["time"].size)
        out["time"] = np.where(np.isfinite(out["time"]), out["time"], grid)
    if prep.force_offset_applied_n:
        out["normal_force"] -= prep.force_offset_applied_n
    if prep.n_negative_velocity:
        out["velocity"] = np.abs(out["velocity"])
    for name in VALUES:
        values = out[name]
        values[np.isinf(values)] = np.nan
    for name, idx in prep.flagged.items():
        out[name][idx] = np.nan
    return out


def _resampled(phase: dict, grid: tuple) -> dict:
    """The phase's signals (stamps) interpolated onto the uniform grid ``(t0, h, m)``
    (:mod:`.timegrid`); rows without a time stamp are left out."""
    t0, h, m = grid
    stamped = np.isfinite(phase["time"])
    tk = phase["time"][stamped]
    left, weight = interpolation(tk, t0, h, m)
    out = {k: interpolate(v[stamped], left, weight) for k, v in phase.items() if k != "time"}
    out["time"] = t0 + h * np.arange(m)
    return out


def _file_rows(prep: Preparation, first_row, frame: TimeFrame, time: np.ndarray | None = None):
    """The file row of each analysed sample (for messages): an inserted row has the row
    after it, a resampled grid point the row at or before it."""
    rows = row_numbers(first_row, prep.start, prep.stop)
    if frame.n_grid and time is not None:     # resampled: the file row at or before each grid point
        stamped = np.flatnonzero(np.isfinite(time[prep.start:prep.stop]))
        left, _ = interpolation(time[prep.start:prep.stop][stamped], frame.t0, frame.h, frame.n_grid)
        return rows[stamped][left]
    if frame.inserted_count.size:
        at = np.repeat(frame.inserted_at, frame.inserted_count)
        rows = rows[np.insert(np.arange(rows.size), at, at)]
    return rows


def _outside_grid(prep: Preparation, time: np.ndarray, frame: TimeFrame) -> None:
    """Rows of the phase before the first / after the last grid point of a resampled phase
    (a stamp off the majority's phase at an end) are trimmed and counted like unloaded rows."""
    tol = ON_STAMP * frame.h
    phase = time[prep.start:prep.stop]
    last = frame.t0 + frame.h * (frame.n_grid - 1)
    before = int(np.count_nonzero(phase < frame.t0 - tol))
    after = int(np.count_nonzero(phase > last + tol))
    prep.start += before
    prep.stop -= after
    if before or after:
        prep.notes.append(f"{before + after} row(s) at the ends outside the resampled grid trimmed")


def _resample_note(frame: TimeFrame, m: int) -> str:
    note = (f"irregular sampling: {m} stamped rows resampled onto a uniform grid of {frame.h:.6g} s "
            f"({frame.n_grid} samples, {frame.n_interpolated} interpolated between stamps)")
    if frame.n_unstamped:
        note += f"; {frame.n_unstamped} row(s) without a time stamp left out"
    return note


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    edges = np.diff(np.concatenate([[0], mask.view(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def _excursions(name: str, values: np.ndarray, rows, time, opts: ReadOptions, force=None):
    """(mask of short non-physical runs, problem text or None) for one signal."""
    test, label = _PHYSICAL[name]
    with np.errstate(invalid="ignore"):
        bad = test(values) & np.isfinite(values)
    if not bad.any():
        return bad, None
    starts, ends = _runs(bad)
    lengths = ends - starts
    long = np.flatnonzero(lengths > opts.max_excursion)
    if not long.size:
        return bad, None
    k = int(starts[long[0]])
    return bad, (f"{label}: {values[k]:.6g} at {where(rows, time, k)} ({int(lengths[long].max())} consecutive "
                 f"sample(s), more than {opts.max_excursion}; {int(bad.sum())} sample(s) in total)"
                 f"{_percent_hint(name, values, force)}")


def _log_spread(x: np.ndarray) -> float:
    return float(np.std(np.log(x)))


def _friction_force(values: np.ndarray, force) -> tuple[float, str] | None:
    """For a COF column out of range: (median of its ratio to the normal force, which reading
    the samples favour) when that ratio is a coefficient (in (0, 2]), else None. A friction
    force ``F_t = mu F_n`` follows the normal force (its ratio scatters less than itself over
    a ramp: "force"); a COF in percent does not ("percent"); a constant force cannot tell
    ("either": with a plateau near 100 N both readings give the same coefficient)."""
    if force is None:
        return None
    ok = np.isfinite(values) & np.isfinite(force) & (values > 0) & (force > 0)
    if np.count_nonzero(ok) < 10:
        return None
    ratio = values[ok] / force[ok]
    median = float(np.median(ratio))
    if not 0.0 < median <= MU_RANGE[1]:
        return None
    own, of_ratio = _log_spread(values[ok]), _log_spread(ratio)
    favoured = "force" if of_ratio < 0.5 * own else "percent" if own < 0.5 * of_ratio else "either"
    return median, favoured


def _percent_hint(name: str, values: np.ndarray, force=None) -> str:
    """For a COF column whose median lies in (2, 200]: it is likely in percent (a coefficient
    of 0.4 written 40) or a friction force in N (``F_t``, not ``F_t / F_n``), which the failure
    says, with the way to read it (:func:`_friction_force` decides which the samples favour);
    for one whose median lies in [-2, 0): a COF signed with the sliding direction (``F_t /
    F_n`` of a rig run the other way), read by its magnitude through a reading profile."""
    if name != "mu":
        return ""
    finite = values[np.isfinite(values)]
    if finite.size and -2.0 <= float(np.median(finite)) < 0.0:
        return ("; the column looks like a COF signed with the sliding direction (median "
                f"{float(np.median(finite)):.4g}): read the file through a reading profile with "
                "mu = { column = ..., absolute = true }")
    if not finite.size or not 2.0 < float(np.median(finite)) <= 200.0:
        return ""
    percent = ("; the column looks like a COF in percent (median "
               f"{float(np.median(finite)):.4g}): the mu column is the coefficient itself, divide it by 100 or read "
               "the file through a reading profile with scale = 0.01")
    found = _friction_force(values, force)
    if found is None or found[1] == "percent":
        return percent
    as_force = (f"a friction force in N (its ratio to normal_force has median {found[0]:.4g}"
                + (", steadier than the column itself: it follows the normal force)" if found[1] == "force" else ")"))
    if found[1] == "force":
        return (f"; the column looks like {as_force}: the mu column is the coefficient F_t / F_n, divide the "
                "friction force by the normal force")
    return (f"; the column looks like a COF in percent (median {float(np.median(finite)):.4g}) or {as_force}: the "
            "mu column is the coefficient itself, divide a percentage by 100 (or read the file through a reading "
            "profile with scale = 0.01), a friction force by the normal force")


def _missing_values(prep: Preparation, analysed: dict, rows, opts: ReadOptions) -> list[str]:
    """Flag non-physical excursions and spikes per signal; count them. Returns problems."""
    problems = []
    real = _real_rows(prep, analysed["time"].size)
    time = analysed["time"]
    for name in VALUES:
        if name in prep.absent:
            continue
        values = analysed[name]
        prep.n_nonfinite += int(np.count_nonzero(~np.isfinite(values) & real))
        flagged = np.zeros(values.size, dtype=bool)
        if name in _PHYSICAL:
            force = None if "normal_force" in prep.absent else analysed["normal_force"]
            flagged, problem = _excursions(name, values, rows, time, opts, force)
            if problem:
                problems.append(problem)
                continue
            prep.n_excursions += int(flagged.sum())
        hits = spikes(np.where(flagged, np.nan, values), opts.spike_half_width, opts.spike_sigmas)
        prep.n_spikes += int(hits.sum())
        flagged |= hits
        if flagged.any():
            prep.flagged[name] = np.flatnonzero(flagged)
    return problems


#: measured channels checked for saturation (the controlled inputs are not: a rig may export
#: the normal force or the speed as its set-point, exactly constant on a plateau)
SATURATION_CHANNELS = ("mu", "temperature")
#: consecutive samples exactly at a channel's extreme from which on it is saturated
SATURATION_RUN = 20
#: ... when at most this fraction of its other consecutive samples repeat a value (a channel
#: that resolves its own noise: a quantised one holds every level for a while)
SATURATION_REPEATS = 0.2


def _saturated(prep: Preparation, analysed: dict, rows) -> list[str]:
    """The problem of a measured channel held exactly at one value for :data:`SATURATION_RUN`
    or more consecutive samples while its other samples vary from one to the next: at its
    maximum or minimum a sensor at the end of its range or a value clipped by the export
    (*saturated*), elsewhere a logger repeating its last value (*frozen*). Read as data, the
    flat stretch entered every fit and mean as measured (a COF clipped at 0.40 gave a mean of
    0.413 for 0.428). The application fails naming the channel, the value and the row."""
    problems = []
    for name in SATURATION_CHANNELS:
        held = None if name in prep.absent else _held_run(analysed[name])
        if held is None:
            continue
        start, run, value, total, kind = held
        problems.append(f"{name} {kind} {value:.6g} for {run} consecutive samples from "
                        f"{where(rows, analysed['time'], start)} ({total} sample(s) at that value, the channel's "
                        "other samples vary from one to the next): "
                        + ("a sensor at the end of its range or a value clipped by the export"
                           if kind.startswith("saturated") else "a logger repeating its last value")
                        + ", not a measurement")
    return problems


def _held_run(values: np.ndarray):
    """``(first index, length, value, samples at the value, kind)`` of the longest run of one
    value in ``values`` when it is a held value (:func:`_saturated`), else None."""
    finite = np.isfinite(values)
    if np.count_nonzero(finite) < 2 * SATURATION_RUN:
        return None
    same = finite[1:] & finite[:-1] & (values[1:] == values[:-1])
    if not same.any():
        return None
    starts, ends = _runs(same)
    k = int(np.argmax(ends - starts))
    start, run = int(starts[k]), int(ends[k] - starts[k]) + 1
    value = float(values[start])
    at = values == value
    others = finite & ~at
    pairs = others[1:] & others[:-1]
    repeats = np.count_nonzero(pairs & same) / max(np.count_nonzero(pairs), 1)
    # too few other samples to say that they vary (a constant channel, a set-point): not judged
    if run < SATURATION_RUN or np.count_nonzero(pairs) < SATURATION_RUN or repeats > SATURATION_REPEATS:
        return None
    lo, hi = float(np.min(values[finite])), float(np.max(values[finite]))
    kind = ("saturated: held at its maximum" if value == hi else "saturated: held at its minimum" if value == lo
            else "frozen: held at")
    return start, run, value, int(at.sum()), kind


def _zero_coefficient(prep: Preparation, analysed: dict) -> list[str]:
    """The problem of a COF that is exactly 0 at every finite loaded sample: a channel that
    recorded nothing (unplugged, never scaled), not a measured coefficient. Read as one, a
    Coulomb fit gave mu = 0 with a model-error band of zero width and the application counted
    as a confidently stable brake."""
    if "mu" in prep.absent:
        return []
    mu = analysed["mu"]
    finite = mu[np.isfinite(mu)]
    if not finite.size or np.any(finite != 0.0):
        return []
    return [f"mu is exactly 0 at every one of the {finite.size} loaded sample(s): a COF channel that recorded "
            "nothing (unplugged or not scaled), not a measured coefficient"]


def _constant_coefficient_note(prep: Preparation, analysed: dict) -> None:
    """Note a COF that holds one value at every finite loaded sample (at least
    :data:`SATURATION_RUN` twice over): no measured channel resolves a sliding contact without
    a change in its last digit, so it is a constant a program wrote, a logger holding one
    value, or a resolution coarser than the friction's variation. The application is kept
    (the value may be the coefficient), but every fit of it sees no noise: its model-error
    band has zero width and no standard error can be estimated from it."""
    if "mu" in prep.absent:
        return
    mu = analysed["mu"]
    finite = mu[np.isfinite(mu)]
    if finite.size < 2 * SATURATION_RUN or np.any(finite != finite[0]):
        return
    prep.notes.append(f"mu holds the one value {float(finite[0]):.6g} at every one of the {finite.size} loaded "
                      "sample(s): a constant written by a program, a logger holding one value or a resolution "
                      "coarser than the friction's variation, not a resolved measurement (its fits see no noise: "
                      "a model-error band of zero width, no standard error)")


def _causes(prep: Preparation, analysed: dict, real: np.ndarray, lo: int, hi: int) -> str:
    """What makes rows ``[lo, hi)`` missing, e.g. ``NaN/inf in mu, spikes in temperature``."""
    causes = []
    if not real[lo:hi].all():
        causes.append("rows missing from the file")
    for name in VALUES:
        values = analysed[name][lo:hi]
        if np.any(~np.isfinite(values) & real[lo:hi]):
            causes.append(f"NaN/inf in {name}")
        idx = prep.flagged.get(name)
        if idx is not None and np.any((idx >= lo) & (idx < hi)):
            causes.append(f"spikes or excursions in {name}")
    return ", ".join(causes)


def _gap_problem(prep: Preparation, analysed: dict, missing: np.ndarray, rows, h: float,
                 max_gap: float) -> str | None:
    starts, ends = _runs(missing)
    if not starts.size:
        return None
    lengths = ends - starts
    worst = int(np.argmax(lengths))
    if lengths[worst] * h <= max_gap * (1.0 + 1e-9):
        return None
    lo, hi = int(starts[worst]), int(ends[worst])
    why = _causes(prep, analysed, _real_rows(prep, missing.size), lo, hi)
    return (f"missing samples: {hi - lo} in a row ({(hi - lo) * h:.3g} s; {why}) from "
            f"{where(rows, analysed['time'], lo)}, longer than the longest bridged gap ({max_gap:g} s)")


def _real_rows(prep: Preparation, m: int) -> np.ndarray:
    """Boolean (m,) of the analysed frame: True for rows of the file, False for inserted ones."""
    real = np.ones(m, dtype=bool)
    if prep.inserted_count.size:
        real[np.repeat(prep.inserted_at, prep.inserted_count) + np.arange(prep.n_rows_inserted)] = False
    return real


def _phase(prep: Preparation, force: np.ndarray, opts: ReadOptions) -> Phase | str:
    """The loaded phase (or why there is none); without a normal force every row."""
    if "normal_force" in prep.absent:
        prep.notes.append("no normal-force column: every row is the loaded phase")
        return Phase(0, force.size, float("nan"), float("nan"))
    return loaded_phase(force, opts.contact, opts.contact_hold)


def _missing_mask(prep: Preparation, analysed: dict) -> np.ndarray:
    """Per analysed sample: True where a held signal is missing (non-finite or flagged)."""
    missing = np.zeros(analysed["time"].size, dtype=bool)
    for name in VALUES:
        if name in prep.absent:
            continue
        missing |= ~np.isfinite(analysed[name])
        if name in prep.flagged:
            missing[prep.flagged[name]] = True
    return missing


#: the reader's note on an application whose velocity column holds negative values
VELOCITY_SIGN_NOTE = ("velocity negative (a sliding direction): analysed as the sliding speed |velocity|, "
                      "as the column is defined")


#: a sampling step from which on the reader says that the time column is read in seconds
SLOW_STEP_S = 1.0
#: how that note starts (``modelgen fit`` prints it)
SLOW_STEP_NOTE_START = "sampling step "


#: a loaded phase shorter than this (s) makes the reader say that the time column is read in
#: seconds: a braking is seconds to minutes long (the law's time constants are seconds), and
#: a column in minutes or hours read as seconds shortens it 60 or 3600 times (a 100 Hz
#: record of 8 s in minutes reads as 0.13 s at 6 kHz; nothing else in the file says so)
SHORT_PHASE_S = 1.0
#: how that note starts (``modelgen fit`` and ``run`` print it)
SHORT_PHASE_NOTE_START = "loaded phase shorter than "
#: a sliding speed (95th percentile of the loaded phase, m/s) beyond any brake or tribometer
#: (a disc of a 400 km/h train slides at well under 100 m/s): the column is in other units
FAST_SPEED_MS = 200.0
#: how that note starts
FAST_SPEED_NOTE_START = "sliding speed above "
#: a sliding speed (95th percentile of the loaded phase, as read in m/s) above which, up to
#: :data:`FAST_SPEED_MS`, the column is likely in km/h: the fastest brake discs slide at about
#: 60 m/s (a 400 km/h train, 111 m/s, on wheels of 0.46 m radius with a friction radius of
#: 0.25 m: 60 m/s; a car at 300 km/h: 83 m/s x 0.17 / 0.33 m, 43 m/s), while an AK-master
#: dynamometer writes vehicle speeds of 40-200 km/h
KMH_SUSPECT_MS = 60.0
#: a temperature (°C as read) at or above which every loaded sample of an application lies
#: when its column is in kelvin: 250 K is -23 °C, colder than any rig hall, so a column in
#: kelvin never reads lower; a disc that never cools below 250 °C in a whole braking is rare
#: (a fade stop), and the note only says what was read
KELVIN_SUSPECT_C = 250.0
#: how that note starts
KELVIN_NOTE_START = "temperature at or above "
#: the starts of every note that a column's unit (the time base, the speed, the temperature)
#: may be wrong (printed on the console of ``fit`` and ``run``)
TIME_UNIT_NOTE_STARTS = (SLOW_STEP_NOTE_START, SHORT_PHASE_NOTE_START, FAST_SPEED_NOTE_START, KELVIN_NOTE_START)


def column_text(signal: str, names: dict | None) -> str:
    """``the velocity column`` in a note, naming the file's column where it is mapped to
    another (``the velocity column 'Speed_kmh'``, ``names``: signal -> the file's column)."""
    column = (names or {}).get(signal, signal)
    return f"the {signal} column" if column == signal else f"the {signal} column {column!r}"


def read_as(signal: str, unit: str, names: dict | None, advice: str) -> str:
    """``the velocity column read in m/s: <advice>`` in a unit note; where a reading profile
    declares the column's unit (``names["units"]``: signal -> a unit other than the reader's),
    the note says so and asks to check that unit instead of advising the profile line it already
    has (a column declared in km/h that still reads above 60 m/s was told to declare km/h)."""
    declared = ((names or {}).get("units") or {}).get(signal)
    if declared:
        return (f"{column_text(signal, names)} read in {declared!r} as the reading profile declares and converted "
                f"to {unit}: check the unit it declares (docs/data.md)")
    return f"{column_text(signal, names)} read in {unit}: {advice}"


def _short_phase_note(names: dict | None = None) -> str:
    """The note on an application whose loaded phase lasts less than :data:`SHORT_PHASE_S`
    (the same text for every one, so that the console counts them on one line; the duration
    and rate are in ``data info``): the time column may be in minutes or hours."""
    return (f"{SHORT_PHASE_NOTE_START}{SHORT_PHASE_S:g} s, "
            + read_as("time", "seconds", names, "a column in minutes, hours or days (a spreadsheet's serial date) is "
                      "read through a reading profile with the time unit \"min\", \"h\" or \"d\" (docs/data.md)"))


def _time_base_notes(prep: Preparation, time: np.ndarray, h: float, names: dict | None = None) -> None:
    """Note an application whose time column may not be in seconds: sampled at a step of
    :data:`SLOW_STEP_S` or more (milliseconds read as seconds), loaded for less than
    :data:`SHORT_PHASE_S` (minutes or hours read as seconds), or sampled at 1/60 or 1/3600
    of a logger's step (:func:`_minutes_step_note`: minutes or hours read as seconds where
    the braking lasts long enough not to look short)."""
    if h >= SLOW_STEP_S:
        prep.notes.append(_slow_step_note(h, names))
    if float(np.nanmax(time) - np.nanmin(time)) < SHORT_PHASE_S:
        prep.notes.append(_short_phase_note(names))
    else:
        note = _minutes_step_note(h, names)
        if note:
            prep.notes.append(note)


#: relative tolerance within which a sampling step is a logger's step (a logger's clock runs
#: within 10**-4 of its nominal rate: the CETR exports' least-squares step is 0.0199988 s)
LOGGER_STEP_TOLERANCE = 1e-3
#: mantissas of a logger's sampling step in seconds (1, 2, 2.5, 4 or 5 times a power of ten:
#: 1 kHz, 500, 400, 250, 200, 100, 50, 25, 20, 10 Hz, ...)
LOGGER_STEP_MANTISSAS = (1.0, 2.0, 2.5, 4.0, 5.0, 10.0)
#: rates (Hz) of video and mains-synchronous loggers, a logger's rates as well (an honest
#: 60 Hz record is not 1 Hz in minutes)
FRAME_RATES_HZ = (24.0, 25.0, 30.0, 48.0, 50.0, 60.0, 120.0, 240.0)
#: time units whose step, read as seconds, is 1/factor of a logger's step: (factor, unit)
COARSE_TIME_UNITS = ((60.0, "min"), (3600.0, "h"))
#: the longest logger's step (s) 1/60 of which is suspected: a logger slower than 5 Hz in
#: minutes reads as less than 300 Hz, among the frame and mains rates of honest loggers
MINUTES_STEP_MAX_S = 0.2


def logger_step(h: float) -> float | None:
    """The logger's sampling step (s) within :data:`LOGGER_STEP_TOLERANCE` of ``h`` — a
    mantissa of :data:`LOGGER_STEP_MANTISSAS` times a power of ten, ``2**-n`` (1024 Hz),
    or 1 / a rate of :data:`FRAME_RATES_HZ` — or None."""
    if not (np.isfinite(h) and h > 0):
        return None
    decade = 10.0 ** np.floor(np.log10(h))
    candidates = [m * decade for m in LOGGER_STEP_MANTISSAS]
    candidates.append(2.0 ** np.round(np.log2(h)))
    candidates += [1.0 / f for f in FRAME_RATES_HZ]
    best = min(candidates, key=lambda c: abs(h / c - 1.0))
    return float(best) if abs(h / best - 1.0) <= LOGGER_STEP_TOLERANCE else None


def _minutes_step_note(h: float, names: dict | None = None) -> str | None:
    """The note on an application sampled at a step that is no logger's but 1/60 (1/3600) of
    one: a 100 Hz record with its time in minutes reads as 6 kHz (1/6000 s), and a braking of
    60 s or more as 1 s or more — long enough to pass as a braking, while every time constant
    a law is fitted with comes out 60 times too short. The step is the only trace: a logger's
    step is a round number of seconds (:func:`logger_step`), 1/6000 s is not, 60 times it is.
    An honest record at such a rate (300, 600 Hz, 1.2, 1.5, 3, 6 kHz, ...) gets the note too;
    it says what was read, and how a column in minutes is read."""
    if logger_step(h) is not None:
        return None
    for factor, unit in COARSE_TIME_UNITS:
        step = logger_step(factor * h)
        if step is not None and step <= MINUTES_STEP_MAX_S:
            return (f"{SLOW_STEP_NOTE_START}{step / factor:.4g} s ({factor / step:.4g} Hz), 1/{factor:g} of a "
                    f"logger's step of {step:g} s ({1.0 / step:.4g} Hz), "
                    + read_as("time", "seconds", names, f"a column in {'minutes' if unit == 'min' else 'hours'} is "
                              f"read through a reading profile with the time unit \"{unit}\" (docs/data.md)"))
    return None


def _slow_step_note(h: float, names: dict | None = None) -> str:
    """The note on an application sampled at a step of ``h`` >= :data:`SLOW_STEP_S` seconds:
    the step a millisecond column read as seconds gives (1 kHz reads as 1 s, 100 Hz as 10 s),
    and nothing else in the file says so: a law with dynamics fitted on it is fitted 1000
    times too slow (a rate-and-state D_c on its upper bound, `ok`)."""
    return (f"{SLOW_STEP_NOTE_START}{h:.4g} s ({_rate(h):.3g} Hz), "
            + read_as("time", "seconds", names, "a column in milliseconds is read through a reading profile with the "
                      "time unit \"ms\" (docs/data.md)"))


def _velocity_sign(prep: Preparation, arrays: dict, names: dict | None = None) -> None:
    """The ``velocity`` column is the sliding speed: a negative value is the direction of
    sliding (a rig run the other way, a reciprocating stroke), and the analysed phase takes
    its magnitude. Counted (``n_negative_velocity``) and noted. Without it every law that
    depends on the speed saw a negative one: the equation-error library of a law written
    with ``abs(F_n*v_r)`` (derived with positive inputs) regressed on ``F_n*v_r < 0`` and
    declared the Ostermeyer law unfit for its own data, and a Stribeck curve
    ``exp(-v_r/v_s)`` was fitted `ok` on ``v_r < 0``, outside the law's ``v_r > 0``."""
    if "velocity" in prep.absent:
        return
    v = np.asarray(arrays["velocity"][prep.start:prep.stop], dtype=np.float64)
    with np.errstate(invalid="ignore"):
        prep.n_negative_velocity = int(np.count_nonzero(v < 0))
    if prep.n_negative_velocity:
        prep.notes.append(VELOCITY_SIGN_NOTE)
    speed = np.abs(v[np.isfinite(v)])
    if speed.size and float(np.percentile(speed, 95)) > FAST_SPEED_MS:
        prep.notes.append(f"{FAST_SPEED_NOTE_START}{FAST_SPEED_MS:g} m/s (95th percentile of the loaded phase), "
                          "beyond any brake or tribometer, "
                          + read_as("velocity", "m/s", names, "a column in mm/s, km/h or rpm is read through a "
                                    "reading profile with its unit (docs/data.md)"))
    elif speed.size and float(np.percentile(speed, 95)) > KMH_SUSPECT_MS:
        prep.notes.append(kmh_note(names))


#: the note on an application whose sliding speed reads between :data:`KMH_SUSPECT_MS` and
#: :data:`FAST_SPEED_MS` (the same text for every one: the console counts them on one line)
def kmh_note(names: dict | None = None) -> str:
    """The note (``names``: signal -> the file's column, which it names where mapped)."""
    column = (names or {}).get("velocity", "velocity")
    return (f"{FAST_SPEED_NOTE_START}{KMH_SUSPECT_MS:g} m/s (95th percentile of the loaded phase), faster than any "
            "brake disc slides (a 400 km/h train's: about 60 m/s), "
            + read_as("velocity", "m/s", names, "a column in km/h (a dynamometer's vehicle speed, 40-200 km/h) is "
                      "read through a reading profile with velocity = "
                      f"{{ column = {_toml_string(column) if column != 'velocity' else '...'}, unit = \"km/h\" }} "
                      "(a units row or a column name saying km/h, --columns velocity=\"v [km/h]\", is refused "
                      "naming it, never read as m/s; docs/data.md)"))


def _toml_string(text: str) -> str:
    """``text`` as a TOML basic string."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


#: the note of a file whose velocity column is named ``velocity``
KMH_NOTE = kmh_note()


def _kelvin_note(prep: Preparation, arrays: dict, names: dict | None = None) -> None:
    """Note an application whose temperature reads :data:`KELVIN_SUSPECT_C` or more at every
    loaded sample: a column in kelvin read as °C (20 °C reads as 293), which no number in a
    plain file tells from a hot disc. Read so, a law with a temperature state (Ostermeyer's
    ``gamma T_p``) is fitted on a temperature 273.15 too high: on 20 stop brakings the
    study's P(stable) read 0.60 for 0.25, 7 of 20 verdicts flipped, with no word."""
    if "temperature" in prep.absent:
        return
    temp = np.asarray(arrays["temperature"][prep.start:prep.stop], dtype=np.float64)
    temp = temp[np.isfinite(temp)]
    if temp.size and float(np.min(temp)) >= KELVIN_SUSPECT_C:
        prep.notes.append(f"{KELVIN_NOTE_START}{KELVIN_SUSPECT_C:g} °C at every loaded sample, "
                          + read_as("temperature", "°C", names, "a column in kelvin (293 K is 20 °C) is read through "
                                    "a reading profile with the unit \"K\" (docs/data.md)"))


#: the reader's note on an application whose temperature column holds no value in its loaded
#: phase (the same text for every one; the laws that read the temperature fail on it)
NO_TEMPERATURE_NOTE = ("no temperature value in the loaded phase (a channel that recorded nothing): analysed "
                       "without it, a law that reads the temperature fails on this application")


#: the reader's note on every application of a plain file without a temperature column
NO_TEMPERATURE_COLUMN_NOTE = ("no temperature column in the file: analysed without it, a law that reads the "
                              "temperature fails on every application")


def _no_temperature(prep: Preparation, arrays: dict, phase: Phase) -> None:
    """A temperature column without a single finite value in the loaded phase is read as
    absent for this application (:attr:`Preparation.absent`, noted): the temperature is a
    signal only some laws read, and the application failed for every law, Coulomb (the mean
    COF) included; now each law that reads it fails naming it (the fit's
    ``_absent_columns``), the others are fitted."""
    if "temperature" in prep.absent:
        return
    if not np.isfinite(arrays["temperature"][phase.start:phase.stop]).any():
        prep.absent = (*prep.absent, "temperature")
        prep.notes.append(NO_TEMPERATURE_NOTE)


def too_short(n: int, time: np.ndarray, absent=()) -> Preparation:
    """The failed :class:`Preparation` of an application of ``n`` < :data:`MIN_SAMPLES` rows."""
    return Preparation(n_rows=n, stop=n, absent=tuple(absent)).fail(
        [f"too short: {n} sample(s), need at least {MIN_SAMPLES}"], _rate(sampling_step(time)))


def duplicate_rows(arrays: dict, values=VALUES) -> np.ndarray:
    """Positions (int64) of the rows that repeat the row before them exactly: the same finite
    time stamp and the same value in every other signal read (bit for bit; a missing value
    equals a missing value), as a logger that writes a row twice leaves it. A row with the
    same stamp and another value is no duplicate (the time check refuses it, naming it), and
    neither is an exact copy among rows that share a stamp with such a row (a time column
    rounded coarser than the sampling, where equal rows are distinct samples). ``values``: the
    signals compared besides the time (a reading profile's displacement, before the speed is
    derived from it)."""
    time = np.asarray(arrays["time"], dtype=np.float64)
    if time.size < 2:
        return NO_ROWS
    same = (time[1:] == time[:-1]) & np.isfinite(time[1:])
    if not same.any():
        return NO_ROWS
    copy = same.copy()
    for name in values:
        v = np.asarray(arrays[name], dtype=np.float64)
        copy &= (v[1:] == v[:-1]) | (np.isnan(v[1:]) & np.isnan(v[:-1]))
    other = same & ~copy
    if other.any():
        # rows sharing one stamp of which one holds other values (a time column coarser than
        # the sampling): none of them is a row written twice, the time check names the stamp
        run = np.cumsum(~same)             # the pairs of one run of equal stamps share a number
        copy &= ~np.isin(run, run[other])
    found = np.flatnonzero(copy) + 1
    return found.astype(np.int64) if found.size else NO_ROWS


def _without_duplicates(arrays: dict, duplicates: np.ndarray) -> dict:
    """``arrays`` without the rows at ``duplicates`` (the arrays themselves when there are none)."""
    if not duplicates.size:
        return arrays
    return {k: np.delete(np.asarray(arrays[k]), duplicates) for k in SIGNALS}


def _kept_rows(first_row, n: int, duplicates: np.ndarray) -> FileLines:
    """The file rows of an application's ``n`` rows without the dropped ``duplicates``, so that
    every message names the row as in the file."""
    lines = first_row if isinstance(first_row, FileLines) else FileLines(first_row + np.arange(n, dtype=np.int64))
    return lines[np.delete(np.arange(n), duplicates)]


def _duplicates_note(duplicates: np.ndarray, first_row) -> str:
    """The reader's note on the rows dropped as exact duplicates: how many, and the first."""
    first = row_numbers(first_row, int(duplicates[0]), int(duplicates[0]) + 1)
    label = first.label(0) if isinstance(first, FileLines) else f"row {int(first[0])}"
    return (f"{duplicates.size} duplicated row(s) dropped, the first at {label} (the same time stamp and values "
            "as the row before: a row the logger wrote twice)")


def prepare_application(arrays: dict, first_row, options: ReadOptions | None = None,
                        absent=(), names: dict | None = None) -> Preparation:
    """Decide what of one application is analysed.

    arrays: column name -> float64 (n,) for the five signals; first_row: 1-based file row
    of its first sample (or the :class:`~.timegrid.FileLines` of every row, as a reading
    profile reads them: blank lines, repeated headers and a second file inside); absent:
    names of signals the source does not hold (all NaN, not
    checked; without a normal force every row is the loaded phase). Never raises for a
    problem of the data: a failed :class:`Preparation` carries the reason. ``names``: signal ->
    the file's column, named in the notes where mapped to another. Rows that repeat
    the row before them exactly (:func:`duplicate_rows`) are dropped first, counted
    (:attr:`Preparation.duplicates`) and noted.
    """
    n = len(arrays["time"])
    duplicates = duplicate_rows(arrays) if n >= MIN_SAMPLES else NO_ROWS
    if not duplicates.size:
        return _prepare(arrays, first_row, options, absent, names)
    prep = _prepare(_without_duplicates(arrays, duplicates), _kept_rows(first_row, n, duplicates), options, absent,
                    names)
    prep.n_rows, prep.duplicates = n, duplicates
    prep.notes.insert(0, _duplicates_note(duplicates, first_row))
    return prep


def _prepare(arrays: dict, first_row, options: ReadOptions | None, absent, names: dict | None = None) -> Preparation:
    """:func:`prepare_application` of rows without exact duplicates."""
    opts = options or ReadOptions()
    time, force = arrays["time"], arrays["normal_force"]
    n = time.size
    if n < MIN_SAMPLES:
        return too_short(n, time, absent)
    prep = Preparation(n_rows=n, stop=n, absent=tuple(absent))
    phase = _phase(prep, force, opts)
    if isinstance(phase, str):
        return prep.fail([phase], _rate(sampling_step(time)))
    prep.plateau_n, prep.threshold_n = phase.plateau, phase.threshold
    _no_temperature(prep, arrays, phase)
    prep.start, prep.stop = _trim_missing_ends(arrays, phase.start, phase.stop, prep.absent)
    if "normal_force" not in prep.absent:
        _offset(prep, force, phase, opts)
    m = prep.stop - prep.start
    if m < MIN_SAMPLES:
        return prep.fail([_short_phase(arrays, phase, m, n, prep.absent)], _rate(sampling_step(time)))
    rows = row_numbers(first_row, prep.start, prep.stop)
    frame = time_frame(time[prep.start:prep.stop], rows, opts.max_gap)
    if isinstance(frame, list):
        return prep.fail(frame, _rate(sampling_step(time[prep.start:prep.stop])))
    prep.rate_hz = _rate(frame.h)
    _time_base_notes(prep, time[prep.start:prep.stop], frame.h, names)
    prep.grid = (frame.t0, frame.h)
    prep.inserted_at, prep.inserted_count = frame.inserted_at, frame.inserted_count
    prep.n_time_filled = frame.n_filled
    if frame.n_grid:
        _outside_grid(prep, time, frame)
        prep.resample = (frame.t0, frame.h, frame.n_grid)
        prep.n_resampled = frame.n_interpolated
        prep.notes.append(_resample_note(frame, m))
    _velocity_sign(prep, arrays, names)
    _kelvin_note(prep, arrays, names)
    analysed = apply_preparation(arrays, prep)
    rows = _file_rows(prep, first_row, frame, time)
    problems = (_missing_values(prep, analysed, rows, opts) or _zero_coefficient(prep, analysed)
                or _saturated(prep, analysed, rows))
    if problems:
        return prep.fail(problems)
    _constant_coefficient_note(prep, analysed)
    missing = _missing_mask(prep, analysed)
    prep.n_bridged = int(missing.sum())
    problem = _gap_problem(prep, analysed, missing, rows, frame.h, opts.max_gap)
    if problem:
        return prep.fail([problem])
    return prep
