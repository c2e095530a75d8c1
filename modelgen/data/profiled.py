"""A procedure read through a reading profile: many export files, cut into applications.

:class:`ProfiledProcedure` is a :class:`~modelgen.data.read.Procedure` whose applications
come from one or more rig exports (files, folders, glob patterns) read as a
:class:`~modelgen.data.profile.Profile` says: columns mapped and converted to the reader's
units, signs and scales applied, the speed derived from the displacement where asked, and
each file cut into applications (per file, per header block, per stroke, per id). Every
application then goes through the same preparation and checks as a plain file
(:mod:`.validate`), and carries where it came from (``source``: file, block, stroke) and
the export's metadata lines. Files are parsed once to build the index and again, one at
a time, when the applications are streamed.
"""

from __future__ import annotations

import glob
import hashlib
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..errors import DataFileError, UserError
from .export import Export, missing_markers, read_export
from .options import ReadOptions
from .profile import Profile, read_profile
from .read import SIGNALS, Procedure, _check_readable, _summarise
from .timegrid import FileLines


def natural_key(path: Path) -> tuple:
    """Sort key of a file path that reads the numbers in it as numbers: ``run_2.csv`` before
    ``run_10.csv`` (a rig numbering its exports without leading zeros); the text itself breaks
    ties (``a01`` and ``a1``)."""
    text = str(path)
    parts = re.split(r"(\d+)", text)
    return tuple(int(p) if i % 2 else p for i, p in enumerate(parts)), text


def resolve_files(items, pattern: str = "*.csv") -> list[Path]:
    """The files named by ``items``: paths, glob patterns (``runs/*.csv``) and folders (their
    files matching ``pattern``, hidden files left out as a shell pattern leaves them out), in the
    order given, each pattern's matches in natural order (:func:`natural_key`: ``run_2`` before
    ``run_10``); duplicates once. Raises a one-line UserError when an item matches nothing."""
    items = [items] if isinstance(items, (str, Path)) else list(items)
    if not items:
        raise UserError("no measurement files given")
    out: list[Path] = []
    for item in items:
        text = str(item)
        if Path(text).is_dir():
            found = sorted((p for p in Path(text).glob(pattern) if p.is_file() and not p.name.startswith(".")),
                           key=natural_key)     # hidden files (macOS's ._name) as a shell pattern
            if not found:
                raise UserError(f"{text}: no files matching {pattern!r} in this folder")
        elif any(c in text for c in "*?["):
            found = sorted((Path(p) for p in glob.glob(text) if Path(p).is_file()), key=natural_key)
            if not found:
                raise UserError(f"{text}: no files match this pattern")
        else:
            found = [Path(text)]
        out.extend(p for p in found if p not in out)
    return out


def _strokes(signal: np.ndarray, hysteresis: float) -> np.ndarray:
    """Stroke number (n,) of each sample: it changes where the signal's sign reverses.

    A sample is of a direction when it lies outside a dead band of ``hysteresis`` times
    the 95th percentile of |signal| (noise around zero at a reversal does not start a
    stroke); between the last sample of one direction and the first of the other, the new
    stroke starts at the first sample whose sign is already the new direction's."""
    n = signal.size
    finite = np.isfinite(signal)
    if not finite.any():
        return np.zeros(n, dtype=np.int64)
    band = hysteresis * float(np.quantile(np.abs(signal[finite]), 0.95))
    mark = np.where(finite & (signal > band), 1, np.where(finite & (signal < -band), -1, 0))
    known = np.flatnonzero(mark)
    if not known.size:
        return np.zeros(n, dtype=np.int64)
    direction = mark[known]
    starts = []
    for k in np.flatnonzero(direction[1:] != direction[:-1]) + 1:
        lo, hi = known[k - 1] + 1, known[k]          # the samples in the band between the two
        same = np.flatnonzero(np.sign(signal[lo:hi + 1]) == direction[k])
        starts.append(lo + int(same[0]) if same.size else hi)
    stroke = np.zeros(n, dtype=np.int64)
    stroke[np.array(starts, dtype=np.int64)] = 1
    return np.cumsum(stroke)


