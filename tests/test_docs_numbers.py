"""Docs numbers rendered from a run, and the numerical facts the docs state about the model."""

import numpy as np
import pytest

from modelgen import docnumbers
from modelgen.errors import UserError

SUMMARY = {"results": {"m": {"p_stable": {"nominal": 0.32079, "min": 0.2743, "max": 0.3695},
                             "bootstrap": {"block_length": 38.0}, "fuzzy": {"lower": [0.1, 0.2]}}},
           "scaling": {"s": 0.0108513}}


def test_markers_render_paths_differences_and_formats():
    text = ("P = <!-- num results.m.p_stable.nominal pct1 -->36 %<!-- /num -->, width "
            "<!-- num results.m.p_stable.max - results.m.p_stable.min pp2 -->x<!-- /num --> pp,\n"
            "b = <!-- num results.m.bootstrap.block_length int -->38<!-- /num -->, "
            "s = <!-- num scaling.s g4 -->0.01085<!-- /num -->, "
            "<!-- num results.m.fuzzy.lower.1 f3 -->0.2<!-- /num -->")
    new, changes = docnumbers.render(text, SUMMARY, "page.md")
    assert "-->32.1 %<!--" in new and "-->9.52<!--" in new and "-->0.200<!--" in new
    assert [(line, old, value) for line, _, old, value in changes] == [
        (1, "36 %", "32.1 %"), (1, "x", "9.52"), (2, "0.2", "0.200")]
    again, more = docnumbers.render(new, SUMMARY)
    assert again == new and more == []


def test_stale_numbers_are_listed_and_bad_markers_name_the_line(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("a\nP = <!-- num results.m.p_stable.min f2 -->0.30<!-- /num -->\n")
    assert docnumbers.stale(SUMMARY, [page]) == [f"{page}:2: results.m.p_stable.min: '0.30' -> '0.27'"]
    assert docnumbers.main([str(page), "--summary", str(_write(tmp_path, SUMMARY)), "--check"]) == 1
    assert docnumbers.main([str(page), "--summary", str(_write(tmp_path, SUMMARY))]) == 0
    assert docnumbers.stale(SUMMARY, [page]) == []
    with pytest.raises(UserError, match=r"page.md:3: 'results.m.nope' is not in the summary"):
        docnumbers.render("\n\n<!-- num results.m.nope f2 -->1<!-- /num -->", SUMMARY, "page.md")
    with pytest.raises(UserError, match="unknown number format 'pct'"):
        docnumbers.render("<!-- num scaling.s pct -->1<!-- /num -->", SUMMARY)
    with pytest.raises(UserError, match="is not a number"):
        docnumbers.render("<!-- num results.m.fuzzy.lower f2 -->1<!-- /num -->", SUMMARY)


def _write(folder, summary):
    import json

    path = folder / "summary.json"
    path.write_text(json.dumps(summary))
    return path


def test_the_shipped_docs_hold_markers():
    files = {p.name for p in docnumbers.default_files()}
    assert {"study.md", "data.md"} <= files


def test_damped_model_crosses_simply_while_the_undamped_one_coalesces():
    """docs/codegen.md: with damping the boundary is a simple crossing at mu = 0.3916; without
    damping the two pairs meet at mu = 0.2785."""
    import modelgen
    from scipy.optimize import brentq

    ev = modelgen.load_model("hoffmann_coulomb").evaluator("numpy")
    critical = brentq(lambda mu: float(ev.max_real({"mu": mu}, neutral=False)[0]), 0.3, 0.5, xtol=1e-12)
    assert critical == pytest.approx(0.3916, abs=5e-5)
    lam = ev.eigenvalues({"mu": critical})[0]
    assert lam.real[2] == pytest.approx(-0.673, abs=1e-3)            # the other pair, far from the axis
    assert np.abs(lam.imag[0]) == pytest.approx(4.773, abs=1e-3)
    mus = np.linspace(0.2, 0.8, 6001)
    E = ev.eigenvalues({"mu": mus})
    upper = np.sort_complex(np.where(E.imag > 0, E, np.inf + 0j))[:, :2]
    gap = np.abs(upper[:, 0] - upper[:, 1])
    assert gap.min() == pytest.approx(0.0927, abs=1e-3) and mus[np.argmin(gap)] == pytest.approx(0.277, abs=2e-3)
    undamped = ev.eigenvalues({"mu": np.array([0.27, 0.278, 0.2784, 0.2786]), "c1": 0.0, "c2": 0.0})
    upper = [np.sort(row[row.imag > 0]) for row in undamped]
    assert np.abs(undamped[:3].real).max() < 1e-9 and undamped[3].real.max() > 1e-4
    gaps = [abs(u[1].imag - u[0].imag) for u in upper]
    assert gaps[0] > gaps[1] > gaps[2] and gaps[3] < 1e-6          # they meet, then split in Re only
    assert upper[3][0].imag == pytest.approx(4.770, abs=1e-3)
