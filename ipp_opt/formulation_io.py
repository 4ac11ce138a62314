"""Formulations as TOML tables of parts, and back.

A formulation is written as the table ``[formulation]``: its ``kind`` (``"adaptive"``,
:class:`~ipp_opt.planning.planner.Formulation`, or ``"lawnmower"``,
:class:`~ipp_opt.planning.coverage.Lawnmower`), its plain fields as keys, and each part
as a nested table with its own ``kind`` and the part's fields::

    [formulation]
    name = "my-global"             # the label in results
    base = "information-global"    # optional: a named formulation to start from
    objective = "information"      # a part may be given by its kind alone
    horizon = 7
    [formulation.optimiser]
    kind = "cmaes"
    popsize = 12
    [formulation.timing]
    kind = "nlp"

Nothing here knows a part's fields: a **registry of part kinds** maps each ``kind`` name
of a group (``objective``, ``optimiser``, ...) to its class (:func:`register_part`), and a
part is written as the table of its dataclass fields (or, for a class that is not a
dataclass, its constructor's parameters read back from the attributes of the same name),
so the format follows the classes when they gain or lose fields.  Values are converted by
the fields' annotations (``float``, ``int``, ``bool``, ``str``, ``tuple[...]``); TOML has
no null, so ``"none"`` stands for ``None`` in a field that may be ``None``, and a part
that may be absent (no optimiser, no refinement) is written ``kind = "none"`` (the timing
part's is ``"ramp"``: the velocity ramp, uniformly scaled).

:func:`to_table` writes every field, defaults included (a *resolved* table);
:func:`from_table` reads one back (``from_table(to_table(f))`` is ``f``), starting from
``base`` (a named formulation) or the classes' defaults: a part table without ``kind``,
or with the starting part's kind, changes only the keys it gives; one with another kind
is that kind's defaults and the keys given.  Every problem is one ``ValueError`` naming
the dotted key (``formulation.optimiser.popsize: must be an integer >= 2, got -3``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ipp_opt.planning.acceptance import (
    OLD_CHECKS,
    BestTotal,
    Dominance,
    EveryImage,
    HoldOut,
    HopsContinuation,
    PlanContinuation,
    PlanEnds,
    ReplanDraws,
    Rollout,
    Shrink,
)
from ipp_opt.planning.cmaes import CMAES
from ipp_opt.planning.coverage import Lawnmower
from ipp_opt.planning.flyable import NLPTiming, Repairs
from ipp_opt.planning.lattice import FootprintLattice, Lattice
from ipp_opt.planning.objectives import Classification, Information, TimeVarying
from ipp_opt.planning.planner import Formulation, ToppraCheck
from ipp_opt.planning.refine import SurrogateRefinement
from ipp_opt.planning.saturation import PaceGate, Saturation
from ipp_opt.planning.terminal import NextImage
from ipp_opt.trajectory import ClosedFormMinSnap

__all__ = [
    "PartKind",
    "digest",
    "dumps",
    "from_table",
    "kinds",
    "load",
    "load_scenario",
    "loads",
    "none_kind",
    "nullable_groups",
    "part_keys",
    "register_part",
    "register_slot",
    "same",
    "to_table",
]

TABLE = "formulation"  # the table's name in a file
NONE = "none"  # None in a field that may be None; the kind of an absent part
META_KEYS = ("base", "description")  # keys of [formulation] that are not fields
GROUPS = (
    "formulation",
    "objective",
    "optimiser",
    "acceptance",
    "continuation",
    "verdict",
    "checks",
    "candidates",
    "timing",
    "refine",
    "terminal",
    "generator",
    "retimer",
    "lattice",
    "repairs",
    "gate",
)
"""The groups of part kinds shipped; :func:`register_part` may open more."""

_NONE_KINDS = {"timing": "ramp"}  # the name of an absent part, where it is not "none"
_MISSING = dataclasses.MISSING


@dataclass(frozen=True)
class PartKind:
    """One ``kind`` of a group: ``cls`` builds it from the table's keys (its fields);
    with ``factory`` the part *is* the class, called later by the planner (a terminal
    value is a factory of the lattice points: ``terminal=NextImage``), and has no keys."""

    group: str
    kind: str
    cls: type
    factory: bool = False


_KINDS: dict[str, dict[str, PartKind]] = {}
_SLOTS: dict[tuple[type, str], tuple[str, bool]] = {}


def register_part(group: str, kind: str, cls: type, *, factory: bool = False) -> None:
    """Make ``cls`` the part of kind ``kind`` in ``group`` (e.g. ``"objective"``), so
    tables can name it and :func:`to_table` can write it.  Its keys are its dataclass
    fields (or constructor parameters); registering the same class again under the same
    name does nothing."""
    if not isinstance(group, str) or not re.fullmatch(r"[a-z][a-z0-9_-]*", group):
        raise ValueError(f"part group must be a lower-case name, got {group!r}")
    if not isinstance(kind, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._+-]*", kind):
        raise ValueError(f"part kind must be a name (letters, digits, . _ + -), got {kind!r}")
    if not isinstance(cls, type):
        raise ValueError(f"part {group}.{kind} must be a class, got {cls!r}")
    table = _KINDS.setdefault(group, {})
    old = table.get(kind)
    if old is not None:
        if old.cls is cls and old.factory == factory:
            return
        raise ValueError(f"{group} kind {kind!r} is already registered ({_qualname(old.cls)})")
    if kind == none_kind(group):
        raise ValueError(f"{group} kind {kind!r} is reserved for an absent part")
    for other in table.values():
        if other.cls is cls:
            raise ValueError(f"{_qualname(cls)} is already the {group} kind {other.kind!r}")
    table[kind] = PartKind(group, kind, cls, factory)


def register_slot(cls: type, field: str, group: str, nullable: bool = False) -> None:
    """Declare that the field ``field`` of the part class ``cls`` holds a part of
    ``group`` (``nullable``: or ``None``).  Needed only where the field's default is not
    already such a part (e.g. a default of ``None``)."""
    _SLOTS[(cls, field)] = (group, bool(nullable))


def kinds(group: str | None = None) -> dict:
    """``{group: {kind: PartKind}}``, or one group's ``{kind: PartKind}``."""
    if group is None:
        return {g: dict(k) for g, k in _KINDS.items()}
    return dict(_KINDS.get(group, {}))