class ProfiledProcedure(Procedure):
    """Applications of one or more rig exports read through a reading profile.

    ``files`` (list of Path), ``profile`` (:class:`Profile`), ``file_metadata`` (file name ->
    its metadata lines), and every :class:`Procedure` attribute; ``path`` is the folder the
    files share (or the single file).
    """

    def __init__(self, profile: Profile | str | Path, files, options: ReadOptions | None = None):
        self.profile = profile if isinstance(profile, Profile) else read_profile(profile)
        self.files = resolve_files(files, self.profile.pattern)
        for f in self.files:
            _check_readable(f)
        self.options = ReadOptions.coerce(options)
        self.format = "profile"
        self.columns = {n: (c.column or f"d({c.derive})/dt") for n, c in self.profile.columns.items()
                        if n in SIGNALS or n == "application"}
        self.path = self.files[0] if len(self.files) == 1 else Path(_common_folder(self.files))
        self.file_metadata: dict = {}
        self.file_counts: dict = {}
        self._empty: set = set()
        self.index = []
        # the unit notes name the export's column the profile maps (a derived speed has none),
        # and the unit it declares where that is not the reader's own (validate.read_as)
        names = {n: c.column for n, c in self.profile.columns.items() if n in SIGNALS and c.column}
        names["units"] = _declared_units(self.profile)
        for app_id, arrays, lines, source, meta, absent in self._pieces(record=True):
            summary = _summarise(app_id, arrays, lines, self.options, absent, names)
            summary.source, summary.metadata = source, meta
            self.index.append(summary)
        self._sha256 = None

    def __repr__(self) -> str:
        return f"ProfiledProcedure({self.profile.name!r}, {len(self.files)} file(s), {len(self.index)} applications)"

    def _runs(self, owned: bool = True) -> Iterator[tuple[int, dict, int]]:
        """(id, arrays, first line) of every application (its own arrays, whatever ``owned``)."""
        for app_id, arrays, lines, *_ in self._pieces():
            yield app_id, arrays, lines.first

    def _pieces(self, record: bool = False):
        """(id, arrays, lines, source, metadata, absent) of every application, in order
        (lines: the :class:`FileLines` of its rows). With ``split = "column"`` the last
        application of a file and the first of the next are one application when they have
        the same id and the time runs on from one to the other (an export cut into files of
        so many rows): joined, its source names both, its messages each file's own line."""
        app_id, pending = 0, None
        for path in self.files:
            export = self._read(path)
            if record:
                self.file_metadata[path.name] = export.metadata
            pieces = [(arrays, (path.name, lines), label, f"{path.name}{label}", meta, absent)
                      for arrays, lines, label, meta, absent in self._applications(export)]
            if record:
                self.file_counts[path.name] = len(pieces)
                if not pieces:
                    raise DataFileError("no data rows under the header", source=str(path))
            if pending is not None and pieces and _continues(pending, pieces[0]):
                pieces[0] = _joined(pending, pieces[0])
            elif pending is not None:
                pieces[:1] = [_not_joined(pending, piece) for piece in pieces[:1]]
                app_id += 1
                yield (app_id, pending[0], _lines(pending[1]), *pending[3:])
            pending = None
            if pieces and self.profile.split == "column":
                pieces, pending = pieces[:-1], pieces[-1]
            for arrays, lines, _, source, meta, absent in pieces:
                app_id += 1
                yield app_id, arrays, _lines(lines), source, meta, absent
        if pending is not None:
            app_id += 1
            yield (app_id, pending[0], _lines(pending[1]), *pending[3:])

    def _read(self, path: Path) -> Export:
        p = self.profile
        wanted = [p.columns["time"].column] + [c for c in p.required_columns() if c != p.columns["time"].column]
        optional = [c.column for c in p.columns.values() if c.column and c.optional]
        export = read_export(path, wanted, optional, separator=p.separator, decimal=p.decimal,
                             units_row=p.units_row, encoding=p.encoding,
                             labels=(p.split_column,) if p.split == "column" else ())
        if p.units_row:
            for block in export.blocks:
                self._check_units(path, block)
        time = p.columns["time"]
        if export.stamps and (time.factor != 1.0 or time.offset != 0.0):
            raise DataFileError(f"column {time.column!r} holds ISO 8601 time stamps, read as seconds: the profile's "
                                f"time unit {time.unit!r} (or scale) does not apply to them; remove it",
                                source=str(path))
        return export

    def _check_units(self, path: Path, block) -> None:
        from . import units

        for spec in self.profile.columns.values():
            given = block.units.get(spec.column)
            if not spec.column or given is None or not given.strip():
                continue
            if not units.same_unit(given, spec.unit or units.TARGET_UNITS[spec.name]):
                raise DataFileError(f"column {spec.column!r} is in {given!r} by the units row (line "
                                    f"{block.header_line + 1}); the profile says {spec.unit or 'no unit'!r}",
                                    source=str(path))

    def _applications(self, export: Export):
        """(arrays, lines, label, metadata, absent) of each application of one export (lines:
        the file line of each row, int64 (n,))."""
        p = self.profile
        blocks = export.blocks
        if p.split == "file" and len(blocks) > 1:
            merged = {c: np.concatenate([b.values[c] for b in blocks]) for c in blocks[0].values}
            lines = np.concatenate([b.lines for b in blocks])
            meta = {f"block {k + 1}": b.metadata for k, b in enumerate(blocks) if b.metadata}
            pieces = [(merged, lines, "", meta)]
        else:
            many = len(blocks) > 1 and p.split != "file"
            pieces = [(b.values, b.lines, f" block {k + 1}" if many else "", b.metadata)
                      for k, b in enumerate(blocks)]
        for values, lines, label, meta in pieces:
            if not lines.size:
                self._empty.add(f"{export.path.name}{label}: a header without data rows (no application)")
                continue
            if p.split == "column":
                _check_ids(values[p.split_column], lines, p.split_column, export.path)
            for part, sub in self._cut(values):
                arrays, absent = self._signals({c: v[part] for c, v in values.items()})
                yield arrays, lines[part], label + sub, meta, absent

    def _cut(self, values: dict):
        """(index array, label) of each application inside one block."""
        p = self.profile
        n = next(iter(values.values())).size
        if p.split == "stroke":
            stroke = _strokes(values[p.stroke_column], p.stroke_hysteresis)
            cuts = np.flatnonzero(np.diff(stroke)) + 1
        elif p.split == "column":
            ids = values[p.split_column]
            if ids.dtype == object:        # text ids (T-01, Probe 3): a new application where the text changes
                cuts = np.flatnonzero(ids[1:] != ids[:-1]) + 1
            else:
                cuts = np.flatnonzero((ids[1:] != ids[:-1]) & ~(np.isnan(ids[1:]) & np.isnan(ids[:-1]))) + 1
        else:
            return [(np.arange(n), "")]
        bounds = [0, *cuts.tolist(), n]
        out = []
        for k, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:])):
            label = (f" stroke {k + 1}" if p.split == "stroke"
                     else f" {p.split_column} {_label(values[p.split_column][lo])}")
            out.append((np.arange(lo, hi), label))
        return out

    def _signals(self, values: dict) -> tuple[dict, tuple]:
        """The reader's five signals (float64 (n,), reader units) of one application."""
        n = next(iter(values.values())).size
        out, absent = {}, list(self.profile.absent)
        for name, spec in self.profile.columns.items():
            if spec.derive:
                continue
            if spec.column not in values:          # an optional column this file does not have
                out[name] = np.full(n, np.nan)
                absent.append(name)
                continue
            v = spec.factor * values[spec.column] + spec.offset
            out[name] = np.abs(v) if spec.absolute else v
        velocity = self.profile.columns.get("velocity")
        if velocity is not None and velocity.derive:
            if "displacement" in absent:
                absent.append("velocity")
                out["velocity"] = np.full(n, np.nan)
            else:
                out["velocity"] = _speed_of_rows(out, velocity.alpha)
        arrays = {k: (out[k] if k in out else np.full(n, np.nan)) for k in SIGNALS}
        return arrays, tuple(dict.fromkeys(a for a in absent if a in SIGNALS))

    @property
    def sha256(self) -> str:
        """SHA-256 over the files' names and SHA-256s (hex)."""
        if self._sha256 is None:
            h = hashlib.sha256()
            for f in self.files:
                inner = hashlib.sha256()
                with open(f, "rb") as fh:
                    for chunk in iter(lambda: fh.read(1 << 20), b""):
                        inner.update(chunk)
                h.update(f"{f.name}\0{inner.hexdigest()}\n".encode())
            self._sha256 = h.hexdigest()
        return self._sha256

    def info(self, per_application: bool = False) -> dict:
        out = super().info(per_application)
        by_file: dict = {}
        for a in self.index:
            name = a.source.split(" block ")[0].split(" stroke ")[0]
            name = next((f.name for f in self.files if a.source.startswith(f.name)), name)
            entry = by_file.setdefault(name, {"n_applications": 0, "n_ok": 0})
            entry["n_applications"] += 1
            entry["n_ok"] += a.status == "ok"
        out["problems"] += sorted(self._empty)
        out["profile"] = self.profile.describe()
        out["files"] = [{"name": f.name, "path": str(f), **by_file.get(f.name, {"n_applications": 0, "n_ok": 0}),
                         "metadata": self.file_metadata.get(f.name, {})} for f in self.files]
        out["n_files"] = len(self.files)
        return out


