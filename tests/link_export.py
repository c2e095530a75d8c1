"""A LINK-like rig export for the reader's tests: metadata lines, a header, a units row,
semicolons, decimal commas, the speed in km/h, read through ``tests/data/link_profile.toml``."""

from pathlib import Path

#: the reading profile's text
LINK = (Path(__file__).parent / "data" / "link_profile.toml").read_text(encoding="utf-8")


def write_link(path, rows, blank_after=()):
    """``rows`` (n, 6): time [s], application id, COF, temperature [°C], normal force [N],
    speed [m/s], written to ``path`` as the export; a blank line after each data row index of
    ``blank_after``. Returns ``path``."""
    lines = ["LINK M2800 export", "Program: AK Master", "Section: 5 Fade", "", "Zeit;Nr;Reibwert;Temp;Fn;v",
             "s;-;-;°C;N;km/h"]
    for i, r in enumerate(rows):
        lines.append(";".join([f"{r[0]:.4f}", str(int(r[1]))] + [f"{x:.6g}" for x in r[2:5]]
                              + [f"{r[5] * 3.6:.6g}"]).replace(".", ","))
        if i in blank_after:
            lines.append("")
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
