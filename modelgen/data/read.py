"""Reading tribometer procedures (Parquet or CSV), one application at a time.

The file holds one row per sample with the columns of :data:`COLUMNS` (names can be
mapped). Rows of one application must be contiguous and applications must appear in
increasing id order; a file where an application's rows are split, or ids run
backwards, is refused as a whole (sort it by application, then time) — a streaming
reader cannot merge fragments without holding the whole file.

Opening a procedure scans the file once in batches (Parquet row-group batches, the
pyarrow streaming CSV reader) and validates everything: file-level problems raise
:class:`~modelgen.errors.DataFileError` at once, per-application problems are recorded
in the index. :meth:`Procedure.applications` streams the file again and yields one
:class:`Application` at a time, so memory stays bounded by one application plus one
batch whatever the file size.

Row numbers in messages count data rows from 1 (in a CSV file, row N is line N + 1).
"""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Iterator

import numpy as np

from ..errors import DataFileError, UserError
from .validate import check_application

#: documented columns and their units
COLUMNS = ("time", "application", "mu", "temperature", "normal_force", "velocity")
UNITS = {"time": "s", "application": "-", "mu": "-", "temperature": "°C",
         "normal_force": "N", "velocity": "m/s"}
SIGNALS = ("time", "mu", "temperature", "normal_force", "velocity")
PARQUET_SUFFIXES = (".parquet", ".pq")
CSV_SUFFIXES = (".csv",)
BATCH_ROWS = 1 << 16
CSV_BLOCK_BYTES = 1 << 22
_NUMBER = r"^\s*[-+]?((\d+\.?\d*)|(\.\d+))([eE][-+]?\d+)?\s*$|^\s*[-+]?(nan|NaN|NAN|inf|Inf|INF)\s*$|^\s*$"


def parse_column_mapping(text: str | None) -> dict[str, str]:
    """Parse ``"mu=COF,temperature=T_disc"`` into {documented name: file column}."""
    if not text:
        return {}
    mapping = {}
    for item in text.split(","):
        if not item.strip():
            continue
        if "=" not in item:
            raise UserError(f"--columns: expected NAME=COLUMN, got {item.strip()!r}")
        key, value = (s.strip() for s in item.split("=", 1))
        if key not in COLUMNS:
            raise UserError(f"--columns: unknown name {key!r} (known: {', '.join(COLUMNS)})")
        if not value:
            raise UserError(f"--columns: empty column name for {key!r}")
        mapping[key] = value
    return mapping


def _check_mapping(columns: dict[str, str] | None) -> dict[str, str]:
    columns = dict(columns or {})
    unknown = [k for k in columns if k not in COLUMNS]
    if unknown:
        raise UserError(f"column mapping: unknown name {unknown[0]!r} (known: {', '.join(COLUMNS)})")
    return {name: columns.get(name, name) for name in COLUMNS}


@dataclass
class Application:
    """One brake application: float64 arrays of shape (n,) in the documented units.

    status is "ok" or "failed"; reason is "" when ok, else the problems found.
    first_row is the 1-based file row of the first sample.
    """

    id: int
    time: np.ndarray
    mu: np.ndarray
    temperature: np.ndarray
    normal_force: np.ndarray
    velocity: np.ndarray
    rate_hz: float
    status: str = "ok"
    reason: str = ""
    first_row: int = 1

    @property
    def n_samples(self) -> int:
        return len(self.time)

    @property
    def dt(self) -> float:
        """Sampling step, s."""
        return 1.0 / self.rate_hz

    @property
    def power(self) -> np.ndarray:
        """Friction-power input of the Ostermeyer law |F_n * v|, W, shape (n,)."""
        return np.abs(self.normal_force * self.velocity)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass
class ApplicationSummary:
    """What the index keeps about one application (no sample arrays)."""

    id: int
    first_row: int
    n_samples: int
    rate_hz: float
    status: str
    reason: str
    t_start: float
    t_end: float
    mean: dict = field(default_factory=dict)   # column -> mean over finite samples
    min: dict = field(default_factory=dict)
    max: dict = field(default_factory=dict)
    mean_power: float = float("nan")           # mean |F_n v|, W

    def as_dict(self) -> dict:
        out = {k: getattr(self, k) for k in ("id", "first_row", "n_samples", "rate_hz",
                                              "status", "reason", "t_start", "t_end",
                                              "mean_power")}
        for stat in ("mean", "min", "max"):
            for col, value in getattr(self, stat).items():
                out[f"{col}_{stat}"] = value
        return out


