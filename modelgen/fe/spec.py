"""Matrix mechanics files (``[mechanics] kind = "matrices"``) and the models that compose them.

A matrix mechanics file describes a linearised structure by FE matrices (see
``docs/fe.md``)::

    [mechanics]   name, title, kind = "matrices"
    [parameters]  as in every model file
    [definitions] scalar shorthands (parameters, earlier definitions, the coefficient)
    [matrices]    name = "file.mat:variable" | "file.mtx" | "file.npz" | "file.npz:member" | "file.npy"
    [symmetry]    symmetric = [...], skew = [...], tolerance = 1e-10   (optional checks);
                  triangle = [...] (files storing one triangle of a symmetric matrix: mirrored);
                  triangular = [...] (matrices triangular as written: not taken for one triangle)
    [assembly]    M, D, K: expressions affine in the matrices
    [friction]    coefficient = "mu"; force = affine vector expression (df/dmu, optional)
    [contact.Q]   value (operating point), displacement, velocity (row vectors; optional)
    [analysis]    region = [re_lo, re_hi, im_lo, im_hi] (default region); ranges = { name = [lo, hi] }
                  (the study's aleatory operating ranges); assumptions = ["...", ...] (shown in reports);
                  sensitivity = { name = [v1, v2, ...] } (the study's P(stable) re-evaluated with
                  an assumed parameter at each value)
    [[validity]]  conditions on parameters, definitions, the coefficient and contact values

The composed model file is the same ``[model]`` file as for symbolic mechanics.
This module checks names, expressions and affinity; the matrices themselves are read
and checked by :mod:`modelgen.fe.system`. Every mistake is one :class:`ModelFileError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from ..symbolic import expressions
from ..errors import ModelFileError
from ..symbolic.spec import (
    Condition,
    LawSpec,
    ModelFile,
    ModelSpec,
    Parameter,
    Quantity,
    check_law_inputs,
    check_law_names,
    compose,
    declare,
    read_toml,
)
from . import affine

KIND = "matrices"
ASSEMBLY_KEYS = ("M", "D", "K")
DEFAULT_SYMMETRY_TOLERANCE = 1e-10
#: at most this many alternative values per ``[analysis] sensitivity`` parameter
MAX_SENSITIVITY_VALUES = 9


@dataclass(frozen=True)
class Affine:
    """An affine matrix (or vector) expression: ``terms`` matrix name -> coefficient tree."""

    text: str
    terms: dict


@dataclass(frozen=True)
class ContactQuantity:
    """A contact quantity ``Q``: operating value ``value`` (scalar tree) and its perturbation
    ``δQ = displacement·x + velocity·ẋ`` (row vectors, each an :class:`Affine` or None)."""

    name: str
    value: tuple
    value_text: str
    displacement: Affine | None
    velocity: Affine | None
    unit: str = ""
    description: str = ""


@dataclass(frozen=True)
class MatrixMechanicsSpec:
    name: str
    title: str
    path: Path
    parameters: dict[str, Parameter]
    definitions: dict[str, Quantity]
    matrices: dict[str, str]
    symmetric: tuple[str, ...]
    skew: tuple[str, ...]
    symmetry_tolerance: float
    assembly: dict[str, Affine]
    coefficient: str
    force: Affine | None
    contact: dict[str, ContactQuantity]
    validity: tuple[Condition, ...]
    region: tuple[float, float, float, float] | None
    document: dict = field(repr=False, default_factory=dict)
    #: ``[analysis] ranges``: parameter -> (lo, hi), the study's aleatory operating ranges
    ranges: dict = field(default_factory=dict)
    #: ``[analysis] assumptions``: statements the report shows beside the FE results
    assumptions: tuple[str, ...] = ()
    #: ``[analysis] sensitivity``: parameter -> alternative values (tuple of floats) of an
    #: assumed parameter; the study reports P(stable) at each (:mod:`modelgen.fe.study`)
    sensitivity: dict = field(default_factory=dict)
    #: ``[symmetry] triangle``: matrices whose file stores one triangle of a symmetric matrix
    #: (mirrored when read, :func:`modelgen.fe.system.one_triangle`)
    triangle: tuple[str, ...] = ()
    #: ``[symmetry] triangular``: matrices that are triangular as written (not refused as one
    #: triangle of a symmetric matrix)
    triangular: tuple[str, ...] = ()


# --------------------------------------------------------------------------- mechanics


_TOP_KEYS = {"mechanics", "parameters", "definitions", "matrices", "symmetry", "assembly", "friction", "contact",
             "analysis", "validity"}


def read_matrix_mechanics(path: Path) -> MatrixMechanicsSpec:
    """Read and check a matrix mechanics file (see module doc); matrices are not read here."""
    file = ModelFile(path, read_toml(path))
    file.unknown_keys(file.doc, _TOP_KEYS, "")
    head = file.table("mechanics", required=True)
    file.unknown_keys(head, {"name", "title", "description", "reference", "kind"}, "mechanics")
    if head.get("kind") != KIND:
        raise file.fail("mechanics.kind", f"expected {KIND!r} for a matrix mechanics file")
    name = file.ident(file.text(head, "name", "mechanics"), "mechanics.name")
    parameters = file.parameters()
    names = set(parameters)

    friction = file.table("friction")
    file.unknown_keys(friction, {"coefficient", "force"}, "friction")
    coefficient = file.ident(file.text(friction, "coefficient", "friction"), "friction.coefficient")
    declare(file, names, [coefficient], "friction.coefficient")
    definitions = file.definitions("definitions", names, set())
    scalars = set(names)

    matrices = _matrix_table(file, names)
    symmetric, skew, tolerance, triangle, triangular = _symmetry(file, matrices)
    assembly = _assembly(file, scalars, matrices)
    contact = _contact(file, scalars, names, matrices)
    force = None
    if "force" in friction:
        force = _affine(file, friction["force"], "friction.force", scalars | set(contact), matrices)
    region, ranges, assumptions, sensitivity = _analysis(file, parameters)
    validity = file.conditions(scalars | set(contact), set())
    return MatrixMechanicsSpec(name, file.text(head, "title", "mechanics", False, name), path, parameters,
                               definitions, matrices, symmetric, skew, tolerance, assembly, coefficient, force,
                               contact, validity, region, file.doc, ranges, assumptions, sensitivity,
                               triangle, triangular)


def _matrix_table(file: ModelFile, names: set[str]) -> dict[str, str]:
    table = file.table("matrices", required=True)
    if not table:
        raise file.fail("matrices", "declare at least one matrix")
    out = {}
    for mname, reference in table.items():
        where = f"matrices.{mname}"
        file.new_name(mname, where, names, " (parameter, definition or coefficient)")
        if not isinstance(reference, str) or not reference.strip():
            raise file.fail(where, "expected a matrix reference string \"file.mat:variable\", \"file.mtx\", "
                                   "\"file.npz\" or \"file.npz:member\"")
        out[mname] = reference.strip()
    names |= set(out)
    return out


def _symmetry(file: ModelFile, matrices: dict) -> tuple[tuple, tuple, float, tuple, tuple]:
    table = file.table("symmetry")
    file.unknown_keys(table, {"symmetric", "skew", "tolerance", "triangle", "triangular"}, "symmetry")
    lists = []
    for key in ("symmetric", "skew", "triangle", "triangular"):
        value = table.get(key, [])
        if not isinstance(value, list) or not all(isinstance(item, str) for item in value):
            raise file.fail(f"symmetry.{key}", "expected an array of matrix names")
        for item in value:
            if item not in matrices:
                raise file.fail(f"symmetry.{key}", f"unknown matrix {item!r} (matrices: {', '.join(matrices)})")
        lists.append(tuple(value))
    for (a, b), (first, second) in {(0, 1): ("symmetric", "skew"), (1, 2): ("skew", "one triangle of a symmetric "
                                    "matrix (triangle)"), (2, 3): ("one triangle (triangle)", "triangular"),
                                    (0, 3): ("symmetric", "triangular")}.items():
        both = set(lists[a]) & set(lists[b])
        if both:
            raise file.fail("symmetry", f"{sorted(both)[0]!r} is declared both {first} and {second}")
    tolerance = DEFAULT_SYMMETRY_TOLERANCE
    if "tolerance" in table:
        tolerance = file.number(table["tolerance"], "symmetry.tolerance")
        if tolerance < 0:
            raise file.fail("symmetry.tolerance", f"must be >= 0, got {tolerance}")
    return lists[0], lists[1], tolerance, lists[2], lists[3]


def _affine(file: ModelFile, value, where: str, scalars: set[str], matrices: dict) -> Affine:
    if not isinstance(value, str):
        raise file.fail(where, f"expected an expression string, got {type(value).__name__}")
    tree = expressions.parse(value, source=file.source, key=where, names=scalars | set(matrices))
    terms = affine.decompose(tree, set(matrices), source=file.source, key=where, expression=value.strip())
    return Affine(value.strip(), terms)


def _assembly(file: ModelFile, scalars: set[str], matrices: dict) -> dict[str, Affine]:
    table = file.table("assembly", required=True)
    file.unknown_keys(table, set(ASSEMBLY_KEYS), "assembly")
    out = {}
    for key in ASSEMBLY_KEYS:
        if key == "D" and key not in table:
            out[key] = Affine("0", {})
            continue
        if key not in table:
            raise file.fail(f"assembly.{key}", "missing")
        out[key] = _affine(file, table[key], f"assembly.{key}", scalars, matrices)
        if key != "D" and not out[key].terms:
            raise file.fail(f"assembly.{key}", f"{key} must name at least one matrix")
    return out


def _contact(file: ModelFile, scalars: set[str], names: set[str], matrices: dict) -> dict[str, ContactQuantity]:
    out: dict[str, ContactQuantity] = {}
    for qname, entry in file.table("contact").items():
        where = f"contact.{qname}"
        file.new_name(qname, where, names)
        if not isinstance(entry, dict):
            raise file.fail(where, "expected a table {value = ..., displacement = ..., velocity = ...}")
        file.unknown_keys(entry, {"value", "displacement", "velocity", "unit", "description"}, where)
        value_text = file.text(entry, "value", where)
        value = expressions.parse(value_text, source=file.source, key=f"{where}.value", names=scalars | set(out))
        rows = {}
        for part in ("displacement", "velocity"):
            rows[part] = (_affine(file, entry[part], f"{where}.{part}", scalars, matrices)
                          if part in entry else None)
        out[qname] = ContactQuantity(qname, value, value_text, rows["displacement"], rows["velocity"],
                                     *file.unit_and_description(entry, where))
    names |= set(out)
    return out


def _analysis(file: ModelFile, parameters: dict) -> tuple:
    """``[analysis]``: the default region, the study's operating ranges, the assumptions and
    the sensitivity values."""
    table = file.table("analysis")
    file.unknown_keys(table, {"region", "ranges", "assumptions", "sensitivity"}, "analysis")
    region = None
    if "region" in table:
        value = table["region"]
        if not isinstance(value, list) or len(value) != 4:
            raise file.fail("analysis.region", "expected [re_lo, re_hi, im_lo, im_hi] (1/s, rad/s)")
        numbers = tuple(file.number(item, "analysis.region") for item in value)
        region = check_region(numbers, source=file.source, key="analysis.region")
    ranges = {pname: file.interval(value, where)
              for pname, value, where in file.parameter_entries("analysis.ranges", parameters)}
    assumptions = table.get("assumptions", [])
    if not isinstance(assumptions, list) or not all(isinstance(item, str) and item.strip() for item in assumptions):
        raise file.fail("analysis.assumptions", "expected an array of non-empty strings")
    sensitivity = {}
    for pname, value, where in file.parameter_entries("analysis.sensitivity", parameters):
        if not isinstance(value, list) or not 1 <= len(value) <= MAX_SENSITIVITY_VALUES:
            raise file.fail(where, f"expected an array of 1 to {MAX_SENSITIVITY_VALUES} values of {pname!r}")
        values = tuple(file.number(item, where) for item in value)
        if len(set(values)) != len(values):
            raise file.fail(where, f"a value is given twice: {list(values)}")
        sensitivity[pname] = values
    return region, ranges, tuple(item.strip() for item in assumptions), sensitivity


def check_region(region, *, source: str = "region", key: str = "region") -> tuple[float, float, float, float]:
    """A region ``(re_lo, re_hi, im_lo, im_hi)`` as four floats with lo < hi, or a one-line error."""
    def fail(message):
        return ModelFileError(f"key {key!r}: {message}", source=source) if key != "region" else \
            ModelFileError(message, source=source)

    try:
        values = tuple(float(item) for item in region)
    except (TypeError, ValueError):
        raise fail(f"expected (re_lo, re_hi, im_lo, im_hi), got {region!r}") from None
    if len(values) != 4:
        raise fail(f"expected 4 numbers (re_lo, re_hi, im_lo, im_hi), got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise fail(f"bounds must be finite numbers, got {values}")
    if not (values[0] < values[1] and values[2] < values[3]):
        raise fail(f"need re_lo < re_hi and im_lo < im_hi, got {values}")
    return values


# --------------------------------------------------------------------------- composed model


def read_fe_model(path: Path) -> ModelSpec:
    """Read a composed model file whose mechanics are matrices, and its law: a
    :class:`~modelgen.symbolic.spec.ModelSpec` whose ``mechanics`` is a :class:`MatrixMechanicsSpec`."""
    return compose(path, read_matrix_mechanics, _check_composition)


def _check_composition(mechanics: MatrixMechanicsSpec, law: LawSpec) -> None:
    check_law_inputs(law, mechanics.name, mechanics.path.name, list(mechanics.contact), " in [contact]")
    check_law_names(law, mechanics.name, set(mechanics.parameters) | set(mechanics.definitions)
                    | set(mechanics.matrices) | set(mechanics.contact))
    coupled = law_is_coupled(law)
    if coupled and mechanics.force is None:
        raise ModelFileError(f"key 'friction.force': law {law.name!r} {coupled}: give the friction force per unit "
                             "coefficient df/dmu (a column vector expression) so that it couples to the structure",
                             source=str(mechanics.path))
    for qname in law.inputs:
        quantity = mechanics.contact[qname]
        if coupled and quantity.displacement is None and quantity.velocity is None:
            raise ModelFileError(f"key 'contact.{qname}': law {law.name!r} {coupled}: its input {qname!r} needs a "
                                 "displacement or velocity row vector (δQ = displacement·x + velocity·ẋ)",
                                 source=str(mechanics.path))


def law_is_coupled(law: LawSpec) -> str:
    """Why the law's coefficient varies with the motion ("has states ..." / "depends on inputs ..."),
    or "" for a constant coefficient (Coulomb)."""
    if law.states:
        return f"has states ({', '.join(s.name for s in law.states)})"
    used = set()
    pending = set(expressions.names_in(law.coefficient))
    while pending:
        name = pending.pop()
        if name in used:
            continue
        used.add(name)
        if name in law.definitions:
            pending |= expressions.names_in(law.definitions[name].tree)
    inputs = [q for q in law.inputs if q in used]
    return f"has a coefficient depending on inputs ({', '.join(inputs)})" if inputs else ""
