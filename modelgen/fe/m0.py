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
from . import files

FILES = {"M1": "BMLL00.mat:BMLL", "D1": "BDLL00.mat:BDLL", "DG": "BYLL00.mat:BYLL", "DR": "BDIWLL00.mat:BDIWLL",
         "D4": "BHLL00.mat:BHLL", "K1": "BKLL00.mat:BKLL", "KR": "BKQLL00.mat:BKQLL", "KG": "BWLL00.mat:BWLL"}
REGION = (-50.0, 1000.0, 0.0, 40000.0)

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
    (out_dir / "m0_mechanics.toml").write_text(files.render("m0_mechanics.toml.j2", matrices=matrices,
                                                            region=", ".join(map(str, REGION))))
    model = out_dir / "m0_coulomb.toml"
    model.write_text(files.render("m0_model.toml.j2", law="coulomb.toml"))
    return model
