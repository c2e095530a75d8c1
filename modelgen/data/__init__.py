"""Measurement data: the tribometer procedure format, validation, synthetic procedures.

    from modelgen.data import open_procedure, synthesize, default_procedure
    proc = open_procedure("procedure.parquet", columns={"mu": "COF"}, contact=0.05, max_gap=0.5)
    for app in proc.applications():      # one at a time, in id order
        app.mu, app.temperature, app.status, app.reason

See ``docs/data.md`` for the file format, the checks and the synthetic generator.
"""

from __future__ import annotations

from .options import ReadOptions
from .read import COLUMNS, Application, Procedure, open_procedure, parse_column_mapping
from .synth import default_procedure, read_truth, synthesize, truth_path

__all__ = ["COLUMNS", "Application", "Procedure", "ReadOptions", "open_procedure", "parse_column_mapping",
           "synthesize", "default_procedure", "read_truth", "truth_path"]