def _declared_units(profile) -> dict:
    """signal -> the unit a profile declares for it where that is not the reader's own
    (``velocity = { column = "Geschw", unit = "km/h" }``: ``{"velocity": "km/h"}``)."""
    from . import units

    return {n: c.unit for n, c in profile.columns.items()
            if n in SIGNALS and c.unit and not units.same_unit(c.unit, units.TARGET_UNITS[n])}


def _speed_of_rows(signals: dict, alpha: float) -> np.ndarray:
    """:func:`_derived_speed` of one application's rows (``signals``: time, displacement and
    the other columns read), a row the logger wrote twice (the same stamp and values,
    :func:`~.validate.duplicate_rows`) left out of the derivative and given the speed of the
    row it repeats, so that the reader drops it as a duplicate: its repeated stamp made every
    speed NaN ('no velocity value in the loaded phase')."""
    from .validate import duplicate_rows

    time = signals["time"]
    repeated = duplicate_rows(signals, [k for k in signals if k != "time"])
    if not repeated.size:
        return _derived_speed(time, signals["displacement"], alpha)
    keep = np.ones(time.size, dtype=bool)
    keep[repeated] = False
    speed = np.full(time.size, np.nan)
    speed[keep] = _derived_speed(time[keep], signals["displacement"][keep], alpha)
    return speed[np.maximum.accumulate(np.where(keep, np.arange(time.size), 0))]


