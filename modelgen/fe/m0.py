"""The public academic disc brake "M0" (4669 DOF, Gräbner et al., ZAMM 2016) as a matrix model.

The matrices are not shipped (BSD-3 data of the repository ``nae9on/BrakeSqueal0.1``).
:func:`locate` finds a folder holding them: ``$MODELGEN_M0_DIR``, else
``../shared/brake-fe/m0`` beside the repository root, else ``/work/shared/brake-fe/m0``.
:func:`write_model` writes the mechanics and composed model files pointing at them
(``docs/fe.md`` shows the files). Assumption stated in the file: the matrices' friction
coefficient ``mu_ref`` is 0.4 (not given with the data), and a coefficient ``mu`` scales
the friction matrices KR and DR by ``mu/mu_ref``.
"""

from __future__ import annotations

import os
from pathlib import Path

from .. import paths

FILES = {"M1": "BMLL00.mat:BMLL", "D1": "BDLL00.mat:BDLL", "DG": "BYLL00.mat:BYLL", "DR": "BDIWLL00.mat:BDIWLL",
         "D4": "BHLL00.mat:BHLL", "K1": "BKLL00.mat:BKLL", "KR": "BKQLL00.mat:BKQLL", "KG": "BWLL00.mat:BWLL"}
REGION = (-50.0, 1000.0, 0.0, 40000.0)

MECHANICS = """\
# M0: academic disc brake, 4669 DOF (Graebner, Mehrmann, Quraishi, Schroeder, von Wagner,
# ZAMM 96(12), 2016, section 5.1); matrices from nae9on/BrakeSqueal0.1 (BSD-3-clause).
# Assumption: the matrices were built with the friction coefficient mu_ref; a coefficient
# mu scales the whole friction term by kappa = mu/mu_ref.
# Convention: BDLL (D1) and BDIWLL (DR) are bitwise identical: D1 is the friction damping
# at Omega_ref (not material damping), the friction damping at Omega is DR*Omega_ref/Omega,
# so D = (D1 - DR) + kappa*DR*Omega_ref/Omega + DG*Omega/Omega_ref + D4/(2 pi f_ref) and
# K = K1 + kappa*KR + KGeo*((Omega/Omega_ref)**2 - 1); at kappa = 1 the source's assembly.
# Matrix paths are absolute (the folder the matrices were found in); the friction law is
# the shipped file named by its name.

[mechanics]
name = "m0"
title = "M0 academic disc brake (4669 DOF)"
kind = "matrices"

[parameters]
Omega = {{ default = 12.566370614359172, unit = "rad/s", description = "disc speed (4 pi)" }}
Omega_ref = {{ default = 1.0, unit = "rad/s", description = "reference speed of the matrices" }}
f_ref = {{ default = 1600.0, unit = "Hz", description = "reference frequency of the hysteretic damping D4" }}
mu_ref = {{ default = 0.4, unit = "-", description = "friction coefficient the matrices were built with (assumed)" }}

[friction]
coefficient = "mu"

[matrices]
{matrices}

[symmetry]
symmetric = ["M1", "D1", "DR", "D4", "K1", "KG"]
skew = ["DG"]
tolerance = 1e-12

[assembly]
M = "M1"
D = "D1 - DR + (mu/mu_ref)*(Omega_ref/Omega)*DR + (Omega/Omega_ref)*DG + D4/(6.283185307179586*f_ref)"
K = "K1 + (mu/mu_ref)*KR + ((Omega/Omega_ref)**2 - 1)*KG"

[analysis]
region = [{region}]
assumptions = [
  "KR and DR hold Coulomb friction at the coefficient mu_ref the matrices were built with (not stated by the source).",
  "mu_ref = 0.4 is assumed; mu scales the whole friction term (KR, DR*Omega_ref/Omega) by mu/mu_ref.",
]
sensitivity = {{ mu_ref = [0.3, 0.5] }}

[[validity]]
condition = "Omega > 0"
reason = "disc at rest (Omega <= 0)"
"""

MODEL = """\
# M0 with Coulomb friction: the law is the shipped file coulomb.toml, named by its name
# (resolved among modelgen's shipped model files when no file of that name lies beside this one).
[model]
name = "m0_coulomb"
title = "M0 disc brake with Coulomb friction"
mechanics = "m0_mechanics.toml"
friction = "{law}"
"""


def locate() -> Path | None:
    """A folder with the M0 matrix files, or None (see module doc)."""
    candidates = []
    if os.environ.get("MODELGEN_M0_DIR"):
        candidates.append(Path(os.environ["MODELGEN_M0_DIR"]))
    root = paths.checkout_root()
    if root is not None:
        candidates.append(root.parent / "shared" / "brake-fe" / "m0")
    candidates.append(Path("/work/shared/brake-fe/m0"))
    for folder in candidates:
        if all((folder / ref.split(":")[0]).is_file() for ref in FILES.values()):
            return folder.resolve()
    return None


def write_model(matrix_dir: Path, out_dir: Path) -> Path:
    """Write ``m0_mechanics.toml`` and ``m0_coulomb.toml`` into ``out_dir``; returns the model file."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    matrices = "\n".join(f'{name} = "{(Path(matrix_dir) / ref.split(":")[0]).as_posix()}:{ref.split(":")[1]}"'
                         for name, ref in FILES.items())
    (out_dir / "m0_mechanics.toml").write_text(MECHANICS.format(matrices=matrices,
                                                                region=", ".join(map(str, REGION))))
    model = out_dir / "m0_coulomb.toml"
    model.write_text(MODEL.format(law="coulomb.toml"))
    return model
