"""The sentence of a friction law with several relaxing steady states (no imports: read by
the symbolic derivation, the study and the report alike)."""

from __future__ import annotations


#: how the closed form picks the root it uses among several relaxing ones (the entry's
#: ``chosen`` says it; an entry without one is the closed form's)
CLOSEST = "of the relaxing roots the one closest to the unloaded position"


def steady_ambiguity(alternatives: list) -> str:
    """One sentence when the law has several relaxing steady states at the operating point
    (``alternatives``: :attr:`modelgen.symbolic.derive.SymbolicModel.steady_alternatives`, the
    one the evaluators use first): which root is used, why, the others with their verdicts, and
    that P(stable) is therefore not determined; "" when the relaxing steady state is unique."""
    if len(alternatives) < 2:
        return ""

    def root(entry):
        states = ", ".join(f"{k} = {v:.6g}" for k, v in entry["states"].items())
        value = entry["max_real"]
        verdict = "stable" if value < 0 else "unstable" if value >= 0 else "no verdict"
        return f"{states} (brake max Re {value:+.3g} 1/s at the defaults, {verdict})"

    used, others = alternatives[0], alternatives[1:]
    return (f"steady state not unique: the friction law relaxes at {len(alternatives)} steady "
            f"states at the operating point; every verdict uses {root(used)}, "
            f"{used.get('chosen', CLOSEST)}; also relaxing: {'; '.join(root(o) for o in others)}. Which "
            "one the brake sits at is not known from the model, so P(stable) is not determined")