def part_keys(cls) -> list:
    """The keys of a part class, in order (each with ``name``, ``annotation``, ``default``):
    its init fields if it is a dataclass, else its constructor's parameters."""
    return _fields(cls)


def nullable_groups() -> set[str]:
    """The groups of the parts a :class:`Formulation` may go without (``kind = "none"``,
    the timing's ``"ramp"``)."""
    return {g for (cls, _), (g, nullable) in _SLOTS.items() if nullable and cls is Formulation}


def none_kind(group: str) -> str:
    """The kind name of an absent part of ``group`` (``"none"``; ``"ramp"`` for timing)."""
    return _NONE_KINDS.get(group, NONE)


for _group, _kind, _cls, _factory in (
    ("formulation", "adaptive", Formulation, False),
    ("formulation", "lawnmower", Lawnmower, False),
    ("objective", "information", Information, False),
    ("objective", "classification", Classification, False),
    ("objective", "time-varying", TimeVarying, False),
    ("optimiser", "cmaes", CMAES, False),
    ("acceptance", "replan-draws", ReplanDraws, False),
    ("acceptance", "hold-out", HoldOut, False),
    ("acceptance", "rollout", Rollout, False),
    ("acceptance", "saturation", Saturation, False),
    ("gate", "pace", PaceGate, False),
    ("continuation", "hops", HopsContinuation, False),
    ("continuation", "plans", PlanContinuation, False),
    ("verdict", "best-total", BestTotal, False),
    ("verdict", "dominance", Dominance, False),
    ("checks", "plan-ends", PlanEnds, False),
    ("checks", "every-image", EveryImage, False),
    ("candidates", "shrink", Shrink, False),
    ("timing", "nlp", NLPTiming, False),
    ("refine", "surrogate", SurrogateRefinement, False),
    ("terminal", "next-image", NextImage, True),
    ("generator", "minsnap", ClosedFormMinSnap, False),
    ("retimer", "toppra", ToppraCheck, False),
    ("lattice", "multiresolution", Lattice, False),
    ("lattice", "footprint", FootprintLattice, False),
    ("repairs", "standard", Repairs, False),
):
    register_part(_group, _kind, _cls, factory=_factory)
