"""Shared by the add-on benchmarks: fit every application of a procedure as the study does.

Returns the per-application fits of the law with states, the tribometer -> model scale
factor and a batched ``max_real(params (N, p))`` in tribometer units, so a benchmark can
build the objectives the study integration will build.
"""

from __future__ import annotations

import time
from pathlib import Path

STATEFUL, PLAIN = "hoffmann_ostermeyer", "hoffmann_coulomb"


def fit_procedure(path: Path | None = None, applications: int | None = None):
    """``(fits, names, s, max_real_law, label)`` for the Ostermeyer law on ``path``."""
    from modelgen.data import default_procedure, open_procedure, scaling
    from modelgen.identify.fit import fit_application
    from modelgen.uq.tasks import law_of, prepared_law
    from modelgen.workspace import Workspace

    path = path or default_procedure()
    proc = open_procedure(path)
    apps = list(proc.applications())[:applications]
    workspace = Workspace((STATEFUL,))
    model = workspace.model(STATEFUL)
    law = prepared_law(workspace, model)
    t0 = time.perf_counter()
    fits = [fit_application(a, law) for a in apps]
    label = f"{len(apps)} applications of {Path(path).name}, fitted in {time.perf_counter() - t0:.1f} s"
    ev = workspace.evaluator(model)
    s = scaling.scale_factor(scaling.operating_point(model, ev)["q"], scaling.reference_power(proc))
    names = list(law.params)
    symbolic_law = law_of(model)

    def max_real_law(P):
        return ev.max_real(scaling.to_model_units({k: P[:, j] for j, k in enumerate(names)}, s, symbolic_law))

    return fits, names, s, max_real_law, label
