"""Measurement data: the tribometer procedure format, validation, synthetic procedures.

    from modelgen.data import open_procedure, synthesize, default_procedure
    proc = open_procedure("procedure.parquet", columns={"mu": "COF"}, contact=0.05, max_gap=0.5)
    for app in proc.applications():      # one at a time, in id order
        app.mu, app.temperature, app.status, app.reason

    synthesize("p.parquet", procedure="my_procedure.toml", artefacts="realistic")

    proc = open_profiled("cetr_umt_linear", "exports/")   # rig exports through a reading profile

See ``docs/data.md`` for the file format, the checks, the synthetic generator and its
procedure files.
"""

from __future__ import annotations

from .procfile import ProcedureSpec, load_procedure
from .options import ReadOptions
from .read import COLUMNS, Application, Procedure, open_procedure, parse_column_mapping
from .profile import Profile, read_profile
from .profiled import ProfiledProcedure, open_profiled
from .synth import default_procedure, generate, read_artefacts, read_truth, synthesize, truth_path

__all__ = ["COLUMNS", "Application", "Procedure", "ReadOptions", "open_procedure", "parse_column_mapping",
           "synthesize", "generate", "default_procedure", "read_truth", "read_artefacts", "truth_path",
           "load_procedure", "ProcedureSpec", "Profile", "read_profile", "ProfiledProcedure", "open_profiled"]