for _field, _group, _nullable in (
    ("objective", "objective", False),
    ("optimiser", "optimiser", True),
    ("generator", "generator", False),
    ("retimer", "retimer", True),
    ("lattice", "lattice", False),
    ("acceptance", "acceptance", False),
    ("refine", "refine", True),
    ("terminal", "terminal", True),
    ("timing", "timing", True),
    ("repairs", "repairs", False),
    ("gate", "gate", True),
):
    register_slot(Formulation, _field, _group, _nullable)
register_slot(Lawnmower, "generator", "generator")
register_slot(TimeVarying, "information", "objective")
register_slot(TimeVarying, "classification", "objective")
register_slot(Rollout, "value", "objective", nullable=True)
register_slot(Rollout, "candidates", "candidates", nullable=True)
register_slot(Saturation, "saturated", "acceptance")
register_slot(PaceGate, "saturated", "optimiser", nullable=True)
register_slot(Saturation, "unsaturated", "acceptance")


# ---------------------------------------------------------------------- old keys

OLD_ROLLOUT_KEYS = ("confidence", "dominance", "shrink", "checks")
"""Keys of the rollout table before it was composed of parts (still read)."""


def _old_rollout_keys(table: dict, start, path: str) -> dict:
    """A rollout table with the old keys (``confidence``, ``dominance = true``,
    ``shrink = [...]``, ``checks``; ``continuation = "plans"`` is the new form too) as
    its ``verdict`` and ``candidates`` tables: the old keys given, the others as
    ``start`` (a :class:`Rollout`, or ``None``: the defaults) has them."""
    old = [k for k in OLD_ROLLOUT_KEYS if k in table]
    if not old:
        return table
    for new in ("verdict", "candidates"):
        if new in table:
            raise ValueError(
                f"{path}.{old[0]}: an old key of the rollout, not allowed with {path}.{new} "
                f"(give it in the [{path}.verdict] or [{path}.candidates] table)"
            )
    start = Rollout() if start is None else start
    verdict, shrink = start.verdict, start.candidates
    if type(verdict) not in (BestTotal, Dominance) or type(shrink) not in (Shrink, type(None)):
        raise ValueError(
            f"{path}.{old[0]}: an old key of the rollout, which cannot change a "
            f"{type(verdict).__name__} verdict; give the [{path}.verdict] table"
        )
    dominance = table.pop("dominance", isinstance(verdict, Dominance))
    if not isinstance(dominance, bool):
        raise ValueError(f"{path}.dominance: must be true or false, got {_show(dominance)}")
    checks = "plan-ends"  # the start's, if it has dominance checks
    if isinstance(verdict, Dominance):
        checks = _kind_of("checks", verdict.checks, f"{path}.verdict.checks", False).kind
    checks = table.pop("checks", checks)
    if not isinstance(checks, str):
        raise ValueError(f"{path}.checks: must be a string, got {_show(checks)}")
    checks = OLD_CHECKS.get(checks, checks)  # its old spelling
    if not dominance and checks != "plan-ends":
        raise ValueError(f"{path}.checks: {checks!r} needs {path}.dominance = true")
    confidence = table.pop("confidence", _plain_out(verdict.confidence, path))
    _old_key_check(BestTotal, None if confidence == NONE else confidence, f"{path}.confidence")
    fractions = table.pop("shrink", list(shrink.fractions) if shrink is not None else [])
    if not isinstance(fractions, list):
        raise ValueError(f"{path}.shrink: must be an array, got {_show(fractions)}")
    if fractions:
        _old_key_check(Shrink, tuple(fractions), f"{path}.shrink")
    if fractions and not dominance:
        raise ValueError(f"{path}.shrink: {_show(fractions)} needs {path}.dominance = true")
    table["verdict"] = {
        "kind": "dominance" if dominance else "best-total",
        "confidence": confidence,
        **({"checks": checks} if dominance else {}),
    }
    table["candidates"] = {"kind": "shrink", "fractions": fractions} if fractions else NONE
    return table


def _old_key_check(cls, value, path: str) -> None:
    """``cls(value)``'s error, if any, as one line naming the old key ``path``."""
    try:
        cls(value)
    except (ValueError, TypeError) as exc:
        text = re.sub(r"^[\w.-]+ (?=must)", "", " ".join(str(exc).split()))
        raise ValueError(f"{path}: {text}") from None