def _derived_speed(time: np.ndarray, displacement: np.ndarray, alpha: float) -> np.ndarray:
    """d(displacement)/dt (n,) by TVR on the time stamps as they are (non-uniform allowed);
    NaN where the time stamp is missing, all NaN when the stamps do not increase (the
    reader then fails the application for its time) or fewer than 3 are usable."""
    from ..identify.tvr import smooth_on_stamps

    out = np.full(time.size, np.nan)
    stamped = np.flatnonzero(np.isfinite(time))
    t = time[stamped]
    if t.size < 3 or not np.all(np.diff(t) > 0):
        return out
    d = displacement[stamped]
    weights = np.isfinite(d).astype(np.float64)
    if np.count_nonzero(weights) < 3:
        return out
    _, w = smooth_on_stamps(np.where(weights > 0, d, 0.0), t, alpha, weights=weights)
    out[stamped] = w
    return out


def _continues(before: tuple, after: tuple) -> bool:
    """Whether the piece ``after`` (the first application of a file) continues ``before``
    (the last of the file before it): the same id, the same columns, and its first time
    stamp after the other's last (pieces: (arrays, first line, label, source, meta, absent))."""
    if before[2] != after[2] or before[5] != after[5]:
        return False
    t0, t1 = before[0]["time"], after[0]["time"]
    t0, t1 = t0[np.isfinite(t0)], t1[np.isfinite(t1)]
    return bool(t0.size and t1.size and t1[0] > t0[-1])


def _not_joined(before: tuple, after: tuple) -> tuple:
    """``after`` (the first application of a file), its source saying so where it has the
    id of ``before`` (the last of the file before) but its time does not run on from it."""
    if after[2] != before[2]:
        return after
    file = before[3][:len(before[3]) - len(before[2])]
    note = f" (the id that ends {file}; its time does not run on from there: another application)"
    return (*after[:3], after[3] + note, *after[4:])


def _joined(before: tuple, after: tuple) -> tuple:
    """One application of two pieces (:func:`_continues`); its lines are each file's own
    (its messages name the file: ``row 5 of b.csv``), its source names both files."""
    arrays = {k: np.concatenate([before[0][k], after[0][k]]) for k in before[0]}
    source = f"{before[3]} + {after[3]} (one application across two files)"
    return arrays, _parts(before[1]) + _parts(after[1]), before[2], source, before[4], before[5]


def _parts(lines) -> list:
    """The (file name, lines) parts of a piece's lines (one part, or those of a joined piece)."""
    return lines if isinstance(lines, list) else [lines]


def _lines(lines) -> FileLines:
    """The :class:`FileLines` of a piece: (file name, lines) or a list of them (joined)."""
    return FileLines.join(_parts(lines))


def _check_ids(ids: np.ndarray, lines: np.ndarray, column: str, path: Path) -> None:
    """Refuse a data row without an application id (an empty cell or a missing-value marker
    in the id column), naming the file, the column and the line, as a plain file refuses a
    missing id: a new application starts where the id changes, so one empty cell cut a
    braking into two applications, each `ok` on its half, and a third of one row."""
    missing = (np.isnan(ids) if ids.dtype != object
               else np.array([v in missing_markers() for v in ids], dtype=bool))
    if missing.any():
        k = int(np.flatnonzero(missing)[0])
        raise DataFileError(f"column {column!r} holds no application id at line {int(lines[k])} "
                            f"({int(missing.sum())} row(s) without one): every data row needs its id",
                            source=str(path))


def _label(value) -> str:
    """An id column's value as the application's source names it (``3``, ``T-01``)."""
    return value if isinstance(value, str) else f"{value:g}"


def _common_folder(files: list[Path]) -> str:
    import os

    return os.path.commonpath([str(f.resolve().parent) for f in files])


def open_profiled(profile, files, options: ReadOptions | dict | None = None, **settings) -> ProfiledProcedure:
    """Open one or more exports through a reading profile (a file or a shipped name).

    files: a path, a glob pattern, a folder or a list of them. options/settings as for
    :func:`~modelgen.data.read.open_procedure`."""
    return ProfiledProcedure(profile, files, ReadOptions.coerce(options, **settings))
