"""Named formulations: the presets, the shipped catalogue, and your own.

A formulation is a frozen dataclass composed of parts
(:class:`ipp_opt.planning.planner.Formulation` or
:class:`ipp_opt.planning.coverage.Lawnmower`), and equally a TOML table of parts
(:mod:`ipp_opt.formulation_io`); names live only here and in the CLI.

- **Presets** (:func:`presets`, ``ipp-opt formulations``): the seed paper's
  configurations, the lawnmower, and the ones the evidence recommends (docs).
- **The catalogue** (:func:`catalogue`, ``ipp-opt formulations --all``): the other
  research variants, one TOML file each in ``formulations/catalogue/`` (package data),
  most of them a preset (``base``) with a part or two replaced.
- **Your own**: :func:`register` a factory by name, :func:`register_part` a part class by
  kind (so tables can name it), from code or from a plugin (:func:`load_plugin`,
  ``ipp-opt --plugin FILE_OR_MODULE``, or the ``ipp_opt.plugins`` entry-point group).

:func:`get` takes any of these names and returns a fresh formulation.

>>> import dataclasses, formulations
>>> from ipp_opt.planning.objectives import Classification
>>> f = dataclasses.replace(formulations.get("information-global"), objective=Classification())
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import sys
from collections.abc import Callable
from importlib import metadata, resources
from pathlib import Path

from ipp_opt import formulation_io
from ipp_opt.formulation_io import register_part
from ipp_opt.planning.acceptance import Rollout, dominance_every
from ipp_opt.planning.cmaes import CMAES
from ipp_opt.planning.coverage import Lawnmower
from ipp_opt.planning.flyable import NLPTiming
from ipp_opt.planning.lattice import FootprintLattice
from ipp_opt.planning.objectives import Classification, Information, TimeVarying
from ipp_opt.planning.planner import Formulation
from ipp_opt.planning.saturation import PaceGate

__all__ = [
    "RECOMMENDED",
    "catalogue",
    "describe",
    "from_file",
    "get",
    "load_entry_points",
    "load_plugin",
    "load_plugins",
    "names",
    "plugins",
    "presets",
    "register",
    "register_part",
    "registered",
]

ENTRY_POINT_GROUP = "ipp_opt.plugins"
CATALOGUE_DIR = "catalogue"
RECOMMENDED = "information-paced-nlp"
"""The formulation ``ipp-opt mission`` and ``make demo`` fly without ``--formulation``
(docs/suite.md has the evidence)."""
TRUST = {"radius": 2.0, "sigma": (1.0, 1.0, 1.0), "popsize": 8, "iterations": 20}
"""CMA-ES within 2 m of the greedy plan, with a quarter of the evaluations."""
IRREGULAR_START_THRESHOLD = 1.3
"""The recommended formulation's start threshold where the field cut the lattice (a
polygon, no-fly zones): below this start pace its gate is open at every replan there
(1 on rectangles; docs/suite.md, "The start threshold", measured on held-out fields)."""

_REGISTRY: dict[str, tuple[Callable[[], object], str]] = {}
_PRESETS: list[str] = []


# ---------------------------------------------------------------------------- catalogue

_CATALOGUE: dict[str, tuple[dict, str]] = {}
_FILES: dict[str, object] = {}
_RESOLVING: list[str] = []


def _catalogue_files() -> dict:
    """``{name: file}`` of the shipped catalogue (the file stems), read once."""
    if not _FILES:
        folder = resources.files(__name__) / CATALOGUE_DIR
        for entry in sorted(folder.iterdir(), key=lambda e: e.name):
            if entry.name.endswith(".toml"):
                _FILES[entry.name[: -len(".toml")]] = entry
    return _FILES


def register(name: str, factory: Callable[[], object], description: str) -> None:
    """Add a named formulation; ``factory()`` must return an object with ``name`` and
    ``plan(...)`` (see docs/formulations.md).  A name is registered once."""
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"a formulation name must be a non-empty string, got {name!r}")
    if name in _REGISTRY or name in _catalogue_files():
        raise ValueError(f"formulation {name!r} is already registered")
    _REGISTRY[name] = (factory, description)


def _preset(name: str, description: str, factory: Callable[[], object]) -> None:
    register(name, factory, description)
    _PRESETS.append(name)


def _adaptive(name: str, objective, optimiser, **parts) -> Callable[[], Formulation]:
    """A factory of ``Formulation(name, objective(), optimiser(), **parts())`` (every part
    made afresh on each call)."""

    def make() -> Formulation:
        return Formulation(
            name=name,
            objective=objective(),
            optimiser=optimiser(),
            **{k: v() for k, v in parts.items()},
        )

    return make


def _dominant_every() -> Rollout:
    return dominance_every(Information())


def _paced_gate() -> PaceGate:
    """The recommended formulation's gate: global CMA-ES at every replan of a mission
    whose start pace is below 1 (below :data:`IRREGULAR_START_THRESHOLD` where the field
    cut the lattice's grid), and in others while the pace says the mission is short of
    time; on saturated maps greedy's plan, or the 2 m trust region where the field cut the
    grid. Where the field cut the grid, its open replans are scored with the velocity ramp
    and flown with the better of the ramp and the timing NLP (docs/suite.md, "The trust
    region where the field cut the lattice", "The start threshold", "The timing of the
    replans the gate opens")."""
    return PaceGate(saturated=CMAES(scope="local", **TRUST), saturated_on="irregular-lattice",
                    irregular_start_threshold=IRREGULAR_START_THRESHOLD,
                    open_timing="both", open_timing_on="irregular-lattice")  # fmt: skip


# the seed paper's study: three objectives with local CMA-ES, three optimisers with the
# time-varying objective; the two other information ones; the evidence-recommended ones
# (docs/planning.md); the lawnmower
for _name, _doc, _factory in (
    ("information-local", "seed: entropy per second, CMA-ES on the intermediate points",
     _adaptive("information-local", Information, lambda: CMAES(scope="local"))),
    ("classification-local", "seed: unclassified cells per second, CMA-ES on intermediates",
     _adaptive("classification-local", Classification, lambda: CMAES(scope="local"))),
    ("time-varying-none", "seed: classification w.p. t/B, else information; greedy only",
     _adaptive("time-varying-none", TimeVarying, lambda: None)),
    ("time-varying-local", "seed: time-varying objective, CMA-ES on the intermediates",
     _adaptive("time-varying-local", TimeVarying, lambda: CMAES(scope="local"))),
    ("time-varying-global", "seed: time-varying objective, CMA-ES on all viewpoints",
     _adaptive("time-varying-global", TimeVarying, lambda: CMAES(scope="global"))),
    ("information-none", "seed: entropy per second, greedy lattice viewpoints only",
     _adaptive("information-none", Information, lambda: None)),
    ("information-global", "seed: entropy per second, CMA-ES on all viewpoints",
     _adaptive("information-global", Information, lambda: CMAES(scope="global"))),
    ("information-none-nlp", "greedy; segment times by the timing NLP (IPOPT)",
     _adaptive("information-none-nlp", Information, lambda: None, timing=NLPTiming)),
    ("information-local-trust-nlp", "CMA-ES within 2 m of the greedy plan; NLP timing",
     _adaptive("information-local-trust-nlp", Information,
               lambda: CMAES(scope="local", **TRUST), timing=NLPTiming)),
    ("information-global-dominant-every-nlp",
     "global trust region; shrunk plans; dominance every image",
     _adaptive("information-global-dominant-every-nlp", Information,
               lambda: CMAES(scope="global", **TRUST), timing=NLPTiming,
               acceptance=_dominant_every)),
    (RECOMMENDED, "default: global CMA-ES if short of time, else greedy/trust",
     _adaptive(RECOMMENDED, Information, CMAES, timing=NLPTiming, lattice=FootprintLattice,
               gate=_paced_gate)),
    ("lawnmower", "boustrophedon coverage at 8.66 m, lanes one footprint apart",
     Lawnmower),
):  # fmt: skip
    _preset(_name, _doc, _factory)


def _entry(name: str) -> tuple[dict, str]:
    """The ``[formulation]`` table and description of a catalogue entry."""
    if name not in _CATALOGUE:
        import tomllib

        entry = _catalogue_files()[name]
        source = f"formulations/{CATALOGUE_DIR}/{entry.name}"
        try:
            table = tomllib.loads(entry.read_text())[formulation_io.TABLE]
        except (tomllib.TOMLDecodeError, KeyError) as exc:  # pragma: no cover - shipped
            raise ValueError(f"{source}: not a formulation file ({exc})") from None
        if table.get("name") != name:  # pragma: no cover - tests check every entry
            raise ValueError(f"{source}: formulation.name must be {name!r}")
        _CATALOGUE[name] = (table, str(table.get("description", "")))
    return _CATALOGUE[name]


def catalogue() -> list[str]:
    """The catalogue's names, sorted."""
    return list(_catalogue_files())


def presets() -> list[str]:
    """The presets' names, in the order ``ipp-opt formulations`` lists them."""
    return list(_PRESETS)


def registered() -> list[str]:
    """The presets and the names :func:`register` added (plugins), in that order."""
    return list(_REGISTRY)


def names() -> list[str]:
    """Every name :func:`get` takes: :func:`registered`, then :func:`catalogue`."""
    return [*_REGISTRY, *(n for n in _catalogue_files() if n not in _REGISTRY)]


def describe(name: str) -> str:
    """The one-line description of ``name``."""
    if name in _REGISTRY:
        return _REGISTRY[name][1]
    if name in _catalogue_files():
        return _entry(name)[1]
    raise _unknown(name)


def get(name: str):
    """A fresh formulation object for ``name`` (a preset, a catalogue entry, or one
    registered)."""
    if name in _REGISTRY:
        return _REGISTRY[name][0]()
    if name not in _catalogue_files():
        raise _unknown(name)
    if name in _RESOLVING:
        chain = " -> ".join([*_RESOLVING[_RESOLVING.index(name) :], name])
        raise ValueError(f"catalogue entry {name!r} is its own base ({chain})")
    table, _ = _entry(name)
    _RESOLVING.append(name)
    try:
        return formulation_io.from_table(table, lookup=get)
    except ValueError as exc:
        raise ValueError(f"formulations/{CATALOGUE_DIR}/{name}.toml: {exc}") from None
    finally:
        _RESOLVING.pop()


def _unknown(name) -> ValueError:
    return ValueError(
        f"unknown formulation {name!r}; choose one of: {', '.join(_REGISTRY)}, or one of the "
        f"{len(_catalogue_files())} in the catalogue (ipp-opt formulations --all)"
    )


def from_file(path):
    """The formulation of the ``[formulation]`` table in the TOML file ``path``
    (:func:`ipp_opt.formulation_io.load`).  Its ``name`` must not be a known name unless
    it is made of the same parts, so a label in results stays one formulation."""
    f = formulation_io.load(path, lookup=get)
    name = getattr(f, "name", None)
    if name in _REGISTRY or name in _catalogue_files():
        try:
            known = formulation_io.to_table(get(name))
        except ValueError:
            known = None
        if known != formulation_io.to_table(f):
            raise ValueError(
                f"{path}: formulation.name: {name!r} is already a formulation with other parts "
                "(see ipp-opt formulations show); choose another name"
            )
    return f


# ------------------------------------------------------------------------------ plugins

_PLUGINS: list[tuple] = []  # what was loaded, in order, as workers load it again
_LOADED: set = set()


def plugins() -> tuple[tuple, ...]:
    """The plugins loaded in this process, as :func:`load_plugins` takes them (a sweep
    hands them to its workers): ``("file", path, source, module)``, ``("module", name)``
    or ``("entry-point", name, value)``."""
    return tuple(_PLUGINS)


def _module_name(path: Path) -> str:
    stem = "".join(c if c.isalnum() or c == "_" else "_" for c in path.stem)
    return f"ipp_opt_plugin_{stem}_{hashlib.sha256(str(path).encode()).hexdigest()[:8]}"


def load_plugin(spec) -> tuple:
    """Import a plugin: a ``.py`` file (a path: it ends in ``.py`` or holds a ``/``), an
    importable module name, or a tuple from :func:`plugins`.  Importing it runs its
    :func:`register` and :func:`register_part` calls; a plugin already loaded is not run
    again.  Returns the tuple :func:`plugins` lists it as.  Any failure is a
    ``ValueError`` naming the plugin."""
    if isinstance(spec, tuple | list):
        kind, *rest = spec
        if kind == "file":
            path, source, module = rest
            return _load_file(Path(path), source, module, str(path))
        if kind == "module":
            return _load_module(rest[0])
        if kind == "entry-point":
            return _load_entry_point(metadata.EntryPoint(rest[0], rest[1], ENTRY_POINT_GROUP))
        raise ValueError(f"unknown plugin {spec!r}")
    text = os.fspath(spec)
    if text.endswith(".py") or "/" in text or os.sep in text:
        path = Path(text).expanduser().resolve()
        try:
            source = path.read_text()
        except FileNotFoundError:
            raise ValueError(f"--plugin {text!r}: no such file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"--plugin {text!r}: cannot be read: {exc}") from None
        return _load_file(path, source, _module_name(path), text)
    return _load_module(text)


def _run(key, record: tuple, what: str, load: Callable[[], None]) -> tuple:
    if key in _LOADED:
        return record
    try:
        load()
    except Exception as exc:  # noqa: BLE001 - a plugin's failure, in one line
        message = " ".join(str(exc).split())
        raise ValueError(f"{what}: {type(exc).__name__}: {message}") from None
    _LOADED.add(key)
    _PLUGINS.append(record)
    return record


def _load_file(path: Path, source: str, module: str, shown: str) -> tuple:
    def load():
        spec = importlib.util.spec_from_loader(module, loader=None, origin=str(path))
        mod = importlib.util.module_from_spec(spec)
        mod.__file__ = str(path)
        sys.modules[module] = mod  # dataclasses and pickle look classes up here
        try:
            exec(compile(source, str(path), "exec"), mod.__dict__)  # noqa: S102 - a plugin
        except BaseException:
            sys.modules.pop(module, None)
            raise

    return _run(("file", module), ("file", str(path), source, module), f"--plugin {shown!r}", load)


def _load_module(name: str) -> tuple:
    def load():
        if name in sys.modules:  # imported already (its registrations ran then)
            return
        importlib.import_module(name)

    return _run(("module", name), ("module", name), f"--plugin {name!r}", load)


def _load_entry_point(ep) -> tuple:
    def load():
        obj = ep.load()
        if callable(obj) and not isinstance(obj, type):  # a registration hook
            obj()

    what = f"plugin entry point {ep.name!r} ({ep.value}) of group {ENTRY_POINT_GROUP}"
    return _run(("entry-point", ep.value), ("entry-point", ep.name, ep.value), what, load)


def load_plugins(specs) -> list[tuple]:
    """:func:`load_plugin` each of ``specs`` in order."""
    return [load_plugin(s) for s in specs or ()]


def entry_points() -> list:
    """The installed packages' entry points of the group ``ipp_opt.plugins``."""
    return list(metadata.entry_points(group=ENTRY_POINT_GROUP))


def load_entry_points() -> list[tuple]:
    """Load every installed ``ipp_opt.plugins`` entry point (a module, imported, or a
    function, imported and called); ``ipp-opt`` does this at start."""
    return [_load_entry_point(ep) for ep in entry_points()]