_OLD_KEYS = {Rollout: _old_rollout_keys}


# ------------------------------------------------------------------------------ fields


@dataclass(frozen=True)
class _Field:
    name: str
    annotation: str
    default: object  # _MISSING when required


def _qualname(cls) -> str:
    return f"{getattr(cls, '__module__', '?')}.{getattr(cls, '__qualname__', repr(cls))}"


def _annotation(a) -> str:
    if a is inspect.Parameter.empty or a is None:
        return ""
    return a if isinstance(a, str) else getattr(a, "__name__", str(a))


def _fields(cls) -> list[_Field]:
    """The keys of a part class: its init fields, or its constructor's parameters."""
    if dataclasses.is_dataclass(cls):
        out = []
        for f in dataclasses.fields(cls):
            if not f.init:
                continue
            if f.default is not _MISSING:
                default = f.default
            elif f.default_factory is not _MISSING:
                default = f.default_factory()
            else:
                default = _MISSING
            out.append(_Field(f.name, _annotation(f.type), default))
        return out
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):
        raise ValueError(f"the parameters of {_qualname(cls)} cannot be read") from None
    out = []
    for p in sig.parameters.values():
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        default = _MISSING if p.default is p.empty else p.default
        out.append(_Field(p.name, _annotation(p.annotation), default))
    return out


def _slot(cls, f: _Field) -> tuple[str, bool] | None:
    """``(group, nullable)`` if the field ``f`` of ``cls`` holds a part."""
    if (cls, f.name) in _SLOTS:
        return _SLOTS[(cls, f.name)]
    kind = _registered(f.default)
    if kind is not None:
        return kind.group, "None" in f.annotation
    return None


def _registered(value) -> PartKind | None:
    """The registered kind of ``value``, in any group, or None."""
    for group in _KINDS.values():
        for k in group.values():
            if (value is k.cls) if k.factory else (type(value) is k.cls):
                return k
    return None


def _kind_of(group: str, value, path: str, nullable: bool) -> PartKind | None:
    """The registered kind of the part ``value`` of ``group`` (None for an absent one)."""
    if value is None:
        if nullable:
            return None
        raise ValueError(f"{path}: a {group} is required here, got None")
    for k in _KINDS.get(group, {}).values():
        if (value is k.cls) if k.factory else (type(value) is k.cls):
            return k
    what = value if isinstance(value, type) else type(value)
    raise ValueError(
        f"{path}: {_qualname(what)} is not a registered {group} kind; register it with "
        f"formulations.register_part({group!r}, KIND, {getattr(what, '__name__', what)})"
    )


# ----------------------------------------------------------------------------- writing


def to_table(obj, path: str = TABLE) -> dict:
    """The resolved table of the formulation (or any registered part) ``obj``: its
    ``kind``, then every field (defaults included), each part a nested table with its own
    ``kind``."""
    kind = _registered(obj)
    return _part_out(obj, "formulation" if kind is None else kind.group, path, nullable=False)


def _part_out(value, group: str, path: str, nullable: bool) -> dict:
    kind = _kind_of(group, value, path, nullable)
    if kind is None:
        return {"kind": none_kind(group)}
    table: dict = {"kind": kind.kind}
    if kind.factory:
        return table
    for f in _fields(kind.cls):
        where = f"{path}.{f.name}"
        try:
            v = getattr(value, f.name)
        except AttributeError:
            raise ValueError(
                f"{where}: {_qualname(kind.cls)} takes {f.name!r} but has no attribute of "
                "that name to write"
            ) from None
        slot = _slot(kind.cls, f)
        if slot is not None:
            table[f.name] = _part_out(v, slot[0], where, slot[1])
        elif (k := _registered(v)) is not None:
            table[f.name] = _part_out(v, k.group, where, False)
        else:
            table[f.name] = _plain_out(v, where)
    return table


def _plain_out(value, path: str):
    if value is None:
        return NONE
    if isinstance(value, bool | str):
        return value
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value)
    if isinstance(value, tuple | list | np.ndarray):
        return [_plain_out(v, f"{path}[{i}]") for i, v in enumerate(value)]
    raise ValueError(
        f"{path}: a {type(value).__name__} cannot be written as TOML (register its class "
        "as a part kind, or use numbers, strings, booleans and arrays)"
    )


