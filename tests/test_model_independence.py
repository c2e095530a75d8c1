"""A model's numbers depend on its own applications and the study's seed, never on which
other models run or in which order (issue 19 item 3).

The per-model random streams (identification draws, P(stable | data), ``--mc``) were
keyed by the model's position in ``--models``: the Ostermeyer model's identification draws
and P(stable | data) and both models' Monte Carlo moved with the order (on 12 applications
of ``modelgen data synth --seed 3 --duration 10`` with ``--mc 300``: the Coulomb model's
Monte Carlo P(stable) 48.7 % first, 50.7 % second). They are
now keyed by the content of the model's files (:mod:`modelgen.uq.streams`).
"""

from __future__ import annotations

import csv
import hashlib
import json
import shutil
from pathlib import Path

import pytest

import modelgen
from modelgen.cli import main
from modelgen.data import synthesize
from modelgen.uq.streams import model_key, seed_words

PLAIN, RICH = "hoffmann_coulomb", "hoffmann_ostermeyer"
#: entries of a law with states that are, by definition, read from a constant-coefficient
#: model in the same study (the frozen-friction limit): present only when one runs
FROZEN_KEYS = (".time_scale_sweep.frozen_limit", ".time_scale_sweep.physical_time_scale",
               ".time_scale_sweep.largest_departure")
FROZEN_COLUMNS = ("mu0", "max_re_frozen")


def _flat(x, prefix=""):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _flat(v, f"{prefix}.{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _flat(v, f"{prefix}[{i}]")
    else:
        yield prefix, repr(x)      # repr: the last digit, and NaN equal to NaN


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """One short procedure, studied with the models in several sets and orders (and a
    renamed copy of the Ostermeyer model's files in another folder)."""
    root = tmp_path_factory.mktemp("independence")
    data = root / "procedure.csv"
    synthesize(data, n_applications=8, seed=3, duration=10.0)
    shipped = Path(modelgen.__file__).parent / "models"
    copy = root / "copy"
    copy.mkdir()
    for name in ("hoffmann.toml", "ostermeyer.toml"):
        shutil.copy(shipped / name, copy / name)
    shutil.copy(shipped / f"{RICH}.toml", copy / "my_brake.toml")
    sets = {"plain,rich": f"{PLAIN},{RICH}", "rich,plain": f"{RICH},{PLAIN}", "plain": PLAIN, "rich": RICH,
            "plain,copy": f"{PLAIN},{copy / 'my_brake.toml'}"}
    out = {}
    for key, models in sets.items():
        folder = root / key.replace(",", "_")
        assert main(["run", "--data", str(data), "--models", models, "--out", str(folder), "--quiet",
                     "--bootstrap", "100", "--mc", "100", "--identification-draws", "50"]) == 0
        summary = json.loads((folder / "summary.json").read_text())
        with open(folder / "applications.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        out[key] = (summary, rows)
    return out


def _numbers(run, model: str, frozen: bool = True) -> tuple[dict, list]:
    """``model``'s summary entries (flattened) and applications.csv rows (empty cells left
    out: the file has the union of every model's columns); without the frozen-limit
    entries when ``frozen`` is False."""
    summary, rows = run
    entries = dict(_flat(summary["results"][model]))
    if not frozen:
        entries = {k: v for k, v in entries.items() if not k.startswith(FROZEN_KEYS)}
    mine = [{k: v for k, v in r.items() if v not in ("", None) and (frozen or k not in FROZEN_COLUMNS)}
            for r in rows if r["model"] == model]
    return entries, mine


def _differences(a, b) -> list[str]:
    (ea, ra), (eb, rb) = a, b
    out = [f"{k}: {ea.get(k)} != {eb.get(k)}" for k in sorted(set(ea) | set(eb)) if ea.get(k) != eb.get(k)]
    assert len(ra) == len(rb)
    for x, y in zip(ra, rb):
        out += [f"application {x['application']} {k}: {x.get(k)} != {y.get(k)}"
                for k in sorted(set(x) | set(y)) if x.get(k) != y.get(k)]
    return out


@pytest.mark.slow
def test_the_order_of_the_models_changes_no_number_of_either(runs):
    for model in (PLAIN, RICH):
        ab, ba = _numbers(runs["plain,rich"], model), _numbers(runs["rich,plain"], model)
        assert _differences(ab, ba) == [], model
    summary = runs["plain,rich"][0]["results"][RICH]
    # the streams in question ran: identification draws, P(stable | data), Monte Carlo
    assert summary["identification"]["available"] and summary["pooling"]["p_stable"]["expected"] is not None
    assert summary["monte_carlo"]["n_valid"] > 0
    assert runs["plain,rich"][0]["results"][PLAIN]["monte_carlo"]["n_valid"] > 0


@pytest.mark.slow
def test_adding_or_removing_a_model_changes_no_number_of_another(runs):
    assert _differences(_numbers(runs["plain"], PLAIN), _numbers(runs["plain,rich"], PLAIN)) == []
    # alone, the law with states has no constant-coefficient model to take its frozen limit from
    alone, both = _numbers(runs["rich"], RICH, frozen=False), _numbers(runs["plain,rich"], RICH, frozen=False)
    assert _differences(alone, both) == []
    assert "frozen_limit_reason" in runs["rich"][0]["results"][RICH]["time_scale_sweep"]


@pytest.mark.slow
def test_a_renamed_copy_of_the_model_files_gives_the_same_numbers(runs):
    """The streams are keyed by the files' content, not their names or folder."""
    assert _differences(_numbers(runs["plain,copy"], RICH), _numbers(runs["plain,rich"], RICH)) == []


def _key_by_hand(files) -> tuple[int, ...]:
    digest = hashlib.sha256()
    for f in files:
        data = Path(f).read_bytes()
        digest.update(len(data).to_bytes(8, "little") + data)
    raw = digest.digest()
    return tuple(int.from_bytes(raw[4 * k:4 * k + 4], "little") for k in range(4))


def test_the_stream_key_is_the_files_content_alone(tmp_path):
    shipped = modelgen.load_model(RICH)
    assert model_key(shipped) == _key_by_hand(shipped.source_files)
    for name in ("hoffmann.toml", "ostermeyer.toml"):
        shutil.copy(Path(modelgen.__file__).parent / "models" / name, tmp_path / name)
    shutil.copy(shipped.path, tmp_path / "renamed.toml")
    assert model_key(modelgen.load_model(tmp_path / "renamed.toml")) == model_key(shipped)
    law = tmp_path / "ostermeyer.toml"
    law.write_text(law.read_text() + "\n# an edit\n")
    assert model_key(modelgen.load_model(tmp_path / "renamed.toml")) != model_key(shipped)
    assert model_key(modelgen.load_model(PLAIN)) != model_key(shipped)
    words = seed_words(7, 0x1D, shipped, 3)
    assert words == (7, 0x1D, *model_key(shipped), 3) and all(0 <= w < 2**32 for w in model_key(shipped))
