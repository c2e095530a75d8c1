"""Third hostile round: inputs written from the docs' words, answers checked against the same
data read the plain way.

* The ``velocity`` column is the sliding speed (docs/data.md): a rig that records the sliding
  direction as a sign (run the other way, reciprocating strokes) must give the same fits as
  the speed itself — the shipped laws depend on the speed only (``abs(F_n*v_r)``; the
  Stribeck curve and rate-and-state are defined for ``v_r > 0``).
"""

import csv

import numpy as np
import pytest

from modelgen.data import open_procedure, synthesize
from modelgen.identify.fit import fit_application
from modelgen.uq.tasks import prepared_law
from modelgen.workspace import Workspace

WORKSPACE = Workspace()


@pytest.fixture(scope="module")
def stops(tmp_path_factory):
    """Four applications of the default procedure (10 s each) as CSV, and the same file with
    the velocity's sign reversed in the second half of every application (strokes)."""
    folder = tmp_path_factory.mktemp("signs")
    plain = folder / "plain.csv"
    synthesize(plain, n_applications=4, seed=5, duration=10.0)
    with open(plain, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    app, vel = header.index("application"), header.index("velocity")
    ids = [r[app] for r in body]
    signed = []
    for i, r in enumerate(body):
        first = ids.index(r[app])
        count = ids.count(r[app])
        r = list(r)
        if i - first >= count // 2:
            r[vel] = "-" + r[vel]
        signed.append(r)
    strokes = folder / "strokes.csv"
    with open(strokes, "w", newline="") as fh:
        csv.writer(fh).writerows([header] + signed)
    return plain, strokes


@pytest.mark.parametrize("model", ["hoffmann_ostermeyer", "hoffmann_stribeck"])
def test_a_signed_velocity_is_read_as_the_sliding_speed(stops, model):
    plain, strokes = stops
    law = prepared_law(WORKSPACE, model)
    fits = {}
    for name, path in (("plain", plain), ("strokes", strokes)):
        proc = open_procedure(path)
        apps = list(proc.applications())
        assert len(apps) == 4 and all(a.status == "ok" for a in apps)
        if name == "strokes":
            for a in apps:
                assert np.all(a.velocity[np.isfinite(a.velocity)] > 0)
                assert "velocity negative" in a.decisions["reader_notes"]
        fits[name] = [fit_application(a, law) for a in apps]
    for a, b in zip(fits["plain"], fits["strokes"]):
        assert a.status == b.status
        for p, v in a.params.items():
            assert v == b.params[p] or (np.isnan(v) and np.isnan(b.params[p])), (p, v, b.params[p])