def dumps(obj, description: str | None = None) -> str:
    """The formulation ``obj`` as TOML text, its resolved table under ``[formulation]``
    (``description``: a comment line first)."""
    lines = [] if description is None else [f"# {' '.join(str(description).split())}"]
    _write_table(lines, [TABLE], to_table(obj))
    return "\n".join(lines) + "\n"


def digest(obj) -> str:
    """SHA-256 (hex) of :func:`dumps` of ``obj``: equal exactly when the parts are."""
    return hashlib.sha256(dumps(obj).encode()).hexdigest()


def same(a, b) -> bool:
    """Whether two formulations are made of the same parts (their resolved tables are
    equal)."""
    return to_table(a) == to_table(b)


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _key(k: str) -> str:
    return k if _BARE_KEY.fullmatch(k) else _string(k)


def _string(s: str) -> str:
    # JSON's escapes are TOML's basic-string escapes; DEL must be escaped in TOML
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)  # the shortest text that reads back as the same float
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise ValueError(f"cannot write {v!r} ({type(v).__name__}) as TOML")


def _write_table(lines: list[str], path: list[str], table: dict) -> None:
    if lines:
        lines.append("")
    lines.append("[" + ".".join(_key(p) for p in path) + "]")
    subs = []
    for k, v in table.items():
        if isinstance(v, dict):
            subs.append((k, v))
        else:
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in subs:
        _write_table(lines, [*path, k], v)


def dumps_document(data: dict) -> str:
    """Any TOML document ``data`` (as :mod:`tomllib` reads it) back as TOML text, every
    top-level key on one line (tables inline)."""
    return "".join(f"{_key(k)} = {_value(v)}\n" for k, v in data.items())


# ----------------------------------------------------------------------------- reading


def _show(value) -> str:
    return f"{value!r} ({type(value).__name__})"


def load(path, lookup=None):
    """The formulation in the ``[formulation]`` table of the TOML file ``path`` (a file
    of its own or a scenario file; other top-level keys are not read); ``lookup`` finds
    a ``base`` by name (see :func:`from_table`)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ValueError(f"formulation file {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"formulation file {str(path)!r} cannot be read: {exc}") from None
    return loads(text, source=str(path), lookup=lookup)


def load_scenario(path):
    """The :class:`~ipp_opt.scenario.Scenario` in the TOML file ``path``, which may also
    hold a ``[formulation]`` table (not read here: see :func:`load`)."""
    from ipp_opt import scenario_io

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        data = {}  # the scenario reader says what is wrong, as it always did
    if TABLE not in data:
        return scenario_io.load(path)

    rest = {k: v for k, v in data.items() if k != TABLE}
    return scenario_io.loads(dumps_document(rest), base_dir=path.parent, source=str(path))


def loads(text: str, source: str = "<formulation>", lookup=None):
    """The formulation in the ``[formulation]`` table of the TOML ``text``; errors name
    ``source`` and the key."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{source}: not valid TOML: {exc}") from None
    if TABLE not in data:
        raise ValueError(f"{source}: no [{TABLE}] table")
    try:
        return from_table(data[TABLE], lookup=lookup)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None


def from_table(table, path: str = TABLE, lookup=None):
    """The formulation of a ``[formulation]`` table (a dict as :mod:`tomllib` reads it).

    ``base`` names the formulation to start from, looked up with ``lookup(name)`` (the
    registry's ``formulations.get``, which passes itself: this module sits below the
    registry and does not import it); ``description`` is not read here (catalogue
    entries carry their one-line description in it).  ``name`` is required."""
    if not isinstance(table, dict):
        raise ValueError(f"{path}: must be a table, got {_show(table)}")
    table = dict(table)
    base = table.pop("base", None)
    description = table.pop("description", None)
    if description is not None and not isinstance(description, str):
        raise ValueError(f"{path}.description: must be a string, got {_show(description)}")
    start = _MISSING
    if base is not None:
        if not isinstance(base, str):
            raise ValueError(f"{path}.base: must be a formulation name, got {_show(base)}")
        if lookup is None:
            raise ValueError(
                f"{path}.base: {base!r} needs the registry to look it up (read the file "
                "with formulations.from_file)"
            )
        try:
            start = lookup(base)
        except ValueError as exc:
            raise ValueError(f"{path}.base: {exc}") from None
    kind = _kind_in(table, "formulation", path, start, nullable=False)
    names = {f.name for f in _fields(kind.cls)}
    if "name" in names and "name" not in table:
        raise ValueError(f"{path}.name: missing (the formulation's label in results)")
    return _build(kind, table, path, start)


