"""Small user-facing defects: each test fails on the code before its fix."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import modelgen
from modelgen import model as model_module
from modelgen.errors import UserError

MODELS = Path(modelgen.__file__).resolve().parent / "models"


def _copy_models(folder: Path) -> Path:
    folder.mkdir(parents=True)
    for name in ("hoffmann.toml", "coulomb.toml", "hoffmann_coulomb.toml"):
        shutil.copy(MODELS / name, folder / name)
    return folder / "hoffmann_coulomb.toml"


def test_a_cached_derivation_names_the_file_loaded_not_the_first_builders(tmp_path, monkeypatch):
    """Build the derivation from a copy in A (another process, so the disk cache is what
    is shared), load an identical copy in B: B's messages name B's law file."""
    from modelgen.identify.base import FitOptions, prepare
    from modelgen.identify.fit import choose_strategy

    first, second = _copy_models(tmp_path / "A"), _copy_models(tmp_path / "B")
    env = {**os.environ, "MODELGEN_CACHE_DIR": str(tmp_path / "cache")}
    code = "import sys, modelgen; m = modelgen.load_model(sys.argv[1]); m.symbolic; m.facts"
    subprocess.run([sys.executable, "-c", code, str(first)], check=True, env=env)
    monkeypatch.setenv("MODELGEN_CACHE_DIR", env["MODELGEN_CACHE_DIR"])
    try:
        model_module._MEMORY.clear()
        loaded = modelgen.load_model(second)
        assert model_module.cache_path(loaded.spec).is_file()
        law_file = str(tmp_path / "B" / "coulomb.toml")
        assert loaded.facts.source == law_file
        assert loaded.symbolic.friction_law.source == law_file
        with pytest.raises(UserError) as raised:
            choose_strategy(prepare(loaded.facts), FitOptions(strategy="equation-error"))
        assert str(raised.value).startswith(law_file + ": ")
        assert str(tmp_path / "A") not in str(raised.value)
        # both copies loaded in one process keep their own file names
        again = modelgen.load_model(first)
        assert again.facts.source == str(tmp_path / "A" / "coulomb.toml")
        assert loaded.facts.source == law_file
    finally:
        model_module._MEMORY.clear()
