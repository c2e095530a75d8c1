"""The built-in default procedure is generated once into the cache and reused."""

from __future__ import annotations

import json

import numpy as np

from modelgen.cli import main
from modelgen.data import default_procedure, open_procedure, read_truth, synth


def test_generated_once_and_reused(tmp_path, monkeypatch):
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(synth, "DEFAULT_ARGS", dict(synth.DEFAULT_ARGS, n_applications=6, duration=10.0))
    path = default_procedure()
    assert path.parent == tmp_path / "data" and path.suffix == ".parquet"
    assert synth.truth_path(path).is_file()
    assert sorted(p.name for p in path.parent.iterdir()) == sorted([path.name, synth.truth_path(path).name])
    stamp = path.stat().st_mtime_ns
    assert default_procedure() == path and path.stat().st_mtime_ns == stamp
    proc = open_procedure(path)
    assert len(proc) == 6 and all(a.status == "ok" for a in proc.index)
    meta = read_truth(path)["metadata"]
    assert meta["procedure"] == "ostermeyer_ak_master" and meta["artefacts"] == "none"
    # other arguments or another generator version -> another file
    monkeypatch.setattr(synth, "GENERATOR_VERSION", "test")
    other = default_procedure()
    assert other != path and other.is_file()


def test_default_arguments():
    """461 applications of the shipped AK-Master-type procedure, seed 0, 100 Hz; no artefacts
    until the reader takes rig files as they are."""
    assert synth.DEFAULT_ARGS == {"n_applications": None, "seed": 0, "duration": None, "rate": 100.0,
                                  "model_error": True, "procedure": None, "artefacts": "none"}
    spec = synth.load_procedure(synth.DEFAULT_ARGS["procedure"])
    assert spec.schedule.applications == 461 and spec.schedule.duration == 50.0
    assert spec.law.name == "ostermeyer" and spec.temperature_state == "T_p"


def test_info_plot(tmp_path, capsys):
    path = tmp_path / "p.parquet"
    synth.synthesize(path, n_applications=10, seed=1, duration=10.0)
    proc = open_procedure(path)
    png = tmp_path / "fig" / "overview.png"
    assert main(["data", "info", str(path), "--plot", str(png)]) == 0
    assert f"plot          {png}" in capsys.readouterr().out
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert (width, height) == (1100, 825)
    assert not list(png.parent.glob(".*tmp*"))
    assert len(proc) == 10


def test_info_json(tmp_path, capsys):
    path = tmp_path / "p.csv"
    synth.synthesize(path, n_applications=3, seed=1, duration=5.0)
    assert main(["data", "info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_applications"] == 3 and info["n_samples"] == np.rint(read_truth(path)["duration_s"] * 100).sum()
    assert np.isclose(info["rate_hz"]["median"], 100.0)
    assert len(info["sha256"]) == 64
