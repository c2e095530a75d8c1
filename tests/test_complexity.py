"""No function of the package is graded worse than C by radon (cyclomatic complexity at most 20).

ruff's C901 (``[tool.ruff.lint.mccabe] max-complexity`` in pyproject.toml) bounds the same
measure more tightly in CI; radon also counts boolean operators, so both are checked.
"""

from pathlib import Path

from radon.complexity import cc_rank, cc_visit

import modelgen

ROOT = Path(modelgen.__file__).parent


def test_no_block_is_graded_worse_than_c():
    worse = []
    for path in sorted(ROOT.rglob("*.py")):
        if "generated" in path.relative_to(ROOT).parts:
            continue
        for block in cc_visit(path.read_text(encoding="utf-8")):
            for item in [block, *getattr(block, "closures", []), *getattr(block, "methods", [])]:
                if cc_rank(item.complexity) not in "ABC":
                    worse.append(f"{path.relative_to(ROOT)}:{item.lineno} {item.name} {item.complexity}")
    assert worse == []


def test_the_check_sees_a_complex_function():
    branches = "\n".join(f"    if x == {i}:\n        return {i}" for i in range(25))
    (block,) = cc_visit(f"def f(x):\n{branches}\n    return -1\n")
    assert cc_rank(block.complexity) not in "ABC"