def _kind_in(table: dict, group: str, path: str, start, nullable: bool):
    """The kind a part table asks for (popping ``kind``): its own, else ``start``'s, else
    the group's first."""
    name = table.pop("kind", None)
    known = _KINDS.get(group, {})
    choices = [*known, *([none_kind(group)] if nullable else [])]
    if name is None:
        if start is not _MISSING:
            return _kind_of(group, start, path, nullable=True) or _NoneKind(group)
        if not known:
            raise ValueError(f"{path}.kind: missing; no {group} kinds are registered")
        return next(iter(known.values()))
    if not isinstance(name, str):
        raise ValueError(f"{path}.kind: must be a string, got {_show(name)}")
    if nullable and name == none_kind(group):
        return _NoneKind(group)
    if name not in known:
        if name == none_kind(group):
            raise ValueError(
                f"{path}.kind: {name!r} is not allowed here (the {group} is required); "
                f"choose one of: {', '.join(choices)}"
            )
        raise ValueError(
            f"{path}.kind: unknown {group} kind {name!r}; choose one of: {', '.join(choices)}"
        )
    return known[name]


@dataclass(frozen=True)
class _NoneKind:
    group: str


def _part_in(raw, group: str, path: str, start, nullable: bool):
    """A part from a table (or a kind name alone), starting from ``start`` when it is of
    the same kind."""
    if isinstance(raw, str):
        table = {"kind": raw}
    elif isinstance(raw, dict):
        table = dict(raw)
    else:
        choices = [*_KINDS.get(group, {}), *([none_kind(group)] if nullable else [])]
        raise ValueError(
            f"{path}: must be a table or a {group} kind ({', '.join(choices)}), got {_show(raw)}"
        )
    kind = _kind_in(table, group, path, start, nullable)
    if isinstance(kind, _NoneKind):
        if table:
            key = next(iter(table))
            raise ValueError(f"{path}.{key}: unknown key; a {none_kind(group)!r} {group} has none")
        return None
    return _build(kind, table, path, start)


def _build(kind: PartKind, table: dict, path: str, start):
    """Build ``kind`` from the keys of ``table`` (``kind`` and meta keys removed), the
    others from ``start`` if it is of this kind, else from the class's defaults."""
    if kind.factory:
        if table:
            key = next(iter(table))
            raise ValueError(f"{path}.{key}: unknown key; the {kind.group} {kind.kind!r} has none")
        return kind.cls
    fields = _fields(kind.cls)
    by_name = {f.name: f for f in fields}
    same_kind = start is not _MISSING and start is not None and type(start) is kind.cls
    if kind.cls in _OLD_KEYS:  # keys of an older form of the class, read as the new
        table = _OLD_KEYS[kind.cls](table, start if same_kind else None, path)
    for key in table:
        if key not in by_name:
            expected = ["kind", *by_name] + (list(META_KEYS) if kind.group == "formulation" else [])
            raise ValueError(f"{path}.{key}: unknown key; expected one of: {', '.join(expected)}")
    kwargs = {}
    for f in fields:
        where = f"{path}.{f.name}"
        inherited = getattr(start, f.name) if same_kind else f.default
        if f.name not in table:
            if inherited is _MISSING:
                raise ValueError(f"{where}: missing (the {kind.group} {kind.kind!r} needs it)")
            kwargs[f.name] = inherited
            continue
        raw = table[f.name]
        slot = _slot(kind.cls, f)
        if slot is None and isinstance(raw, dict) and "kind" in raw:
            slot = _group_of_kind(raw["kind"], where)
        if slot is not None:
            kwargs[f.name] = _part_in(raw, slot[0], where, inherited, slot[1])
        else:
            kwargs[f.name] = _plain_in(raw, f, where)
    return _construct(kind, kwargs, [k for k in table if k in by_name], path, start, same_kind)