def _file_format(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix in PARQUET_SUFFIXES:
        return "parquet"
    if suffix in CSV_SUFFIXES:
        return "csv"
    raise DataFileError(f"unknown file type {path.suffix or '(no suffix)'!r} "
                        f"(expected .parquet, .pq or .csv)", source=str(path))


def _check_readable(path: Path) -> None:
    if not path.exists():
        raise DataFileError("no such file", source=str(path))
    if path.is_dir():
        raise DataFileError("is a directory, not a measurement file", source=str(path))
    try:
        with open(path, "rb") as fh:
            fh.read(1)
    except OSError as exc:
        raise DataFileError(f"cannot read: {exc.strerror or exc}", source=str(path)) from None
    if path.stat().st_size == 0:
        raise DataFileError("file is empty", source=str(path))


def _missing(mapping: dict[str, str], present: list[str], path: Path) -> None:
    for name in COLUMNS:
        col = mapping[name]
        if col not in present:
            mapped = f" (mapped to {name})" if col != name else ""
            shown = ", ".join(present[:12]) + (" ..." if len(present) > 12 else "")
            raise DataFileError(f"missing column {col!r}{mapped}; columns present: {shown}",
                                source=str(path))


def _first_text(values, path: Path, col: str, row0: int = 0) -> None:
    """Raise naming the first non-numeric value of a string column (pyarrow array)."""
    import pyarrow.compute as pc

    ok = pc.match_substring_regex(values.cast("string"), _NUMBER)
    ok = ok.fill_null(True).to_numpy(zero_copy_only=False)
    bad = np.flatnonzero(~ok)
    if bad.size:
        k = int(bad[0])
        raise DataFileError(f"column {col!r} is not numeric: row {row0 + k + 1} holds "
                            f"{values[k].as_py()!r}", source=str(path))


def _parquet_batches(path: Path, mapping: dict[str, str]) -> Iterator[dict]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        pf = pq.ParquetFile(path)
    except (pa.ArrowException, OSError) as exc:
        raise DataFileError(f"not a readable Parquet file ({str(exc).splitlines()[0]})",
                            source=str(path)) from None
    schema = pf.schema_arrow
    _missing(mapping, schema.names, path)
    for name in COLUMNS:
        col = mapping[name]
        typ = schema.field(col).type
        if not (pa.types.is_integer(typ) or pa.types.is_floating(typ)):
            if pa.types.is_string(typ) or pa.types.is_large_string(typ):
                for batch in pf.iter_batches(batch_size=BATCH_ROWS, columns=[col]):
                    _first_text(batch.column(0), path, col)
            raise DataFileError(f"column {col!r} is not numeric (type {typ})", source=str(path))
    if pf.metadata.num_rows == 0:
        raise DataFileError("no data rows", source=str(path))
    cols = [mapping[n] for n in COLUMNS]
    try:
        for batch in pf.iter_batches(batch_size=BATCH_ROWS, columns=cols):
            yield {name: batch.column(cols.index(mapping[name])).to_numpy(zero_copy_only=False)
                   .astype(np.float64, copy=False) for name in COLUMNS}
    except (pa.ArrowException, OSError) as exc:
        raise DataFileError(f"cannot read Parquet data ({str(exc).splitlines()[0]})",
                            source=str(path)) from None


def _csv_reader(path: Path, include: list[str], types: dict):
    import pyarrow.csv as pcsv

    return pcsv.open_csv(
        path,
        read_options=pcsv.ReadOptions(block_size=CSV_BLOCK_BYTES),
        convert_options=pcsv.ConvertOptions(include_columns=include, column_types=types),
    )


def _csv_text_error(path: Path, cols: list[str], exc: Exception) -> DataFileError:
    """Find which column and row of a CSV file hold text, for the one-line message."""
    import pyarrow as pa

    match = re.search(r"column #(\d+)", str(exc))
    suspects = cols
    if match:
        try:
            header = _csv_reader(path, None, None).schema.names
            suspects = [header[int(match.group(1))]]
        except (pa.ArrowException, IndexError):
            pass
    for col in suspects:
        reader = _csv_reader(path, [col], {col: pa.string()})
        row0 = 0
        for batch in reader:
            _first_text(batch.column(0), path, col, row0)
            row0 += batch.num_rows
    return DataFileError(f"CSV conversion failed ({str(exc).splitlines()[0]})", source=str(path))


def _csv_batches(path: Path, mapping: dict[str, str]) -> Iterator[dict]:
    import pyarrow as pa

    try:
        header = _csv_reader(path, None, None).schema.names
    except (pa.ArrowException, OSError) as exc:
        raise DataFileError(f"not a readable CSV file ({str(exc).splitlines()[0]})",
                            source=str(path)) from None
    _missing(mapping, header, path)
    cols = [mapping[n] for n in COLUMNS]
    types = {c: pa.float64() for c in cols}
    n_rows = 0
    try:
        reader = _csv_reader(path, cols, types)
        for batch in reader:
            n_rows += batch.num_rows
            yield {name: batch.column(cols.index(mapping[name])).to_numpy(zero_copy_only=False)
                   .astype(np.float64, copy=False) for name in COLUMNS}
    except pa.ArrowInvalid as exc:
        if "conversion error" in str(exc):
            raise _csv_text_error(path, cols, exc) from None
        raise DataFileError(f"not a readable CSV file ({str(exc).splitlines()[0]})",
                            source=str(path)) from None
    if n_rows == 0:
        raise DataFileError("no data rows", source=str(path))


def _check_ids(ids: np.ndarray, row0: int, path: Path) -> None:
    bad = ~np.isfinite(ids)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise DataFileError(f"application id missing at row {row0 + k + 1}", source=str(path))
    frac = ids != np.round(ids)
    if frac.any():
        k = int(np.flatnonzero(frac)[0])
        raise DataFileError(f"application id {ids[k]:g} at row {row0 + k + 1} is not an integer",
                            source=str(path))
    low = ids < 1
    if low.any():
        k = int(np.flatnonzero(low)[0])
        raise DataFileError(f"application id {int(ids[k])} at row {row0 + k + 1} "
                            f"(ids are integers >= 1)", source=str(path))


def iter_runs(path: Path, fmt: str, mapping: dict[str, str]) -> Iterator[tuple[int, dict, int]]:
    """Yield (application id, column -> float64 (n,), first row) for each application.

    Raises DataFileError when the file, its columns or the application ids are wrong.
    """
    batches = _parquet_batches(path, mapping) if fmt == "parquet" else _csv_batches(path, mapping)
    pending: list[dict] = []
    current, start, last = None, 1, 0
    seen: set[int] = set()
    row0 = 0
    for batch in batches:
        ids = batch["application"]
        _check_ids(ids, row0, path)
        cuts = np.flatnonzero(ids[1:] != ids[:-1]) + 1
        bounds = [0, *cuts.tolist(), len(ids)]
        for lo, hi in zip(bounds[:-1], bounds[1:]):
            app_id = int(ids[lo])
            if app_id != current:
                if current is not None:
                    yield current, _concat(pending), start
                if app_id <= last:
                    what = (f"rows of application {app_id} are not contiguous: it appears again"
                            if app_id in seen else f"applications out of order: {app_id}")
                    raise DataFileError(
                        f"{what} at row {row0 + lo + 1} after application {current} "
                        f"(sort the file by application, then time)", source=str(path))
                seen.add(app_id)
                pending, current, start, last = [], app_id, row0 + lo + 1, app_id
            pending.append({name: batch[name][lo:hi] for name in SIGNALS})
        row0 += len(ids)
    if current is not None:
        yield current, _concat(pending), start


def _concat(parts: list[dict]) -> dict:
    """One application's arrays, owned and writable (not views into a read-only batch)."""
    if len(parts) == 1:
        return {k: np.array(v, dtype=np.float64) for k, v in parts[0].items()}
    return {name: np.concatenate([p[name] for p in parts]) for name in SIGNALS}


def _summarise(app_id: int, arrays: dict, first_row: int) -> ApplicationSummary:
    status, reason, rate = check_application(arrays, first_row)
    time = arrays["time"]
    finite = {k: v[np.isfinite(v)] for k, v in arrays.items()}
    stat = lambda f, v: float(f(v)) if v.size else float("nan")  # noqa: E731
    power = np.abs(arrays["normal_force"] * arrays["velocity"])
    power = power[np.isfinite(power)]
    return ApplicationSummary(
        id=app_id, first_row=first_row, n_samples=len(time), rate_hz=rate,
        status=status, reason=reason,
        t_start=stat(np.min, finite["time"]), t_end=stat(np.max, finite["time"]),
        mean={k: stat(np.mean, v) for k, v in finite.items() if k != "time"},
        min={k: stat(np.min, v) for k, v in finite.items() if k != "time"},
        max={k: stat(np.max, v) for k, v in finite.items() if k != "time"},
        mean_power=stat(np.mean, power),
    )


class Procedure:
    """A validated tribometer procedure on disk.

    ``index`` lists one :class:`ApplicationSummary` per application in id order;
    ``applications()`` streams the samples. ``columns`` maps documented names to the
    file's column names.
    """

    def __init__(self, path, columns: dict[str, str] | None = None):
        self.path = Path(path)
        self.columns = _check_mapping(columns)
        self.format = _file_format(self.path)
        _check_readable(self.path)
        self.index: list[ApplicationSummary] = [
            _summarise(app_id, arrays, first_row)
            for app_id, arrays, first_row in iter_runs(self.path, self.format, self.columns)
        ]
        self._sha256: str | None = None

    def __repr__(self) -> str:
        return f"Procedure({str(self.path)!r}, {len(self.index)} applications)"

    def __len__(self) -> int:
        return len(self.index)

    @property
    def sha256(self) -> str:
        """SHA-256 of the file bytes (hex)."""
        if self._sha256 is None:
            h = hashlib.sha256()
            with open(self.path, "rb") as fh:
                for chunk in iter(lambda: fh.read(1 << 20), b""):
                    h.update(chunk)
            self._sha256 = h.hexdigest()
        return self._sha256

    def applications(self) -> Iterator[Application]:
        """Yield each application in id order, failed ones included (with their reason)."""
        for summary, (app_id, arrays, first_row) in zip(
                self.index, iter_runs(self.path, self.format, self.columns)):
            yield Application(id=app_id, rate_hz=summary.rate_hz, status=summary.status,
                              reason=summary.reason, first_row=first_row, **arrays)

    def info(self) -> dict:
        """Summary: counts, sampling rate, durations, value ranges, problems found."""
        idx = self.index
        ok = [a for a in idx if a.status == "ok"]
        rates = np.array([a.rate_hz for a in idx if math.isfinite(a.rate_hz)])
        durations = np.array([a.n_samples / a.rate_hz for a in idx
                              if math.isfinite(a.rate_hz) and a.rate_hz > 0])
        ids = [a.id for a in idx]
        skipped = sorted(set(range(ids[0], ids[-1] + 1)) - set(ids)) if ids else []

        def spread(values):
            values = np.asarray([v for v in values if math.isfinite(v)])
            if not values.size:
                return None
            return {"min": float(values.min()), "median": float(np.median(values)),
                    "max": float(values.max())}

        ranges = {}
        for col in ("time", "mu", "temperature", "normal_force", "velocity"):
            lo = [a.t_start if col == "time" else a.min.get(col, math.nan) for a in idx]
            hi = [a.t_end if col == "time" else a.max.get(col, math.nan) for a in idx]
            lo = [v for v in lo if math.isfinite(v)]
            hi = [v for v in hi if math.isfinite(v)]
            ranges[col] = [min(lo), max(hi)] if lo and hi else None
        mean_mu = np.array([a.mean.get("mu", math.nan) for a in ok])
        mean_mu = mean_mu[np.isfinite(mean_mu)]
        problems = [f"application {a.id} (row {a.first_row}): {a.reason}"
                    for a in idx if a.status != "ok"]
        if skipped:
            shown = ", ".join(map(str, skipped[:10])) + (" ..." if len(skipped) > 10 else "")
            problems.append(f"application ids skipped: {shown}")
        power = [a.mean_power for a in ok if math.isfinite(a.mean_power)]
        return {
            "path": str(self.path),
            "format": self.format,
            "columns": {k: v for k, v in self.columns.items() if k != v},
            "n_applications": len(idx),
            "n_ok": len(ok),
            "n_failed": len(idx) - len(ok),
            "n_samples": int(sum(a.n_samples for a in idx)),
            "rate_hz": spread(rates),
            "duration_s": spread(durations),
            "ranges": ranges,
            "mean_mu": ({"mean": float(mean_mu.mean()), "std": float(mean_mu.std()),
                         "min": float(mean_mu.min()), "max": float(mean_mu.max())}
                        if mean_mu.size else None),
            "reference_power_w": float(np.median(power)) if power else None,
            "problems": problems,
        }


def open_procedure(path, columns: dict[str, str] | None = None) -> Procedure:
    """Open and validate a measurement file (Parquet or CSV).

    columns: optional {documented name: column name in the file}, e.g. {"mu": "COF"}.
    Raises DataFileError (one line naming the file and column/row) for file-level problems.
    """
    return Procedure(path, columns)
