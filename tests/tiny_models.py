"""Tiny model files for fast tests: one mass on a belt with a Coulomb or a first-order law.

``write(folder)`` writes ``block.toml`` (mechanics), ``coulomb.toml``, ``lag.toml`` (laws),
``model.toml`` (block + Coulomb) and ``lagmodel.toml`` (block + lag). Derivation takes a
fraction of a second, so hostile-input tests can derive many variants.

Reference numbers at the defaults: block + Coulomb has the eigenvalues -0.05 +- 1.99937 j
(m x'' + c x' + k x = 0 with m = 1, c = 0.1, k = 4).
"""

from __future__ import annotations

from pathlib import Path

import pytest

import modelgen
from modelgen.errors import ModelFileError

BLOCK = """\
[mechanics]
name = "block"
title = "one mass on a belt"

[parameters]
m = { default = 1.0, unit = "kg", description = "mass" }
k = { default = 4.0, unit = "N/m", description = "stiffness" }
c = { default = 0.1, unit = "N s/m", description = "damping" }
v = { default = 1.0, unit = "m/s", description = "belt speed" }
N = { default = 10.0, unit = "N", description = "normal force" }

[definitions]
K = "k"

[coordinates.x]
mass = "m"
force = "-c*dot(x) - K*x + mu*N"

[contact]
F_n = "N"
v_r = "v - dot(x)"

[friction]
coefficient = "mu"

[[validity]]
condition = "v_r > 0"
reason = "not sliding"
"""

COULOMB = """\
[law]
name = "coulomb"
inputs = []
coefficient = "mu"

[parameters]
mu = { default = 0.4, unit = "-", description = "coefficient of friction" }
"""

LAG = """\
[law]
name = "lag"
inputs = ["v_r"]
coefficient = "mu"

[parameters]
a = { default = 2.0, unit = "1/s", description = "rate" }
mu_s = { default = 0.5, unit = "-", description = "static level" }
b = { default = 0.1, unit = "s/m", description = "falling slope" }

[states.mu]
rate = "-a*(mu - mu_s + b*v_r)"
"""

MODEL = """\
[model]
name = "{name}"
mechanics = "block.toml"
friction = "{law}.toml"
"""

FORCE = 'force = "-c*dot(x) - K*x + mu*N"'


def write(folder: Path, name: str = "block_coulomb") -> Path:
    """Write the tiny files into ``folder``; returns the path of ``model.toml``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "block.toml").write_text(BLOCK, encoding="utf-8")
    (folder / "coulomb.toml").write_text(COULOMB, encoding="utf-8")
    (folder / "lag.toml").write_text(LAG, encoding="utf-8")
    (folder / "model.toml").write_text(MODEL.format(name=name, law="coulomb"), encoding="utf-8")
    (folder / "lagmodel.toml").write_text(MODEL.format(name="block_lag", law="lag"), encoding="utf-8")
    return folder / "model.toml"


def patch(folder: Path, file: str, old: str | None, new) -> None:
    """Replace ``old`` by ``new`` once in ``folder/file`` (``old`` None: write ``new`` as the whole file)."""
    path = Path(folder) / file
    if old is None:
        if isinstance(new, bytes):
            path.write_bytes(new)
        else:
            path.write_text(new, encoding="utf-8")
        return
    text = path.read_text(encoding="utf-8")
    assert old in text, (file, old)
    path.write_text(text.replace(old, new, 1), encoding="utf-8")


def model_file_error(path) -> str:
    """The message of the :class:`ModelFileError` that loading the model file ``path``
    raises, checked to be one line."""
    with pytest.raises(ModelFileError) as info:
        modelgen.load_model(path)
    message = str(info.value)
    assert "\n" not in message
    return message


def write_procedure_csv(path: Path, n_apps: int = 12, n: int = 200, seed: int = 0) -> Path:
    """A small measurement file in the reader's plain CSV: ``n_apps`` applications of ``n``
    samples at t = 10 app + (0 ... n/100 s), COF 0.4 + 0.02 sin + noise 0.002, temperature
    60 + 2 t °C, normal force 1000 N, speed 1 m/s."""
    import numpy as np

    rng = np.random.default_rng(seed)
    rows = ["time,application,mu,temperature,normal_force,velocity"]
    t = np.arange(n) / 100.0
    for app in range(1, n_apps + 1):
        mu = 0.4 + 0.02 * np.sin(t + app) + 0.002 * rng.standard_normal(n)
        rows += [f"{ti:.3f},{app},{m:.5f},{60 + 2 * ti:.3f},1000,1.0" for ti, m in zip(t + 10.0 * app, mu)]
    path.write_text("\n".join(rows) + "\n")
    return path


def speed_law(mu0: float) -> str:
    """A user law file written from docs/model-files.md: the coefficient relaxes at rate
    ``alpha`` to a level linear in speed, ``mu0 + c v_r``, with a similarity map."""
    return f"""
[law]
name = "speedlaw"
inputs = ["v_r"]
coefficient = "mu"

[parameters]
alpha = {{ default = 2.0, unit = "1/s", description = "relaxation rate", sign = "positive" }}
mu0 = {{ default = {mu0!r}, unit = "-", description = "level at rest" }}
c = {{ default = 0.02, unit = "s/m", description = "speed slope" }}

[states.mu]
unit = "-"
description = "coefficient of friction"
rate = "-alpha*(mu - mu0 - c*v_r)"

[measured]
mu = "mu"
v_r = "velocity"

[similarity]
quantity = "abs(v_r)"

[similarity.exponents]
alpha = {{ time = -1 }}
mu0 = {{}}
c = {{ quantity = -1 }}
"""