def _group_of_kind(name, path: str) -> tuple[str, bool]:
    groups = [g for g, ks in _KINDS.items() if name in ks]
    if len(groups) != 1:
        raise ValueError(
            f"{path}.kind: {name!r} is "
            + (
                "no registered part kind"
                if not groups
                else f"a kind of several groups ({', '.join(groups)})"
            )  # fmt: skip
        )
    return groups[0], False


def _construct(kind: PartKind, kwargs: dict, given: list, path: str, start, same_kind: bool):
    """``kind.cls(**kwargs)``; its error names the key at fault: the first given key that
    fails alone (the others as they would be without the table)."""
    try:
        return kind.cls(**kwargs)
    except (ValueError, TypeError) as exc:
        message = " ".join(str(exc).split())
        plain = {
            f.name: (getattr(start, f.name) if same_kind else f.default) for f in _fields(kind.cls)
        }
        plain = {k: v for k, v in plain.items() if v is not _MISSING}
        for key in given:
            try:
                kind.cls(**{**plain, key: kwargs[key]})
            except (ValueError, TypeError) as alone:  # this key is wrong by itself
                text = " ".join(str(alone).split())
                m = re.match(rf"^(?:[\w-]+\.)*{re.escape(key)}((?:\[\d+\])?)\s+(.*)$", text)
                if m:
                    raise ValueError(f"{path}.{key}{m.group(1)}: {m.group(2)}") from None
                raise ValueError(f"{path}.{key}: {text}") from None
            except Exception:  # noqa: BLE001 - not this key's fault alone
                continue
        raise ValueError(f"{path}: {message}") from None


_OPTIONAL = re.compile(r"^(?:Optional\[(.*)\]|(.*?)\s*\|\s*None|None\s*\|\s*(.*))$")


def _plain_in(raw, f: _Field, path: str):
    """A TOML value for the field ``f``, converted by its annotation."""
    return _convert(raw, f.annotation.strip(), f.default, path)


def _convert(raw, annotation: str, default, path: str):
    m = _OPTIONAL.match(annotation)
    optional = bool(m) or annotation in ("", "object", "Any", "typing.Any")
    core = next((g for g in m.groups() if g is not None), "").strip() if m else annotation
    if optional and raw == NONE:
        return None
    if (
        core in ("", "object", "Any", "typing.Any")
        and default is not None
        and default is not _MISSING
    ):
        core = type(default).__name__  # no useful annotation: the default's type
    if core == "float":
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ValueError(f"{path}: must be a number, got {_show(raw)}")
        return float(raw)
    if core == "int":
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise ValueError(f"{path}: must be an integer, got {_show(raw)}")
        return raw
    if core == "bool":
        if not isinstance(raw, bool):
            raise ValueError(f"{path}: must be true or false, got {_show(raw)}")
        return raw
    if core == "str":
        if not isinstance(raw, str):
            raise ValueError(f"{path}: must be a string, got {_show(raw)}")
        return raw
    if core.startswith(("tuple", "list", "Sequence")) or "ndarray" in core:
        if not isinstance(raw, list):
            raise ValueError(f"{path}: must be an array, got {_show(raw)}")
        inner = re.fullmatch(r"\w+\[(.*)\]", core)
        parts = [p.strip() for p in inner.group(1).split(",")] if inner else []
        if "ndarray" in core:
            parts = ["float", "..."]
        if len(parts) == 2 and parts[1] == "...":
            types = [parts[0]] * len(raw)
        elif parts and len(parts) == len(raw):
            types = parts
        else:
            types = [""] * len(raw)
        out = tuple(_convert(v, t, _MISSING, f"{path}[{i}]") for i, (v, t) in enumerate(
            zip(raw, types, strict=True)))  # fmt: skip
        return np.array(out, dtype=float) if "ndarray" in core else out
    return _generic(raw, path)


def _generic(raw, path: str):
    if isinstance(raw, list):
        return tuple(_generic(v, f"{path}[{i}]") for i, v in enumerate(raw))
    if isinstance(raw, dict):
        raise ValueError(f"{path}: must not be a table (a part table needs its kind)")
    return raw
